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
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import optimize
from scipy.stats import qmc

from soilstudy.errors import AnalysisError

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

    def to_dict(self) -> dict:
        return {"optimum": self.natural, "optimum_coded": self.coded, "predictions": self.predictions,
                "d": self.d, "desirability": self.D, "region": self.region, "n_starts": self.n_starts}

    def summary(self) -> str:
        lines = [f"Optimum by desirability (region: {self.region}, {self.n_starts} starts): D = {self.D:.4f}"]
        lines += [f"  {k} = {v:.5g}  (coded {self.coded[k2]:+.3f})"
                  for (k, v), k2 in zip(self.natural.items(), self.coded, strict=True)]
        lines += [f"  {r}: predicted {p:.5g}, d = {self.d[r]:.4f}" for r, p in self.predictions.items()]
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


def optimize_desirability(models: Mapping[str, Callable[[np.ndarray], np.ndarray]], goals: Sequence[Goal],
                          symbols: Sequence[str], to_natural: Callable[[np.ndarray], dict[str, float]],
                          region: str = "cube", radius: float | None = None, n_starts: int = 20,
                          seed: int = 0) -> Optimum:
    """Maximise D over coded factor space.

    ``models`` map a response to a function of coded settings (n x k) returning
    predictions; ``region`` is 'cube' (every coded factor within [-radius, radius],
    default 1) or 'sphere' (coded distance from the centre at most ``radius``, default
    sqrt(2), the distance of a Box-Behnken design's edge points).
    Multi-start: the best of a scrambled Sobol sample are polished by SLSQP.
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
        res = optimize.minimize(lambda x: -D(x)[0], x0, method="SLSQP", bounds=bounds, constraints=cons)
        x = np.clip(res.x, -radius, radius)
        if region == "sphere" and np.linalg.norm(x) > radius:
            x = x * radius / np.linalg.norm(x)
        v = float(D(x)[0])
        if v > best_v:
            best_x, best_v = x, v
    preds = {g.response: float(models[g.response](best_x[None, :])[0]) for g in goals}
    return Optimum(coded=dict(zip(symbols, map(float, best_x), strict=True)), natural=to_natural(best_x),
                   predictions=preds, d={g.response: float(g.d(preds[g.response])) for g in goals},
                   D=best_v, region=region if region == "cube" else f"sphere r={radius:.3g}",
                   n_starts=n_starts)
