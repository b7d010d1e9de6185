"""The split ring against the periodic cell: what the shear test's cell adds to the soil.

The calibration's friction angle and cohesion come from one virtual shear test. The paper's
apparatus, a split ring about twelve grains across in the simulation, measures the soil and its
rings together; the periodic cell (``yade_scripts/simple_shear.py``) measures the soil alone.
This stage runs both on the same contact parameters at a few design points, several seeds each,
and states their difference with its confidence interval (Welch's t on the seeds' envelopes):
the bias the choice of test puts into a calibration.

The design points are the optimum and the optimum moved to either edge of the surface region in
the factor the friction-angle model leans on most (its largest linear coefficient), so that the
comparison spans the friction angles the calibration saw.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from soilstudy import mohr_coulomb
from soilstudy.errors import ConfigError, SoilstudyError, did_you_mean
from soilstudy.points import Point

TESTS = ("shear", "simple-shear")
RESPONSES = ("friction_angle_deg", "cohesion_kPa")


@dataclass(frozen=True)
class BiasConfig:
    points: int = 3
    seeds: int = 3


def parse(raw: dict, where: str) -> BiasConfig:
    unknown = set(raw) - {"points", "seeds"}
    if unknown:
        raise ConfigError(f"{where}: [shear_bias] has unknown key(s) {', '.join(sorted(unknown))}"
                          f"{did_you_mean(unknown, ('points', 'seeds'))}; allowed: points, seeds")
    cfg = BiasConfig(**raw)
    for k in ("points", "seeds"):
        v = getattr(cfg, k)
        if not isinstance(v, int) or isinstance(v, bool) or v < (1 if k == "points" else 2):
            raise ConfigError(f"{where}: [shear_bias] {k} = {v!r} must be a whole number, at least "
                              f"{1 if k == 'points' else 2} (the seeds' scatter needs two)")
    if cfg.points > 3:
        raise ConfigError(f"{where}: [shear_bias] points = {cfg.points}: at most 3 (the optimum and the two edges)")
    return cfg


def design(optimum_coded: dict[str, float], lean: str, points: int) -> list[tuple[str, dict[str, float]]]:
    """The coded settings of the comparison: the optimum, then ``lean`` at -1 and +1."""
    out = [("optimum", dict(optimum_coded))]
    for label, v in (("low edge", -1.0), ("high edge", 1.0)):
        out.append((f"{lean} at its {label}", {**optimum_coded, lean: v}))
    return out[:points]


def leaning_factor(fit) -> str:
    """The factor (its symbol) with the largest linear coefficient in a response-surface fit (``rsm.RSMFit``)."""
    coef = fit.coefficients_coded
    linear = {s: abs(float(coef[fit.labels[k]])) for k, (t, s) in enumerate(zip(fit.terms, fit.space.symbols,
                                                                                    strict=False)) if len(t) == 1}
    if not linear:
        raise SoilstudyError("the friction-angle model has no linear terms to choose the comparison's factor by")
    return max(linear, key=linear.get)


def envelope(metrics: dict) -> dict[str, float]:
    fit = mohr_coulomb.fit(metrics["normal_stress_kPa"], metrics["peak_shear_stress_kPa"])
    return {"friction_angle_deg": fit.friction_angle_deg, "cohesion_kPa": fit.cohesion_kPa}


def compare(runs: pd.DataFrame, alpha: float = 0.05) -> pd.DataFrame:
    """Per point and response: each test's mean and sd over its seeds, the difference periodic - ring
    and its 1 - alpha confidence interval (Welch: unequal variances), from one row per run
    (``point``, ``test``, ``seed`` and the responses)."""
    rows = []
    for point, g in runs.groupby("point", sort=False):
        for r in RESPONSES:
            a = g.loc[g["test"] == "shear", r].dropna().to_numpy(float)
            b = g.loc[g["test"] == "simple-shear", r].dropna().to_numpy(float)
            row = {"point": point, "response": r, "ring_n": len(a), "periodic_n": len(b),
                   "ring_mean": a.mean() if len(a) else np.nan, "ring_sd": a.std(ddof=1) if len(a) > 1 else np.nan,
                   "periodic_mean": b.mean() if len(b) else np.nan,
                   "periodic_sd": b.std(ddof=1) if len(b) > 1 else np.nan}
            row["difference"] = row["periodic_mean"] - row["ring_mean"]
            if len(a) > 1 and len(b) > 1:
                t = stats.ttest_ind(b, a, equal_var=False)
                ci = t.confidence_interval(1 - alpha)
                row.update(ci_low=float(ci.low), ci_high=float(ci.high), p=float(t.pvalue))
            else:
                row.update(ci_low=np.nan, ci_high=np.nan, p=np.nan)
            rows.append(row)
    return pd.DataFrame(rows)


def run(runner, settings: list[tuple[str, dict]], seeds: list[int]) -> dict:
    """Both shear tests at each of ``settings`` (label, contact parameters) on ``seeds``; the runs' table
    and the comparison."""
    points = [Point(label, contact, s) for label, contact in settings for s in seeds]
    rows = []
    for test in TESTS:
        docs = runner.docs(points, (test,))
        for p, res in zip(points, runner.results("shear bias", docs), strict=True):
            runner.note_warnings("shear bias", p.label, test, res)
            row = {"point": p.label, "test": test, "seed": p.seed, "status": res.status,
                   "run": os.path.relpath(res.run_dir, runner.folder) if res.run_dir else ""}
            row.update(envelope(res.metrics) if res.ok else {r: np.nan for r in RESPONSES})
            rows.append(row)
    table = pd.DataFrame(rows)
    return {"runs": table, "comparison": compare(table), "seeds": list(seeds),
            "settings": {label: contact for label, contact in settings}}
