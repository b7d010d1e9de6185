"""Two-level screening (Plackett-Burman): effects, ANOVA with pooled dummies, Lenth.

For a two-level orthogonal design in coded units (-1, +1) each factor's effect is
mean(y at +1) - mean(y at -1), its coefficient half that, and its sum of squares
N b^2. The ANOVA is the statsmodels OLS fit of the named factors; the dummy columns
are left out of the model, so their sums of squares pool into the residual, as in
Design-Expert and in the paper's Tables 4-6. When no residual degree of freedom is
left (a saturated design), Lenth's (1989) pseudo standard error judges the effects.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import statsmodels.api as sm
from scipy import stats

from soilstudy.errors import AnalysisError
from soilstudy.tables import steady


@dataclass(frozen=True)
class Lenth:
    pse: float
    df: float
    margin_of_error: float
    simultaneous_margin_of_error: float
    alpha: float


@dataclass(frozen=True)
class ScreeningResult:
    response: str
    factors: tuple[str, ...]
    dummies: tuple[str, ...]
    effects: pd.DataFrame  # by factor: effect, coefficient, sum_sq, contribution_pct, rank
    anova: pd.DataFrame  # rows Model, factors, Residual, Total; columns sum_sq, df, mean_sq, F, p
    intercept: float
    r2: float
    lenth: Lenth | None  # over all columns, factors and dummies
    alpha: float

    @property
    def significant(self) -> list[str]:
        """Factors significant at ``alpha``: by the ANOVA when it has residual df, else by Lenth's ME."""
        if np.isfinite(self.anova.loc["Residual", "df"]) and self.anova.loc["Residual", "df"] > 0:
            return [f for f in self.factors if self.anova.loc[f, "p"] < self.alpha]
        me = self.lenth.margin_of_error
        return [f for f in self.factors if abs(self.effects.loc[f, "effect"]) > me]

    def coefficients(self) -> dict[str, float]:
        return {f: float(self.effects.loc[f, "coefficient"]) for f in self.factors}

    def to_dict(self) -> dict:
        return {
            "response": self.response,
            "factors": list(self.factors),
            "dummies": list(self.dummies),
            "intercept": self.intercept,
            "r2": self.r2,
            "alpha": self.alpha,
            "effects": {f: {k: _num(v) for k, v in row.items()} for f, row in self.effects.iterrows()},
            "anova": anova_rows(self.anova),
            "significant": self.significant,
            "lenth": None if self.lenth is None else self.lenth.__dict__,
        }

    def summary(self) -> str:
        out = [f"Screening of {self.response}: {len(self.factors)} factors, "
               f"{len(self.dummies)} dummy columns pooled as error",
               "", format_anova(self.anova), "",
               self.effects.to_string(float_format=lambda v: f"{steady(v):.4f}")]
        if self.lenth:
            L = self.lenth
            out.append(f"\nLenth: PSE = {steady(L.pse):.4f}, ME = {steady(L.margin_of_error):.4f}, "
                       f"SME = {steady(L.simultaneous_margin_of_error):.4f} (d = {L.df:.2f})")
        out.append(f"\nsignificant at {self.alpha}: {', '.join(self.significant) or 'none'}")
        return "\n".join(out)


def _num(v):
    if isinstance(v, float | np.floating):
        return None if not np.isfinite(v) else float(v)
    if isinstance(v, np.integer):
        return int(v)
    return v


def anova_rows(anova: pd.DataFrame) -> list[dict]:
    return [{"source": src, **{k: _num(row[k]) for k in ("sum_sq", "df", "mean_sq", "F", "p")}}
            for src, row in anova.iterrows()]


def format_anova(anova: pd.DataFrame) -> str:
    def f(v, fmt):
        return "" if v is None or not np.isfinite(v) else format(steady(v), fmt)

    lines = [f"{'Source':<14}{'Sum of sq':>12}{'df':>5}{'Mean sq':>12}{'F':>10}{'p':>10}"]
    for src, r in anova.iterrows():
        p = r["p"]
        ptxt = "" if not np.isfinite(p) else ("< 0.0001" if p < 1e-4 else f"{steady(p):.4f}")
        lines.append(f"{src:<14}{f(r['sum_sq'], '12.4f')}{f(r['df'], '5.0f')}{f(r['mean_sq'], '12.4f')}"
                     f"{f(r['F'], '10.3f')}{ptxt:>10}")
    return "\n".join(lines)


def lenth(effects: Sequence[float], alpha: float = 0.05) -> Lenth:
    """Lenth's pseudo standard error of unreplicated two-level effects, with the
    margin of error (t at 1 - alpha/2, d = m/3 df) and the simultaneous margin of
    error (t at gamma = (1 + (1 - alpha)^(1/m)) / 2)."""
    c = np.abs(np.asarray(effects, dtype=float))
    m = len(c)
    if m < 3:
        raise AnalysisError("Lenth's method needs at least 3 effects")
    s0 = 1.5 * np.median(c)
    pse = 1.5 * np.median(c[c < 2.5 * s0]) if np.any(c < 2.5 * s0) else s0
    d = m / 3
    me = stats.t.ppf(1 - alpha / 2, d) * pse
    gamma = (1 + (1 - alpha) ** (1 / m)) / 2
    sme = stats.t.ppf(gamma, d) * pse
    return Lenth(float(pse), float(d), float(me), float(sme), alpha)


def screen(df: pd.DataFrame, response: str, factors: Sequence[str],
           dummies: Sequence[str] | None = None, alpha: float = 0.05,
           require_orthogonal: bool = True) -> ScreeningResult:
    """Effects and ANOVA of ``response`` on two-level coded ``factors``.

    ``dummies``: columns of the design that carry no factor; they are not fitted, so
    their sums of squares form the residual (their names are only checked and
    recorded; leaving them out of ``factors`` is what pools them). With no residual
    df, the Lenth analysis replaces F tests. ``require_orthogonal=False`` accepts a design
    with runs missing: each factor's sum of squares is then its partial (Type III) one.
    """
    factors = list(factors)
    dummies = list(dummies or [])
    if not 0 < alpha < 1:
        raise AnalysisError(f"alpha {alpha:g} is not a significance level: give a number between 0 and 1, e.g. 0.05")
    for what, names in (("factor", factors), ("dummy", dummies)):
        twice = sorted({c for c in names if names.count(c) > 1})
        if twice:
            raise AnalysisError(f"{what} column(s) {', '.join(twice)} listed twice; list each column once")
    if response in factors or response in dummies:
        raise AnalysisError(f"the response {response!r} is also listed as a factor or dummy; a column is one or "
                            "the other")
    for col in [response, *factors, *dummies]:
        if col not in df.columns:
            raise AnalysisError(f"column {col!r} is not in the data; the columns are {', '.join(map(str, df.columns))}")
    overlap = set(factors) & set(dummies)
    if overlap:
        raise AnalysisError(f"{', '.join(sorted(overlap))} cannot be both a factor and a dummy")
    X = df[factors + dummies].astype(float).to_numpy()
    y = df[response].astype(float).to_numpy()
    if not np.all(np.isfinite(y)):
        raise AnalysisError(f"response {response!r} has missing values; a screening design needs every run")
    if np.ptp(y) <= 1e-12 * max(1.0, float(np.abs(y).max())):
        raise AnalysisError(f"response {response!r} is {y[0]:g} in every run: there is no effect to estimate; "
                            "check the column")
    levels = np.unique(X)
    if not set(levels) <= {-1.0, 1.0}:
        raise AnalysisError("screening needs coded two-level columns (-1 and +1 only); "
                            f"found levels {', '.join(f'{v:g}' for v in levels)}")
    n = len(y)
    orthogonal = np.abs(X.T @ X - n * np.eye(X.shape[1])).max() <= 1e-9
    if require_orthogonal and not orthogonal:
        raise AnalysisError("the two-level columns are not orthogonal (is a run missing or duplicated?); "
                            "effects would be biased")
    Xf = X[:, : len(factors)]
    single = [f for f, col in zip(factors, Xf.T, strict=True) if np.unique(col).size < 2]
    if single:
        raise AnalysisError(f"factor(s) {', '.join(single)} take one level only in these runs: their effect "
                            "cannot be estimated; leave them out")
    df_res = n - 1 - len(factors)
    sst = math.fsum((y - math.fsum(y) / n) ** 2)
    if orthogonal:
        # The closed forms of an orthogonal two-level design, b = sum(x y) / n and SS = n b^2, summed
        # exactly (fsum): the same bits on every machine, whatever its BLAS.
        intercept = math.fsum(y) / n
        b = np.array([math.fsum(col * y) / n for col in Xf.T])
        ss = n * b ** 2
        ss_model = math.fsum(ss)
    else:
        res = sm.OLS(y, sm.add_constant(Xf, has_constant="add")).fit()
        intercept = float(res.params[0])
        b = np.asarray(res.params[1:])
        ss = np.asarray(res.tvalues[1:]) ** 2 * res.scale if df_res > 0 else n * b ** 2
        ss_model = float(sst - res.ssr)
    rows = {}
    sse = max(sst - ss_model, 0.0)
    mse = sse / df_res if df_res > 0 else np.nan
    rows["Model"] = _anova_row(ss_model, len(factors), mse, df_res)
    for f, s_ in zip(factors, ss, strict=True):
        rows[f] = _anova_row(float(s_), 1, mse, df_res)
    rows["Residual"] = {"sum_sq": sse, "df": df_res, "mean_sq": mse, "F": np.nan, "p": np.nan}
    rows["Total"] = {"sum_sq": sst, "df": n - 1, "mean_sq": np.nan, "F": np.nan, "p": np.nan}
    anova = pd.DataFrame(rows).T[["sum_sq", "df", "mean_sq", "F", "p"]].astype(float)
    eff = pd.DataFrame({"effect": 2 * b, "coefficient": b, "sum_sq": ss,
                        "contribution_pct": 100 * ss / sst}, index=factors)
    eff["rank"] = eff["sum_sq"].rank(ascending=False, method="min").astype(int)
    eff.index.name = "factor"
    # Lenth over every column (dummies included): the judge when no residual df is left,
    # and a cross-check of the pooled-error ANOVA otherwise.
    all_effects = (np.array([2 * math.fsum(col * y) / n for col in X.T]) if orthogonal else 2 * b)
    len_res = lenth(all_effects, alpha) if len(all_effects) >= 3 else None
    if df_res <= 0 and len_res is None:
        raise AnalysisError("no residual degrees of freedom and too few effects for Lenth's method")
    eff[["effect", "coefficient", "sum_sq", "contribution_pct"]] = eff[
        ["effect", "coefficient", "sum_sq", "contribution_pct"]].map(steady)
    return ScreeningResult(response, tuple(factors), tuple(dummies), eff, anova.map(steady), steady(float(intercept)),
                           steady(float(ss_model / sst)), len_res, alpha)


def _anova_row(ss: float, df: int, mse: float, df_res: int) -> dict:
    ms = ss / df
    if df_res > 0 and mse > 0:
        F = ms / mse
        p = float(stats.f.sf(F, df, df_res))
    else:
        F, p = np.nan, np.nan
    return {"sum_sq": ss, "df": df, "mean_sq": ms, "F": F, "p": p}
