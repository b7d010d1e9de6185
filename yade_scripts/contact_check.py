"""Checks of the contact law on each kind of wall body the tests use (wall, box, facet).

1. Rebound: a sphere dropped from ``drop_height_m`` onto the body rises again to
   e^2 of that height (e = restitution_steel).
2. Rolling: a sphere launched rolling without slip at ``rolling_speed_m_s`` decelerates
   at 5 mu_r g / 7 (mu_r = rolling_steel), EDEM's constant rolling-friction torque.

Usage: /usr/bin/python3 contact_check.py PARAMS.json RESULT.json
"""

import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import contact  # noqa: E402

KINDS = ("wall", "box", "facet")
G = 9.81
PHASES = 8


def _plane(ns, sc, kind, x0, size):
    from yade import utils

    if kind == "wall":
        # an infinite plane z = 0; each check builds its own scene, so nothing else touches it
        return sc.add_wall_bodies(sc.O.bodies.append(utils.wall((0, 0, 0), axis=2, material=sc.steel)))
    if kind == "box":
        b = utils.box((x0, 0, -size / 20), (size, size / 4, size / 20), fixed=True, material=sc.steel)
        return sc.add_wall_bodies(sc.O.bodies.append(b))
    # two triangles whose shared edge runs from (x0 - size, +w) to (x0 + size, -w): the drop point
    # (x0, w/2) and the rolling line y = w/2 stay off it except for one crossing
    w = size / 4
    a, b_, c, d = (x0 - size, -w, 0), (x0 + size, -w, 0), (x0 + size, w, 0), (x0 - size, w, 0)
    f1 = utils.facet((a, b_, d), fixed=True, material=sc.steel)
    f2 = utils.facet((b_, c, d), fixed=True, material=sc.steel)
    return sc.add_wall_bodies(sc.O.bodies.append([f1, f2]))


def run(ns, doc):
    from yade import utils

    g = doc["geometry"]
    c = doc["contact"]
    r = g["sphere_diameter_m"] / 2
    metrics, series, warnings = {}, {}, []
    e = c["restitution_steel"]
    mu_r = c["rolling_steel"]
    for kind in KINDS:
        # rebound: drops from heights spread over one step of travel, so that the contacts
        # begin at evenly spread phases of the time step (the phase changes one impact's e by
        # a few per cent at a coarse step); one scene per drop, nothing else touches the sphere
        ratios = []
        for j in range(PHASES):
            sc = contact.Scene(ns, doc)
            _plane(ns, sc, kind, 0.0, 40 * r)
            h0 = g["drop_height_m"]
            h = h0 + (j + 0.5) / PHASES * math.sqrt(2 * G * h0) * sc.dt
            sid = sc.O.bodies.append(utils.sphere((0, 5 * r, r + h), r, material=sc.soil))
            sc.engines()
            O = sc.O
            bounced, peak, t_end = False, 0.0, 4 * math.sqrt(2 * h / G)
            zs, ts = [], []
            while O.time < t_end:
                contact.advance(O, 5)
                z = O.bodies[sid].state.pos[2] - r
                vz = O.bodies[sid].state.vel[2]
                zs.append(z)
                ts.append(O.time)
                if not bounced and vz > 0:
                    bounced = True
                if bounced:
                    peak = max(peak, z)
                    if vz < 0:
                        break
            ratios.append(peak / h)
        metrics[f"rebound_ratio_{kind}"] = sum(ratios) / len(ratios)
        metrics[f"rebound_ratio_min_{kind}"] = min(ratios)
        metrics[f"rebound_ratio_max_{kind}"] = max(ratios)
        metrics[f"rebound_expected_{kind}"] = e * e
        series[f"rebound_{kind}"] = {"t_s": ts, "height_m": zs}
        # rolling
        sc = contact.Scene(ns, doc)
        size = 4.0
        _plane(ns, sc, kind, 0.0, size)
        v0 = g["rolling_speed_m_s"]
        sid = sc.O.bodies.append(utils.sphere((-0.9 * size + r, size / 8, r * 0.9999), r, material=sc.soil))
        b = sc.O.bodies[sid]
        b.state.vel = (v0, 0, 0)
        b.state.angVel = (0, v0 / r, 0)
        sc.engines()
        O = sc.O
        contact.advance(O, 200)  # contact established, spring loaded
        decel_expected = 5 * mu_r * G / 7
        t_stop = v0 / decel_expected if decel_expected > 0 else 1.0
        ts, vs = [], []
        while O.time < 0.6 * t_stop and O.bodies[sid].state.pos[0] < 0.9 * size:
            contact.advance(O, 50)
            ts.append(O.time)
            vs.append(O.bodies[sid].state.vel[0])
        n = len(ts)
        if n < 5:
            raise RuntimeError(f"rolling on {kind}: too few samples ({n})")
        tm, vm = sum(ts) / n, sum(vs) / n
        slope = sum((t - tm) * (v - vm) for t, v in zip(ts, vs, strict=True)) / sum((t - tm) ** 2 for t in ts)
        metrics[f"rolling_decel_{kind}"] = -slope
        metrics[f"rolling_decel_expected_{kind}"] = decel_expected
        series[f"rolling_{kind}"] = {"t_s": ts, "vx_m_s": vs}
    return metrics, series, warnings, {}


if __name__ == "__main__":
    contact.main(run, __file__)
