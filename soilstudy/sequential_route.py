"""The sequential route as a stage of the study: ``soilstudy.sequential`` driving the study's runner
over the factors of ``[calibration]``, then the confirmation at the posterior median.

Every simulation is a design point of the study's runner (the funnel and the shear test, cached by
their documents, retried once on failure), so a second start of the study finds the runs of the
first: the route is deterministic given its runs (seeded Sobol' start, seeded GP fits and SMC), it
asks for the same points again and the runner reads them from the folder.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from soilstudy import confirmation, posterior, sequential
from soilstudy.points import Point

ROUTE = "sequential"


@dataclass
class RouteResult:
    calibration: sequential.SequentialResult
    optimum: dict  # factor -> posterior median, natural units
    contact: dict  # the contact parameters of the optimum (fixed factors included)
    confirmation_table: pd.DataFrame
    confirmation: dict


def run(runner, space, settings: dict, targets: dict, tolerance: dict, responses, contact_of: Callable[[dict], dict],
        next_seed: Callable[[], int], confirm_seeds: int, seed: int) -> RouteResult:
    """Calibrate ``settings["factors"]`` (over their ranges in ``space``) on the targets, the runs
    through ``runner``; ``contact_of(natural)`` gives a point's contact parameters with the fixed
    factors filled in. Then the confirmation at the posterior median on ``confirm_seeds`` new seeds."""
    bounds = {n: (space[n].low, space[n].high) for n in settings["factors"]}
    count = [0]

    def simulate(points: list[dict], seeds: list[int]) -> list[dict]:
        pts = []
        for p, s in zip(points, seeds, strict=True):
            count[0] += 1
            pts.append(Point(f"SEQ{count[0]}", contact_of(p), s))
        out = []
        for pr in runner.evaluate(ROUTE, pts):
            y = {r: pr.responses[r] for r in responses}
            if pr.missing:
                y["reason"] = "; ".join(pr.missing)
            out.append(y)
        return out

    cal = sequential.calibrate(simulate, bounds, posterior.goals(targets, tolerance, responses), budget=settings["budget"],
                               n_start=settings["start"], batch=settings["batch"],
                               replicates=settings["replicates"], seed=seed, next_seed=next_seed)
    optimum = dict(cal.posterior.estimate)
    contact = contact_of(optimum)
    sur = cal.surrogate
    u = np.array([[(optimum[n] - bounds[n][0]) / (bounds[n][1] - bounds[n][0]) for n in bounds]])
    pred = sur.predict(u)

    def predicted(r):  # a new run at the optimum: the GP's mean, its variance and the seed scatter
        m, v = pred[r][0][0], pred[r][1][0]
        half = 1.96 * np.sqrt(v + sur.noise[r])
        return m, m - half, m + half

    cpoints = [Point(f"confirm{j + 1}", contact, next_seed()) for j in range(confirm_seeds)]
    table, record = confirmation.run(runner, cpoints, targets, predicted, responses)
    return RouteResult(calibration=cal, optimum=optimum, contact=contact, confirmation_table=table,
                       confirmation=record)
