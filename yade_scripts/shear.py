"""Direct shear of a split ring under constant vertical load (the paper's section 2.2).

The cell: a lower ring (fixed) and an upper ring (moving) of facets, ``box_diameter_m``
across, with a ``gap_m`` between them at mid-height of the sample, a fixed bottom and a
free top platen. Not YADE's KinemCNLEngine, which is a simple-shear box.

1. Filling: grains are rained into the ring without friction (the dense state of a
   compacted specimen), trimmed at the ring height (``sample_height_m``), and given the
   particle density at which the specimen has the measured bulk density
   (rho_p = bulk density / solid fraction); then their real friction is switched on. With
   ``bonds.bond_strength_Pa`` > 0 the specimen is left to come to rest (its contacts no longer
   changing) and the grains in contact are then bonded (``bonds.py``). This
   packing is kept in memory and every vertical stress starts from it.
2. Consolidation: the platen, free to move vertically, carries sigma x area
   (a ForceEngine); it has settled when its speed is below 1 % of the shear speed.
3. Shearing: the upper ring and the platen move horizontally at ``shear_velocity_m_s``;
   shear stress (the horizontal force that the grains below the shear plane exert on
   the grains above it, over the nominal area; the apparatus' own measure, the
   horizontal reaction of the lower ring and base, is recorded beside it: with grains
   this coarse it includes the ring edge pushing grains, which lab-sized grains escape),
   normal stress (the contact force on the platen over the area) and the platen's
   vertical displacement are recorded against the horizontal displacement.

A load stops before the stated displacement once its peak is behind it: the stress (an
11-sample moving average) 10 % below its running maximum, ``stop_after_peak_m`` past that
maximum (0: never).

The result per stress: the peak shear stress, or the stress at the end of the stated
displacement when the stress is still rising (flagged); the inertial number
I = (v / 10 d50) d50 sqrt(rho_p / sigma), the shear band taken as ten grains thick.

Usage: /usr/bin/python3 shear.py PARAMS.json RESULT.json
"""

import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bonds  # noqa: E402
import contact  # noqa: E402

RAMP_S = 0.02  # s over which the vertical load is applied


def annulus(z, r_in, r_out, material, utils, n=16):
    """A flat ring of facets at height z between radii r_in and r_out (the polygon's inner
    edges lie outside the circle r_in, so the flange never reaches into the cell)."""
    r_in /= math.cos(math.pi / n)
    out = []
    for k in range(n):
        a0, a1 = 2 * math.pi * k / n, 2 * math.pi * (k + 1) / n
        p = [(r * math.cos(a), r * math.sin(a), z) for r in (r_in, r_out) for a in (a0, a1)]
        out.append(utils.facet([p[0], p[2], p[3]], material=material))
        out.append(utils.facet([p[0], p[3], p[1]], material=material))
    return out


STOP_SMOOTH = 11  # samples (of 200 per test) in the moving average that the stop rule watches
STOP_DROP = 0.10  # how far below its running maximum that average must have fallen


def stop_index(xs, taus, after_m):
    """The first sample at which the peak is behind the test, or None.

    The peak is behind once the moving average of the last ``STOP_SMOOTH`` samples has
    fallen ``STOP_DROP`` below its running maximum and the box has moved ``after_m`` since
    that maximum; ``after_m`` = 0 never stops (the whole displacement is sheared).
    """
    if after_m <= 0:
        return None
    best, x_best = -math.inf, 0.0
    for k in range(STOP_SMOOTH - 1, len(taus)):
        s = sum(taus[k - STOP_SMOOTH + 1:k + 1]) / STOP_SMOOTH
        if s > best:
            best, x_best = s, xs[k]
        elif xs[k] - x_best >= after_m and s < (1 - STOP_DROP) * best:
            return k
    return None


def peak_of(taus, w=None):
    """Peak of a shear record: the mean over ``w`` samples either side of its maximum (by
    default 2.5 % of the record's length), and whether the maximum is at the end (the stress
    still rising)."""
    k_peak = max(range(len(taus)), key=lambda k: taus[k])
    w = max(1, len(taus) // 40) if w is None else w
    lo, hi = max(0, k_peak - w), min(len(taus), k_peak + w + 1)
    return sum(taus[lo:hi]) / (hi - lo), k_peak, k_peak >= len(taus) - w - 1


def run(ns, doc):
    from yade import geom, pack, utils

    g, c, m = doc["geometry"], doc["control"], doc["material"]
    sc = contact.Scene(ns, doc)
    O = sc.O
    bonded = bonds.active(doc)
    if bonded:
        bonds.bonded_soil(sc)
    R, H, gap = g["box_diameter_m"] / 2, g["sample_height_m"], g["gap_m"]
    area = math.pi * R * R
    d = m["psd_diameters_m"]
    d50 = 0.5 * (d[0] + d[-1])
    z_split = H / 2
    h_fill = 4.0 * H
    lower = geom.facetCylinder((0, 0, z_split / 2), R, z_split, wallMask=4, segmentsNumber=40,
                               material=sc.smooth, color=(0.5, 0.5, 0.5))
    upper = geom.facetCylinder((0, 0, z_split + gap + (h_fill - z_split - gap) / 2), R, h_fill - z_split - gap,
                               wallMask=4, segmentsNumber=40, material=sc.smooth, color=(0.7, 0.7, 0.7))
    # flanges: the rings of the apparatus are thick; thin facet rings would open a slot as
    # wide as the displacement beside the gap, through which grains left the cell
    w = g["shear_displacement_m"] + 2 * d[-1]
    lower += annulus(z_split, R, R + w, sc.smooth, utils)
    upper += annulus(z_split + gap, R, R + w, sc.smooth, utils)
    lower_ids = sc.add_wall_bodies(O.bodies.append(lower))
    upper_ids = sc.add_wall_bodies(O.bodies.append(upper))
    base_id = sc.add_wall_bodies(O.bodies.append(utils.wall((0, 0, 0), axis=2, material=sc.steel)))[0]
    # fill: 15 % more grains than a sample of solid fraction 0.62 needs, rained in without
    # friction, then trimmed at the ring height like a specimen cut into its ring
    rho = m["particle_density_kg_m3"]
    v_need = 0.62 * area * H * 1.15
    sp = pack.SpherePack()
    side = R * 0.99
    sp.makeCloud((-side, -side, 0.3 * d[-1]), (side, side, h_fill * 0.98), num=-1, psdSizes=d,
                 psdCumm=m["psd_cumulative"], distributeMass=True, seed=doc["seed"] + 1, porosity=0.6)
    grains = [(cen, rad) for cen, rad in sp if math.hypot(cen[0], cen[1]) < R - rad * 1.05]
    grains.sort(key=lambda gr: gr[0][2])  # the lowest first: a short fall (sizes do not depend on height)
    chosen, vol = [], 0.0
    for cen, rad in grains:
        if vol >= v_need or (g["n_particles"] > 0 and len(chosen) >= g["n_particles"]):
            break
        chosen.append((cen, rad))
        vol += 4 / 3 * math.pi * rad ** 3
    if g["n_particles"] == 0 and vol < 0.98 * v_need:
        raise RuntimeError(f"the fill region holds only {vol:.3e} of {v_need:.3e} m3 of grains")
    ids = O.bodies.append([utils.sphere(cen, rad, material=sc.soil) for cen, rad in chosen])
    sc.engines()
    bond_ip2 = bonds.install(sc) if bonded else None
    ip2 = O.engines[2].physDispatcher.functors[0]
    ip2_friction = ip2.frictAngle
    ip2.frictAngle = sc.pair(0.0, 0.0, 0.0)  # frictionless filling: a dense sample
    if bonded:
        bond_ip2.frictAngle = ip2.frictAngle
    newton = O.engines[-1]
    newton.gravity = (0, 0, -10 * 9.81)  # filling under 10 g: the same packing, sooner
    # and with Cundall's local damping (the specimen's preparation is not the contact law being
    # calibrated); frictionless grains still keep moving, so the filling usually runs to 0.3 s
    newton.damping = 0.5
    t0 = O.time
    while True:
        contact.advance(O, 100)
        vmax = max(O.bodies[i].state.vel.norm() for i in ids)
        if (O.time - t0 > 0.01 and vmax < 0.1) or O.time - t0 > 0.3:
            break
    newton.gravity = (0, 0, -9.81)
    newton.damping = doc["bonds"]["numerical_damping"]
    if g["n_particles"] == 0:
        for i in list(ids):
            b = O.bodies[i]
            if b.state.pos[2] > H:
                O.bodies.erase(i)
        ids = [i for i in ids if O.bodies[i] is not None]
        contact.advance(O, 200)
    vol = sum(4 / 3 * math.pi * O.bodies[i].shape.radius ** 3 for i in ids)
    solid_fraction = vol / (area * H)
    # particle density such that the specimen has the measured bulk density
    rho_p = m["bulk_density_kg_m3"] / solid_fraction if g["n_particles"] == 0 else rho
    for i in ids:
        b = O.bodies[i]
        r = b.shape.radius
        b.state.mass = rho_p * 4 / 3 * math.pi * r ** 3
        b.state.inertia = (0.4 * b.state.mass * r * r,) * 3
    mass = rho_p * vol
    ip2.frictAngle = ip2_friction
    if bonded:
        bond_ip2.frictAngle = ip2_friction
    tan_ss, tan_st = doc["contact"]["friction_soil"], doc["contact"]["friction_steel"]
    spheres = set(ids)
    for i in O.interactions:
        if i.isReal:
            both = i.id1 in spheres and i.id2 in spheres
            smooth = any(O.bodies[k].material.id == sc.smooth for k in (i.id1, i.id2))
            i.phys.tangensOfFrictionAngle = tan_ss if both else (0.0 if smooth else tan_st)
    settle_steps = 0
    if bonded:  # the specimen as cut, come to rest (bonds.settle): a bonded soil
        settle_steps, _ = bonds.settle(O, spheres)
    n_bonds = bonds.bond_now(O, bond_ip2) if bonded else 0
    z_top = max(O.bodies[i].state.pos[2] + O.bodies[i].shape.radius for i in ids)
    platen = utils.wall((0, 0, z_top + 0.1 * d[0]), axis=2, sense=-1, material=sc.steel)
    pid = O.bodies.append(platen)
    sc.add_wall_bodies([pid])
    pb = O.bodies[pid]
    pb.dynamic = True
    pb.state.mass = mass
    pb.state.inertia = (1, 1, 1)
    pb.state.blockedDOFs = "xyXYZ"
    force_engine = ns["ForceEngine"](ids=[pid], force=(0, 0, 0), label="platenLoad")
    O.engines = O.engines[:-1] + [force_engine, O.engines[-1]]
    upper_x0 = O.bodies[upper_ids[0]].state.pos[0]
    O.saveTmp("filled")
    # every load restarts from the filled sample (loadTmp rewinds O.iter and O.time): the
    # steps and simulated time of the run are the filling's plus every load's own
    fill_steps, fill_time = O.iter, O.time
    counts = {"steps": fill_steps, "sim_time_s": fill_time}
    filled_height = z_top
    print(f"ring: {len(ids)} grains filled to {z_top * 1e3:.1f} mm, particle density {rho_p:.0f} kg/m3, "
          f"{len(g['normal_stresses_kPa'])} loads to shear {g['shear_displacement_m'] * 1e3:g} mm each",
          file=sys.stderr, flush=True)
    v = g["shear_velocity_m_s"]
    sample_every = max(1, int(g["shear_displacement_m"] / v / sc.dt / 200))
    results, series, warnings = [], {}, list(sc.warnings)
    # grains of a quasi-static test move at about the shear speed, but a grain pinched at the
    # edge of the moving ring is flicked at up to 6 m/s (seen at 250 and 400 kPa); an
    # unstable step gave 1100 m/s, and a grain that leaves the cell fails the run anyway
    v_limit = max(20.0, 300 * v)

    def check_sample(stage):
        """A grain far faster than the box, or outside it, means the run is not a direct shear test."""
        fast, out, where = 0.0, 0, None
        for i in ids:
            b = O.bodies[i]
            p = b.state.pos
            if b.state.vel.norm() > fast:
                fast, where = b.state.vel.norm(), p
            if math.hypot(p[0] - (0 if p[2] < z_split else O.bodies[upper_ids[0]].state.pos[0] - upper_x0), p[1]) \
                    > R + d[-1] or not -d[-1] < p[2] < h_fill:
                out += 1
        if fast > v_limit or out:
            raise RuntimeError(f"{stage}: the sample is unstable ({out} grains left the cell, fastest grain "
                               f"{fast:.3g} m/s at ({where[0]:.4f}, {where[1]:.4f}, {where[2]:.4f}) m, against a "
                               f"shear speed of {v:g} m/s)")
    for sigma_kPa in g["normal_stresses_kPa"]:
        O.loadTmp("filled")
        pb = O.bodies[pid]
        fe = [e for e in O.engines if isinstance(e, ns["ForceEngine"])][0]
        F = sigma_kPa * 1e3 * area
        # consolidation: the load rises linearly over RAMP_S (applied at once, it slammed the
        # platen into the sample and squeezed grains out through the gap at 10 m/s)
        t0 = O.time
        while True:
            ramp = min(1.0, (O.time - t0) / RAMP_S)
            fe.force = (0, 0, -(ramp * F - pb.state.mass * 9.81))
            contact.advance(O, 200)
            if ramp >= 1 and O.time - t0 > RAMP_S + 0.005 and abs(O.bodies[pid].state.vel[2]) < 0.01 * v:
                break
            if O.time - t0 > 0.5:
                warnings.append(f"{sigma_kPa:g} kPa: consolidation did not settle in 0.5 s")
                break
        check_sample(f"{sigma_kPa:g} kPa consolidation")
        print(f"ring: {sigma_kPa:g} kPa: consolidated in {O.time - t0:.3f} s; shearing", file=sys.stderr, flush=True)
        z0 = O.bodies[pid].state.pos[2]
        for fid in upper_ids:
            O.bodies[fid].state.vel = (v, 0, 0)
        O.bodies[pid].state.vel = (v, 0, O.bodies[pid].state.vel[2])
        xs, taus, taus_plane, sigs, sigs_plane, dzs = [], [], [], [], [], []
        z_plane = z_split + gap / 2
        t_shear = O.time
        n_steps = int(g["shear_displacement_m"] / v / sc.dt)
        done = 0
        stopped = False
        while done < n_steps and O.time - t_shear < c["max_sim_time_s"] and not stopped:
            contact.advance(O, sample_every)
            done += sample_every
            if len(xs) % 10 == 0:
                check_sample(f"{sigma_kPa:g} kPa shearing")
            fx = sum(O.forces.f(fid)[0] for fid in lower_ids) + O.forces.f(base_id)[0]
            fx_plane = fz_plane = 0.0  # grain-grain contacts whose branch vector crosses the shear plane
            for i in O.interactions:
                if not i.isReal or i.id1 not in spheres or i.id2 not in spheres:
                    continue
                z1, z2 = O.bodies[i.id1].state.pos[2], O.bodies[i.id2].state.pos[2]
                if (z1 < z_plane) != (z2 < z_plane):
                    # YADE applies -(Fn + Fs) to id1 and +(Fn + Fs) to id2; this sums the force
                    # of the lower grain on the upper one
                    fxi = i.phys.normalForce[0] + i.phys.shearForce[0]
                    fzi = i.phys.normalForce[2] + i.phys.shearForce[2]
                    fx_plane += fxi if z2 >= z_plane else -fxi
                    fz_plane += fzi if z2 >= z_plane else -fzi
            fz = sum(i.phys.normalForce[2] + i.phys.shearForce[2] for i in O.bodies[pid].intrs() if i.isReal)
            fz = abs(fz)
            xs.append(v * (O.time - t_shear))
            taus.append(abs(fx) / area / 1e3)
            taus_plane.append(-fx_plane / area / 1e3)
            sigs_plane.append(fz_plane / area / 1e3)
            sigs.append(fz / area / 1e3)
            dzs.append(O.bodies[pid].state.pos[2] - z0)
            # stopped: the rule fired before the whole displacement was sheared
            stopped = done < n_steps and stop_index(xs, taus_plane, g["stop_after_peak_m"]) is not None
            if len(xs) % 20 == 0:
                print(f"ring: {sigma_kPa:g} kPa: sheared {xs[-1] * 1e3:.2f} of {g['shear_displacement_m'] * 1e3:g} "
                      f"mm, tau {taus_plane[-1]:.1f} kPa", file=sys.stderr, flush=True)
        for fid in upper_ids:
            O.bodies[fid].state.vel = (0, 0, 0)
        counts["steps"] += O.iter - fill_steps
        counts["sim_time_s"] += O.time - fill_time
        # the peak's window is that of the whole record, also when the test stopped early
        w = max(1, n_steps // sample_every // 40)
        peak, k_peak, rising = peak_of(taus_plane, w)
        peak_app, _, rising_app = peak_of(taus, w)
        tail = sigs[len(sigs) // 2:]
        sig_mean = sum(tail) / len(tail)
        sig_plane = sum(sigs_plane[len(sigs_plane) // 2:]) / len(tail)
        inertial = (v / (10 * d50)) * d50 * math.sqrt(rho / (sigma_kPa * 1e3))
        if rising:
            warnings.append(f"{sigma_kPa:g} kPa: no peak within {g['shear_displacement_m'] * 1e3:g} mm; "
                            "the stress at the end of the displacement is reported")
        if inertial > 1e-3:
            warnings.append(f"{sigma_kPa:g} kPa: not quasi-static, inertial number {inertial:.2e} > 1e-3")
        if abs(sig_mean / sigma_kPa - 1) > 0.05:
            warnings.append(f"{sigma_kPa:g} kPa: the platen held {sig_mean:.1f} kPa on average")
        ov, ov_mean = sc.overlap_ratios()
        if ov_mean > 0.01:
            warnings.append(f"{sigma_kPa:g} kPa: overlap above 1 % of radius: mean {100 * ov_mean:.2f} %, "
                            f"largest {100 * ov:.2f} %")
        results.append({"normal_stress_kPa": sigma_kPa, "peak_shear_stress_kPa": peak,
                        "apparatus_peak_shear_stress_kPa": peak_app, "apparatus_peak_found": not rising_app,
                        "displacement_at_peak_m": xs[k_peak], "peak_found": not rising,
                        "displacement_sheared_m": xs[-1], "stopped_after_peak": stopped,
                        "mean_normal_stress_kPa": sig_mean, "plane_normal_stress_kPa": sig_plane, "dilation_at_end_m": dzs[-1],
                        "inertial_number": inertial, "max_overlap_ratio": ov,
                        "mean_overlap_ratio": ov_mean, "bonds_at_end": bonds.intact(O) if bonded else 0})
        print(f"ring: {sigma_kPa:g} kPa: peak {peak:.1f} kPa at {xs[k_peak] * 1e3:.2f} mm"
              f"{' (still rising)' if rising else ''}", file=sys.stderr, flush=True)
        series[f"load{int(sigma_kPa)}"] = {"displacement_m": xs, "shear_stress_kPa": taus_plane,
                                           "apparatus_shear_stress_kPa": taus,
                                           "normal_stress_kPa": sigs, "plane_normal_stress_kPa": sigs_plane,
                                           "vertical_displacement_m": dzs}
    metrics = {
        "loads": results, "particles": len(ids), "sample_mass_kg": mass, "solid_fraction": solid_fraction,
        "particle_density_kg_m3": rho_p, "bulk_density_kg_m3": mass / (area * H),
        "filled_height_m": filled_height, "timestep_s": sc.dt, "bonds_made": n_bonds, "bond_settle_steps": settle_steps,
        "normal_stress_kPa": [r["normal_stress_kPa"] for r in results],
        "peak_shear_stress_kPa": [r["peak_shear_stress_kPa"] for r in results],
        "apparatus_peak_shear_stress_kPa": [r["apparatus_peak_shear_stress_kPa"] for r in results],
    }
    if not 1000 < rho_p < 5000:
        warnings.append(f"reaching the measured bulk density needs a particle density of {rho_p:.0f} kg/m3")
    return metrics, series, warnings, counts


if __name__ == "__main__":
    contact.main(run, __file__)
