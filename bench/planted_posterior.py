"""The planted cases of tests/test_sequential.py, counted: over 50 replicates, how often each
route's 95 % credible interval holds the true values, how many design points the sequential route
took, and what it said of the factor no target sees. The test asserts bounds; this prints the
numbers docs/method.md quotes.

Usage: python bench/planted_posterior.py
"""

import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
import test_sequential  # noqa: E402
from test_sequential import BOUNDS, SCATTER, planted, simulator  # noqa: E402

from soilstudy import sequential  # noqa: E402


def main():
    for tolerance, budget in ((None, 30), (1.0, 20)):
        sequential_cases(tolerance, budget)
    doe_cases()


def sequential_cases(tolerance, budget):
    """The test's cases (tolerance 1.5) or the same with another tolerance, which makes the route run
    batches."""
    covered, runs, ratio, stops = {"a": 0, "b": 0}, [], [], []
    for rep in range(50):
        rng, true, goals = planted(rep)
        if tolerance:
            goals = [type(g)(g.response, g.value, g.se, tolerance) for g in goals]
        res = sequential.calibrate(simulator(rng), BOUNDS, goals, budget=budget, seed=rep)
        p = res.posterior
        for k in covered:
            covered[k] += p.credible[k][0] <= true[k] <= p.credible[k][1]
        runs.append(res.n_runs)
        ratio.append(p.sd_ratio["c"])
        stops.append(res.stopped)
    print(f"sequential, tolerance {tolerance or goals[0].tolerance}, budget {budget}: truth within the 95 % interval "
          f"{covered} of 50; design points mean {np.mean(runs):.1f} ({min(runs)} to {max(runs)}); unseen factor's "
          f"sd ratio {min(ratio):.2f} to {max(ratio):.2f}; stopped {pd.Series(stops).value_counts().to_dict()}")


def doe_cases():
    covered, ratio = test_sequential.doe_cases()
    print(f"doe posterior (17 Box-Behnken points): truth within the 95 % interval {covered} of 50; "
          f"unseen factor's sd ratio {min(ratio):.2f} to {max(ratio):.2f}")
    rng, _, goals = planted(0)
    fitted = sequential.calibrate(simulator(rng), BOUNDS, goals, budget=30, seed=0, replicates=0, n_start=8)
    print(f"the GP's own noise without replicates: sd {fitted.noise_sd} against a scatter of {SCATTER}")


if __name__ == "__main__":
    main()
