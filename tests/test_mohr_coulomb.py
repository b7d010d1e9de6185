import numpy as np
import pytest

from soilstudy import measured, mohr_coulomb
from soilstudy.errors import AnalysisError


def test_three_points_by_hand():
    # sigma = 100, 200, 300; tau = 80, 130, 185. By hand: mean sigma 200, mean tau 131.667,
    # Sxy = (-100)(-51.667) + 0 + (100)(53.333) = 10500, Sxx = 20000 -> slope 0.525,
    # intercept 131.667 - 0.525 * 200 = 26.667; phi = atan(0.525) = 27.699 deg.
    # Residuals: 80 - 79.167 = 0.833, 130 - 131.667 = -1.667, 185 - 184.167 = 0.833;
    # s^2 = (0.694 + 2.778 + 0.694) / 1 = 4.1667; se(slope) = sqrt(4.1667 / 20000) = 0.014434.
    f = mohr_coulomb.fit([100, 200, 300], [80, 130, 185])
    assert f.slope == pytest.approx(0.525, abs=1e-9)
    assert f.cohesion_kPa == pytest.approx(26.6667, abs=1e-4)
    assert f.friction_angle_deg == pytest.approx(27.699, abs=1e-3)
    assert f.slope_se == pytest.approx(0.014434, rel=1e-4)
    # 95 % CI of the slope with 1 df: 0.525 +/- 12.706 * 0.014434; phi CI is its arctangent
    lo, hi = 0.525 - 12.7062 * 0.014434, 0.525 + 12.7062 * 0.014434
    assert f.friction_angle_ci95[0] == pytest.approx(np.degrees(np.arctan(lo)), abs=1e-2)
    assert f.friction_angle_ci95[1] == pytest.approx(np.degrees(np.arctan(hi)), abs=1e-2)
    assert f.lack_of_fit is None  # no replicates
    assert f.curvature is None  # 3 points: no df left for a quadratic test


def test_paper_envelope_from_measured_readings(root):
    df = measured.load_direct_shear(root / "data/measured/direct_shear.csv")
    f = mohr_coulomb.fit(df["normal_stress_kPa"], df["shear_stress_kPa"])
    assert round(f.friction_angle_deg, 2) == 28.13
    assert round(f.cohesion_kPa, 2) == 32.31
    assert f.n == 12 and f.n_levels == 4
    assert f.lack_of_fit is not None and f.lack_of_fit.df_pure_error == 8


def test_lack_of_fit_by_hand():
    # two replicates at 100, 200, 300: pure error SS = 2 * (1^2 + 1^2 + 1^2) = 6 with 3 df;
    # the means 80, 140, 180 are not on a line: line through means has SSE(means) = 2 * 66.67
    s = [100, 100, 200, 200, 300, 300]
    t = [79, 81, 139, 141, 179, 181]
    f = mohr_coulomb.fit(s, t)
    lf = f.lack_of_fit
    assert lf.ss_pure_error == pytest.approx(6.0)
    assert lf.df_pure_error == 3 and lf.df_lack_of_fit == 1
    # means 80, 140, 180: slope 0.5, intercept 33.33; deviations 80-83.33, 140-133.33, 180-183.33
    assert lf.ss_lack_of_fit == pytest.approx(2 * (3.3333 ** 2 + 6.6667 ** 2 + 3.3333 ** 2), rel=1e-4)


def _planted(seed, curvature):
    rng = np.random.default_rng(seed)
    s = np.repeat([50.0, 100, 200, 300, 400], 3)
    tau = 20 + 0.6 * s - curvature * s ** 2 + rng.normal(0, 3, s.size)
    return mohr_coulomb.fit(s, tau)


def test_planted_curvature_is_found():
    # tau = 20 + 0.6 s - 4e-4 s^2: the secant friction angle falls from 30 to 23 deg over 50-400 kPa
    found = [_planted(seed, 4e-4).curvature.significant for seed in range(50)]
    assert np.mean(found) > 0.95
    f = _planted(0, 4e-4)
    assert f.curvature.quadratic_coef < 0
    assert f.curvature.power_b < 1  # the curved envelope is concave


def test_no_curvature_false_positive_rate():
    rate = np.mean([_planted(seed, 0.0).curvature.significant for seed in range(400)])
    # nominal 5 %; binomial sd over 400 trials is 1.1 %
    assert 0.02 < rate < 0.085


def test_cohesionless_ci_covers_zero():
    rng = np.random.default_rng(3)
    s = np.repeat([100.0, 200, 300, 400], 3)
    f = mohr_coulomb.fit(s, s * np.tan(np.radians(30)) + rng.normal(0, 2, s.size))
    assert f.cohesion_ci95[0] < 0 < f.cohesion_ci95[1]
    assert f.friction_angle_ci95[0] < 30 < f.friction_angle_ci95[1]


@pytest.mark.parametrize("sigma,tau,msg", [
    ([100, 100, 100], [50, 51, 52], "one normal stress"),
    ([100, 200], [50, 90], "third test"),
    ([100, -200, 300], [50, 90, 120], "greater than zero"),
    ([100, 200, np.nan], [50, 90, 120], "NaN"),
])
def test_bad_input(sigma, tau, msg):
    with pytest.raises(AnalysisError, match=msg):
        mohr_coulomb.fit(sigma, tau)


def test_clean_data_give_no_warning():
    rng = np.random.default_rng(3)
    s = np.repeat([100.0, 200, 300, 400], 3)
    assert mohr_coulomb.fit(s, 20 + s * np.tan(np.radians(30)) + rng.normal(0, 2, s.size)).warnings == ()


@pytest.mark.parametrize("tau,phrase", [
    ([170, 140, 110, 80], "below 0"),  # falling: phi = atan(-0.3)
    ([300, 600, 900, 1200], "above the 60"),  # tan(phi) = 3: phi = 71.6 deg
    ([0.085, 0.138, 0.192, 0.245], "Pa or MPa"),  # shear stresses in MPa beside normal stresses in kPa
])
def test_suspicious_envelopes_are_fitted_with_a_warning(tau, phrase):
    f = mohr_coulomb.fit([100, 200, 300, 400], tau)
    assert len(f.warnings) == 1 and phrase in f.warnings[0]
    assert f"warning: {f.warnings[0]}" in f.summary()
    assert "warning" not in f.summary(show_warnings=False)


def test_a_cohesion_below_zero_with_all_its_interval_is_named():
    # tau = -40 + 0.6 sigma with a little scatter: c is -40 kPa, well outside its interval's reach of 0
    s = np.repeat([100.0, 200, 300, 400], 3)
    f = mohr_coulomb.fit(s, -40 + 0.6 * s + np.tile([-1.0, 0, 1], 4))
    assert f.cohesion_ci95[1] < 0
    assert any("cohesion" in w and "below zero" in w for w in f.warnings)


def _studentised_by_hand(sigma, tau, i):
    """Test i's residual over the sd of the fit without it, and that fit's residual degrees of freedom."""
    sigma, tau = np.asarray(sigma, float), np.asarray(tau, float)
    X = np.column_stack([np.ones_like(sigma), sigma])
    h = X[i] @ np.linalg.inv(X.T @ X) @ X[i]
    e = tau[i] - X[i] @ np.linalg.lstsq(X, tau, rcond=None)[0]
    keep = np.arange(sigma.size) != i
    e_without = tau[keep] - X[keep] @ np.linalg.lstsq(X[keep], tau[keep], rcond=None)[0]
    df = keep.sum() - 2
    return e / (np.sqrt((e_without ** 2).sum() / df) * np.sqrt(1 - h)), df


def test_four_tests_read_to_the_kpa_have_no_outlier_on_a_line_of_three():
    # without its first test the first envelope's other three lie on a line, and so do the second's without
    # its second test, to rounding: the fit without the test has no scatter, and the test's studentised
    # residual was -inf and -2.6e12, each named an outlier
    for tau in ([86.0, 140, 193, 246], [80.0, 133.1, 187, 240.5]):
        f = mohr_coulomb.fit([100, 200, 300, 400], tau)
        assert not [w for w in f.warnings if "outlier" in w], (tau, f.warnings)


def test_with_four_tests_a_residual_of_six_is_not_yet_an_outlier_with_twelve_it_is():
    from scipy import stats

    s4, tau4 = [100.0, 200, 300, 400], [80.0, 133.1, 187.0, 244.0]
    t, df = _studentised_by_hand(s4, tau4, 3)
    assert df == 1 and 6.0 < t < 6.2
    assert 4 * 2 * stats.t.sf(t, df) > 0.4  # Bonferroni over the 4 tests: a residual this size is common
    assert not [w for w in mohr_coulomb.fit(s4, tau4).warnings if "outlier" in w]
    # three tests at each stress, the same scatter, one test 4 kPa high: on 9 df that is an outlier
    s12 = np.repeat(s4, 3)
    tau12 = 30 + 0.5 * s12 + np.tile([-0.3, 0.1, 0.2], 4)
    tau12[11] += 4.0
    t12, df12 = _studentised_by_hand(s12, tau12, 11)
    assert df12 == 9 and 12 * 2 * stats.t.sf(t12, df12) < 0.05 and t12 > 3
    (w,) = [w for w in mohr_coulomb.fit(s12, tau12).warnings if "outlier" in w]
    assert f"{t12:+.1f}" in w and "over the 12 tests" in w


def test_the_outlier_is_named_by_its_point_name():
    s = np.repeat([100.0, 200, 300, 400], 3)
    tau = 30 + 0.5 * s + np.tile([-1.0, 0.5, 0.5], 4)
    tau[4] += 40
    f = mohr_coulomb.fit(s, tau, point_names=[f"test {i + 1}" for i in range(12)])
    assert [w for w in f.warnings if "outlier" in w] == [w for w in f.warnings if "test 5:" in w]
    assert len(f.warnings) == 1


@pytest.mark.parametrize("sigma,tau,msg", [
    ([100, 200, 300], [50, 1e300, 120], "beyond any soil"),
    ([100, 200, 2e6], [50, 90, 120], "beyond any soil"),
])
def test_stresses_beyond_any_soil_are_refused(sigma, tau, msg):
    with pytest.raises(AnalysisError, match=msg):
        mohr_coulomb.fit(sigma, tau)


@pytest.mark.parametrize("alpha", [0, 1, 5, -0.1])
def test_alpha_must_be_a_significance_level(alpha):
    with pytest.raises(AnalysisError, match="between 0 and 1"):
        mohr_coulomb.fit([100, 200, 300], [80, 130, 185], alpha=alpha)


def test_a_flat_envelope_says_its_r2_is_undefined(recwarn):
    fit = mohr_coulomb.fit([100, 200, 300, 400], [86, 86, 86, 86])
    assert fit.friction_angle_deg == 0 and fit.cohesion_kPa == pytest.approx(86)
    assert np.isnan(fit.r2) and any("86 kPa in every test" in w for w in fit.warnings)
    assert fit.curvature is None  # nothing to test on a flat line, and no power law to fit
    assert not [str(w.message) for w in recwarn]  # neither statsmodels' 0/0 nor curve_fit's covariance


def test_exact_replicates_leave_the_curvature_untested_and_say_why():
    # two readings to the kPa at each load that agree: no pure error. The means 86, 140, 193 miss the
    # line by 0.33 kPa^2 in all: lack of fit F = inf, and the parabola through them leaves nothing to test
    sigma, tau = [100, 100, 200, 200, 300, 300], [86, 86, 140, 140, 193, 193]
    fit = mohr_coulomb.fit(sigma, tau)
    assert fit.lack_of_fit.ss_pure_error == 0 and fit.lack_of_fit.F == np.inf
    assert np.isnan(fit.curvature.F) and not fit.curvature.significant
    assert any("agree exactly" in n for n in fit.notes) and "agree exactly" in fit.summary()
    scattered = mohr_coulomb.fit(sigma, [85, 87, 139, 141, 192, 194])  # the same means, with scatter
    assert np.isfinite(scattered.curvature.F) and not scattered.notes
