"""Ridge cut by a scraper on both sides (the paper's section 4.5).

1. Ridge: two-sphere clumps (soil aggregates) rained into a box mould as wide as the
   ridge's foot on a steel ground and settled; the isosceles trapezoid (top and bottom
   widths, height, ``length_m`` along x) is carved out of the fill (the aggregates outside
   it are removed) and the mould taken away. The ridge then settles on its own: its height before the
   scraper arrives is measured and reported (a cohesionless ridge slumps; that is a
   result, not a failure).
2. Scrapers: one curved blade on each side of the ridge, each a cylindrical sheet of
   facets (``scraper_radius_m``, ``scraper_height_m`` high, ``scraper_length_m`` long) whose
   long axis lies at ``scraper_inclination_deg`` to the travel direction, concave side
   towards the ridge, its inner edge ``scraper_depth_m`` inside the ridge's foot; both
   move along x at ``speed_m_s``.
   With ``bonds.bond_strength_Pa`` > 0 the aggregates are bonded to each other as moulded
   (``bonds.py``), before the mould goes; with ``geometry.anchored_base`` the aggregates
   on the ground outside the blades' reach are held still, as the soil the field ridge
   stands on (the model's ground is steel, on which a bonded ridge slides off whole); with
   ``geometry.anchored_ends`` so are those at the segment's two ends between the blades' paths,
   as the ridge that runs on along the row (a free bonded segment is pushed off its base whole).
3. Measurement: the ridge height (highest grain top within one grain of the ridge
   axis) at ``stations`` positions spread over the middle half of the ridge, before the
   blades arrive and after they have passed, and the cross-section (highest grain top in
   bins across the ridge) at the middle station before and after.

Usage: /usr/bin/python3 ridge.py PARAMS.json RESULT.json
"""

import math
import os
import random
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bonds  # noqa: E402
import contact  # noqa: E402


def _inside_trapezoid(y, z, top, bottom, height, margin):
    if z < margin or z > height - margin:
        return False
    half = bottom / 2 - (bottom - top) / 2 * z / height
    return abs(y) < half - margin


def _blade_facets(utils, side, g, material, x0, n_len=14, n_arc=8):
    """Facets of one curved blade on the ridge's ``side`` (+1: +y flank, -1: -y flank).

    The blade's leading point is at x0, ``scraper_depth_m`` inside the ridge foot; its
    line runs backwards and outwards at the inclination to x. Across the line the blade
    is a circular arc of ``scraper_radius_m`` from the ground to ``scraper_height_m``,
    concave towards the front, so that the soil it meets slides up and outwards.
    """
    Rb, Hb, Lb = g["scraper_radius_m"], g["scraper_height_m"], g["scraper_length_m"]
    inc = math.radians(g["scraper_inclination_deg"])
    y0 = side * (g["bottom_width_m"] / 2 - g["scraper_depth_m"])
    ux, uy = -math.cos(inc), side * math.sin(inc)  # along the blade, from its leading point
    nx, ny = (-uy, ux) if -uy > 0 else (uy, -ux)  # horizontal normal of the working face (forward)
    if nx <= 0:  # a blade parallel to the travel direction: face the ridge axis
        nx, ny = 0.0, -side
    alpha = math.asin(min(1.0, Hb / (2 * Rb)))
    pts = []
    for i in range(n_len + 1):
        s = Lb * i / n_len
        row = []
        for j in range(n_arc + 1):
            a = -alpha + 2 * alpha * j / n_arc
            z = Hb / 2 + Rb * math.sin(a)
            sag = Rb * (math.cos(a) - math.cos(alpha))  # 0 at top and bottom, deepest at mid-height
            row.append((x0 + s * ux - sag * nx, y0 + s * uy - sag * ny, z))
        pts.append(row)
    facets = []
    for i in range(n_len):
        for j in range(n_arc):
            a, b, c, d = pts[i][j], pts[i + 1][j], pts[i + 1][j + 1], pts[i][j + 1]
            facets.append(utils.facet((a, b, c), fixed=True, material=material))
            facets.append(utils.facet((a, c, d), fixed=True, material=material))
    return facets


def _heights(O, ns, stations, band):
    out = []
    for xs in stations:
        zmax = 0.0
        for b in O.bodies:
            if b is None or not isinstance(b.shape, ns["Sphere"]):
                continue
            p = b.state.pos
            if abs(p[0] - xs) < band and abs(p[1]) < band:
                zmax = max(zmax, p[2] + b.shape.radius)
        out.append(zmax)
    return out


def _section(O, ns, xs, band, width, bins=40):
    edges = [-width + 2 * width * k / bins for k in range(bins + 1)]
    tops = [0.0] * bins
    for b in O.bodies:
        if b is None or not isinstance(b.shape, ns["Sphere"]):
            continue
        p = b.state.pos
        if abs(p[0] - xs) < band and -width <= p[1] < width:
            k = min(bins - 1, int((p[1] + width) / (2 * width) * bins))
            tops[k] = max(tops[k], p[2] + b.shape.radius)
    return [0.5 * (edges[k] + edges[k + 1]) for k in range(bins)], tops


UNSTABLE_SPEED = 30.0  # m/s: the blades move at 1.4 m/s, a fall from the ridge top reaches 3.4 m/s


def _fastest(O, stage: str) -> float:
    vmax = max((b.state.vel.norm() for b in O.bodies if b is not None and b.isClump), default=0.0)
    if vmax > UNSTABLE_SPEED:
        raise RuntimeError(f"{stage}: the simulation is unstable, an aggregate moved at {vmax:.3g} m/s")
    return vmax


def run(ns, doc):
    from yade import utils

    g, c, m = doc["geometry"], doc["control"], doc["material"]
    sc = contact.Scene(ns, doc)
    O = sc.O
    bonded = bonds.active(doc)
    if bonded:
        bonds.bonded_soil(sc)
    top, bottom, height, length = g["top_width_m"], g["bottom_width_m"], g["height_m"], g["length_m"]
    d = m["psd_diameters_m"]
    d_mean = 0.5 * (d[0] + d[-1])
    sc.add_wall_bodies(O.bodies.append(utils.wall((0, 0, 0), axis=2, material=sc.steel)))
    # a box mould as wide as the ridge's foot, filled with aggregates rained from a jittered
    # lattice 3.5 times the ridge height (the lattice is about 20 % solid, the settled fill 55 %)
    t_w = 0.02
    mould = [utils.box((0, side * (bottom / 2 + t_w), 1.8 * height), (length / 2 + 2 * t_w, t_w, 1.8 * height),
                       fixed=True, material=sc.steel) for side in (1, -1)]
    mould += [utils.box((side * (length / 2 + t_w), 0, 1.8 * height), (t_w, bottom / 2, 1.8 * height),
                        fixed=True, material=sc.steel) for side in (1, -1)]
    mould_ids = sc.add_wall_bodies(O.bodies.append(mould))
    rng = random.Random(doc["seed"])
    cum, sizes = m["psd_cumulative"], d
    step = 1.02 * d[-1]
    n_clumps = 0
    nx, ny, nz = int(length / step), int(bottom / step), int(3.5 * height / step)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                u = rng.random()  # diameter from the (mass-)cumulative curve, linear between sieves
                q = next(q for q in range(1, len(cum)) if cum[q] >= u)
                dia = sizes[q - 1] + (sizes[q] - sizes[q - 1]) * (u - cum[q - 1]) / max(cum[q] - cum[q - 1], 1e-12)
                rad = dia / 2
                jit = 0.5 * (step - dia)
                cen = [-length / 2 + (i + 0.5) * step + rng.uniform(-jit, jit),
                       -bottom / 2 + (j + 0.5) * step + rng.uniform(-jit, jit),
                       (k + 0.5) * step + rng.uniform(-jit, jit)]
                th, ph = math.acos(rng.uniform(-1, 1)), rng.uniform(0, 2 * math.pi)
                e = (math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th))
                r2, off = 0.7 * rad, 0.3 * rad  # two overlapping spheres inside the aggregate's sphere
                s1 = utils.sphere([cen[q] + off * e[q] for q in range(3)], r2, material=sc.soil)
                s2 = utils.sphere([cen[q] - off * e[q] for q in range(3)], r2, material=sc.soil)
                O.bodies.appendClumped([s1, s2])
                n_clumps += 1
    sc.engines()
    bond_ip2 = bonds.install(sc) if bonded else None
    print(f"ridge: {n_clumps} aggregates raining into the mould, time step {sc.dt:.3g} s", file=sys.stderr,
          flush=True)
    next(e for e in O.engines if type(e).__name__ == "NewtonIntegrator").damping = doc["bonds"]["numerical_damping"]
    t0 = O.time
    while True:
        contact.advance(O, 100)
        vmax = _fastest(O, "filling the mould")
        if O.iter % 10000 < 100:
            print(f"ridge: filling, t = {O.time - t0:.2f} s, fastest {vmax:.2f} m/s (done below 0.05)",
                  file=sys.stderr, flush=True)
        if (O.time - t0 > 0.3 and vmax < 0.05) or O.time - t0 > c["max_sim_time_s"] / 2:
            break
    # carve the trapezoid: aggregates outside it (or above the ridge height) are taken away
    for b in list(O.bodies):
        if b is None or not b.isClump:
            continue
        p = b.state.pos
        rad = max(O.bodies[mid].shape.radius for mid in b.shape.members.keys()) * (1 / 0.7)
        if not _inside_trapezoid(p[1], p[2], top, bottom, height, 0.5 * rad):
            O.bodies.erase(b.id, True)
            n_clumps -= 1
    # the ridge's soil goes on into the ground (anchored_base: its lowest aggregates do not move) and along
    # the row (anchored_ends: nor do those within one aggregate of its two ends), in both cases only
    # between the blades' paths, where the blades do not reach
    y_free = bottom / 2 - g["scraper_depth_m"] - d[-1]
    anchored = anchored_ends = 0
    for b in O.bodies:
        if b is None or not b.isClump or abs(b.state.pos[1]) >= y_free:
            continue
        base = g["anchored_base"] and b.state.pos[2] < d[-1]
        end = g["anchored_ends"] and abs(b.state.pos[0]) > length / 2 - d[-1]
        if base or end:
            b.state.blockedDOFs = "xyzXYZ"
            b.state.vel = b.state.angVel = (0, 0, 0)
            anchored += 1
            anchored_ends += bool(end) and not base
    n_bonds = bonds.bond_now(O, bond_ip2) if bonded else 0
    for i in mould_ids:
        O.bodies.erase(i)
    sc.wall_ids = [i for i in sc.wall_ids if O.bodies[i] is not None]
    contact.advance(O, 2)
    h_moulded = _heights(O, ns, [0.0], d_mean)[0]
    print(f"ridge: {n_clumps} aggregates carved, {h_moulded:.3f} m high, {n_bonds} bonds; settling",
          file=sys.stderr, flush=True)
    t0 = O.time
    while True:
        contact.advance(O, 100)
        vmax = _fastest(O, "the ridge settling")
        if (O.time - t0 > 0.2 and vmax < c["settle_speed_m_s"] * 10) or O.time - t0 > c["max_sim_time_s"] / 2:
            break
    stations = [-length / 4 + length / 2 * k / max(1, g["stations"] - 1) for k in range(g["stations"])]
    band = d[-1]
    before = _heights(O, ns, stations, band)
    bonds_before = bonds.intact(O) if bonded else 0
    sec_before = _section(O, ns, 0.0, band, bottom)
    # blades: leading points just behind the ridge, both sides, moving +x over the whole ridge
    reach = g["scraper_length_m"] * math.cos(math.radians(g["scraper_inclination_deg"]))
    x_start = -length / 2 - d[-1]
    blade_ids = []
    for side in (1, -1):
        blade_ids += sc.add_wall_bodies(O.bodies.append(_blade_facets(utils, side, g, sc.steel, x_start)))
    v = g["speed_m_s"]
    for i in blade_ids:
        O.bodies[i].state.vel = (v, 0, 0)
    travel = length + reach + 2 * d[-1]
    t0 = O.time
    print(f"ridge: {sum(before) / len(before):.3f} m high before the scraper; cutting {travel:.2f} m in "
          f"{int(travel / v / sc.dt)} steps", file=sys.stderr, flush=True)
    contact.advance(O, int(travel / v / sc.dt))
    for i in blade_ids:
        O.bodies[i].state.vel = (0, 0, 0)
    t_cut = O.time - t0
    contact.advance(O, int(0.2 / sc.dt))
    after = _heights(O, ns, stations, band)
    sec_after = _section(O, ns, 0.0, band, bottom)
    warnings = list(sc.warnings)
    mean_before = sum(before) / len(before)
    mean_after = sum(after) / len(after)
    if mean_before < 0.9 * height:
        warnings.append(f"the ridge slumped on its own to {mean_before:.3f} m before the scraper "
                        f"(moulded {h_moulded:.3f} m)")
    ov, ov_mean = sc.overlap_ratios()
    if ov_mean > 0.01:
        warnings.append(f"overlap above 1 % of radius: mean {100 * ov_mean:.2f} %")
    metrics = {
        "height_moulded_m": h_moulded, "height_before_m": mean_before, "height_after_m": mean_after,
        "heights_before_m": before, "heights_after_m": after, "stations_m": stations,
        "clumps": n_clumps, "cut_time_s": t_cut, "timestep_s": sc.dt, "mean_overlap_ratio": ov_mean,
        "anchored_clumps": anchored, "anchored_end_clumps": anchored_ends, "bonds_made": n_bonds, "bonds_before_scraper": bonds_before,
        "bonds_at_end": bonds.intact(O) if bonded else 0,
    }
    series = {"section": {"y_m": sec_before[0], "z_before_m": sec_before[1], "z_after_m": sec_after[1]},
              "stations": {"x_m": stations, "before_m": before, "after_m": after}}
    return metrics, series, warnings, {}


if __name__ == "__main__":
    contact.main(run, __file__)
