"""Derringer-Suich desirability: individual d-functions, the overall D, and its
optimisation over fitted response surfaces.

d-functions (Derringer and Suich 1980; Design-Expert's forms):

- maximize: 0 below ``low``, ((y - low)/(high - low))^w between, 1 above ``high``;
- minimize: 1 below ``low``, ((high - y)/(high - low))^w between, 0 above ``high``;
- target:   ((y - low)/(target - low))^w1 from low to target,
            ((high - y)/(high - target))^w2 from target to high, 0 outside.

Overall D = (prod d_i^r_i)^(1 / sum r_i), r_i the importances (1 to 5 in Design-Expert;
any positive number here). The paper's own index (its Eq. 8) is a min-max
normalisation of each response over the design runs, a larger-is-better index, and is
given by :func:`paper_index` so that its Table 8 column can be recomputed.

The optimum records how far each model reaches over the region (``reach``) and warns
when a goal is out of reach: no setting gives it d > 0 (then D = 0 everywhere and the
point found is arbitrary), or a target lies beyond what its model can give.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import optimize
from scipy.stats import qmc

from soilstudy.errors import AnalysisError
from soilstudy.tables import steady

KINDS = ("maximize", "minimize", "target")


@dataclass(frozen=True)
class Goal:
    response: str
    kind: str
    low: float
    high: float
    target: float | None = None
    weight: float = 1.0  # shape exponent (lower side for a target)
    weight_upper: float | None = None  # upper-side exponent for a target; defaults to ``weight``
    importance: float = 1.0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise AnalysisError(f"goal for {self.response!r}: kind must be one of {', '.join(KINDS)}")
        if not self.low < self.high:
            raise AnalysisError(f"goal for {self.response!r}: low ({self.low:g}) must be below high ({self.high:g})")
        if self.kind == "target":
            if self.target is None or not self.low < self.target < self.high:
                raise AnalysisError(f"goal for {self.response!r}: the target must lie strictly between "
                                    f"low ({self.low:g}) and high ({self.high:g})")
        for name, w in (("weight", self.weight), ("weight_upper", self.weight_upper),
                        ("importance", self.importance)):
            if w is not None and not w > 0:
                raise AnalysisError(f"goal for {self.response!r}: {name} must be greater than zero")

    def d(self, y) -> np.ndarray:
        y = np.asarray(y, dtype=float)
        lo, hi, w = self.low, self.high, self.weight
        if self.kind == "maximize":
            out = np.clip((y - lo) / (hi - lo), 0, 1) ** w
        elif self.kind == "minimize":
            out = np.clip((hi - y) / (hi - lo), 0, 1) ** w
        else:
            t = self.target
            wu = self.weight_upper if self.weight_upper is not None else w
            below = np.clip((y - lo) / (t - lo), 0, 1) ** w
            above = np.clip((hi - y) / (hi - t), 0, 1) ** wu
            out = np.where(y <= t, below, above)
        return np.where(np.isfinite(y), out, 0.0)

    def describe(self) -> str:
        if self.kind == "target":
            return f"{self.response}: target {self.target:g} within [{self.low:g}, {self.high:g}]"
        return f"{self.response}: {self.kind} over [{self.low:g}, {self.high:g}]"


def parse_goal(text: str) -> Goal:
    """Parse the command-line form ``COL=target:LOW:TARGET:HIGH``, ``COL=max:LOW:HIGH``
    or ``COL=min:LOW:HIGH``."""
    try:
        col, spec = text.split("=", 1)
        kind, *nums = spec.split(":")
        vals = [float(v) for v in nums]
    except ValueError:
        raise AnalysisError(f"goal {text!r}: write COL=target:LOW:TARGET:HIGH, COL=max:LOW:HIGH "
                            "or COL=min:LOW:HIGH") from None
    kind = {"max": "maximize", "min": "minimize"}.get(kind, kind)
    if kind == "target":
        if len(vals) != 3:
            raise AnalysisError(f"goal {text!r}: a target needs LOW:TARGET:HIGH")
        return Goal(col, "target", vals[0], vals[2], vals[1])
    if kind in ("maximize", "minimize"):
        if len(vals) != 2:
            raise AnalysisError(f"goal {text!r}: {kind} needs LOW:HIGH")
        return Goal(col, kind, vals[0], vals[1])
    raise AnalysisError(f"goal {text!r}: unknown kind {kind!r}; use target, max or min")


def overall(ds: Sequence[np.ndarray], importances: Sequence[float] | None = None) -> np.ndarray:
    """Weighted geometric mean of individual desirabilities (0 if any is 0)."""
    ds = np.asarray(ds, dtype=float)
    r = np.ones(len(ds)) if importances is None else np.asarray(importances, dtype=float)
    with np.errstate(divide="ignore"):
        logs = np.log(ds)
    return np.exp((r[:, None] * logs.reshape(len(ds), -1)).sum(0) / r.sum()).reshape(ds.shape[1:])


def paper_index(df: pd.DataFrame, responses: Sequence[str]) -> pd.Series:
    """The paper's Eq. (8): each response min-max normalised over the runs, then the
    geometric mean. Larger-is-better: it rewards the largest values, not the measured ones."""
    ds = []
    for r in responses:
        y = df[r].astype(float)
        span = y.max() - y.min()
        if span == 0:
            raise AnalysisError(f"{r!r} is constant over the runs; Eq. (8) cannot normalise it")
        ds.append(((y - y.min()) / span).to_numpy())
    return pd.Series(overall(ds), index=df.index, name="evaluation_index")


@dataclass(frozen=True)
class Optimum:
    coded: dict[str, float]
    natural: dict[str, float]
    predictions: dict[str, float]
    d: dict[str, float]
    D: float
    region: str
    n_starts: int
    reach: dict[str, tuple[float, float]] = field(default_factory=dict)  # each model's lowest and highest value
    unreachable: tuple[str, ...] = ()  # responses whose goal gives d = 0 everywhere in the region
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        return {"optimum": self.natural, "optimum_coded": self.coded, "predictions": self.predictions,
                "d": self.d, "desirability": self.D, "region": self.region, "n_starts": self.n_starts,
                "reach": {r: list(v) for r, v in self.reach.items()}, "unreachable": list(self.unreachable),
                "warnings": list(self.warnings)}

    def summary(self, show_warnings: bool = True) -> str:
        lines = [f"Optimum by desirability (region: {self.region}, {self.n_starts} starts): "
                 f"D = {steady(self.D):.4f}"]
        lines += [f"  {k} = {steady(v):.5g}  (coded {steady(self.coded[k2]):+.3f})"
                  for (k, v), k2 in zip(self.natural.items(), self.coded, strict=True)]
        lines += [f"  {r}: predicted {steady(p):.5g}, d = {steady(self.d[r]):.4f}"
                  for r, p in self.predictions.items()]
        lines += [f"  warning: {w}" for w in self.warnings] if show_warnings else []
        return "\n".join(lines)


GOAL_SET_D = 0.95  # goal_set's default: each goal's d at least this
GOAL_SET_N = 2 ** 14  # and the size of its sample of the region


def _region_sample(k: int, region: str, radius: float | None, n: int, seed: int) -> tuple[np.ndarray, float]:
    """A scrambled Sobol sample of ``n`` points of the coded region, cube (every factor within
    [-radius, radius], default 1) or sphere (the points of that cube within ``radius`` of the centre,
    default sqrt(2)), and the radius used."""
    if region not in ("cube", "sphere"):
        raise AnalysisError("region must be 'cube' or 'sphere'")
    if radius is None:
        radius = 1.0 if region == "cube" else float(np.sqrt(2.0))
    x = (qmc.Sobol(k, scramble=True, seed=seed).random(n) * 2 - 1) * radius
    if region == "sphere":
        x = x[np.linalg.norm(x, axis=1) <= radius]
    return x, radius


def goal_set(models: Mapping[str, Callable[[np.ndarray], np.ndarray]], goals: Sequence[Goal],
             symbols: Sequence[str], to_natural: Callable[[np.ndarray], dict[str, float]],
             d_min: float = GOAL_SET_D, region: str = "cube", radius: float | None = None, n: int = GOAL_SET_N,
             seed: int = 0) -> pd.DataFrame:
    """The settings the ``goals`` cannot tell apart: the points of a scrambled Sobol sample of the
    region (``n`` of them, cube or sphere as in ``optimize_desirability``) at which every goal's d is
    at least ``d_min``. One row per point: the coded factors, their natural values (``to_natural``)
    and the prediction of every model in ``models``, the goals' and any other."""
    k = len(symbols)
    x, _ = _region_sample(k, region, radius, n, seed)
    keep = np.ones(len(x), dtype=bool)
    for g in goals:
        keep &= g.d(models[g.response](x)) >= d_min
    x = x[keep]
    nat = pd.DataFrame([to_natural(row) for row in x], columns=list(to_natural(np.zeros(k))))
    return pd.concat([pd.DataFrame(x, columns=[f"{s}_coded" for s in symbols]), nat,
                      pd.DataFrame({r: m(x) if len(x) else [] for r, m in models.items()})], axis=1)


def _extremes(model: Callable[[np.ndarray], np.ndarray], sample: np.ndarray, region: str, radius: float,
              bounds, cons) -> tuple[float, float]:
    """The lowest and highest value of ``model`` over the region: the sample's extremes, polished by
    SLSQP (its end point brought back into the region, which SLSQP may leave by a hair)."""
    y = np.asarray(model(sample), dtype=float)
    out = []
    for sign in (1.0, -1.0):
        x0 = sample[int(np.argmin(sign * y))]
        res = optimize.minimize(lambda x, s=sign: s * float(model(x[None, :])[0]), x0, method="SLSQP",
                                bounds=bounds, constraints=cons)
        x = np.clip(res.x, -radius, radius)
        if region == "sphere" and np.linalg.norm(x) > radius:
            x = x * radius / np.linalg.norm(x)
        out.append(sign * min(float((sign * y).min()), float(sign * model(x[None, :])[0])))
    return out[0], out[1]


def _reach_warnings(goals: Sequence[Goal], reach: Mapping[str, tuple[float, float]], where: str
                    ) -> tuple[list[str], list[str]]:
    unreachable, warnings = [], []
    for g in goals:
        lo, hi = reach[g.response]
        span = f"its model gives {steady(lo):.4g} to {steady(hi):.4g} over the {where}"
        if (g.kind != "minimize" and hi <= g.low) or (g.kind != "maximize" and lo >= g.high):
            unreachable.append(g.response)
            side = f"not above the goal's low {g.low:g}" if hi <= g.low else f"not below the goal's high {g.high:g}"
            warnings.append(f"the goal for {g.response} is out of reach: {span}, {side}, so its d is 0 "
                            "everywhere and so is D; move the goal's limits")
        elif g.kind == "target" and not lo <= g.target <= hi:
            warnings.append(f"the target {g.target:g} of {g.response} is out of reach: {span}; the optimum comes "
                            "only as near as it can")
    return unreachable, warnings


def _polish(D, x0: np.ndarray, v0: float, radius: float, region: str, tol: float) -> tuple[np.ndarray, float]:
    """Nelder-Mead from ``x0`` (its coordinates within 1e-6 of a bound put on it) to tolerance ``tol``."""
    x0 = np.where(np.abs(np.abs(x0) - radius) < 1e-6, np.sign(x0) * radius, x0)

    def inside(x):
        return region == "cube" or x @ x <= radius ** 2 * (1 + 1e-12)

    res = optimize.minimize(lambda x: -float(D(x)[0]) if inside(x) else 1.0, x0, method="Nelder-Mead",
                            bounds=[(-radius, radius)] * len(x0),
                            options={"xatol": tol, "fatol": tol, "maxiter": 200 * len(x0) ** 2 * 10,
                                     "maxfev": 400 * len(x0) ** 2 * 10})
    x = np.clip(res.x, -radius, radius)
    v = float(D(x)[0]) if inside(x) else 0.0
    return (x, v) if v >= v0 else (x0, float(D(x0)[0]))


def optimize_desirability(models: Mapping[str, Callable[[np.ndarray], np.ndarray]], goals: Sequence[Goal],
                          symbols: Sequence[str], to_natural: Callable[[np.ndarray], dict[str, float]],
                          region: str = "cube", radius: float | None = None, n_starts: int = 20,
                          seed: int = 0, tol: float | None = None) -> Optimum:
    """Maximise D over coded factor space.

    ``models`` map a response to a function of coded settings (n x k) returning
    predictions; ``region`` is 'cube' (every coded factor within [-radius, radius],
    default 1) or 'sphere' (coded distance from the centre at most ``radius``, default
    sqrt(2), the distance of a Box-Behnken design's edge points).
    Multi-start: the best of a scrambled Sobol sample are polished by SLSQP. With ``tol``
    the best of them is polished further, to that tolerance, by Nelder-Mead, which copes
    with the kinks of D at a target (SLSQP stops within about 1e-6 of them, at a point
    that differs from machine to machine). The optimum carries each goal's model's range
    over the region and warnings for goals out of reach.
    """
    k = len(symbols)
    for g in goals:
        if g.response not in models:
            raise AnalysisError(f"goal for {g.response!r} has no fitted model; models: {', '.join(models)}")
    rng_pts, radius = _region_sample(k, region, radius, 2048, seed)
    imp = [g.importance for g in goals]

    def D(x):
        x = np.atleast_2d(x)
        return overall([g.d(models[g.response](x)) for g in goals], imp)

    vals = D(rng_pts)
    starts = rng_pts[np.argsort(vals)[::-1][:n_starts]]
    bounds = [(-radius, radius)] * k
    cons = [] if region == "cube" else [{"type": "ineq", "fun": lambda x: radius ** 2 - x @ x}]
    best_x, best_v = starts[0], float(D(starts[0])[0])
    for x0 in starts:
        res = optimize.minimize(lambda x: -D(x)[0], x0, method="SLSQP", bounds=bounds, constraints=cons, tol=tol)
        x = np.clip(res.x, -radius, radius)
        if region == "sphere" and np.linalg.norm(x) > radius:
            x = x * radius / np.linalg.norm(x)
        v = float(D(x)[0])
        if v > best_v:
            best_x, best_v = x, v
    if tol is not None and best_v > 0:
        best_x, best_v = _polish(D, best_x, best_v, radius, region, tol)
    preds = {g.response: float(models[g.response](best_x[None, :])[0]) for g in goals}
    where = region if region == "cube" else f"sphere r={radius:.3g}"
    reach = {g.response: _extremes(models[g.response], rng_pts, region, radius, bounds, cons) for g in goals}
    unreachable, warnings = _reach_warnings(goals, reach,
                                            "cube" if region == "cube" else f"sphere of radius {radius:.3g}")
    if best_v == 0 and not unreachable:
        warnings.append("no setting in the region meets every goal at once: D = 0 wherever the search went, so the "
                        "point found is arbitrary; widen the goals' limits")
    return Optimum(coded=dict(zip(symbols, map(float, best_x), strict=True)), natural=to_natural(best_x),
                   predictions=preds, d={g.response: float(g.d(preds[g.response])) for g in goals},
                   D=best_v, region=where, n_starts=n_starts, reach=reach, unreachable=tuple(unreachable),
                   warnings=tuple(warnings))
