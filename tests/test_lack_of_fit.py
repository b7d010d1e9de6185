import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
from scipy import stats

from soilstudy import extension, mohr_coulomb, rsm
from soilstudy.lack_of_fit import cells, lack_of_fit

# three settings, two replicates each; by hand: the means 80, 140, 180 (pure error SS = 6 on 3 df);
# the line through them, 0.5 x + 33.33, misses them by -3.33, 6.67, -3.33 (SS_lof = 2 * 66.67 on 1 df)
X = [100, 100, 200, 200, 300, 300]
Y = [79, 81, 139, 141, 179, 181]
F_BY_HAND = (2 * (3.3333 ** 2 + 6.6667 ** 2 + 3.3333 ** 2) / 1) / (6.0 / 3)


def _line(x, y):
    return sm.OLS(np.asarray(y, float), sm.add_constant(np.asarray(x, float))).fit()


def test_the_line_against_the_means_by_hand():
    lof = lack_of_fit(X, Y, _line(X, Y))
    assert (lof.df_lack_of_fit, lof.df_pure_error) == (1, 3)
    assert lof.ss_pure_error == pytest.approx(6.0)
    assert lof.F == pytest.approx(F_BY_HAND, rel=1e-4)
    assert lof.p == pytest.approx(stats.f.sf(F_BY_HAND, 1, 3), rel=1e-3) and lof.significant


def test_the_three_analyses_that_test_a_line_give_one_f():
    mc = mohr_coulomb.fit(X, Y).lack_of_fit
    bond = extension.calibrate(X, Y, target_kPa=130.0).lack_of_fit
    surface = rsm.fit(pd.DataFrame({"x": X, "y": Y}), "y", rsm.space_from_ranges(["x"], [100], [300]),
                      order="linear").anova
    assert mc.F == pytest.approx(F_BY_HAND, rel=1e-4)
    assert bond["F"] == pytest.approx(mc.F, rel=1e-12)
    assert surface.loc["Lack of fit", "F"] == pytest.approx(mc.F, rel=1e-12)
    assert surface.loc["Pure error", "sum_sq"] == pytest.approx(6.0)


def test_settings_are_rows_rounded_and_blocks_split_them():
    third = 1 / 3
    rows = pd.DataFrame({"x": [third, 1 - 2 / 3, 0.5, 0.5], "block": ["a", "a", "a", "b"]})
    assert list(cells(rows)) == [0, 0, 1, 2]  # 1/3 computed two ways is one setting; two blocks, two settings
    assert list(cells(np.array([[1.0, 2.0], [1.0, 2.0], [2.0, 1.0]]))) == [0, 0, 1]


def test_replicates_that_agree_exactly_leave_no_pure_error():
    x, y = [1, 1, 2, 2, 3, 3], [1.0, 1.0, 2.0, 2.0, 9.0, 9.0]
    missed = lack_of_fit(x, y, _line(x, y))
    assert missed.ss_pure_error == 0 and missed.F == np.inf and missed.p == 0 and missed.significant
    on_line = [1.0, 1.0, 2.0, 2.0, 3.0, 3.0]
    fitted = lack_of_fit(x, on_line, _line(x, on_line))
    assert np.isnan(fitted.F) and fitted.p == 1 and not fitted.significant
    # the bond calibration does not read a form off an F against no pure error
    assert extension.calibrate(x, y, target_kPa=5.0).lack_of_fit is None


def test_no_replicate_or_no_df_left_cannot_be_tested():
    assert lack_of_fit([1, 2, 3], [1.0, 2.0, 4.0], _line([1, 2, 3], [1.0, 2.0, 4.0])) is None
    x, y = [1, 1, 2, 2], [1.0, 1.5, 2.0, 2.5]  # two settings: the line runs through both means
    assert lack_of_fit(x, y, _line(x, y)) is None
