"""Constant-normal-stress simple shear of the soil in a periodic cell: no walls, no gravity.

What the split ring (``shear.py``) measures is the soil and its cell together: about twelve
grains across, rings, a gap and a platen. Here the soil alone is sheared, homogeneously: a
periodic cell (YADE's ``O.periodic``) holds ``n_particles`` grains of the study's size
distribution, so the sample has no boundary at all.

1. Preparation: one specimen per seed. A loose cloud is compacted isotropically to
   ``prep_stress_kPa`` under a reference law that does not depend on the parameters under test
   (frictionless, no rolling resistance, no adhesion, restitution 0.5, Cundall's damping 0.5: a
   dense specimen, as the ring's is filled frictionless), so that every design point and every
   bond strength of a seed starts from the same grains at the same places (``specimen_hash``).
   The test's own law then brings that specimen to equilibrium at the same stress with its
   friction; with ``bonds.bond_strength_Pa`` > 0 it is left to come to rest and the grains in
   contact are bonded (``bonds.py``), as in the ring. Every load starts from this state.
2. Consolidation: one-dimensional, as in a shear box: the vertical stress (zz) is brought to
   the load by ``PeriTriaxController`` while the cell's two lateral sizes stay fixed, until the
   stress is within 0.5 % and the unbalanced force below 0.01.
3. Shearing: the cell's velocity gradient gets a constant xz component (the x velocity grows
   with z: simple shear) at the rate that gives the inertial number
   ``inertial_number`` = rate d50 sqrt(rho_p / sigma) at this load, with rho_p the density
   simulated; the controller keeps the vertical stress at the load and the lateral sizes
   fixed, as the split box does. Stresses are the cell's (Love-Weber, ``utils.getStress``).
   Density scaling is not used: at a given inertial number, the steps a strain takes do not
   depend on the density (the time step grows as sqrt(rho) and the rate falls as 1/sqrt(rho)).

Per load: the peak stress ratio tau/sigma (the maximum of an 11-sample moving average) and
the shear strain at it; the critical state, the mean over the strain past
``critical_state_from`` of ``shear_strain`` (flagged when the sample still dilates or contracts
there: |d eps_v / d gamma| > 0.05); the dilatancy d eps_v / d gamma (positive: dilation) at the
peak and in the critical state; the mechanical coordination number; the inertial number; the
overlaps. The Mohr-Coulomb envelopes of the peak and of the critical state are fitted by the
package from ``peak_shear_stress_kPa`` and ``critical_shear_stress_kPa``.

Usage: /usr/bin/python3 simple_shear.py PARAMS.json RESULT.json
"""

import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bonds  # noqa: E402
import contact  # noqa: E402

PREP_SOLID_FRACTION = 0.25  # the loose cloud the cell is sized for
PREP_DAMPING = 0.5
PREP_STEPS = 10000  # nominal steps of the compaction from the cloud (sets its strain rate)
STRESS_TOL = 0.005  # consolidated: the vertical stress within this share of the load
UNBALANCED_TOL = 0.01  # and the unbalanced force (mean resultant / mean contact force) below this
# (0.05 for the frictionless preparation: a frictionless packing is marginally stable, and its
# unbalanced force hovered at 0.02-0.05 for 50 000 steps; it sets the density, not the stresses)
UNBALANCED_TOL_PREP = 0.05
MAX_CONSOLIDATION_CHUNKS = 400  # of 200 steps
SAMPLES = 400  # records per load
SMOOTH = 11  # samples in the moving average of the stress ratio
STEADY_DILATANCY = 0.05  # |d eps_v / d gamma| above which the end of a load is no critical state


def mean_grain_volume(d, cum):
    """Number-mean grain volume of a mass-based size distribution (each class at its mid size)."""
    inv = 0.0
    for k in range(1, len(d)):
        w = cum[k] - cum[k - 1]
        if w > 0:
            inv += w / (math.pi / 6 * (0.5 * (d[k - 1] + d[k])) ** 3)
    return 1.0 / inv


def moving_average(xs, n=SMOOTH):
    out, s = [], 0.0
    for k, x in enumerate(xs):
        s += x
        if k >= n:
            s -= xs[k - n]
        out.append(s / min(k + 1, n))
    return out


def slope(xs, ys):
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sxx if sxx > 0 else 0.0


# the law the specimen is prepared with, whatever the contact parameters under test: every design
# point and bond strength of a seed then starts from the same grains at the same places. The steel's
# too: the cell has no steel, but the time step follows the most damped contact of the scene's
# materials, and with the screening's soil-steel restitution of 0.25 the specimen of seed 1 was
# another one (its steps smaller, its compaction faster in time) than at 0.6
REFERENCE_CONTACT = {"restitution_soil": 0.5, "restitution_soil_tangential": 0.5, "friction_soil": 0.0,
                     "rolling_soil": 0.0, "surface_energy_J_m2": 0.0, "adhesion": False,
                     "restitution_steel": 0.5, "friction_steel": 0.0, "rolling_steel": 0.0}


def stress(utils):
    s = utils.getStress()
    return [[s[i, j] for j in range(3)] for i in range(3)]


def consolidate(O, utils, goal, what, mask, tol, warnings):
    """Step until the controlled stresses are at ``goal`` and the sample is in equilibrium."""
    axes = [k for k in range(3) if mask & (1 << k)]
    for n in range(MAX_CONSOLIDATION_CHUNKS):
        contact.advance(O, 200)
        s = stress(utils)
        ok = all(abs(s[k][k] / -goal - 1) < STRESS_TOL for k in axes)
        unbalanced = utils.unbalancedForce()
        if n % 25 == 0:
            print(f"{what}: stress {', '.join(f'{-s[k][k] / 1e3:.1f}' for k in axes)} of "
                  f"{goal / 1e3:g} kPa, unbalanced force {unbalanced:.3f}", file=sys.stderr, flush=True)
        if ok and unbalanced < tol:
            return True
    warnings.append(f"{what}: not in equilibrium after {200 * MAX_CONSOLIDATION_CHUNKS} steps")
    return False


def controller(ns, p):
    return ns["PeriTriaxController"](goal=(-p, -p, -p), stressMask=7, dynCell=True, maxUnbalanced=UNBALANCED_TOL,
                                     relStressTol=STRESS_TOL, globUpdate=5, maxStrainRate=(1.0, 1.0, 1.0),
                                     label="triax")


def specimen(ns, doc, warnings):
    """The seed's specimen: a loose cloud compacted isotropically to ``prep_stress_kPa`` under the
    reference law (frictionless, no rolling resistance, no adhesion, no bonds, Cundall's damping):
    its grains (centre, radius), its cell, the steps it took and its hash."""
    import copy
    import hashlib

    from yade import pack, utils
    from yade.minieigenHP import Matrix3

    ref = copy.deepcopy(doc)
    ref["contact"].update(REFERENCE_CONTACT)
    ref["bonds"]["bond_strength_Pa"] = 0.0
    g, m = doc["geometry"], doc["material"]
    sc = contact.Scene(ns, ref)
    O = sc.O
    d = m["psd_diameters_m"]
    side = (g["n_particles"] * mean_grain_volume(d, m["psd_cumulative"]) / PREP_SOLID_FRACTION) ** (1 / 3)
    O.periodic = True
    O.cell.hSize = Matrix3(side, 0, 0, 0, side, 0, 0, 0, side)
    sp = pack.SpherePack()
    sp.makeCloud((0, 0, 0), (side, side, side), num=g["n_particles"], periodic=True, psdSizes=d,
                 psdCumm=m["psd_cumulative"], distributeMass=True, seed=doc["seed"] + 1)
    ids = list(O.bodies.append([utils.sphere(cen, rad, material=sc.soil) for cen, rad in sp]))
    if len(ids) < 0.98 * g["n_particles"]:
        warnings.append(f"the cloud holds {len(ids)} of the {g['n_particles']} grains asked for")
    p = g["prep_stress_kPa"] * 1e3
    triax = controller(ns, p)
    sc.engines(extra=[triax], gravity=(0, 0, 0))
    triax.maxStrainRate = (0.5 / (PREP_STEPS * sc.dt),) * 3
    O.engines[-1].damping = PREP_DAMPING
    print(f"preparing {len(ids)} grains in a periodic cell {side * 1e3:.1f} mm wide", file=sys.stderr, flush=True)
    consolidate(O, utils, p, "preparation", 7, UNBALANCED_TOL_PREP, warnings)
    grains = [(tuple(O.bodies[i].state.pos), O.bodies[i].shape.radius) for i in ids]
    h = hashlib.sha256(repr([(tuple(round(x, 9) for x in c), round(r, 9)) for c, r in grains]).encode())
    return grains, Matrix3(O.cell.hSize), O.iter, h.hexdigest()[:16]


def run(ns, doc):
    from yade import utils
    from yade.minieigenHP import Matrix3

    g, c, m = doc["geometry"], doc["control"], doc["material"]
    warnings = []
    grains0, cell0, specimen_steps, specimen_hash = specimen(ns, doc, warnings)
    # the test's own law on that specimen: brought to equilibrium at the preparation stress with its
    # friction (and damping 0.5: still the preparation), then bonded where bonds are asked for
    sc = contact.Scene(ns, doc)
    O = sc.O
    warnings += sc.warnings
    bonded = bonds.active(doc)
    if bonded:
        bonds.bonded_soil(sc)
    d, rho = m["psd_diameters_m"], m["particle_density_kg_m3"]
    d50 = 0.5 * (d[0] + d[-1])
    O.periodic = True
    O.cell.hSize = cell0
    ids = list(O.bodies.append([utils.sphere(cen, rad, material=sc.soil) for cen, rad in grains0]))
    grains = set(ids)
    p_prep = g["prep_stress_kPa"] * 1e3
    triax = controller(ns, p_prep)
    sc.engines(extra=[triax], gravity=(0, 0, 0))
    bond_ip2 = bonds.install(sc) if bonded else None
    rate_prep = 0.5 / (PREP_STEPS * sc.dt)
    triax.maxStrainRate = (rate_prep,) * 3
    newton = O.engines[-1]
    newton.damping = PREP_DAMPING
    consolidate(O, utils, p_prep, "the specimen under the test's law", 7, UNBALANCED_TOL_PREP, warnings)
    newton.damping = doc["bonds"]["numerical_damping"]
    settle_steps = 0
    if bonded:
        settle_steps, _ = bonds.settle(O, grains)
    n_bonds = bonds.bond_now(O, bond_ip2) if bonded else 0
    vol = sum(4 / 3 * math.pi * O.bodies[i].shape.radius ** 3 for i in ids)
    solid_fraction = vol / O.cell.volume
    prep_side = O.cell.hSize[0, 0]
    O.saveTmp("prepared")
    prep_steps, prep_time = O.iter, O.time
    counts = {"steps": specimen_steps + prep_steps, "sim_time_s": prep_time}
    results, series = [], {}
    for sigma_kPa in g["normal_stresses_kPa"]:
        O.loadTmp("prepared")
        triax = next(e for e in O.engines if type(e).__name__ == "PeriTriaxController")
        sigma = sigma_kPa * 1e3
        rate = g["inertial_number"] / (d50 * math.sqrt(rho / sigma))
        O.cell.trsf = Matrix3.Identity  # the lateral sizes held at those of the specimen
        triax.goal = (0, 0, -sigma)
        triax.stressMask = 4
        triax.maxStrainRate = (rate_prep,) * 3
        consolidate(O, utils, sigma, f"{sigma_kPa:g} kPa consolidation", 4, UNBALANCED_TOL, warnings)
        h0 = O.cell.hSize[2, 2]
        solid_consolidated = vol / O.cell.volume
        triax.maxStrainRate = (5 * rate,) * 3
        vg = Matrix3(O.cell.velGrad)
        vg[0, 2] = rate
        O.cell.velGrad = vg
        n_steps = int(g["shear_strain"] / (rate * sc.dt))
        every = max(1, n_steps // SAMPLES)
        t0, i0 = O.time, O.iter
        gam, ratio, sig_zz, tau, eps_v, coord = [], [], [], [], [], []
        print(f"{sigma_kPa:g} kPa: shearing to gamma = {g['shear_strain']:g} in {n_steps} steps",
              file=sys.stderr, flush=True)
        next_report = 0.1
        while O.iter - i0 < n_steps and O.time - t0 < c["max_sim_time_s"]:
            contact.advance(O, every)
            s = stress(utils)
            gam.append(rate * (O.time - t0))
            tau.append(s[0][2])  # positive against a positive shear rate
            sig_zz.append(-s[2][2])
            ratio.append(tau[-1] / sig_zz[-1] if sig_zz[-1] > 0 else 0.0)
            eps_v.append(math.log(O.cell.hSize[2, 2] / h0))
            coord.append(2 * bonds.contacts(O, grains) / len(ids))
            if gam[-1] >= next_report * g["shear_strain"]:
                print(f"{sigma_kPa:g} kPa: gamma {gam[-1]:.3f} of {g['shear_strain']:g}, tau/sigma "
                      f"{ratio[-1]:.3f}", file=sys.stderr, flush=True)
                next_report += 0.1
            if len(gam) % 20 == 0:
                fast = max(O.bodies[i].state.vel.norm() for i in ids)
                if fast > max(20.0, 1000 * rate * prep_side):
                    raise RuntimeError(f"{sigma_kPa:g} kPa shearing: the sample is unstable (a grain at "
                                       f"{fast:.3g} m/s, shear speed across the cell {rate * prep_side:.3g} m/s)")
        if O.iter - i0 < n_steps:
            warnings.append(f"{sigma_kPa:g} kPa: stopped at gamma = {gam[-1]:.3f} by control.max_sim_time_s")
        counts["steps"] += O.iter - prep_steps
        counts["sim_time_s"] += O.time - prep_time
        smooth = moving_average(ratio)
        k_peak = max(range(len(smooth)), key=lambda k: smooth[k])
        rising = k_peak >= len(smooth) - SMOOTH
        k_cs = next(k for k, x in enumerate(gam) if x >= g["critical_state_from"] * g["shear_strain"])
        cs_ratio = sum(ratio[k_cs:]) / len(ratio[k_cs:])
        cs_sigma = sum(sig_zz[k_cs:]) / len(sig_zz[k_cs:])
        lo, hi = max(0, k_peak - SMOOTH), min(len(gam), k_peak + SMOOTH + 1)
        dil_peak = slope(gam[lo:hi], eps_v[lo:hi])
        dil_cs = slope(gam[k_cs:], eps_v[k_cs:])
        cs_drift = slope(gam[k_cs:], ratio[k_cs:])  # change of the stress ratio per unit strain
        peak_sigma = sum(sig_zz[lo:hi]) / (hi - lo)
        inertial = rate * d50 * math.sqrt(rho / sigma)
        if rising:
            warnings.append(f"{sigma_kPa:g} kPa: no peak within gamma = {g['shear_strain']:g}; the ratio at the "
                            "end is reported")
        if abs(dil_cs) > STEADY_DILATANCY:
            warnings.append(f"{sigma_kPa:g} kPa: no critical state by gamma = {g['shear_strain']:g} "
                            f"(d eps_v / d gamma = {dil_cs:.3f})")
        if abs(cs_sigma / sigma - 1) > 0.02:
            warnings.append(f"{sigma_kPa:g} kPa: the vertical stress held {cs_sigma / 1e3:.1f} kPa on average")
        ov, ov_mean = sc.overlap_ratios()
        if ov_mean > 0.01:
            warnings.append(f"{sigma_kPa:g} kPa: overlap above 1 % of radius: mean {100 * ov_mean:.2f} %, "
                            f"largest {100 * ov:.2f} %")
        results.append({
            "normal_stress_kPa": sigma_kPa, "peak_stress_ratio": smooth[k_peak],
            "peak_shear_stress_kPa": smooth[k_peak] * peak_sigma / 1e3, "strain_at_peak": gam[k_peak],
            "peak_found": not rising, "critical_stress_ratio": cs_ratio,
            "critical_shear_stress_kPa": cs_ratio * cs_sigma / 1e3, "critical_state_drift": cs_drift,
            "dilatancy_at_peak": dil_peak, "dilatancy_critical": dil_cs, "volumetric_strain_at_end": eps_v[-1],
            "coordination_at_peak": coord[k_peak], "coordination_critical": sum(coord[k_cs:]) / len(coord[k_cs:]),
            "solid_fraction_consolidated": solid_consolidated, "shear_rate_1_s": rate, "inertial_number": inertial,
            "mean_normal_stress_kPa": cs_sigma / 1e3, "max_overlap_ratio": ov, "mean_overlap_ratio": ov_mean,
            "lateral_strain": max(abs(math.log(O.cell.trsf[k, k])) for k in (0, 1)),
            "bonds_at_end": bonds.intact(O) if bonded else 0, "steps": O.iter - i0})
        series[f"load{int(sigma_kPa)}"] = {"shear_strain": gam, "shear_stress_kPa": [t / 1e3 for t in tau],
                                           "normal_stress_kPa": [s / 1e3 for s in sig_zz],
                                           "stress_ratio": ratio, "volumetric_strain": eps_v,
                                           "coordination": coord}
    metrics = {
        "loads": results, "particles": len(ids), "cell_size_m": prep_side, "solid_fraction": solid_fraction,
        "particle_density_kg_m3": rho, "bulk_density_kg_m3": rho * solid_fraction, "timestep_s": sc.dt,
        "bonds_made": n_bonds, "bond_settle_steps": settle_steps, "preparation_steps": specimen_steps + prep_steps,
        "specimen_hash": specimen_hash, "specimen_steps": specimen_steps,
        "normal_stress_kPa": [r["normal_stress_kPa"] for r in results],
        "peak_shear_stress_kPa": [r["peak_shear_stress_kPa"] for r in results],
        "critical_shear_stress_kPa": [r["critical_shear_stress_kPa"] for r in results],
    }
    return metrics, series, warnings, counts


if __name__ == "__main__":
    contact.main(run, __file__)
