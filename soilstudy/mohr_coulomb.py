"""The Mohr-Coulomb envelope tau = c + sigma tan(phi), fitted and tested.

Least squares by statsmodels. The friction angle's confidence interval is the
arctangent of the slope's interval (exact, since arctan is monotone); its standard
error is the delta-method one, se(phi) = se(b) / (1 + b^2). With replicates at each
normal stress the straight line is tested for lack of fit against pure error. With
three or more normal stresses the envelope is tested for curvature by adding a
quadratic term (an extra-sum-of-squares F test); a power-law envelope tau = a sigma^b
is fitted beside it so that a curved soil can be described when the test finds it.

Numbers that are legal but suspicious do not stop the fit; they come back as
``warnings`` (shown by ``summary()``): a friction angle below 0 or above 60 degrees,
stresses whose size or ratio points to a wrong unit (Pa or MPa under a kPa header), a
test with an externally studentised residual above 3 whose Bonferroni p-value over the
tests is below 0.05 (an outlier, as R's ``car::outlierTest`` names one), a cohesion whose
whole confidence interval lies below zero. Stresses beyond any soil's strength
(above 1 GPa) are refused.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import statsmodels.api as sm
from scipy import optimize

from soilstudy.errors import AnalysisError
from soilstudy.lack_of_fit import ROUNDING, LackOfFit, lack_of_fit
from soilstudy.outliers import OUTLIER_T, outliers
from soilstudy.tables import steady


@dataclass(frozen=True)
class Curvature:
    """Quadratic-term test and the curved envelopes fitted beside the line."""

    quadratic_coef: float  # kPa per kPa^2
    quadratic_se: float
    F: float
    p: float
    significant: bool
    alpha: float
    power_a: float  # tau = a * sigma^b, sigma and tau in kPa
    power_b: float
    power_rss: float
    linear_rss: float


@dataclass(frozen=True)
class MohrCoulombFit:
    cohesion_kPa: float
    cohesion_se: float
    cohesion_ci95: tuple[float, float]
    friction_angle_deg: float
    friction_angle_se: float
    friction_angle_ci95: tuple[float, float]
    slope: float
    slope_se: float
    r2: float
    residual_sd_kPa: float
    n: int
    n_levels: int
    normal_stress_kPa: tuple[float, ...]
    shear_stress_kPa: tuple[float, ...]
    residuals_kPa: tuple[float, ...]
    lack_of_fit: LackOfFit | None = None
    curvature: Curvature | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)
    warnings: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["ci95"] = {"cohesion_kPa": list(self.cohesion_ci95),
                     "friction_angle_deg": list(self.friction_angle_ci95)}
        return d

    def summary(self, show_warnings: bool = True) -> str:
        lo_c, hi_c = self.cohesion_ci95
        lo_f, hi_f = self.friction_angle_ci95
        lines = [
            f"Mohr-Coulomb fit, n = {self.n} at {self.n_levels} normal stresses",
            f"  friction angle  phi = {self.friction_angle_deg:8.2f} deg  (se {self.friction_angle_se:.2f}; "
            f"95% CI {lo_f:.2f} to {hi_f:.2f})",
            f"  cohesion          c = {self.cohesion_kPa:8.2f} kPa  (se {self.cohesion_se:.2f}; "
            f"95% CI {lo_c:.2f} to {hi_c:.2f})",
            f"  R^2 = {self.r2:.4f}, residual sd = {self.residual_sd_kPa:.3f} kPa",
        ]
        if self.lack_of_fit:
            lf = self.lack_of_fit
            lines.append(f"  lack of fit: F({lf.df_lack_of_fit},{lf.df_pure_error}) = {steady(lf.F):.3f}, "
                         f"p = {steady(lf.p):.4f}{'  <- the straight line does not fit' if lf.significant else ''}")
        if self.curvature:
            cv = self.curvature
            lines.append(f"  curvature (quadratic term): F = {steady(cv.F):.3f}, p = {steady(cv.p):.4f}"
                         f"{'  <- curved envelope' if cv.significant else ''}")
            if cv.significant:
                lines.append(f"  power-law envelope: tau = {steady(cv.power_a):.4g} sigma^{steady(cv.power_b):.4f} "
                             f"(kPa); RSS {steady(cv.power_rss):.3g} vs linear {steady(cv.linear_rss):.3g}")
        lines += [f"  note: {n}" for n in self.notes]
        lines += [f"  warning: {w}" for w in self.warnings] if show_warnings else []
        return "\n".join(lines)


def _levels(sigma: np.ndarray) -> np.ndarray:
    return np.unique(np.round(sigma, 9))


def _power_law(sigma: np.ndarray, tau: np.ndarray) -> tuple[float, float, float]:
    if np.any(tau <= 0):
        return np.nan, np.nan, np.nan
    b0, la0 = np.polyfit(np.log(sigma), np.log(tau), 1)
    popt, _ = optimize.curve_fit(lambda s, a, b: a * s ** b, sigma, tau, p0=[np.exp(la0), b0], maxfev=20000)
    rss = float(((tau - popt[0] * sigma ** popt[1]) ** 2).sum())
    return float(popt[0]), float(popt[1]), rss


MAX_STRESS_KPA = 1e6  # 1 GPa: above the strength of any soil and of most rock; a larger value is a typo or a unit
PLAUSIBLE_PHI_DEG = (0.0, 60.0)  # friction angles of soils; outside, the fit is reported with a warning
DIRECT_SHEAR_KPA = (1.0, 5000.0)  # normal stresses of direct-shear tests (usually 10-1000 kPa)


def check_alpha(alpha: float) -> float:
    """``alpha`` as a float if it is a significance level (strictly between 0 and 1)."""
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise AnalysisError(f"alpha {alpha!r} is not a number; give a significance level such as 0.05") from None
    if not 0 < a < 1:
        raise AnalysisError(f"alpha {alpha:g} is not a significance level: give a number between 0 and 1, "
                            "e.g. 0.05")
    return a


def _unit_warnings(sigma: np.ndarray, tau: np.ndarray) -> list[str]:
    """A wrong unit shows as a ratio of the two columns far from a soil's (tau / sigma of order 1)
    or, when both columns share it, as stresses no direct-shear test applies."""
    lo, hi = DIRECT_SHEAR_KPA
    smax, tmax = float(sigma.max()), float(np.abs(tau).max())
    ratio = tmax / smax
    if tmax > 0 and not 1 / 30 < ratio < 30:
        return [f"the shear stresses reach {tmax:g} kPa and the normal stresses {smax:g} kPa, a ratio of "
                f"{ratio:.2g} where a soil's is of order 1: one column looks to be in Pa or MPa and the other in "
                "kPa; convert it"]
    if max(smax, tmax) > hi:
        return [f"the stresses reach {smax:g} kPa (normal) and {tmax:g} kPa (shear), beyond the {lo:g}-{hi:g} kPa "
                "of a direct-shear test: if both columns are in Pa, divide them by 1000"]
    if smax < lo:
        return [f"the normal stresses are at most {smax:g} kPa, below the {lo:g}-{hi:g} kPa of a direct-shear "
                "test: if both columns are in MPa, multiply them by 1000"]
    return []


def _name(point_names, i: int, sigma, tau) -> str:
    where = f"{point_names[i]}: " if point_names is not None else ""
    return f"{where}sigma = {sigma[i]:g} kPa, tau = {tau[i]:g} kPa"


def fit(normal_stress_kPa, shear_stress_kPa, alpha: float = 0.05,
        point_names: Sequence[str] | None = None) -> MohrCoulombFit:
    """Fit tau = c + sigma tan(phi) to paired stresses (kPa).

    Needs at least two distinct normal stresses and three points; a CI needs one
    residual degree of freedom. Raises :class:`AnalysisError` otherwise, and for
    stresses above 1 GPa (a typo or a wrong unit). ``point_names`` (one per test, e.g.
    the file's line numbers) name the tests that the warnings point at.
    """
    alpha = check_alpha(alpha)
    sigma = np.asarray(normal_stress_kPa, dtype=float)
    tau = np.asarray(shear_stress_kPa, dtype=float)
    if sigma.shape != tau.shape or sigma.ndim != 1:
        raise AnalysisError("normal and shear stresses must be two columns of equal length")
    if point_names is not None and len(point_names) != len(sigma):
        raise AnalysisError("give one point name per test")
    if not (np.all(np.isfinite(sigma)) and np.all(np.isfinite(tau))):
        raise AnalysisError("stresses contain NaN or infinity; remove or fix those rows")
    if np.any(sigma <= 0):
        raise AnalysisError("normal stresses must be greater than zero")
    for what, v in (("normal", sigma), ("shear", tau)):
        i = int(np.argmax(np.abs(v)))
        if abs(v[i]) > MAX_STRESS_KPA:
            raise AnalysisError(f"{what} stress {v[i]:g} kPa ({_name(point_names, i, sigma, tau)}) is beyond "
                                f"any soil's strength (at most {MAX_STRESS_KPA:g} kPa, 1 GPa): check the value "
                                "and its unit")
    levels = _levels(sigma)
    if len(levels) < 2:
        raise AnalysisError(f"all {len(sigma)} tests are at one normal stress ({levels[0]:g} kPa); "
                            "an envelope needs at least two, usually four (100-400 kPa)")
    if len(sigma) < 3:
        raise AnalysisError("two points define a line but leave no degree of freedom for its uncertainty; "
                            "add a third test")
    X = sm.add_constant(sigma)
    res = sm.OLS(tau, X).fit()
    sst = float(((tau - tau.mean()) ** 2).sum())
    c, b = res.params
    se_c, se_b = res.bse
    ci = res.conf_int(alpha)
    phi = np.degrees(np.arctan(b))
    phi_se = float(np.degrees(se_b / (1 + b * b)))
    notes = []
    # the tests lie on a line, to rounding (a flat one too: no curvature to test, no power law to fit)
    exact = sst == 0 or res.ssr <= 1e-20 * sst
    warnings = _unit_warnings(sigma, tau)
    if sst == 0:
        warnings.append(f"the shear stress is {tau[0]:g} kPa in every test: R^2 is undefined and the envelope "
                        "flat; check that the column holds each test's peak")
    lo_phi, hi_phi = PLAUSIBLE_PHI_DEG
    if phi < lo_phi:
        warnings.append(f"the friction angle is {phi:.2f} deg, below {lo_phi:g}: the shear stress falls as the "
                        "normal stress rises, which no soil does; check the readings and the order of the columns")
    elif phi > hi_phi:
        warnings.append(f"the friction angle is {phi:.2f} deg, above the {hi_phi:g} deg of any soil; check the "
                        "readings and the units of both columns")
    if len(sigma) >= 4 and not exact:
        for i, t_ext, p_bonf in outliers(res, sst):
            warnings.append(f"the test at {_name(point_names, i, sigma, tau)} has an externally studentised "
                            f"residual of {t_ext:+.1f} (beyond +/-{OUTLIER_T:g}; Bonferroni p {p_bonf:.2g} "
                            f"over the {len(sigma)} tests): an outlier that pulls the envelope; check it, and fit "
                            "without it to compare")
    if ci[0, 1] < 0 and c < -1e-9 * float(np.abs(tau).max()):
        warnings.append(f"the cohesion is {c:.2f} kPa, below zero with all its 95 % interval "
                        f"({ci[0, 0]:.2f} to {ci[0, 1]:.2f}): a soil has none below zero; look for an outlier, "
                        "a curved envelope or a wrong reading")
    lof = lack_of_fit(sigma, tau, res, alpha)
    if lof is not None and lof.ss_pure_error == 0:
        notes.append("the replicates at each normal stress agree exactly: there is no pure error, so any miss of "
                     "the line counts as lack of fit and the curvature cannot be tested (F = nan); readings rounded "
                     "to the same value do this")
    curv = None
    if len(levels) >= 3 and len(sigma) >= 4 and not exact:
        scale = float(sigma.max())  # the quadratic term is fitted on sigma / scale, for conditioning
        Xq = np.column_stack([X, (sigma / scale) ** 2])
        rq = sm.OLS(tau, Xq).fit()
        if rq.ssr > ROUNDING * sst:
            F, p, _ = rq.compare_f_test(res)
            F, p = max(float(F), 0.0), float(p)
        else:  # the parabola passes through every test (three levels, exact replicates): nothing to test with
            F, p = np.nan, np.nan
        a_pw, b_pw, rss_pw = _power_law(sigma, tau)
        curv = Curvature(float(rq.params[2]) / scale ** 2, float(rq.bse[2]) / scale ** 2, F, p, bool(p < alpha),
                         alpha, a_pw, b_pw, rss_pw, float(res.ssr))
    st = steady  # ten significant digits: the rest is the machine's linear-algebra noise
    with np.errstate(divide="ignore", invalid="ignore"):  # nan where the shear stress never varies
        r2 = st(float(res.rsquared)) if sst > 0 else float("nan")
    return MohrCoulombFit(
        cohesion_kPa=st(float(c)), cohesion_se=st(float(se_c)), cohesion_ci95=(st(float(ci[0, 0])), st(float(ci[0, 1]))),
        friction_angle_deg=st(float(phi)), friction_angle_se=st(phi_se),
        friction_angle_ci95=(st(float(np.degrees(np.arctan(ci[1, 0])))), st(float(np.degrees(np.arctan(ci[1, 1]))))),
        slope=st(float(b)), slope_se=st(float(se_b)), r2=r2,
        residual_sd_kPa=st(float(np.sqrt(res.scale))), n=len(sigma), n_levels=len(levels),
        normal_stress_kPa=tuple(sigma.tolist()), shear_stress_kPa=tuple(tau.tolist()),
        residuals_kPa=tuple(st(v) for v in res.resid.tolist()), lack_of_fit=lof, curvature=curv, notes=tuple(notes),
        warnings=tuple(warnings),
    )
