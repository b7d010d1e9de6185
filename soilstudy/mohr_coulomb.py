"""The Mohr-Coulomb envelope tau = c + sigma tan(phi), fitted and tested.

Least squares by statsmodels. The friction angle's confidence interval is the
arctangent of the slope's interval (exact, since arctan is monotone); its standard
error is the delta-method one, se(phi) = se(b) / (1 + b^2). With replicates at each
normal stress the straight line is tested for lack of fit against pure error. With
three or more normal stresses the envelope is tested for curvature by adding a
quadratic term (an extra-sum-of-squares F test); a power-law envelope tau = a sigma^b
is fitted beside it so that a curved soil can be described when the test finds it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import statsmodels.api as sm
from scipy import optimize

from soilstudy.errors import AnalysisError
from soilstudy.lack_of_fit import LackOfFit, lack_of_fit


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

    def to_dict(self) -> dict:
        d = asdict(self)
        d["ci95"] = {"cohesion_kPa": list(self.cohesion_ci95),
                     "friction_angle_deg": list(self.friction_angle_ci95)}
        return d

    def summary(self) -> str:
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
            lines.append(f"  lack of fit: F({lf.df_lack_of_fit},{lf.df_pure_error}) = {lf.F:.3f}, "
                         f"p = {lf.p:.4f}{'  <- the straight line does not fit' if lf.significant else ''}")
        if self.curvature:
            cv = self.curvature
            lines.append(f"  curvature (quadratic term): F = {cv.F:.3f}, p = {cv.p:.4f}"
                         f"{'  <- curved envelope' if cv.significant else ''}")
            if cv.significant:
                lines.append(f"  power-law envelope: tau = {cv.power_a:.4g} sigma^{cv.power_b:.4f} (kPa); "
                             f"RSS {cv.power_rss:.3g} vs linear {cv.linear_rss:.3g}")
        lines += [f"  note: {n}" for n in self.notes]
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


def fit(normal_stress_kPa, shear_stress_kPa, alpha: float = 0.05) -> MohrCoulombFit:
    """Fit tau = c + sigma tan(phi) to paired stresses (kPa).

    Needs at least two distinct normal stresses and three points; a CI needs one
    residual degree of freedom. Raises :class:`AnalysisError` otherwise.
    """
    sigma = np.asarray(normal_stress_kPa, dtype=float)
    tau = np.asarray(shear_stress_kPa, dtype=float)
    if sigma.shape != tau.shape or sigma.ndim != 1:
        raise AnalysisError("normal and shear stresses must be two columns of equal length")
    if not (np.all(np.isfinite(sigma)) and np.all(np.isfinite(tau))):
        raise AnalysisError("stresses contain NaN or infinity; remove or fix those rows")
    if np.any(sigma <= 0):
        raise AnalysisError("normal stresses must be greater than zero")
    levels = _levels(sigma)
    if len(levels) < 2:
        raise AnalysisError(f"all {len(sigma)} tests are at one normal stress ({levels[0]:g} kPa); "
                            "an envelope needs at least two, usually four (100-400 kPa)")
    if len(sigma) < 3:
        raise AnalysisError("two points define a line but leave no degree of freedom for its uncertainty; "
                            "add a third test")
    X = sm.add_constant(sigma)
    res = sm.OLS(tau, X).fit()
    c, b = res.params
    se_c, se_b = res.bse
    ci = res.conf_int(alpha)
    phi = np.degrees(np.arctan(b))
    phi_se = float(np.degrees(se_b / (1 + b * b)))
    notes = []
    if b <= 0:
        notes.append("the shear stress does not rise with the normal stress: no friction angle can be read")
    lof = lack_of_fit(sigma, tau, res, alpha)
    curv = None
    if len(levels) >= 3 and len(sigma) >= 4:
        Xq = np.column_stack([X, sigma ** 2])
        rq = sm.OLS(tau, Xq).fit()
        F, p, _ = rq.compare_f_test(res)
        a_pw, b_pw, rss_pw = _power_law(sigma, tau)
        curv = Curvature(float(rq.params[2]), float(rq.bse[2]), float(F), float(p), bool(p < alpha), alpha,
                         a_pw, b_pw, rss_pw, float(res.ssr))
    return MohrCoulombFit(
        cohesion_kPa=float(c), cohesion_se=float(se_c), cohesion_ci95=(float(ci[0, 0]), float(ci[0, 1])),
        friction_angle_deg=float(phi), friction_angle_se=phi_se,
        friction_angle_ci95=(float(np.degrees(np.arctan(ci[1, 0]))), float(np.degrees(np.arctan(ci[1, 1])))),
        slope=float(b), slope_se=float(se_b), r2=float(res.rsquared),
        residual_sd_kPa=float(np.sqrt(res.scale)), n=len(sigma), n_levels=len(levels),
        normal_stress_kPa=tuple(sigma.tolist()), shear_stress_kPa=tuple(tau.tolist()),
        residuals_kPa=tuple(res.resid.tolist()), lack_of_fit=lof, curvature=curv, notes=tuple(notes),
    )
