"""The confirmation: the calibrated point simulated again on new seeds, against the lab's targets
and against what the route predicted there."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import pandas as pd


def run(runner, points: Sequence, targets: dict, predict: Callable[[str], tuple[float, float, float]] | None,
        responses: Sequence[str]) -> tuple[pd.DataFrame, dict]:
    """Run ``points`` (one per seed, all at the calibrated contact) as the stage "confirmation": the
    table of their responses and, by response, the mean and sd over the seeds, the target and the
    relative error against it, and the route's prediction ``predict(response)`` -> (mean, lower,
    upper of the 95 % interval for a new run), when there is one."""
    done = runner.evaluate("confirmation", points)
    table = pd.DataFrame([{**pr.responses, "seed": pr.point.seed, "missing": "; ".join(pr.missing)} for pr in done],
                         columns=[*responses, "seed", "missing"])
    record = {}
    for r in responses:
        vals = table[r].dropna()
        t = targets[r].value
        record[r] = {
            "mean": float(vals.mean()) if len(vals) else None,
            "sd": float(vals.std(ddof=1)) if len(vals) > 1 else None, "n": int(len(vals)),
            "target": t, "relative_error_pct": float(100 * abs(vals.mean() - t) / abs(t)) if len(vals) and t else None,
        }
        if predict is not None:
            mean, lo, hi = predict(r)
            record[r].update(predicted=float(mean), pi_lower=float(lo), pi_upper=float(hi))
    return table, record
