"""Three calibration routes side by side on one simulator: the paper's designs (screening, path,
surface, desirability), the sequential route (soilstudy.sequential) and GrainLearning's iterative
Bayesian filter (bench/grainlearning_route.py, in its own environment).

Each route calibrates the study's factors on the lab's targets, then its calibrated point is run
on 3 new seeds (the same seeds for every route). Writes ``compare.json``: one object per route
with ``route``, ``runs`` (design points; a point is a funnel and a shear run), ``yade_h``,
``errors_pct`` (the confirmation's relative error by target), ``posterior_sd`` (by parameter) and,
on the planted soil, ``truth_error`` (the estimate's distance from the planted truth, in prior sds).

Usage: python bench/compare_routes.py [--simulator planted|yade] [--fidelity smoke] [--out DIR]
       [--reuse results/default]
The planted soil (bench/planted_soil.py) runs in seconds; the YADE simulator runs the study's tests.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import routes_common as rc

from soilstudy import doe_route, sequential_route
from soilstudy.points import Seeds

ROOT = rc.HERE.parent


def doe(cfg, runner, confirm_seed: int) -> dict:
    seeds = Seeds(cfg.seed)

    def contact_of(nat):
        return rc.contact_of(cfg, nat)

    sc = doe_route.screen(cfg, runner, seeds, contact_of)
    pa = doe_route.path(cfg, runner, seeds, contact_of, sc)
    space = doe_route.surface_space(sc.space, sc.significant, pa.centre, cfg.path_step)
    su = doe_route.surface(cfg, runner, seeds, contact_of, space)
    runs = len(sc.table) + len(pa.table) + len(su.table)
    post = su.posterior["Every target"]
    return {"route": "doe", "runs": runs, "yade_h": rc.yade_h(runner), "estimate": su.optimum.natural,
            "posterior_sd": post.posterior_sd, "posterior_prior": "the surface's box",
            "carried_forward": sc.significant,
            "confirmation": rc.confirm(runner, cfg, su.optimum.natural, first=confirm_seed)}


def sequential(cfg, runner, confirm_seed: int) -> dict:
    route = sequential_route.run(runner, cfg.space, cfg.sequential, cfg.targets, cfg.tolerance, rc.study.RESPONSES,
                                 lambda nat: rc.contact_of(cfg, nat), Seeds(cfg.seed + 300_000), 0, cfg.seed)
    cal = route.calibration
    return {"route": "sequential", "runs": cal.n_runs, "yade_h": rc.yade_h(runner), "estimate": route.optimum,
            "posterior_sd": cal.posterior.posterior_sd, "posterior_prior": "the factors' ranges",
            "stopped": cal.stopped, "confirmation": rc.confirm(runner, cfg, route.optimum, first=confirm_seed)}


def grainlearning(args, seed: int, confirm_seed: int) -> dict:
    py = ROOT / ".venv-gl" / "bin" / "python"
    if not py.exists():
        return {"route": "grainlearning", "failed": f"{py} is missing: see bench/grainlearning_route.py"}
    cmd = [str(py), str(rc.HERE / "grainlearning_route.py"), "--config", args.config, "--simulator", args.simulator,
           "--folder", str(Path(args.out) / "grainlearning"), "--seed", str(seed), "--confirm-seed", str(confirm_seed)] + (["--fidelity", args.fidelity] if args.fidelity else [])
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode:
        return {"route": "grainlearning", "failed": p.stderr.strip().splitlines()[-1]}
    out = json.loads(p.stdout.strip().splitlines()[-1])
    out["posterior_prior"] = "the factors' ranges"
    return out


def summarise(rows: list[dict], truth: dict | None = None) -> dict:
    """One route over its replicates: the means of its runs, time, errors, posterior sds and distances;
    with a ``truth``, the share of replicates whose estimate lies within 2 posterior sds of it."""
    ok = [r for r in rows if "failed" not in r]
    if not ok:
        return rows[0]

    def mean(key):
        keys = ok[0][key]
        return {k: float(np.mean([r[key][k] for r in ok])) for k in keys}

    out = {"route": ok[0]["route"], "replicates": len(ok), "runs": float(np.mean([r["runs"] for r in ok])),
           "yade_h": float(np.mean([r["yade_h"] for r in ok])), "errors_pct": mean("errors_pct"),
           "posterior_sd": mean("posterior_sd"), "posterior_prior": ok[0]["posterior_prior"]}
    if "truth_error" in ok[0]:
        out["truth_error"] = mean("truth_error")
    if truth:
        out["truth_within_2sd"] = {n: float(np.mean([abs(r["estimate"][n] - truth[n]) < 2 * r["posterior_sd"][n]
                                                     for r in ok])) for n in truth}
    if len(ok) < len(rows):
        out["failed"] = [r["failed"] for r in rows if "failed" in r]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=str(ROOT / "study.toml"))
    ap.add_argument("--fidelity")
    ap.add_argument("--simulator", choices=("planted", "yade"), default="planted")
    ap.add_argument("--out", default=str(ROOT / "results" / "compare-planted"))
    ap.add_argument("--routes", default="doe,sequential,grainlearning")
    ap.add_argument("--replicates", type=int, default=1, help="each route this many times, on other seeds")
    ap.add_argument("--budget", type=int, help="the sequential route's budget (default: [calibration] budget)")
    ap.add_argument("--reuse", help="a study folder (results/default) whose finished runs the routes read instead of "
                                    "running them again: the paper's route of that study costs only its confirmation")
    args = ap.parse_args()
    cfg = rc.load(args.config, args.fidelity)
    if args.budget:
        cfg.sequential["budget"] = args.budget
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    truth = rc.truth(cfg) if args.simulator == "planted" else None
    rows, base = [], cfg.seed
    for rep in range(args.replicates):
        cfg.seed = base + 1000 * rep  # every route's own seeds, and the confirmation's, differ by replicate
        confirm_seed = rc.CONFIRM_SEED + 10 * rep
        for name in args.routes.split(","):
            if name == "grainlearning":
                row = grainlearning(args, 700_000 + 1000 * rep, confirm_seed)
            else:
                runner = rc.runner_for(args.simulator, cfg, out / name, args.reuse)
                row = {"doe": doe, "sequential": sequential}[name](cfg, runner, confirm_seed)
            row["replicate"] = rep
            if "confirmation" in row:
                row["errors_pct"] = {r: c["error_pct"] for r, c in row["confirmation"].items()}
            if truth and "estimate" in row:
                row["truth_error"] = {n: abs(row["estimate"][n] - truth[n]) / ((cfg.space[n].high - cfg.space[n].low)
                                                                                 / 12 ** 0.5)
                                      for n in truth if n in row["estimate"]}
            rows.append(row)
            print(json.dumps(row), flush=True)
    routes = [summarise([r for r in rows if r["route"] == name], truth) for name in args.routes.split(",")]
    doc = {"simulator": args.simulator, "fidelity": cfg.fidelity, "truth": truth,
           "targets": {k: v.value for k, v in cfg.targets.items()}, "replicates": args.replicates, "routes": routes,
           "runs": rows}
    (out / "compare.json").write_text(json.dumps(doc, indent=2))
    lines = [f"Mean over {args.replicates} replicate(s) of each route (its own seeds and the confirmation's differ "
             "by replicate).", "",
             "| route | runs | YADE h | error % (repose, phi, c) | posterior sd | from the truth (prior sd) | "
             "truth within 2 sd |", "|---|---|---|---|---|---|---|"]
    for r in routes:
        if "errors_pct" not in r:
            lines.append(f"| {r['route']} | failed: {r['failed']} | | | | | |")
            continue
        e = r["errors_pct"]
        lines.append(f"| {r['route']} | {r['runs']:.1f} | {r['yade_h']:.2f} | "
                     + ", ".join(f"{e[k]:.1f}" for k in rc.study.RESPONSES) + " | "
                     + ", ".join(f"{k} {v:.3g}" for k, v in r["posterior_sd"].items()) + " | "
                     + (", ".join(f"{k} {v:.2f}" for k, v in r.get("truth_error", {}).items()) or "-") + " | "
                     + (", ".join(f"{v:.0%}" for v in r.get("truth_within_2sd", {}).values()) or "-") + " |")
    (out / "compare.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
