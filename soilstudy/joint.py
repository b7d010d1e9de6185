"""A joint calibration of several parameters on several lab targets, with the specimen as a random effect.

The extended soil has (at least) two parameters to find, the soil friction and the bond strength,
and three lab targets that see them: the angle of repose, the friction angle and the cohesion.
Each design point is run on the same seeds, and a seed is one specimen for every point, so the
runs of a seed share an error (the specimen's) that a least-squares fit over all runs would take
for independent scatter, and the scatter itself differs between points.

The estimator is the two-stage (summary-statistics) form of a random-coefficients model: each
seed's runs give that seed's own linear response surface for every response (ordinary least
squares over the design points, in coded units); the seeds' coefficients are independent draws
around the population's, whatever the specimen effect and however the scatter varies between
points, so their mean and covariance over the seeds (on n - 1 degrees of freedom) carry the
surface's uncertainty without a model of either. The calibrated parameters minimise the targets'
misfit weighted by the lab's standard errors; their interval comes from Monte Carlo draws of the
coefficients (multivariate t on n - 1 df around their mean, the seeds' covariance over n) and of
the lab targets (normal, the lab's standard errors), each draw solved again.

``mixed_model`` fits statsmodels' MixedLM (a random intercept per seed) to one response: its
variance components say how much of the scatter is the specimen's. Its Wald intervals are not
used for the calibration: with five seeds they are z-intervals on a variance estimated from five
groups, and on planted data they covered less than the stated level (``tests/test_joint.py``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from soilstudy.errors import AnalysisError


@dataclass(frozen=True)
class JointCalibration:
    factors: tuple[str, ...]
    responses: tuple[str, ...]
    coded: dict[str, float]  # the calibrated point, coded units
    interval: dict[str, tuple[float, float]]  # 95 % (or 1 - alpha), coded units
    predicted: dict[str, float]  # each response's surface at the calibrated point
    misfit: dict[str, float]  # (predicted - target) / target se
    seeds: int
    coefficients: pd.DataFrame  # response x (intercept, factors): the seeds' mean
    draws: np.ndarray = field(repr=False)  # Monte Carlo draws of the calibrated point, coded

    def summary(self) -> str:
        lines = [f"joint calibration of {', '.join(self.factors)} on {', '.join(self.responses)} "
                 f"({self.seeds} seeds, the seed a random effect):"]
        for f in self.factors:
            lo, hi = self.interval[f]
            lines.append(f"  {f}: {self.coded[f]:+.3f} coded (95 % {lo:+.3f} to {hi:+.3f})")
        for r in self.responses:
            lines.append(f"  {r}: predicted {self.predicted[r]:.4g} ({self.misfit[r]:+.2f} lab se from the target)")
        return "\n".join(lines)


def seed_surfaces(runs: pd.DataFrame, factors, responses, seed: str = "seed") -> np.ndarray:
    """Each seed's linear surface of each response: array (seeds, responses, 1 + factors)."""
    out = []
    for _, g in runs.groupby(seed, sort=True):
        X = np.column_stack([np.ones(len(g)), g[list(factors)].to_numpy(float)])
        if np.linalg.matrix_rank(X) < X.shape[1]:
            raise AnalysisError(f"seed {g[seed].iloc[0]}'s runs do not span the factors {', '.join(factors)}: "
                                "every seed needs the whole design")
        coef = [np.linalg.lstsq(X, g[r].to_numpy(float), rcond=None)[0] for r in responses]
        out.append(coef)
    return np.asarray(out)


def _solve(coef: np.ndarray, targets: np.ndarray, se: np.ndarray) -> np.ndarray:
    """The point(s) minimising sum(((a + B x - t) / se)^2): coef (..., responses, 1 + k), targets (..., responses)."""
    a, B = coef[..., 0], coef[..., 1:]
    w = 1.0 / se
    Bw = B * w[:, None]
    rw = (targets - a) * w
    BtB = np.einsum("...rk,...rl->...kl", Bw, Bw)
    Btr = np.einsum("...rk,...r->...k", Bw, rw)
    return np.linalg.solve(BtB, Btr[..., None])[..., 0]


def calibrate(runs: pd.DataFrame, factors, targets: dict[str, tuple[float, float]], seed: str = "seed",
              alpha: float = 0.05, draws: int = 4000, rng=None) -> JointCalibration:
    """Calibrate ``factors`` (coded columns of ``runs``) on ``targets`` (response: (value, se)); one row per
    run with its ``seed``. Needs at least as many targets as factors and three seeds."""
    factors, responses = tuple(factors), tuple(targets)
    if len(responses) < len(factors):
        raise AnalysisError(f"{len(factors)} parameters need at least as many targets; got {len(responses)}")
    missing = [c for c in (*factors, *responses, seed) if c not in runs.columns]
    if missing:
        raise AnalysisError(f"the runs lack column(s) {', '.join(missing)}")
    coef = seed_surfaces(runs, factors, responses, seed)  # (n, R, 1 + k)
    n = len(coef)
    if n < 3:
        raise AnalysisError(f"{n} seeds: the specimen's scatter needs at least three")
    t = np.array([targets[r][0] for r in responses], float)
    se = np.array([targets[r][1] for r in responses], float)
    if np.any(se <= 0):
        raise AnalysisError("every target needs a positive standard error")
    mean = coef.mean(axis=0)
    flat = coef.reshape(n, -1)
    cov = np.cov(flat, rowvar=False, ddof=1) / n
    x_hat = _solve(mean, t, se)
    rng = np.random.default_rng(rng)
    # multivariate t on n - 1 df: a normal draw scaled by sqrt((n - 1) / chi2(n - 1))
    z = rng.multivariate_normal(np.zeros(flat.shape[1]), cov, size=draws, method="eigh")
    z *= np.sqrt((n - 1) / rng.chisquare(n - 1, size=draws))[:, None]
    cdraw = (mean.reshape(-1) + z).reshape(draws, *mean.shape)
    tdraw = t + rng.normal(size=(draws, len(t))) * se
    xs = _solve(cdraw, tdraw, se)
    lo, hi = np.quantile(xs, [alpha / 2, 1 - alpha / 2], axis=0)
    pred = mean[:, 0] + mean[:, 1:] @ x_hat
    return JointCalibration(
        factors, responses, dict(zip(factors, map(float, x_hat), strict=True)),
        {f: (float(lo[i]), float(hi[i])) for i, f in enumerate(factors)},
        dict(zip(responses, map(float, pred), strict=True)),
        {r: float((pred[i] - t[i]) / se[i]) for i, r in enumerate(responses)}, n,
        pd.DataFrame(mean, index=list(responses), columns=["intercept", *factors]), xs)


def mixed_model(runs: pd.DataFrame, factors, response: str, seed: str = "seed"):
    """statsmodels MixedLM of one response, linear in ``factors``, with a random intercept per seed."""
    import statsmodels.formula.api as smf

    formula = f"{response} ~ " + " + ".join(f"Q('{f}')" for f in factors)
    with warnings.catch_warnings():  # five groups often put the variance on its boundary: the result says so
        warnings.simplefilter("ignore")
        return smf.mixedlm(formula, runs, groups=runs[seed]).fit(reml=True)
