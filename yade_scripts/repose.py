"""Funnel angle of repose (the paper's section 3.3.1).

A funnel (facet cone: top and outlet diameters from the document) above a steel plate;
the particles are generated above the funnel, fall through it and pile up on the plate.
The run stops once the heap's answer is known: the outflow has stopped (the count of grains
above the outlet unchanged between two checks, 0.02 s apart: the funnel empty, or a grain or an
arch left in it) and the angle, measured every 0.1 s as below, has stayed within 0.2 deg over
three readings (the grains still creeping over the flank no longer move it); or when the
fastest grain moves slower than ``settle_speed_m_s`` (translational speed: the rolling springs
keep the total kinetic energy from decaying), as it does when the heap reaches the outlet and
stops the outflow (the fixed-funnel method); or at ``max_sim_time_s``.

The heap is the grains below the outlet joined to the plate by a chain of contacts: grains
hanging under the outlet from those a jammed funnel keeps are not heap. The angle is measured
on the heap's surface, not from one height: in each of 8 azimuthal sectors the surface height
is the highest grain top in each radial bin, and a straight line is fitted to the flank between
15 % of the heap height (at least 1.5 grain diameters, above the toe's loose monolayer) and
75 % (below the apex, which the outlet shapes). The result is the mean over sectors with its
standard error, the left/right difference (x > 0 against x < 0, the two flanks of a
photograph) and the largest difference between opposite sectors.

A bonded soil (``bonds.bond_strength_Pa`` > 0, ``bonds.py``) is poured as the lab pours a
cohesive one: the grains first fill the funnel behind a closed outlet, come to rest and are
bonded where they touch (the charge as placed, as a shear specimen is bonded once filled); then
the outlet opens and the same measurement follows, its times counted from the opening. A charge
that does not flow leaves no heap, and the run fails with the number of grains left in the funnel.

Usage: /usr/bin/python3 repose.py PARAMS.json RESULT.json
"""

import math
import os
import random
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bonds  # noqa: E402
import contact  # noqa: E402

SECTORS = 8
FLANK = (0.15, 0.75)
STEADY_EVERY_S = 0.1  # s between readings of the angle once the outflow has stopped
STEADY_READINGS = 3
STEADY_DEG = 0.2  # the readings' range below which the angle is steady


def _fit_line(rs, zs):
    n = len(rs)
    if n < 3:
        return None
    mr, mz = sum(rs) / n, sum(zs) / n
    sxx = sum((r - mr) ** 2 for r in rs)
    if sxx == 0:
        return None
    b = sum((r - mr) * (z - mz) for r, z in zip(rs, zs, strict=True)) / sxx
    return math.degrees(math.atan(-b)), mz - b * mr


def surface_profile(grains, phi_lo, phi_hi, bin_w):
    """Highest grain top in each radial bin of the sector [phi_lo, phi_hi)."""
    top = {}
    for x, y, z, rad in grains:
        phi = math.atan2(y, x) % (2 * math.pi)
        if not phi_lo <= phi < phi_hi:
            continue
        k = int(math.hypot(x, y) / bin_w)
        top[k] = max(top.get(k, 0.0), z + rad)
    ks = sorted(top)
    return [(k + 0.5) * bin_w for k in ks], [top[k] for k in ks]


def flank_angle(rs, zs, height, d_max):
    # above the toe's loose monolayer and below the apex, which the outlet shapes
    # only outside the sector's crest: inside it the falling stream digs a crater
    lo, hi = max(FLANK[0] * height, 1.5 * d_max), FLANK[1] * height
    if not zs:
        return None
    r_crest = rs[zs.index(max(zs))]
    sel = [(r, z) for r, z in zip(rs, zs, strict=True) if lo <= z <= hi and r > r_crest]
    fit = _fit_line([r for r, _ in sel], [z for _, z in sel])
    return None if fit is None else fit[0]


def sector_angles(on_plate, height, bin_w, d_max):
    """The flank angle of each of the ``SECTORS`` sectors (None where it cannot be fitted), and the profiles."""
    angles, profiles = [], {}
    for s in range(SECTORS):
        lo, hi = 2 * math.pi * s / SECTORS, 2 * math.pi * (s + 1) / SECTORS
        rs, zs = surface_profile(on_plate, lo, hi, bin_w)
        profiles[f"sector{s}_r_m"], profiles[f"sector{s}_z_m"] = rs, zs
        angles.append(flank_angle(rs, zs, height, d_max))
    return angles, profiles


def steady(readings):
    """Whether the last ``STEADY_READINGS`` mean angles lie within ``STEADY_DEG`` of each other."""
    last = readings[-STEADY_READINGS:]
    return len(last) == STEADY_READINGS and None not in last and max(last) - min(last) <= STEADY_DEG


UNSTABLE_SPEED = 20.0  # m/s


def run(ns, doc):
    from yade import geom, pack, utils

    g, c = doc["geometry"], doc["control"]
    sc = contact.Scene(ns, doc)
    O = sc.O
    bonded = bonds.active(doc)
    if bonded:
        bonds.bonded_soil(sc)
    R_top, R_out = g["funnel_top_diameter_m"] / 2, g["funnel_outlet_diameter_m"] / 2
    z_out = g["outlet_height_m"]
    z_top = z_out + g["funnel_height_m"]
    # one facet over the cone's whole height: cut into 8 rings (fewer potential contacts) the
    # first 0.8 s ran 22 % faster in a paired profile, but the 5-seed bench showed no gain
    funnel = geom.facetCone((0, 0, z_out + g["funnel_height_m"] / 2), R_top, R_out, g["funnel_height_m"],
                            wallMask=4, segmentsNumber=32, material=sc.steel, color=(0.6, 0.6, 0.6))
    sc.add_wall_bodies(O.bodies.append(funnel))
    half = g["plate_diameter_m"] / 2
    plate = utils.box((0, 0, -0.005), (half, half, 0.005), fixed=True, material=sc.steel)
    plate_id = O.bodies.append(plate)
    sc.add_wall_bodies(plate_id)
    m = doc["material"]
    d_mean = 0.5 * (m["psd_diameters_m"][0] + m["psd_diameters_m"][-1])
    v_mean = math.pi / 6 * d_mean ** 3
    n = g["n_particles"]
    side = 0.75 * R_top
    # a column above the funnel, 30 % solid: tall enough to hold n grains. A column too short for them
    # makes YADE shrink every grain (appliedPsdScaling < 1; 1000 smoke grains got 0.956): the column
    # is made taller until the grains keep their sizes
    for tall in (1.0, 1.5, 2.0, 3.0):
        h_col = tall * n * v_mean / (0.30 * (2 * side) ** 2)
        sp = pack.SpherePack()
        sp.makeCloud((-side, -side, z_top + 0.01), (side, side, z_top + 0.01 + h_col), num=n,
                     psdSizes=m["psd_diameters_m"], psdCumm=m["psd_cumulative"], distributeMass=True,
                     seed=doc["seed"] + 1, porosity=0.7)
        if sp.appliedPsdScaling == 1.0:
            break
    else:
        raise RuntimeError(f"YADE could place {n} grains only by shrinking them ({sp.appliedPsdScaling:.3f} of "
                           f"their sizes) in a column {h_col:.2f} m high")
    grains = [(center, rad) for center, rad in sp]
    random.Random(doc["seed"]).shuffle(grains)
    ids = O.bodies.append([utils.sphere(center, rad, material=sc.soil) for center, rad in grains])
    if len(ids) < 0.95 * n:
        sc.warnings.append(f"only {len(ids)} of {n} particles could be generated")
    state = {"lost": 0, "settled": False, "t_stopped": None, "readings": [], "t_read": None, "vmax": None,
             "in_funnel": len(ids), "t_open": 0.0}
    dt_check = 0.02
    d_max = m["psd_diameters_m"][-1]
    print(f"funnel: {len(ids)} grains over a {2 * R_out * 1e3:g} mm outlet, G {m['shear_modulus_Pa']:.3g} Pa, "
          f"time step {sc.dt:.3g} s, at most {c['max_sim_time_s']:g} s of flow", file=sys.stderr, flush=True)

    def below_outlet():
        """The grains below the outlet (by id) and how many are at or above it, in one pass."""
        below, above = {}, 0
        for b in O.bodies:
            if b is None or not isinstance(b.shape, ns["Sphere"]):
                continue
            z = b.state.pos[2]
            if z >= z_out:
                above += 1
            elif z > -0.02:
                below[b.id] = b
        return below, above

    def heap_grains(below=None):
        """The heap: the grains below the outlet joined to the plate by a chain of contacts below it.

        Not heap: the grains left in the funnel, those in flight, and sticky grains hanging under
        the outlet from the ones a jammed funnel keeps (a ring at the outlet's rim, whose height
        would otherwise pass for the heap's and set the flank's window)."""
        below = below_outlet()[0] if below is None else below
        links = {}
        for i in O.interactions:
            if i.isReal:
                links.setdefault(i.id1, []).append(i.id2)
                links.setdefault(i.id2, []).append(i.id1)
        todo = [k for k in links.get(plate_id, ()) if k in below]
        joined = set(todo)
        while todo:
            for k in links.get(todo.pop(), ()):
                if k in below and k not in joined:
                    joined.add(k)
                    todo.append(k)
        return [(below[k].state.pos[0], below[k].state.pos[1], below[k].state.pos[2], below[k].shape.radius)
                for k in joined]

    def mean_angle():
        heap = heap_grains()
        if not heap:
            return None
        good = [a for a in sector_angles(heap, max(z + r for _, _, z, r in heap), d_mean, d_max)[0]
                if a is not None]
        return sum(good) / len(good) if len(good) >= SECTORS // 2 else None

    def check():
        B = O.bodies
        vmax, in_funnel = 0.0, 0
        for b in list(B):
            if b is None or not isinstance(b.shape, ns["Sphere"]):
                continue
            p = b.state.pos
            if p[2] < -0.05:
                B.erase(b.id)
                state["lost"] += 1
                continue
            if p[2] > z_out - 0.5 * d_mean:
                in_funnel += 1
            vmax = max(vmax, b.state.vel.norm())
        if vmax > UNSTABLE_SPEED:  # a free fall from the funnel reaches about 2 m/s
            state["unstable"] = vmax
            O.pause()
        state["vmax"] = vmax
        # the outflow has stopped once some grains have left and the count above the outlet has not
        # changed since the last check; should it flow again, the readings start afresh
        flowing = in_funnel != state["in_funnel"] or in_funnel == len(ids)
        state["in_funnel"] = in_funnel
        if flowing:
            state["t_stopped"], state["t_read"], state["readings"] = None, None, []
        elif state["t_stopped"] is None:
            state["t_stopped"] = O.time
        if state["t_stopped"] is not None and (state["t_read"] is None
                                               or O.time - state["t_read"] >= STEADY_EVERY_S - 0.5 * dt_check):
            state["t_read"] = O.time
            state["readings"].append(mean_angle())
            if steady(state["readings"]):
                state["settled"] = "angle steady"
                O.pause()
        # at rest: every grain slow, the funnel empty or stopped by the heap reaching its outlet
        # (the end of the fixed-funnel method)
        if vmax < c["settle_speed_m_s"] and O.time - state["t_open"] > 0.2:
            state["settled"] = "at rest"
            O.pause()
        if int(O.time / 0.25) != int((O.time - max(1, int(dt_check / sc.dt)) * sc.dt) / 0.25):  # each 0.25 s
            print(f"funnel: t = {O.time:.2f} of at most {c['max_sim_time_s']:g} s, {in_funnel} of {len(ids)} "
                  f"grains above the outlet, fastest {vmax:.2f} m/s, {state['lost']} lost", file=sys.stderr,
                  flush=True)
        if O.time - state["t_open"] >= c["max_sim_time_s"]:
            O.pause()

    import builtins

    builtins.repose_check = check
    extra = [ns["PyRunner"](command="repose_check()", iterPeriod=max(1, int(dt_check / sc.dt)), dead=bonded)]
    sc.engines(extra)
    n_bonds = 0
    if bonded:
        bond_ip2 = bonds.install(sc)
        next(e for e in O.engines if type(e).__name__ == "NewtonIntegrator").damping = \
            doc["bonds"]["numerical_damping"]
        gate = O.bodies.append(utils.box((0, 0, z_out - 0.005), (2 * R_out, 2 * R_out, 0.005), fixed=True,
                                         material=sc.steel))
        sc.add_wall_bodies(gate)
        t0 = O.time
        while True:  # the funnel's charge comes to rest behind the closed outlet
            contact.advance(O, 200)
            vmax = max(O.bodies[i].state.vel.norm() for i in ids)
            if (O.time - t0 > 0.3 and vmax < 10 * c["settle_speed_m_s"]) or O.time - t0 > c["max_sim_time_s"]:
                break
        bonds.settle(O, set(ids))
        n_bonds = bonds.bond_now(O, bond_ip2)
        print(f"funnel: the charge at rest after {O.time - t0:.2f} s, {n_bonds} bonds; opening the outlet",
              file=sys.stderr, flush=True)
        O.bodies.erase(gate)
        sc.wall_ids = [i for i in sc.wall_ids if O.bodies[i] is not None]
        state["t_open"] = O.time
        extra[0].iterPeriod, extra[0].dead = max(1, int(dt_check / sc.dt)), False  # at the bonds' shorter step
    O.run()
    O.wait()
    print(f"funnel: stopped at t = {O.time:.2f} s ({state['settled'] or 'the time limit'}); measuring the heap",
          file=sys.stderr, flush=True)
    if state.get("unstable"):
        raise RuntimeError(f"the simulation is unstable: a grain moved at {state['unstable']:.3g} m/s "
                           f"(more than {UNSTABLE_SPEED:g} m/s) at t = {O.time:.3f} s")
    below, in_funnel = below_outlet()
    on_plate = heap_grains(below)
    apart = len(below) - len(on_plate)  # below the outlet but not joined to the heap
    height = max(z + r for _, _, z, r in on_plate) if on_plate else 0.0
    bin_w = d_mean
    angles, profiles = sector_angles(on_plate, height, bin_w, d_max)
    good = [a for a in angles if a is not None]
    if len(good) < SECTORS // 2:
        raise RuntimeError(f"the heap has no measurable flank in {SECTORS - len(good)} of {SECTORS} sectors "
                           f"(height {height * 1000:.1f} mm, {in_funnel} of {len(ids)} grains left in the funnel)")
    mean = sum(good) / len(good)
    sd = math.sqrt(sum((a - mean) ** 2 for a in good) / (len(good) - 1)) if len(good) > 1 else float("nan")
    halves = []
    for right in (True, False):  # the two flanks of a side view along y
        sel = [grain for grain in on_plate if (grain[0] > 0) == right]
        rs, zs = surface_profile(sel, 0.0, 2 * math.pi, bin_w)
        halves.append(flank_angle(rs, zs, height, d_max))
    opposite = [abs(angles[s] - angles[s + SECTORS // 2]) for s in range(SECTORS // 2)
                if angles[s] is not None and angles[s + SECTORS // 2] is not None]
    warnings = list(sc.warnings)
    if not state["settled"]:
        warnings.append(f"not settled: stopped at max_sim_time_s = {c['max_sim_time_s']} s")
    if in_funnel:
        # a heap whose top is within two grains of the outlet has stopped the outflow itself
        why = "the heap reached the outlet" if height >= z_out - 2 * d_max else \
            f"the funnel jammed (heap {height * 1000:.0f} mm high, outlet at {z_out * 1000:.0f} mm)"
        warnings.append(f"{in_funnel} particles left in the funnel: {why}")
    if apart:
        warnings.append(f"{apart} particles below the outlet are not joined to the heap (hanging from the "
                        f"funnel's grains, or in flight): not heap")
    if state["lost"]:
        warnings.append(f"particles lost: {state['lost']} fell off the plate")
    ov, ov_mean = sc.overlap_ratios()
    if ov_mean > 0.01:
        warnings.append(f"overlap above 1 % of radius: mean {100 * ov_mean:.2f} %, largest {100 * ov:.2f} %")
    if height < 10 * d_mean:
        warnings.append(f"heap only {height / d_mean:.1f} particle diameters high: the angle depends on the grains")
    metrics = {
        "repose_angle_deg": mean, "repose_angle_se_deg": sd / math.sqrt(len(good)),
        "repose_angle_sd_sectors_deg": sd, "sectors_measured": len(good),
        "left_right_deg": (halves[0] - halves[1]) if None not in halves else float("nan"),
        "opposite_sector_max_diff_deg": max(opposite) if opposite else None,
        "heap_height_m": height, "heap_height_diameters": height / d_mean,
        "particles": len(on_plate), "particles_lost": state["lost"], "particles_in_funnel": in_funnel,
        "particles_apart": apart,
        **({"discharge_time_s": state["t_stopped"] - state["t_open"]} if state["t_stopped"] is not None else {}),
        "stopped_by": state["settled"] or "max_sim_time_s", "max_speed_at_end_m_s": state["vmax"],
        "max_overlap_ratio": ov, "mean_overlap_ratio": ov_mean, "timestep_s": sc.dt,
        **({"bonds_made": n_bonds, "bonds_at_end": bonds.intact(O), "opened_at_s": state["t_open"]} if bonded else {}),
    }
    if metrics["opposite_sector_max_diff_deg"] is None:
        metrics.pop("opposite_sector_max_diff_deg")
        warnings.append("no pair of opposite sectors could both be fitted")
    if None in halves:
        metrics.pop("left_right_deg")
        warnings.append("left/right flanks could not both be fitted")
    metrics["sector_angles_deg"] = [a if a is not None else -1.0 for a in angles]
    return metrics, {"profile": profiles}, warnings, {}


if __name__ == "__main__":
    contact.main(run, __file__)
