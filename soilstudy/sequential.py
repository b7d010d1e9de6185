"""The sequential route: a Bayesian calibration that chooses its own simulations.

In the order it runs:

1. A space-filling start: a scrambled Sobol' sample of the factors' box (``n_start`` runs) and
   ``replicates`` runs at the box's centre, each on its own seed. Their scatter is the seed
   scatter, fixed as the surrogate's noise: a GP left to fit its noise on a few runs takes the
   scatter for signal and calls the surface known (on the planted data it found a noise sd of
   0.003 for a scatter of 0.5, and stopped after the start).
2. A surrogate per response, fitted on every run so far (``Surrogate``): a Gaussian process in
   the unit cube, Matern-5/2 with one length scale per factor, plus that white noise.
3. The posterior over the factors, from the lab's targets (``soilstudy.posterior``).
4. The next batch (``next_batch``): among the posterior's particles, the point where the
   surrogate's variance, in units of each target's standard error, is largest, which is where a
   run narrows the posterior most; the next point of the batch after the GP has been told the
   first one's predicted value (the "kriging believer"), so that a batch of two keeps both cores
   busy on two different points.
5. The stop: when the central 95 % of every target's mean response predicted over the posterior
   lies within its tolerance of the target, or at the run budget.

Why scikit-learn's ``GaussianProcessRegressor``: the maintained, documented GP of the scientific
Python stack, with anisotropic kernels and a white-noise kernel that can be fixed or fitted; the
route needs nothing more for a few tens of runs over a few factors.

``calibrate`` takes a simulator (a callable from points and seeds to responses) and returns a
``SequentialResult``: the study's runner, or an analytic simulator, is that callable.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.stats import qmc

from soilstudy import posterior
from soilstudy.errors import AnalysisError
from soilstudy.posterior import Goal


@dataclass
class SequentialResult:
    posterior: posterior.Posterior
    runs: pd.DataFrame  # every run: iteration, seed, factors (natural), responses (NaN: failed), reason
    history: list = field(default_factory=list)  # per iteration: runs so far, the predictive's worst miss
    stopped: str = ""  # "tolerance" or "budget"
    noise_sd: dict = field(default_factory=dict)  # response -> the seed scatter the surrogate took
    surrogate: Surrogate | None = None  # the last one, fitted on every run

    @property
    def n_runs(self) -> int:
        return len(self.runs)


class Surrogate:
    """One Gaussian process per response over the unit cube; ``predict`` gives the mean response
    and the variance of that mean (the seed scatter is not in it: the target is the mean)."""

    def __init__(self, u: np.ndarray, y: pd.DataFrame, noise: dict | None = None, kernels: dict | None = None,
                 restarts: int = 2, seed: int = 0):
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

        d = u.shape[1]
        self.gps, self.noise = {}, {}
        for r in y.columns:
            ok = y[r].notna().to_numpy()
            if ok.sum() < d + 2:
                raise AnalysisError(f"{r}: {int(ok.sum())} runs succeeded; a surrogate over {d} factors "
                                    f"needs at least {d + 2}")
            yr = y[r].to_numpy()[ok]
            if kernels and r in kernels:  # the fitted kernel, kept: a refit on one more point (a batch)
                gp = GaussianProcessRegressor(kernels[r], normalize_y=True, optimizer=None)
            else:
                # the seed scatter measured on replicates, fixed (in the GP's normalised units); fitted
                # only when there are none: a GP fitted on a few runs takes the scatter for signal
                level = noise[r] / np.var(yr) if noise and np.isfinite(noise.get(r, np.nan)) else None
                white = WhiteKernel(max(level, 1e-10), "fixed") if level is not None else WhiteKernel(1e-2, (1e-6, 1.0))
                k = ConstantKernel(1.0, (1e-3, 1e3)) * Matern([0.5] * d, (0.03, 30.0), nu=2.5) + white
                gp = GaussianProcessRegressor(k, normalize_y=True, n_restarts_optimizer=restarts,
                                              random_state=seed)
            with warnings.catch_warnings():  # a length scale at its bound: the factor does not matter
                warnings.simplefilter("ignore")
                gp.fit(u[ok], yr)
            self.gps[r] = gp
            # the white kernel's level, in the response's units (normalize_y scales by the sd)
            self.noise[r] = float(gp.kernel_.k2.noise_level * np.var(yr))

    @property
    def kernels(self) -> dict:
        return {r: gp.kernel_ for r, gp in self.gps.items()}

    def predict(self, u: np.ndarray) -> dict:
        """response -> (mean, variance of the mean) at the unit-cube points ``u``."""
        out = {}
        for r, gp in self.gps.items():
            m, s = gp.predict(u, return_std=True)
            out[r] = (m, np.maximum(s ** 2 - self.noise[r], 1e-12))
        return out


def seed_scatter(runs: pd.DataFrame, names: Sequence[str], responses: Sequence[str]) -> dict:
    """response -> the pooled variance of runs repeated at the same factors on other seeds (NaN
    without replicates)."""
    out = {}
    for r in responses:
        ok = runs.dropna(subset=[r])
        groups = [g[r].astype(float) for _, g in ok.groupby(list(names)) if len(g) > 1]
        dof = sum(len(g) - 1 for g in groups)
        out[r] = float(sum(((g - g.mean()) ** 2).sum() for g in groups) / dof) if dof else float("nan")
    return out


def next_batch(sur: Surrogate, u_runs: np.ndarray, y_runs: pd.DataFrame, goals: Sequence[Goal],
               particles: np.ndarray, size: int, candidates: int = 400, seed: int = 0) -> np.ndarray:
    """``size`` points among the posterior's particles where the surrogate's variance, summed over
    the targets in units of their standard errors, is largest; after each, the GP is refitted (its
    kernel kept) with that point's predicted value, so the next one goes elsewhere."""
    rng = np.random.default_rng(seed)
    cand = particles[rng.choice(len(particles), min(candidates, len(particles)), replace=False)]
    u, y, cur, out = u_runs.copy(), y_runs.copy(), sur, []
    for _ in range(size):
        pred = cur.predict(cand)
        score = sum(pred[g.response][1] / g.se ** 2 for g in goals)
        best = cand[int(np.argmax(score))]
        out.append(best)
        believed = {r: float(cur.predict(best[None])[r][0][0]) for r in y.columns}
        u = np.vstack([u, best])
        y = pd.concat([y, pd.DataFrame([believed])], ignore_index=True)
        cur = Surrogate(u, y, noise=cur.noise, kernels=cur.kernels)
    return np.array(out)


def calibrate(simulate: Callable[[list[dict], list[int]], list[dict]], bounds: dict[str, tuple[float, float]],
              goals: Sequence[Goal], *, budget: int = 40, n_start: int | None = None, batch: int = 2,
              replicates: int = 4, particles: int = 2000, seed: int = 0, next_seed: Callable[[], int] | None = None,
              done: pd.DataFrame | None = None) -> SequentialResult:
    """Calibrate the factors ``bounds`` (name -> (low, high)) on ``goals``.

    ``simulate(points, seeds)`` runs the points (natural units, one dict per point) and returns one
    dict of responses per point; a failed run returns NaN (or leaves the response out) and is kept
    in the result's runs with its reason under ``"reason"``. ``done`` is a table of runs already made
    (columns: the factors, the responses, ``seed``, ``iteration``), from which a calibration
    resumes. The start is ``n_start`` runs (default 2 d + 2, rounded up to the batch) of a Sobol'
    sample and ``replicates`` runs at the box's centre on their own seeds, which measure the seed
    scatter the surrogate takes as its noise."""
    names = list(bounds)
    d = len(names)
    if d < 1:
        raise AnalysisError("a sequential calibration needs at least one factor")
    for n, (lo, hi) in bounds.items():
        if not hi > lo:
            raise AnalysisError(f"factor {n}: its high ({hi}) must exceed its low ({lo})")
    responses = [g.response for g in goals]
    for g in goals:
        if not (g.se > 0 and g.tolerance > 0):
            raise AnalysisError(f"{g.response}: the target's standard error and tolerance must be positive")
    lo_, hi_ = np.array([bounds[n][0] for n in names]), np.array([bounds[n][1] for n in names])
    if batch < 1:
        raise AnalysisError(f"a batch of {batch} points: give at least 1")
    # the route's own seeds, after any a resumed calibration has used
    used = int(done["seed"].max()) if done is not None and len(done) else seed * 100_000
    seeds = iter(range(max(used, seed * 100_000) + 1, 10 ** 12))
    draw_seed = next_seed or (lambda: next(seeds))
    runs = done.copy() if done is not None else pd.DataFrame(columns=["iteration", "seed", *names, *responses,
                                                                      "reason"])

    def run(u: np.ndarray, it: int):
        nonlocal runs
        pts = [dict(zip(names, (lo_ + x * (hi_ - lo_)).tolist(), strict=True)) for x in u]
        ss = [draw_seed() for _ in pts]
        ys = simulate(pts, ss)
        rows = [{"iteration": it, "seed": s, **p, **{r: y.get(r, np.nan) for r in responses},
                 "reason": y.get("reason", "")} for p, s, y in zip(pts, ss, ys, strict=True)]
        runs = pd.concat([runs, pd.DataFrame(rows)], ignore_index=True) if len(runs) else pd.DataFrame(rows)

    n0 = n_start or -(-(2 * d + 2) // batch) * batch
    if len(runs) < n0 + replicates:  # the start: a Sobol' sample, and the box's centre on several seeds
        start = np.vstack([qmc.Sobol(d, scramble=True, seed=seed).random(n0), np.full((replicates, d), 0.5)])
        run(start[len(runs):], 0)
    history, stopped = [], "budget"
    while True:
        u = ((runs[names].to_numpy(float) - lo_) / (hi_ - lo_))
        it = int(runs["iteration"].max())
        sur = Surrogate(u, runs[responses].astype(float), noise=seed_scatter(runs, names, responses),
                        seed=seed + it)
        post = posterior.of(sur, goals, bounds, n=particles, seed=seed + it)
        parts = (post.samples[names].to_numpy() - lo_) / (hi_ - lo_)
        history.append({"iteration": it, "runs": len(runs),
                        "worst_miss": max(max(abs(p["lower"] - p["target"]), abs(p["upper"] - p["target"]))
                                          / p["tolerance"] for p in post.predictive.values())})
        if post.within:
            stopped = "tolerance"
            break
        if len(runs) >= budget:
            break
        size = min(batch, budget - len(runs))
        run(next_batch(sur, u, runs[responses].astype(float), goals, parts, size, seed=seed + it), it + 1)
    return SequentialResult(posterior=post, runs=runs, history=history, stopped=stopped,
                            noise_sd={r: float(np.sqrt(v)) for r, v in sur.noise.items()}, surrogate=sur)
