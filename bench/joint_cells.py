"""The joint calibration's runs of a study folder, read from their run folders before the study has
written its report: the design's runs (the extension's seeds, the ``[joint]`` frictions and
strengths), the calibration ``soilstudy.joint_calibration.analyse`` makes of them, and the runs
found at the calibrated point (its confirmation and its funnel), printed as the report's section 12.

Usage: .venv/bin/python bench/joint_cells.py [--folder results/default] [--seeds 39-43]
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from soilstudy import joint_calibration, mohr_coulomb, runstore, study  # noqa: E402

RTOL = runstore.REUSE_RTOL


def _runs(folder: Path, test: str, seeds: set[int]) -> list[dict]:
    out = []
    for d in sorted((folder / "runs").glob(f"{test}-*")):
        if (d / "result.json").exists():
            r = json.loads((d / "result.json").read_text())
            if r["params"]["seed"] in seeds and r["params"].get("bonds", {}).get("bond_strength_Pa", 0) > 1:
                out.append(r)
    return out


def _row(r: dict) -> dict:
    p, m = r["params"], r["metrics"]
    row = {"seed": p["seed"], "friction_soil": p["contact"]["friction_soil"],
           "bond_strength_Pa": p["bonds"]["bond_strength_Pa"], "missing": "" if r["status"] == "ok" else r["reason"],
           "attempts": 1, "specimen_hash": m.get("specimen_hash")}
    fit = mohr_coulomb.fit(m["normal_stress_kPa"], m["peak_shear_stress_kPa"]) if r["status"] == "ok" else None
    row["friction_angle_deg"] = fit.friction_angle_deg if fit else np.nan
    row["cohesion_kPa"] = fit.cohesion_kPa if fit else np.nan
    return row


def _near(x, levels) -> bool:
    return any(np.isclose(x, v, rtol=RTOL, atol=0) for v in levels)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folder", type=Path, default=Path("results/default"))
    ap.add_argument("--config", type=Path, default=Path("study.toml"))
    ap.add_argument("--seeds", default="39-43", help="first-last: the extension's seeds")
    a = ap.parse_args(argv)
    cfg = study.load_config(a.config)
    lo, _, hi = a.seeds.partition("-")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    rows = pd.DataFrame([_row(r) for r in _runs(a.folder, cfg.shear_test, set(seeds))])
    mu0 = rows.loc[np.isclose(rows["bond_strength_Pa"], cfg.joint.bond_strengths_Pa[0]), "friction_soil"].max()
    frictions = [mu0 * s for s in cfg.joint.friction_scales]
    design = rows[rows["friction_soil"].map(lambda x: _near(x, frictions))
                  & rows["bond_strength_Pa"].map(lambda x: _near(x, cfg.joint.bond_strengths_Pa))]
    coders = {"friction_soil": joint_calibration._coder(frictions),
              "bond_strength_Pa": joint_calibration._coder(cfg.joint.bond_strengths_Pa)}
    targets = {r: (cfg.targets[r].value, cfg.targets[r].se) for r in joint_calibration.RESPONSES}
    res = joint_calibration.analyse(design, coders, targets, seeds, cfg.joint, rng=seeds[0])
    print(f"{a.folder}: {len(design)} design runs at soil friction {', '.join(f'{f:.4g}' for f in frictions)}")
    if res.failed is None:
        at = rows[np.isclose(rows["friction_soil"], res.point["friction_soil"], rtol=RTOL, atol=0)
                  & np.isclose(rows["bond_strength_Pa"], res.point["bond_strength_Pa"], rtol=RTOL, atol=0)]
        res.confirmation = at if len(at) else None
        pours = [r for r in _runs(a.folder, "repose", set(seeds))
                 if np.isclose(r["params"]["bonds"]["bond_strength_Pa"], res.point["bond_strength_Pa"], rtol=RTOL)
                 and np.isclose(r["params"]["contact"]["friction_soil"], res.point["friction_soil"], rtol=RTOL)]
        if pours:
            angles = [r["metrics"]["repose_angle_deg"] for r in pours if r["status"] == "ok"]
            t = cfg.targets["repose_angle_deg"].value
            res.repose = {"runs": [{"seed": r["params"]["seed"], "reason": r["reason"]} for r in pours],
                          "measured": len(angles), "repose_angle_deg_mean": np.mean(angles) if angles else None,
                          "repose_angle_deg_sd": np.std(angles, ddof=1) if len(angles) > 1 else None,
                          "target_deg": t, "error_pct": 100 * (np.mean(angles) - t) / t if angles else None}
    print("\n".join(joint_calibration.lines(res)))
    print(joint_calibration.answer_line(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
