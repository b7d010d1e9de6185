"""GrainLearning's iterative Bayesian filter calibrating the study's factors, as its users run it:
a callback that runs each sample of an iteration and hands the responses back.

GrainLearning 2.0.5 requires numpy < 2, so it runs in an environment of its own (``.venv-gl``:
``python3 -m venv .venv-gl && .venv-gl/bin/pip install grainlearning==2.0.5 && .venv-gl/bin/pip
install -e .``), and ``bench/compare_routes.py`` starts it there. Its samples run through the same
runner as the other routes (the planted soil, or the study's YADE runner with its cache).

The lab's three targets are GrainLearning's observations (three observables, one step). Its
likelihood's covariance is sigma times the observations squared, weighted by ``inv_obs_weight``;
the weights here are each target's relative variance (the seed scatter and the lab's se), and
GrainLearning itself sets sigma so that the posterior keeps its target effective sample size
(ess_target 0.3): its posterior width follows from that choice, not from the lab's errors.

Prints one JSON object: route, runs, the posterior mean and sd of each factor (the last
iteration's weighted ensemble), and the confirmation at the posterior mean.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import routes_common as rc
from grainlearning import BayesianCalibration

from soilstudy.points import Point, Seeds


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", required=True)
    ap.add_argument("--fidelity")
    ap.add_argument("--simulator", choices=("planted", "yade"), default="planted")
    ap.add_argument("--folder", default="results/compare/grainlearning")
    ap.add_argument("--samples", type=int, default=12, help="samples per iteration")
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--seed", type=int, default=700_000, help="the first seed of its runs")
    ap.add_argument("--confirm-seed", type=int, default=rc.CONFIRM_SEED, help="the first seed of the confirmation")
    args = ap.parse_args()
    cfg = rc.load(args.config, args.fidelity)
    runner = rc.runner_for(args.simulator, cfg, Path(args.folder))
    names = cfg.sequential["factors"]
    responses = list(rc.study.RESPONSES)
    obs = np.array([[cfg.targets[r].value] for r in responses])
    scatter = rc.planted_soil.SCATTER  # the standard study's pure error
    weight = [(scatter[r] ** 2 + cfg.targets[r].se ** 2) / cfg.targets[r].value ** 2 for r in responses]
    seeds, count, t0 = Seeds(args.seed), [0], time.time()

    def run_sim(calib):
        pts = []
        for row in calib.system.param_data:
            count[0] += 1
            pts.append(Point(f"GL{count[0]}", rc.contact_of(cfg, dict(zip(names, map(float, row), strict=True))),
                             seeds()))
        done = runner.evaluate("grainlearning", pts)
        data = [[[pr.responses[r]] for r in responses] for pr in done]
        calib.system.set_sim_data(np.nan_to_num(np.array(data, dtype=float), nan=1e6))

    calib = BayesianCalibration.from_dict({
        "num_iter": args.iterations, "callback": run_sim,
        "system": {"param_names": names, "param_min": [cfg.space[n].low for n in names],
                   "param_max": [cfg.space[n].high for n in names], "num_samples": args.samples,
                   "obs_data": obs, "obs_names": responses, "ctrl_data": [0.0], "inv_obs_weight": weight},
        "inference": {"Bayes_filter": {"ess_target": 0.3},
                      "sampling": {"max_num_components": 2, "random_state": args.seed % 2 ** 31}},
        "save_fig": -1})
    calib.run()
    w = calib.inference.posterior
    x = calib.system.param_data
    mean = w @ x
    sd = np.sqrt(w @ (x - mean) ** 2)
    estimate = dict(zip(names, map(float, mean), strict=True))
    out = {"route": "grainlearning", "runs": count[0], "iterations": len(calib.inference.param_data_list) - 1,
           "yade_h": rc.yade_h(runner), "estimate": estimate,
           "posterior_sd": dict(zip(names, map(float, sd), strict=True)), "wall_s": time.time() - t0}
    out["confirmation"] = rc.confirm(runner, cfg, estimate, first=args.confirm_seed)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
