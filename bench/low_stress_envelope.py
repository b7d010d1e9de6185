"""Where does the periodic cell's intercept come from? The cell's peak envelope below the lab's
100–400 kPa: the standard cell at 25, 50, 100, 200 and 400 kPa, at the ring study's optimum (seeds
1..S) and at the screening point with the largest intercept without adhesion (soil friction 0.9,
rolling friction 0.2, its own seed 4). Prints each load's peak stress ratio and the straight line
through 100–400 kPa against the peaks below 100 kPa.

A run whose folder already holds the result of the same document is read, not run again.

Usage: .venv/bin/python bench/low_stress_envelope.py [--seeds 3] [--out results/low-stress-envelope]
"""

import argparse
import json
import math
from pathlib import Path

import numpy as np
from critical_state import OPT, document, run

from soilstudy import simulate

LOADS = [25, 50, 100, 200, 400]
# the screening's point 3 (results/ring-study/plackett_burman.csv): c = 21.7 kPa on the cell without adhesion
ROUGH = {"restitution_soil": 0.75, "restitution_soil_tangential": 0.75, "friction_soil": 0.9, "rolling_soil": 0.2,
         "surface_energy_J_m2": 0.0, "adhesion": False, "restitution_steel": 0.25, "friction_steel": 0.3,
         "rolling_steel": 0.4}


def envelope(res: simulate.SimResult) -> dict:
    loads = res.metrics["loads"]
    s = np.array([ld["normal_stress_kPa"] for ld in loads])
    t = np.array([ld["peak_shear_stress_kPa"] for ld in loads])
    hi = s >= 100
    slope, c = np.polyfit(s[hi], t[hi], 1)
    return {"ratios": {int(a): float(b / a) for a, b in zip(s, t, strict=True)},
            "line_100_400": {"phi_deg": math.degrees(math.atan(slope)), "c_kPa": float(c)},
            "below_line_kPa": {int(a): float(b - (c + slope * a)) for a, b in zip(s[~hi], t[~hi], strict=True)}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", default="results/low-stress-envelope")
    a = ap.parse_args()
    out = Path(a.out)
    cases = [("optimum", OPT, s) for s in range(1, a.seeds + 1)] + [("friction 0.9, rolling 0.2", ROUGH, 4)]
    rows = []
    for name, contact, seed in cases:
        res = run(document(seed, contact, normal_stresses_kPa=LOADS),
                  out / f"{'optimum' if contact is OPT else 'rough'}-seed-{seed}")
        row = {"point": name, "seed": seed, "status": res.status, "reason": res.reason, "cpu_s": res.cpu_s}
        if res.ok:
            row.update(envelope(res))
        rows.append(row)
    lines = ["The standard cell's peaks below and within the lab's range (`bench/low_stress_envelope.py`): the "
             "line through 100–400 kPa, and how far each peak below 100 kPa lies under it.", "",
             "| point | seed | peak τ/σ at " + ", ".join(f"{s}" for s in LOADS) + " kPa | line 100–400: φ (°), c (kPa) | "
             "peak − line at 25, 50 kPa (kPa) |", "|---|---|---|---|---|"]
    for r in rows:
        if r["status"] != "ok":
            lines.append(f"| {r['point']} | {r['seed']} | failed: {r['reason']} | | |")
            continue
        ln = r["line_100_400"]
        lines.append(f"| {r['point']} | {r['seed']} | " + ", ".join(f"{r['ratios'][s]:.3f}" for s in LOADS)
                     + f" | {ln['phi_deg']:.1f}, {ln['c_kPa']:.1f} | "
                     + ", ".join(f"{v:+.1f}" for v in r["below_line_kPa"].values()) + " |")
    (out / "low_stress_envelope.json").write_text(json.dumps({"loads_kPa": LOADS, "runs": rows}, indent=2))
    (out / "low_stress_envelope.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
