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

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from extension_cells import cells  # noqa: E402  (this folder, on the path as the script's own)

from soilstudy import extension, joint_calibration, runstore, simulate, study  # noqa: E402


def _near(x, levels) -> bool:
    """Whether ``x`` is one of ``levels`` within the study's reuse tolerance."""
    return any(np.isclose(x, v, rtol=runstore.REUSE_RTOL, atol=0) for v in levels)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folder", type=Path, default=Path("results/default"))
    ap.add_argument("--config", type=Path, default=Path("study.toml"))
    ap.add_argument("--seeds", default="39-43", help="first-last: the extension's seeds")
    a = ap.parse_args(argv)
    cfg = study.load_config(a.config)
    lo, _, hi = a.seeds.partition("-")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    rows = cells(a.folder, set(seeds), cfg.shear_test)
    rows = rows[rows["bond_strength_Pa"] > 1].assign(missing=rows["reason"], attempts=1)  # bonded, on their seeds
    mu0 = rows.loc[np.isclose(rows["bond_strength_Pa"], cfg.joint.bond_strengths_Pa[0]), "friction_soil"].max()
    frictions = [mu0 * s for s in cfg.joint.friction_scales]
    design = rows[rows["friction_soil"].map(lambda x: _near(x, frictions))
                  & rows["bond_strength_Pa"].map(lambda x: _near(x, cfg.joint.bond_strengths_Pa))]
    targets = {r: (cfg.targets[r].value, cfg.targets[r].se) for r in joint_calibration.RESPONSES}
    res = joint_calibration.analyse(design, joint_calibration.coders(cfg.joint, mu0), targets, seeds, cfg.joint,
                                    rng=seeds[0])
    print(f"{a.folder}: {len(design)} design runs at soil friction {', '.join(f'{f:.4g}' for f in frictions)}")
    if res.failed is None:
        def at_point(friction, strength):
            return _near(friction, [res.point["friction_soil"]]) and _near(strength, [res.point["bond_strength_Pa"]])

        at = rows[[at_point(f, s) for f, s in zip(rows["friction_soil"], rows["bond_strength_Pa"], strict=True)]]
        res.confirmation = at if len(at) else None
        pours = []
        for d in sorted((a.folder / "runs").glob("repose-*")):
            p = json.loads((d / "params.json").read_text())
            if (d / "result.json").exists() and p["seed"] in seeds and "bonds" in p \
                    and at_point(p["contact"]["friction_soil"], p["bonds"]["bond_strength_Pa"]):
                pours.append(simulate.load_result(d))
        if pours:
            res.repose = extension.repose_record(res.point["bond_strength_Pa"], [r.params["seed"] for r in pours],
                                                 pours, cfg.targets["repose_angle_deg"], a.folder)
    print("\n".join(joint_calibration.lines(res)))
    print(joint_calibration.answer_line(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
