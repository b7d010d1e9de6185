"""The confirmation: the calibrated point simulated again on new seeds, against the lab's targets
and against what the route predicted there."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path

import pandas as pd

from soilstudy.runner import RETRY_SEED_SHIFT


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


def _contact_value(contact: dict, name: str):
    """A factor's value in a run document's contact section: under its name or its name with a unit."""
    if name in contact:
        return contact[name]
    return next((v for k, v in contact.items() if k.startswith(name + "_")), None)


def _close(a, b, rtol: float = 1e-5) -> bool:
    return a is not None and b is not None and abs(a - b) <= rtol * max(abs(a), abs(b), 1e-300)


def optimum_runs(res, out: Path) -> dict[str, dict[int, dict]]:
    """The stored results (``result.json``, parameters included) of the confirmation's runs, by test and
    seed: the runs of ``runs/`` at the optimum's settings without bonds, on the confirmation's seeds (or
    their retries' seeds), that finished."""
    ctab, o = res.tables.get("confirmation"), res.optimum
    if ctab is None or o is None or not len(ctab):
        return {}
    seeds = {int(v) for v in ctab["seed"]}
    found: dict[str, dict[int, dict]] = {}
    for f in sorted((out / "runs").glob("*/result.json")):
        try:
            rj = json.loads(f.read_text())
            p = rj["params"]
        except (OSError, ValueError, KeyError):
            continue
        seed = p.get("seed")
        first = seed - RETRY_SEED_SHIFT if isinstance(seed, int) and seed - RETRY_SEED_SHIFT in seeds else seed
        if rj.get("status") != "ok" or first not in seeds or p.get("test") not in ("repose", res.cfg.shear_test):
            continue
        if any(p.get("bonds", {}).get(k, 0.0) for k in ("bond_strength_Pa", "numerical_damping")):
            continue
        if not all(_close(_contact_value(p["contact"], n), v) for n, v in o.natural.items()):
            continue
        rj["run_dir"] = str(f.parent.relative_to(out))
        have = found.setdefault(p["test"], {})
        if first not in have or seed == first:  # the first attempt, when it finished, is the one used
            have[first] = rj
    return found
