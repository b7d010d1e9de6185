"""The soil with bonds made under load, calibrated jointly on the lab's friction angle and cohesion,
then run on the same seeds and poured through the funnel.

The design: the reference soil's (``bench/activated_bonds.py --reference``) standard shear
documents, one per seed, with the soil friction at ``--friction-scales`` times the reference's and
sigma_b at ``--strengths``, every contact bonding once it has carried ``--activation`` r_min^2
(a 2^2 factorial with its centre: the corners and the centre of the two lists). The calibration is
``soilstudy.joint_calibration.analyse`` (per-seed linear surfaces, the seeds' coefficients a
sample), as for the bonds made at rest; the calibrated soil then runs on the same seeds, and
the first ``--pours`` of them pour through the standard funnel (the reference's pour, on each seed),
and ``--smoke-pours`` seeds through the smoke funnel.

Usage: .venv/bin/python bench/activated_joint.py [--activation 1e5] [--friction-scales 0.9 1 1.1]
       [--strengths 3e5 4e5 5e5] [--pours 3 | --pour-seeds 40 ...] [--smoke-pours 0] [--max-sim-time 7]
       [--out results/activated-bonds]
"""

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from activated_bonds import changed_soil, envelope, evaluate, pour, references, smoke_doc  # noqa: E402  (this folder)

from soilstudy import joint_calibration, measured, study  # noqa: E402


def point(doc: dict, friction: float, strength: float) -> dict:
    return changed_soil(doc, {"friction_soil": friction, "bond_strength_Pa": strength})


def poured(funnel: dict, seed: int, friction: float, strength: float, max_sim_time: float | None) -> dict:
    """The reference's standard funnel on ``seed`` at the point, its limit of simulated time
    ``max_sim_time`` (None: the reference's)."""
    doc = point({**funnel, "seed": seed}, friction, strength)
    if max_sim_time is not None:
        doc["control"]["max_sim_time_s"] = max_sim_time
    return doc


def rows(results: list[tuple[dict, dict]]) -> pd.DataFrame:
    """The runs as ``joint_calibration.analyse`` reads them (responses NaN where a run failed)."""
    out = []
    for doc, res in results:
        fit = envelope(res)
        out.append({"seed": doc["seed"], "friction_soil": doc["contact"]["friction_soil"],
                    "bond_strength_Pa": doc["bonds"]["bond_strength_Pa"],
                    "friction_angle_deg": fit[1] if fit else np.nan, "cohesion_kPa": fit[0] if fit else np.nan,
                    "missing": "" if fit else res["reason"], "attempts": 1,
                    "specimen_hash": res["metrics"].get("specimen_hash")})
    return pd.DataFrame(out)


def under_load(jobs: list[tuple[str, dict]], activation: float, out: Path) -> list[tuple[dict, dict]]:
    """(document, result) of each (name, document) of ``jobs``, its bonds made under ``activation``."""
    return list(zip([d for _, d in jobs], evaluate([(n, d, activation) for n, d in jobs], out), strict=True))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default="results/default")
    ap.add_argument("--reference", default="repose-1dbe1d204f55cf6a")
    ap.add_argument("--activation", type=float, default=1e5)
    ap.add_argument("--friction-scales", type=float, nargs=3, default=[0.9, 1.0, 1.1])
    ap.add_argument("--strengths", type=float, nargs=3, default=[3e5, 4e5, 5e5])
    ap.add_argument("--pours", type=int, default=3, help="standard pours at the calibrated point (its first seeds)")
    ap.add_argument("--pour-seeds", type=int, nargs="+", help="standard pours on these seeds instead (e.g. 40, "
                    "the seed of the reference's pour)")
    ap.add_argument("--smoke-pours", type=int, default=0, help="smoke pours at the calibrated point (seeds 1..N)")
    ap.add_argument("--max-sim-time", type=float, help="the standard pours' limit of simulated time in s (default: "
                    "the reference's, 5 s); a pour with another limit is its own run, named for it")
    ap.add_argument("--out", default="results/activated-bonds")
    a = ap.parse_args()
    out = Path(a.out)
    refs = references(Path(a.study), a.reference, 1)
    shear = [doc for _, doc, _ in refs if doc["test"] == "simple-shear"]
    funnel = next((doc for _, doc, _ in refs if doc["test"] == "repose"), None)
    if len(shear) < 3:
        sys.exit(f"{len(shear)} standard shear documents of {a.reference}'s soil in {a.study}: the calibration "
                 "needs three seeds")
    mu0 = shear[0]["contact"]["friction_soil"]
    fs, ss = a.friction_scales, a.strengths
    corners = [(fs[i], ss[j]) for i in (0, 2) for j in (0, 2)] + [(fs[1], ss[1])]
    tag = f"activated-{a.activation:g}"
    limit = "" if a.max_sim_time is None else f"-limit{a.max_sim_time:g}s"
    jobs = [(f"simple-shear-standard-seed{d['seed']}-{tag}-mu{mu0 * f:.5g}-sb{s:g}", point(d, mu0 * f, s))
            for f, s in corners for d in shear]
    table = rows(under_load(jobs, a.activation, out))
    cfg = study.load_config(Path("study.toml"))
    targets = {r: (cfg.targets[r].value, cfg.targets[r].se) for r in joint_calibration.RESPONSES}
    jc = joint_calibration.JointConfig(tuple(fs), tuple(ss))
    seeds = sorted(table["seed"].unique().tolist())
    res = joint_calibration.analyse(table, joint_calibration.coders(jc, mu0), targets, seeds, jc, rng=seeds[0])
    print(f"bonds made under {a.activation:g} Pa r^2; design: soil friction {', '.join(f'{mu0 * f:.4g}' for f in fs)}"
          f" x sigma_b {', '.join(f'{s:g}' for s in ss)} Pa (corners and centre), seeds {seeds}")
    print(table.groupby(["friction_soil", "bond_strength_Pa"])[list(joint_calibration.RESPONSES)]
          .agg(["mean", "std"]).round(2).to_string())
    if res.failed is None:
        f, s = res.point["friction_soil"], res.point["bond_strength_Pa"]
        conf = [(f"simple-shear-standard-seed{d['seed']}-{tag}-joint", point(d, f, s)) for d in shear]
        conf += [(f"repose-standard-seed{seed}-{tag}-joint{limit}", poured(funnel, seed, f, s, a.max_sim_time))
                 for seed in ((a.pour_seeds or seeds[:a.pours]) if funnel else [])]
        conf += [(f"repose-smoke-seed{seed}-{tag}-joint", smoke_doc("repose", seed, point(shear[0], f, s)))
                 for seed in range(1, a.smoke_pours + 1)]
        done = under_load(conf, a.activation, out)
        res.confirmation = rows([x for x in done if x[0]["test"] == "simple-shear"])
        lab = measured.load_repose(measured.DEFAULT_DIR / "repose.csv")["angle_deg"]
        for doc, r in done:
            if doc["test"] == "repose":
                print(f"pour, {doc['fidelity']} funnel, seed {doc['seed']}: {pour(r)}; the lab's {lab.mean():.2f} ± "
                      f"{lab.std():.2f} deg")
    print("\n".join(joint_calibration.lines(res)))


if __name__ == "__main__":
    main()
