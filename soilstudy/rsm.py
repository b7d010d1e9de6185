"""Response surfaces: linear, interaction and full second-order models with the
ANOVA page of Design-Expert and the canonical analysis of R's ``rsm``.

The model is fitted by statsmodels OLS on coded factors (-1..+1 over each factor's
range) and again on natural units, so both forms of the equation come from a fit
rather than from a hand transformation. Terms are labelled as Design-Expert labels
them: ``A``, ``B``, ``AB``, ``A^2``.

ANOVA rows: ``Block`` (sequential, first, when a block column is given), ``Model``
(adjusted for blocks), each term (Type III: the rise of the residual sum of squares
when that term alone is dropped, which in coded units is Design-Expert's partial SS),
``Residual``, ``Lack of fit`` and ``Pure error`` (replicated settings), ``Cor Total``.
Fit statistics: Std. Dev., Mean, C.V. %, R², adjusted R², predicted R² (from PRESS),
and adequate precision (the range of the predictions at the design points over the
root mean prediction variance, p s²/n).

A model with a negative predicted R² (it predicts a new run worse than the mean of the
runs does: Design-Expert's warning) is returned with a warning in ``warnings``, which
``summary()`` shows. A constant response and natural-unit data passed as coded are
refused.
"""

from __future__ import annotations

import itertools
import string
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import statsmodels.api as sm
from scipy import optimize, stats

from soilstudy.doe import Factor, FactorSpace
from soilstudy.errors import AnalysisError
from soilstudy.lack_of_fit import lack_of_fit
from soilstudy.outliers import OUTLIER_T, outliers
from soilstudy.screening import anova_rows, format_anova
from soilstudy.tables import steady

ORDERS = ("linear", "interaction", "quadratic")


def max_coded(k: int) -> float:
    """The farthest a design's run lies from the centre, in coded units: the axial runs of a rotatable
    central composite design in k factors lie at (2^k)^(1/4) (1.68 for 3), and a run a quarter beyond
    that is not a design point (its factor's low and high are not the design's)."""
    return 1.25 * (2.0 ** k) ** 0.25


def term_labels(k: int, order: str = "quadratic", letters: Sequence[str] | None = None) -> list[tuple]:
    """Model terms as tuples of factor indices: (0,) is A, (0, 1) is AB, (0, 0) is A^2."""
    if order not in ORDERS:
        raise AnalysisError(f"order must be one of {', '.join(ORDERS)}")
    terms = [(i,) for i in range(k)]
    if order in ("interaction", "quadratic"):
        terms += list(itertools.combinations(range(k), 2))
    if order == "quadratic":
        terms += [(i, i) for i in range(k)]
    return terms


def _label(term: tuple, letters: Sequence[str], sep: str = "") -> str:
    if len(term) == 2 and term[0] == term[1]:
        return f"{letters[term[0]]}^2"
    return sep.join(letters[i] for i in term)


def _model_array(x: np.ndarray, terms: Sequence[tuple], n_block: int = 0) -> np.ndarray:
    """The model's columns: the intercept, ``n_block`` zero block columns (predictions are averaged over
    blocks, sum coding), then a column per term."""
    return np.column_stack([np.ones(len(x)), *([np.zeros(len(x))] * n_block),
                            *(np.prod(x[:, list(t)], axis=1) for t in terms)])


def _model_matrix(x: np.ndarray, terms: list[tuple], labels: list[str]) -> pd.DataFrame:
    return pd.DataFrame(_model_array(x, terms), columns=["Intercept", *labels])


@dataclass(frozen=True)
class Canonical:
    stationary_coded: dict[str, float]
    stationary_natural: dict[str, float]
    predicted: float
    eigenvalues: tuple[float, ...]
    eigenvectors: tuple[tuple[float, ...], ...]  # columns, one per eigenvalue
    kind: str  # maximum, minimum, saddle, ridge
    inside_region: bool
    distance_coded: float

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class RSMFit:
    response: str
    space: FactorSpace  # the coded factors, in model order
    letters: tuple[str, ...]
    order: str
    terms: tuple[tuple, ...]
    labels: tuple[str, ...]
    block: str | None
    coefficients_coded: pd.Series
    coefficients_natural: pd.Series
    std_errors_coded: pd.Series
    anova: pd.DataFrame
    stats: dict
    coded_result: object  # statsmodels RegressionResults, coded units
    natural_result: object  # the same model fitted in natural units
    n_block_params: int
    y: np.ndarray
    x_coded: np.ndarray
    warnings: tuple[str, ...] = field(default_factory=tuple)

    def design_matrix(self, coded: np.ndarray) -> pd.DataFrame:
        coded = np.atleast_2d(np.asarray(coded, dtype=float))
        blocks = [f"Block{j + 1}" for j in range(self.n_block_params)]
        return pd.DataFrame(_model_array(coded, self.terms, self.n_block_params),
                            columns=["Intercept", *blocks, *self.labels])

    def predict_coded(self, coded) -> np.ndarray:
        # the product statsmodels' predict forms (exog @ params), without a DataFrame per call: the
        # desirability search calls this some 30 000 times, and the frames took 60 % of `soilstudy paper`
        X = _model_array(np.atleast_2d(np.asarray(coded, dtype=float)), self.terms, self.n_block_params)
        return np.dot(X, np.asarray(self.coded_result.params, dtype=float))

    def predict(self, natural: pd.DataFrame | Mapping) -> np.ndarray:
        """Predicted response at natural-unit settings (columns or keys by factor name)."""
        if isinstance(natural, pd.DataFrame):
            nat = natural
        else:
            nat = pd.DataFrame({k: np.atleast_1d(v) for k, v in natural.items()})
        return self.predict_coded(self.space.coded(nat)[self.space.symbols].to_numpy())

    def prediction_interval(self, coded, alpha: float = 0.05) -> pd.DataFrame:
        """Mean, its CI and the prediction interval for a new observation, at coded settings."""
        sf = self.coded_result.get_prediction(self.design_matrix(coded)).summary_frame(alpha=alpha)
        return sf.rename(columns={"obs_ci_lower": "pi_lower", "obs_ci_upper": "pi_upper",
                                  "mean_ci_lower": "ci_lower", "mean_ci_upper": "ci_upper"}).map(steady)

    def gradient_parts(self) -> tuple[np.ndarray, np.ndarray]:
        """b (linear coded coefficients) and B (symmetric second-order matrix): y = b0 + x'b + x'Bx."""
        k = len(self.letters)
        b = np.zeros(k)
        B = np.zeros((k, k))
        for t, lab in zip(self.terms, self.labels, strict=True):
            c = self.coefficients_coded[lab]
            if len(t) == 1:
                b[t[0]] = c
            elif t[0] == t[1]:
                B[t[0], t[0]] = c
            else:
                B[t[0], t[1]] = B[t[1], t[0]] = c / 2
        return b, B

    def canonical(self, ridge_ratio: float = 0.05) -> Canonical:
        """Stationary point and eigen-analysis of the second-order part (rsm's ``canonical``).

        ``kind`` is 'ridge' when the smallest |eigenvalue| is below ``ridge_ratio``
        times the largest: the surface is then nearly flat along that eigenvector and
        the stationary point is poorly defined.
        """
        if self.order != "quadratic":
            raise AnalysisError("canonical analysis needs a quadratic model; use steepest() for a first-order fit")
        b, B = self.gradient_parts()
        lam, vec = np.linalg.eigh(B)
        absl = np.abs(lam)
        if absl.max() == 0:
            raise AnalysisError("all second-order coefficients are zero")
        if absl.min() < ridge_ratio * absl.max():
            kind = "ridge"
        elif np.all(lam < 0):
            kind = "maximum"
        elif np.all(lam > 0):
            kind = "minimum"
        else:
            kind = "saddle"
        xs = -0.5 * np.linalg.lstsq(B, b, rcond=None)[0]
        nat = {f.name: float(f.to_natural(v)) for f, v in zip(self.space.factors, xs, strict=True)}
        return Canonical(
            stationary_coded={s: steady(float(v)) for s, v in zip(self.space.symbols, xs, strict=True)},
            stationary_natural={k: steady(v) for k, v in nat.items()},
            predicted=steady(float(self.predict_coded(xs)[0])),
            eigenvalues=tuple(steady(float(v)) for v in lam[::-1]),
            eigenvectors=tuple(tuple(steady(float(v)) for v in col) for col in vec[:, ::-1].T),
            kind=kind,
            inside_region=bool(np.all(np.abs(xs) <= 1 + 1e-9)),
            distance_coded=float(np.linalg.norm(xs)),
        )

    def steepest(self, distances: Sequence[float] = (0, 0.5, 1, 1.5, 2, 2.5, 3, 3.5, 4, 4.5, 5),
                 descent: bool = False) -> pd.DataFrame:
        """Path of steepest ascent (descent) from the design centre, at coded ``distances``.

        First-order model: along the gradient b/|b| (rsm's ``steepest``). Second-order
        model: ridge analysis, the optimum of the surface on each sphere of radius r.
        """
        b, B = self.gradient_parts()
        sign = -1.0 if descent else 1.0
        pts = []
        for r in distances:
            if r == 0:
                x = np.zeros(len(b))
            elif self.order == "linear" or not B.any():
                if not b.any():
                    raise AnalysisError("the first-order coefficients are all zero: no direction to follow")
                x = sign * r * b / np.linalg.norm(b)
            else:
                x = self._best_on_sphere(r, sign)
            pts.append(x)
        pts = np.array(pts)
        df = pd.DataFrame(pts, columns=self.space.symbols)
        out = pd.concat([pd.Series(distances, name="distance"), df, self.space.natural(df)], axis=1)
        out[self.response] = self.predict_coded(pts)
        return out

    def _best_on_sphere(self, r: float, sign: float) -> np.ndarray:
        k = len(self.letters)
        rng = np.random.default_rng(0)
        best, best_val = None, -np.inf
        starts = [r * self.gradient_parts()[0] / (np.linalg.norm(self.gradient_parts()[0]) or 1)]
        starts += [r * v / np.linalg.norm(v) for v in rng.normal(size=(16, k))]
        for x0 in starts:
            if not np.any(x0):
                continue
            res = optimize.minimize(lambda x: -sign * self.predict_coded(x)[0], x0, method="SLSQP",
                                    constraints=[{"type": "eq", "fun": lambda x: x @ x - r * r}])
            if res.success and -res.fun > best_val:
                best, best_val = res.x, -res.fun
        return best

    def equation(self, natural: bool = False, digits: int = 4) -> str:
        coefs = self.coefficients_natural if natural else self.coefficients_coded
        names = ([f.name for f in self.space.factors] if natural else list(self.letters))
        parts = [f"{steady(coefs['Intercept']):.{digits}f}"]
        for t, lab in zip(self.terms, self.labels, strict=True):
            c = steady(coefs[lab])
            term = _label(t, names, sep="*")
            parts.append(f"{'-' if c < 0 else '+'} {abs(c):.{digits}f}*{term}")
        return f"{self.response} = " + " ".join(parts)

    def to_dict(self) -> dict:
        d = {
            "response": self.response,
            "order": self.order,
            "factors": {L: f.name for L, f in zip(self.letters, self.space.factors, strict=True)},
            "coefficients": {"coded": self.coefficients_coded.to_dict(),
                             "natural": self.coefficients_natural.to_dict(),
                             "coded_se": self.std_errors_coded.to_dict()},
            "equation_coded": self.equation(False),
            "equation_natural": self.equation(True),
            "anova": anova_rows(self.anova),
            "fit": self.stats,
            "warnings": list(self.warnings),
        }
        if self.order == "quadratic":
            c = self.canonical()
            d["stationary_point"] = {"coded": c.stationary_coded, "natural": c.stationary_natural,
                                     "predicted": c.predicted, "kind": c.kind,
                                     "inside_region": c.inside_region}
            d["eigenvalues"] = list(c.eigenvalues)
        return d

    def summary(self, natural: bool = True, show_warnings: bool = True) -> str:
        """The ANOVA page, the equations, the canonical analysis and the warnings. ``natural=False``
        leaves out the natural-unit equation and point, for data given in coded units only."""
        s = {k: steady(v) for k, v in self.stats.items()}
        lines = [f"Response surface for {self.response} ({self.order} model, coded factors "
                 + ", ".join(f"{L} = {f.name} [{f.low:g}, {f.high:g}]"
                             for L, f in zip(self.letters, self.space.factors, strict=True)) + ")",
                 "", format_anova(self.anova), "",
                 f"Std. Dev. {s['std_dev']:.4g}   Mean {s['mean']:.4g}   C.V. % {s['cv_pct']:.2f}",
                 f"R² {s['r2']:.4f}   Adjusted R² {s['adj_r2']:.4f}   Predicted R² {s['pred_r2']:.4f}   "
                 f"Adeq Precision {s['adeq_precision']:.3f}   PRESS {s['press']:.4g}",
                 "", "coded:   " + self.equation(False)]
        if natural:
            lines.append("natural: " + self.equation(True))
        if self.order == "quadratic":
            c = self.canonical()
            point = c.stationary_natural if natural else c.stationary_coded
            lines += ["", f"stationary point ({c.kind}"
                      f"{', inside' if c.inside_region else ', OUTSIDE'} the design region): "
                      + ", ".join(f"{k} = {steady(v):.4g}" for k, v in point.items())
                      + f"; predicted {self.response} = {steady(c.predicted):.4g}",
                      "eigenvalues: " + ", ".join(f"{steady(v):.4g}" for v in c.eigenvalues)]
        lines += [f"warning: {w}" for w in self.warnings] if show_warnings else []
        return "\n".join(lines)


def weak_models(fits: Mapping[str, RSMFit], responses: Sequence[str], alpha: float = 0.05) -> list[str]:
    """The ``responses`` whose model predicts no better than the mean of its runs: the model's F test
    not significant at ``alpha``, or a negative predicted R² (Design-Expert's warning)."""
    return [r for r in responses if r in fits and (not fits[r].anova.loc["Model", "p"] < alpha
                                                   or not fits[r].stats["pred_r2"] >= 0)]


def fit(df: pd.DataFrame, response: str, space: FactorSpace, order: str = "quadratic",
        block: str | None = None, coded: bool = False, letters: Sequence[str] | None = None,
        alpha: float = 0.05) -> RSMFit:
    """Fit a response surface to ``df``.

    ``space`` gives the factors (by name, in model order) and their ranges for coding.
    The data hold each factor in natural units under its name, or, with
    ``coded=True``, in coded units under its name (levels symmetric about 0, as
    :func:`not_coded` checks).
    """
    if not 0 < alpha < 1:
        raise AnalysisError(f"alpha {alpha:g} is not a significance level: give a number between 0 and 1, e.g. 0.05")
    k = len(space.factors)
    letters = tuple(letters or string.ascii_uppercase[:k])
    if response in space.names:
        raise AnalysisError(f"the response {response!r} is also a factor; a column is one or the other")
    if block and block in (response, *space.names):
        raise AnalysisError(f"the block column {block!r} is also the response or a factor")
    for col in [response, *space.names, *([block] if block else [])]:
        if col not in df.columns:
            raise AnalysisError(f"column {col!r} is not in the data; the columns are {', '.join(map(str, df.columns))}")
    if coded:
        bad = not_coded(df, space.names)
        if bad:
            raise AnalysisError(f"the data are not in coded units: {bad}; fit them in natural units with the "
                                "factors' ranges (coded=False)")
    data = df.dropna(subset=[response])
    if len(data) < len(df):
        raise AnalysisError(f"{len(df) - len(data)} run(s) have no value of {response!r}; "
                            "a missing run must be reported, not silently dropped: remove it explicitly")
    raw = data[space.names].astype(float).to_numpy()
    x = raw if coded else np.column_stack([f.to_coded(raw[:, j]) for j, f in enumerate(space.factors)])
    nat = np.column_stack([f.to_natural(x[:, j]) for j, f in enumerate(space.factors)])
    y = data[response].astype(float).to_numpy()
    if not np.all(np.isfinite(y)):
        raise AnalysisError(f"response {response!r} has non-finite values")
    if len(y) and np.ptp(y) <= 1e-12 * max(1.0, float(np.abs(y).max())):
        raise AnalysisError(f"response {response!r} is {y[0]:g} in every run: there is nothing to model; "
                            "check the column")
    terms = term_labels(k, order)
    labels = [_label(t, letters) for t in terms]
    Xc = _model_matrix(x, terms, labels)
    Xn = _model_matrix(nat, terms, labels)
    blocks = None
    n_bp = 0
    if block:
        blocks = data[block].astype(str).to_numpy()
        levels = sorted(set(blocks))
        n_bp = len(levels) - 1
        for j, lev in enumerate(levels[:-1]):  # sum (deviation) coding: predictions average the blocks
            col = np.where(blocks == lev, 1.0, np.where(blocks == levels[-1], -1.0, 0.0))
            Xc.insert(1 + j, f"Block{j + 1}", col)
            Xn.insert(1 + j, f"Block{j + 1}", col)
    n, p = Xc.shape
    if np.linalg.matrix_rank(Xc.to_numpy()) < p:
        raise AnalysisError(f"the design cannot estimate a {order} model in {k} factors "
                            f"({n} runs, {p} parameters, some terms aliased); use a lower order or more runs")
    if n <= p:
        raise AnalysisError(f"{n} runs for {p} parameters leave no residual degree of freedom")
    res = sm.OLS(y, Xc).fit()
    res_n = sm.OLS(y, Xn).fit()
    sse = float(res.ssr)
    df_e = n - p
    mse = sse / df_e
    sst = float(((y - y.mean()) ** 2).sum())
    rows = {}
    ss_block = 0.0
    if block:
        rb = sm.OLS(y, Xc.iloc[:, : 1 + n_bp]).fit()
        ss_block = sst - float(rb.ssr)
        rows["Block"] = {"sum_sq": ss_block, "df": n_bp, "mean_sq": ss_block / n_bp if n_bp else np.nan,
                         "F": np.nan, "p": np.nan}
    ss_model = sst - ss_block - sse
    df_model = len(terms)
    rows["Model"] = _row(ss_model, df_model, mse, df_e)
    for lab in labels:
        ss_t = float(res.tvalues[lab] ** 2 * mse)
        rows[lab] = _row(ss_t, 1, mse, df_e)
    rows["Residual"] = {"sum_sq": sse, "df": df_e, "mean_sq": mse, "F": np.nan, "p": np.nan}
    settings = pd.DataFrame(x) if blocks is None else pd.DataFrame(x).assign(block=blocks)
    lof = lack_of_fit(settings, y, res, alpha)
    if lof is not None:
        rows["Lack of fit"] = {"sum_sq": lof.ss_lack_of_fit, "df": lof.df_lack_of_fit,
                               "mean_sq": lof.ss_lack_of_fit / lof.df_lack_of_fit, "F": lof.F, "p": lof.p}
        rows["Pure error"] = {"sum_sq": lof.ss_pure_error, "df": lof.df_pure_error,
                              "mean_sq": lof.ss_pure_error / lof.df_pure_error, "F": np.nan, "p": np.nan}
    rows["Cor Total"] = {"sum_sq": sst, "df": n - 1, "mean_sq": np.nan, "F": np.nan, "p": np.nan}
    anova = pd.DataFrame(rows).T[["sum_sq", "df", "mean_sq", "F", "p"]].astype(float)
    h = res.get_influence().hat_matrix_diag
    press = float(((res.resid / (1 - h)) ** 2).sum()) if np.all(h < 1 - 1e-12) else np.inf
    ss_tot_adj = ss_model + sse
    yhat = res.fittedvalues
    sd = float(np.sqrt(mse))
    statsd = {
        "std_dev": sd, "mean": float(y.mean()), "cv_pct": float(100 * sd / abs(y.mean())) if y.mean() else np.nan,
        "r2": float(ss_model / ss_tot_adj) if ss_tot_adj > 0 else np.nan,
        "adj_r2": float(1 - (sse / df_e) / (ss_tot_adj / (df_model + df_e))) if ss_tot_adj > 0 else np.nan,
        "pred_r2": float(1 - press / ss_tot_adj) if ss_tot_adj > 0 else np.nan,
        "adeq_precision": float((yhat.max() - yhat.min()) / np.sqrt(p * mse / n)) if mse > 0 else np.inf,
        "press": press, "n": n, "p": p, "df_residual": df_e,
    }
    warnings = []
    if not np.isfinite(statsd["press"]):
        warnings.append("a run has leverage 1 (the model passes through it): PRESS and the predicted R² cannot "
                        "be computed; add runs")
    elif statsd["pred_r2"] < 0:
        warnings.append(f"predicted R² is {steady(statsd['pred_r2']):.2f}: the model of {response} predicts a "
                        "new run worse than the mean of the runs does, so its optimum and contours are not to "
                        "be trusted (a model of another order, or more runs, may predict better)")
    for f, lo, hi in zip(space.factors, x.min(axis=0), x.max(axis=0), strict=True):
        # a design's runs straddle the centre of its range and lie within max_coded(k) of it
        if max(-lo, hi) > max_coded(k) or abs(lo + hi) / 2 > 1:
            warnings.append(f"the runs' {f.name} spans {steady(lo):.3g} to {steady(hi):.3g} coded units of the "
                            f"range {f.low:g} to {f.high:g}, not the range of a design around its centre: "
                            "check the factor's low and high, or whether the data are already coded")
    warnings += _outliers(res, sst, response)
    # The coefficients and fit statistics to ten significant digits: beyond that they are the noise of the
    # linear algebra, which differs between machines and would flip a printed digit that sits on a rounding
    # edge (the ANOVA table keeps every digit; format_anova rounds it the same way before printing).
    return RSMFit(response, space, letters, order, tuple(terms), tuple(labels), block,
                  res.params.rename(None).map(steady), res_n.params.rename(None).map(steady),
                  res.bse.rename(None).map(steady), anova, {k: steady(v) for k, v in statsd.items()},
                  res, res_n, n_bp, y, x, tuple(warnings))


def _outliers(res, sst: float, response: str) -> list[str]:
    """The warnings of the runs ``outliers.outliers`` names (the rule of ``mohr_coulomb.fit``)."""
    if res.df_resid < 2:
        return []
    return [f"{response}: the run in row {i + 1} of the data has an externally studentised residual of "
            f"{t:+.1f} (beyond +/-{OUTLIER_T:g}; Bonferroni p {p:.2g} over the {res.nobs:.0f} runs): an outlier "
            "that pulls the surface; check it, and fit without it to compare" for i, t, p in outliers(res, sst)]


def _row(ss, df, mse, df_e) -> dict:
    ms = ss / df
    F = ms / mse if mse > 0 else np.inf
    return {"sum_sq": ss, "df": df, "mean_sq": ms, "F": F,
            "p": float(stats.f.sf(F, df, df_e)) if np.isfinite(F) else 0.0}


def not_coded(df: pd.DataFrame, names: Sequence[str]) -> str:
    """Why the columns ``names`` of ``df`` are not coded factor levels, or '' if they may be.

    Coded levels are centred on 0: each column takes values on both sides of 0, its lowest
    and highest level equally far from it (within 5 % of its span), none beyond 3 (a central
    composite design's axial points stay below that).
    """
    for n_ in names:
        v = df[n_].astype(float)
        lo, hi = float(v.min()), float(v.max())
        if not (lo < 0 < hi) or abs(lo + hi) > 0.05 * (hi - lo) or max(-lo, hi) > 3:
            return f"column {n_!r} runs from {lo:g} to {hi:g}, not over levels symmetric about 0 such as -1, 0, 1"
    return ""


def space_from_ranges(names: Sequence[str], low: Sequence[float], high: Sequence[float]) -> FactorSpace:
    """A factor space for ad-hoc data; coded columns are named NAME_coded."""
    if not (len(names) == len(low) == len(high)):
        raise AnalysisError("give one low and one high value per factor")
    fs = []
    for n_, lo, hi in zip(names, low, high, strict=True):
        if lo >= hi:
            raise AnalysisError(f"factor {n_!r}: low ({lo:g}) must be below high ({hi:g})")
        fs.append(Factor(n_, f"{n_}_coded", float(lo), float(hi)))
    return FactorSpace(tuple(fs))


def space_from_data(df: pd.DataFrame, names: Sequence[str]) -> FactorSpace:
    """Ranges from the data: coded -1 and +1 are each factor's smallest and largest value."""
    for n_ in names:
        if n_ not in df.columns:
            raise AnalysisError(f"column {n_!r} is not in the data")
    return space_from_ranges(names, [float(df[n_].min()) for n_ in names],
                             [float(df[n_].max()) for n_ in names])
