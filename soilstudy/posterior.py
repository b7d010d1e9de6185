"""The posterior over a calibration's factors, given the lab's targets and a surrogate of the
simulations' mean responses: samples, credible intervals, which factors the targets identify, and
the mean response the runs predict for every target over the posterior.

A surrogate is anything with ``predict(u) -> {response: (mean, variance of the mean)}`` over the
unit cube of the factors' box: the sequential route's Gaussian processes
(``soilstudy.sequential.Surrogate``), or the DOE route's fitted response surfaces
(``SurfaceSurrogate``), so that both routes state their uncertainty the same way.

The prior is uniform on the box. The likelihood of each target is normal, its variance the lab's
standard error squared plus the surrogate's variance of the mean response at that point: a
poorly known surface widens the posterior instead of narrowing it falsely. Samples come from a
sequential Monte Carlo with adaptive tempering (each stage keeps half the particles' effective
size) and random-walk Metropolis moves scaled to the particles' spread, vectorised over all the
particles. Why it is written here and is not emcee: emcee moves a few tens of walkers a step at a
time, so each step calls the surrogate on a few tens of points; the tempered SMC calls it on
thousands at once (the planted test's fifty calibrations take seconds each), and its tempering
reaches a posterior far narrower than the prior without a burn-in to tune.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

IDENTIFIED_BELOW = 0.8  # posterior sd / prior sd: a factor the targets do not see stays above this


@dataclass(frozen=True)
class Goal:
    """A lab target the calibration must meet: its value, its standard error, and how close the
    simulated mean response must come (the stop)."""

    response: str
    value: float
    se: float
    tolerance: float


def goals(targets: dict, tolerance: dict, responses: Sequence[str]) -> list[Goal]:
    """The lab's targets (``measured.Target`` by response) with their tolerances, as goals."""
    return [Goal(r, targets[r].value, targets[r].se, tolerance[r]) for r in responses]


@dataclass
class Posterior:
    names: list[str]
    bounds: dict  # factor -> (low, high), natural units: the uniform prior
    samples: pd.DataFrame  # natural units
    estimate: dict  # factor -> posterior median
    credible: dict  # factor -> (2.5 %, 97.5 %)
    prior_sd: dict
    posterior_sd: dict
    sd_ratio: dict  # posterior sd / prior sd: below IDENTIFIED_BELOW, the targets identify the factor
    correlation: pd.DataFrame
    predictive: dict  # response -> mean, sd, 2.5 %, 97.5 % of the mean response, target, tolerance, within

    @property
    def identified(self) -> dict:
        return {n: bool(self.sd_ratio[n] < IDENTIFIED_BELOW) for n in self.names}

    @property
    def within(self) -> bool:
        """Whether the central 95 % of every target's predicted mean response over the posterior lies within
        its tolerance."""
        return all(p["within"] for p in self.predictive.values())

    def to_dict(self) -> dict:
        return {"estimate": self.estimate, "credible_95": {n: list(v) for n, v in self.credible.items()},
                "prior_sd": self.prior_sd, "posterior_sd": self.posterior_sd, "sd_ratio": self.sd_ratio,
                "identified": self.identified, "correlation": self.correlation.to_dict(),
                "predictive": self.predictive}


def of(sur, goals: Sequence[Goal], bounds: dict, n: int = 2000, seed: int = 0) -> Posterior:
    """The posterior over the box ``bounds`` (name -> (low, high)) from the surrogate ``sur``."""
    names = list(bounds)
    lo, hi = np.array([bounds[k][0] for k in names]), np.array([bounds[k][1] for k in names])
    u = sample(sur, goals, len(names), n=n, seed=seed)
    samples = pd.DataFrame(lo + u * (hi - lo), columns=names)
    prior_sd = {k: float((hi[i] - lo[i]) / np.sqrt(12)) for i, k in enumerate(names)}
    post_sd = {k: float(samples[k].std(ddof=1)) for k in names}
    return Posterior(names=names, bounds=dict(bounds), samples=samples,
                     estimate={k: float(samples[k].median()) for k in names},
                     credible={k: tuple(float(q) for q in np.percentile(samples[k], [2.5, 97.5])) for k in names},
                     prior_sd=prior_sd, posterior_sd=post_sd,
                     sd_ratio={k: post_sd[k] / prior_sd[k] for k in names}, correlation=samples.corr(),
                     predictive=predictive(sur, goals, u, seed=seed))


class SurfaceSurrogate:
    """The DOE route's fitted response surfaces (``soilstudy.rsm.RSMFit`` by response) as a
    surrogate over the unit cube of their coded box [-1, 1]: the fit's mean and the variance of
    that mean (x' Cov(b) x, the coefficients' covariance from the fit)."""

    def __init__(self, fits: dict):
        self.fits = fits

    def predict(self, u: np.ndarray) -> dict:
        out = {}
        for r, f in self.fits.items():
            x = f.design_matrix(2 * np.asarray(u) - 1).to_numpy()
            cov = np.asarray(f.coded_result.cov_params())
            out[r] = (x @ np.asarray(f.coded_result.params), np.einsum("ij,jk,ik->i", x, cov, x))
        return out


def _loglik(sur, goals: Sequence[Goal], u: np.ndarray) -> np.ndarray:
    pred = sur.predict(u)
    ll = np.zeros(len(u))
    for g in goals:
        m, v = pred[g.response]
        var = g.se ** 2 + v
        ll += -0.5 * (g.value - m) ** 2 / var - 0.5 * np.log(var)
    return np.nan_to_num(ll, nan=-np.inf)  # a surrogate that predicts nothing there: no mass


def _systematic(w: np.ndarray, rng) -> np.ndarray:
    pos = (rng.random() + np.arange(len(w))) / len(w)
    return np.minimum(np.searchsorted(np.cumsum(w), pos), len(w) - 1)


def _next_temperature(ll: np.ndarray, beta: float) -> float:
    """The temperature after ``beta`` at which the reweighted particles keep half their effective size."""
    def ess(b):
        w = np.exp((b - beta) * (ll - ll.max()))
        return w.sum() ** 2 / (w ** 2).sum()
    if ess(1.0) >= len(ll) / 2:
        return 1.0
    lo, hi = beta, 1.0
    for _ in range(40):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if ess(mid) >= len(ll) / 2 else (lo, mid)
    return max(lo, beta + 1e-6)


def sample(sur, goals: Sequence[Goal], d: int, n: int = 2000, moves: int = 5,
              seed: int = 0) -> np.ndarray:
    """Samples of the posterior over the unit cube: a tempered sequential Monte Carlo from the
    uniform prior (each stage's temperature keeps half the particles' effective size), each stage
    resampled and moved by ``moves`` random-walk Metropolis steps scaled to the particles' spread."""
    rng = np.random.default_rng(seed)
    u = rng.random((n, d))
    ll = _loglik(sur, goals, u)
    beta = 0.0
    while beta < 1.0:
        nb = _next_temperature(ll, beta)
        w = np.exp((nb - beta) * (ll - ll.max()))
        idx = _systematic(w / w.sum(), rng)
        u, ll, beta = u[idx], ll[idx], nb
        cov = np.atleast_2d(np.cov(u.T)) * 2.38 ** 2 / d + 1e-10 * np.eye(d)
        chol = np.linalg.cholesky(cov)
        for _ in range(moves):
            prop = u + rng.standard_normal((n, d)) @ chol.T
            inside = np.all((prop >= 0) & (prop <= 1), axis=1)
            llp = np.full(n, -np.inf)
            llp[inside] = _loglik(sur, goals, prop[inside])
            acc = np.log(rng.random(n)) < beta * (llp - ll)
            u[acc], ll[acc] = prop[acc], llp[acc]
    return u


def predictive(sur, goals: Sequence[Goal], particles: np.ndarray, seed: int = 0) -> dict:
    """What the simulations would give over the posterior: the surrogate's mean response mu(theta) ~
    N(m, v) at the posterior's particles, as the runs alone know it. It is not conditioned on the lab's
    value again: given z too, mu would be pulled towards z by v / (v + se^2), so a response the runs
    know poorly would seem to meet its target, and a model that cannot reach the target (the
    Hertz-Mindlin soil's cohesion: 4.5 kPa at the confirmation against the lab's 32.3) would look as
    if it did. The surrogate's variance v thus enters twice, as it should: once in the likelihood (a
    poorly known surface widens the posterior over theta), once here (it widens what the next runs
    would show)."""
    rng = np.random.default_rng(seed)
    pred = sur.predict(particles)
    out = {}
    for g in goals:
        m, v = pred[g.response]
        draw = m + np.sqrt(v) * rng.standard_normal(len(m))
        lo, hi = np.percentile(draw, [2.5, 97.5])
        out[g.response] = {"mean": float(draw.mean()), "sd": float(draw.std(ddof=1)), "lower": float(lo),
                           "upper": float(hi), "target": g.value, "tolerance": g.tolerance,
                           "within": bool(g.value - g.tolerance <= lo and hi <= g.value + g.tolerance)}
    return out
