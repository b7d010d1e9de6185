"""The extension's shear cells of a study folder, read from their run folders before the study has
written its report: by bond strength, the Mohr-Coulomb fit of each run's peaks (mean ± sd over the
seeds), the grain counts, and the calibration of sigma_b on the lab's cohesion
(soilstudy.extension.calibrate, as the study makes it).

A cell is a run of the shear test whose document has bonds, on the given seeds, at the given soil
friction (the commonest among them, within the study's reuse tolerance: soilstudy.runstore).

Usage: .venv/bin/python bench/extension_cells.py [--folder results/default] [--seeds 39-43]
"""

import argparse
import collections
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from soilstudy import extension, measured, mohr_coulomb, runstore  # noqa: E402


def cells(folder: Path, seeds: set[int], test: str) -> pd.DataFrame:
    rows = []
    for d in sorted((folder / "runs").glob(f"{test}-*")):
        if not (d / "result.json").exists():
            continue
        p = json.loads((d / "params.json").read_text())
        if p["seed"] not in seeds or "bonds" not in p:
            continue
        r = json.loads((d / "result.json").read_text())
        if r["status"] != "ok":
            rows.append({"run": d.name, "seed": p["seed"], "status": r["status"], "reason": r["reason"],
                         "friction_soil": p["contact"]["friction_soil"],
                         "bond_strength_Pa": p["bonds"]["bond_strength_Pa"]})
            continue
        m = r["metrics"]
        fit = mohr_coulomb.fit(m["normal_stress_kPa"], m["peak_shear_stress_kPa"])
        rows.append({"run": d.name, "seed": p["seed"], "status": "ok", "reason": "", "friction_soil": p["contact"]["friction_soil"],
                     "bond_strength_Pa": p["bonds"]["bond_strength_Pa"], "cohesion_kPa": fit.cohesion_kPa,
                     "friction_angle_deg": fit.friction_angle_deg, "particles": m.get("particles"),
                     "specimen_hash": m.get("specimen_hash")})
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folder", type=Path, default=Path("results/default"))
    ap.add_argument("--seeds", default="39-43", help="first-last")
    ap.add_argument("--test", default="simple-shear")
    a = ap.parse_args(argv)
    lo, _, hi = a.seeds.partition("-")
    t = cells(a.folder, set(range(int(lo), int(hi or lo) + 1)), a.test)
    failed = t[t["status"] != "ok"]
    t = t[t["status"] == "ok"]
    mu = collections.Counter(t["friction_soil"]).most_common(1)[0][0]
    t = t[np.isclose(t["friction_soil"], mu, rtol=runstore.REUSE_RTOL, atol=0)]
    print(f"{a.folder}: {len(t)} cells at soil friction {mu:.4g}, {len(failed)} failed")
    print("| sigma_b (Pa) | seeds | c (kPa) | φ (°) | grains |\n|---|---|---|---|---|")
    for s, g in t.groupby("bond_strength_Pa"):
        print(f"| {s:.4g} | {len(g)} | {g.cohesion_kPa.mean():.1f} ± {g.cohesion_kPa.std():.1f} | "
              f"{g.friction_angle_deg.mean():.1f} ± {g.friction_angle_deg.std():.1f} | "
              f"{', '.join(map(str, sorted(set(g.particles))))} |")
    per_seed = t.groupby("seed")["specimen_hash"].nunique()
    print(f"\nspecimens: {', '.join(f'seed {k} {v}' for k, v in per_seed.items())} (hashes of the prepared packing "
          "over every strength and model: 1 is one specimen)")
    kind = np.where(t.bond_strength_Pa == 0, "hertz_mindlin",
                    np.where(t.bond_strength_Pa == extension.LINEAR_BASELINE_Pa, "linear", "bonded"))
    table = t.assign(model=kind)
    target = measured.targets()["cohesion_kPa"]
    on = extension.line_points(table)
    cal = extension.calibrate(on["strength_Pa"], on["cohesion_kPa"], target.value, target.se, on["seed"])
    lof = cal.lack_of_fit or {}
    print(f"\nline: c = {cal.intercept_kPa:.2f} kPa + {cal.slope_kPa_per_Pa:.3g} sigma_b (R² {cal.r2:.3f}); meets "
          f"{target.value:.2f} kPa at {cal.strength_Pa:.4g} Pa; lack of fit F = {lof.get('F', float('nan')):.3g} on "
          f"({lof.get('df_lack_of_fit')}, {lof.get('df_pure_error')}) df, p = {lof.get('p', float('nan')):.2g}")
    print(f"chosen ({cal.chosen_by}): sigma_b = {cal.chosen_strength_Pa:.4g} Pa"
          + (f", 95 % {cal.bracketed_ci95_Pa[0]:.4g} to {cal.bracketed_ci95_Pa[1]:.4g} Pa" if cal.chosen_by == "broken line"
             else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
