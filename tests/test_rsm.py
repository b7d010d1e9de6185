import numpy as np
import pandas as pd
import pytest

from soilstudy import doe, rsm
from soilstudy.errors import AnalysisError

# Montgomery, DAE, Example 11.2 (chemical process yield, central composite design in coded units).
# Published: y = 79.94 + 0.995 x1 + 0.515 x2 - 1.376 x1^2 - 1.001 x2^2 + 0.250 x1 x2;
# stationary point x1 = 0.389, x2 = 0.306, predicted 80.21; eigenvalues -0.9634 and -1.4141.
CCD = [(-1, -1, 76.5), (-1, 1, 77.0), (1, -1, 78.0), (1, 1, 79.5), (0, 0, 79.9), (0, 0, 80.3),
       (0, 0, 80.0), (0, 0, 79.7), (0, 0, 79.8), (1.414, 0, 78.4), (-1.414, 0, 75.6), (0, 1.414, 78.5),
       (0, -1.414, 77.0)]


def _ccd():
    df = pd.DataFrame(CCD, columns=["x1", "x2", "y"])
    df["time"] = 85 + 5 * df["x1"]
    df["temp"] = 175 + 5 * df["x2"]
    return df


def test_textbook_ccd():
    space = rsm.space_from_ranges(["time", "temp"], [80, 170], [90, 180])
    f = rsm.fit(_ccd(), "y", space)
    c = f.coefficients_coded
    for term, v in {"Intercept": 79.94, "A": 0.995, "B": 0.515, "A^2": -1.376, "B^2": -1.001, "AB": 0.250}.items():
        assert c[term] == pytest.approx(v, abs=6e-4)
    can = f.canonical()
    assert can.kind == "maximum"
    assert can.stationary_coded["time_coded"] == pytest.approx(0.389, abs=1e-3)
    assert can.stationary_coded["temp_coded"] == pytest.approx(0.306, abs=1e-3)
    assert can.stationary_natural["time"] == pytest.approx(85 + 5 * 0.389, abs=5e-3)
    assert can.predicted == pytest.approx(80.21, abs=5e-3)
    assert sorted(can.eigenvalues) == pytest.approx([-1.4141, -0.9634], abs=2e-4)
    # the 5 centre points give pure error: deviations from 79.94 are -0.04, 0.36, 0.06, -0.24, -0.14,
    # SS = 0.0016 + 0.1296 + 0.0036 + 0.0576 + 0.0196 = 0.212 with 4 df
    assert f.anova.loc["Pure error", "sum_sq"] == pytest.approx(0.212, abs=1e-9)
    assert f.anova.loc["Pure error", "df"] == 4
    assert f.anova.loc["Lack of fit", "df"] == 3


def test_natural_coefficients_transform_the_coded_ones():
    space = rsm.space_from_ranges(["time", "temp"], [80, 170], [90, 180])
    f = rsm.fit(_ccd(), "y", space)
    n = f.coefficients_natural
    c = f.coefficients_coded
    # x1 = (time - 85)/5: the time^2 coefficient is c_A2 / 25 and the time*temp one c_AB / 25
    assert n["A^2"] == pytest.approx(c["A^2"] / 25)
    assert n["AB"] == pytest.approx(c["AB"] / 25)
    assert f.predict({"time": 87.0, "temp": 176.0})[0] == pytest.approx(f.predict_coded([[0.4, 0.2]])[0])


def test_paper_regression_equation(root):
    df = pd.read_csv(root / "data/paper/table8_box_behnken.csv")
    space = rsm.space_from_ranges(["A", "B", "C"], [0.45, 0.55, 0.125], [0.75, 0.9, 0.2])
    f = rsm.fit(df, "evaluation_index", space)
    printed = {"Intercept": -18.8137, "A": 12.4924, "B": 27.0763, "C": 73.0083, "AB": -4.0952,
               "AC": 9.3333, "BC": 5.7143, "A^2": -9.2556, "B^2": -17.4122, "C^2": -247.6444}
    for term, v in printed.items():
        assert f.coefficients_natural[term] == pytest.approx(v, abs=6e-5)
    assert round(f.stats["r2"], 4) == 0.9882
    assert round(f.stats["adj_r2"], 4) == 0.9731
    # the Table 9 rows that the paper got right
    assert round(f.anova.loc["B^2", "F"], 3) == 317.222
    assert round(f.anova.loc["AB", "p"], 4) == 0.0100
    assert round(f.anova.loc["Lack of fit", "F"], 3) == 5.288


def test_predicted_r2_and_adeq_precision_by_hand():
    # PRESS from the hat matrix of y = b0 + b1 x on 4 points, by numpy alone
    x = np.array([-1.0, -0.5, 0.5, 1.0, 0.0])
    y = np.array([1.0, 2.1, 2.9, 4.2, 2.4])
    f = rsm.fit(pd.DataFrame({"x": x, "y": y}), "y", rsm.space_from_ranges(["x"], [-1], [1]), order="linear")
    X = np.column_stack([np.ones(5), x])
    H = X @ np.linalg.inv(X.T @ X) @ X.T
    e = y - H @ y
    press = ((e / (1 - np.diag(H))) ** 2).sum()
    sst = ((y - y.mean()) ** 2).sum()
    assert f.stats["press"] == pytest.approx(press)
    assert f.stats["pred_r2"] == pytest.approx(1 - press / sst)
    mse = (e ** 2).sum() / 3
    yhat = H @ y
    assert f.stats["adeq_precision"] == pytest.approx((yhat.max() - yhat.min()) / np.sqrt(2 * mse / 5))


def _bbd_with(seed, interaction):
    space = doe.load_factor_space(doe.Path(__file__).resolve().parent.parent / "study.toml").subset(["X1", "X2", "X3"])
    d = doe.box_behnken(space, center=5, seed=seed)
    rng = np.random.default_rng(seed)
    d["y"] = 10 + 2 * d["X1"] - d["X2"] ** 2 + interaction * d["X1"] * d["X3"] + rng.normal(0, 0.5, len(d))
    return rsm.fit(d, "y", space)


def test_planted_interaction_found():
    hits = [_bbd_with(s, 1.5).anova.loc["AC", "p"] < 0.05 for s in range(40)]
    assert np.mean(hits) > 0.9
    f = _bbd_with(0, 1.5)
    assert f.coefficients_coded["AC"] == pytest.approx(1.5, abs=0.8)


def test_no_interaction_false_positive_rate():
    flags = []
    for s in range(200):
        a = _bbd_with(500 + s, 0.0).anova
        flags += [a.loc[t, "p"] < 0.05 for t in ("AB", "AC", "BC")]
    assert 0.025 < np.mean(flags) < 0.08  # 600 tests, binomial sd 0.9 %


def test_blocks_are_separated():
    # a shift of 3 between the blocks lies in the span of the block column: it must change the
    # block row and nothing else (coefficients, residual)
    df = _ccd()
    df["block"] = ["1"] * 7 + ["2"] * 6
    space = rsm.space_from_ranges(["time", "temp"], [80, 170], [90, 180])
    f0 = rsm.fit(df, "y", space, block="block")
    shifted = df.assign(y=df["y"] + np.where(df["block"] == "2", 3.0, 0.0))
    f3 = rsm.fit(shifted, "y", space, block="block")
    for term in ("Intercept", "A", "B", "AB", "A^2", "B^2"):
        assert f3.coefficients_coded[term] == pytest.approx(f0.coefficients_coded[term] + (1.5 if term == "Intercept" else 0))
    assert f3.anova.loc["Residual", "sum_sq"] == pytest.approx(f0.anova.loc["Residual", "sum_sq"])
    # block SS (entered first) = n1 n2 / n * (mean1 - mean2)^2; block 1 sums to 551.2 over 7 runs,
    # block 2 to 469.0 over 6 (+3 each after the shift)
    assert f0.anova.loc["Block", "sum_sq"] == pytest.approx(42 / 13 * (551.2 / 7 - 469.0 / 6) ** 2)
    assert f3.anova.loc["Block", "sum_sq"] == pytest.approx(42 / 13 * (551.2 / 7 - 469.0 / 6 - 3) ** 2)
    assert f3.anova.loc["Model", "sum_sq"] == pytest.approx(f0.anova.loc["Model", "sum_sq"], rel=1e-6)


def test_steepest_first_order_and_errors():
    df = pd.DataFrame({"x1": [-1, 1, -1, 1, 0, 0], "x2": [-1, -1, 1, 1, 0, 0],
                       "y": [10, 14, 11, 15, 12.4, 12.6]})
    f = rsm.fit(df, "y", rsm.space_from_ranges(["x1", "x2"], [-1, -1], [1, 1]), order="linear")
    path = f.steepest([0, 1, 2])
    # b = (2, 0.5): unit direction (0.970, 0.243)
    assert path.loc[1, "x1_coded"] == pytest.approx(2 / np.hypot(2, 0.5))
    assert path.loc[2, "x2_coded"] == pytest.approx(2 * 0.5 / np.hypot(2, 0.5))
    with pytest.raises(AnalysisError, match="quadratic"):
        f.canonical()
    with pytest.raises(AnalysisError, match="cannot estimate"):
        rsm.fit(df, "y", rsm.space_from_ranges(["x1", "x2"], [-1, -1], [1, 1]))
    with pytest.raises(AnalysisError, match="missing|no value"):
        rsm.fit(df.assign(y=[1, 2, np.nan, 4, 5, 6]), "y", rsm.space_from_ranges(["x1", "x2"], [-1, -1], [1, 1]),
                order="linear")


def test_weak_models_are_those_that_predict_no_better_than_the_mean():
    space = rsm.space_from_ranges(["a", "b", "c"], [0, 0, 0], [1, 1, 1])
    design = doe.box_behnken(space, center=5)
    rng = np.random.default_rng(3)
    x = space.coded(design)[space.symbols].to_numpy()
    df = design.assign(effect=5 + 4 * x[:, 0] + rng.normal(0, 1, len(x)),  # planted: 4 per coded unit of a
                       noise=rng.normal(0, 1, len(x)))  # nothing but scatter
    fits = {r: rsm.fit(df, r, space) for r in ("effect", "noise")}
    assert fits["noise"].anova.loc["Model", "p"] > 0.05 and fits["effect"].anova.loc["Model", "p"] < 1e-4
    assert rsm.weak_models(fits, ["effect", "noise", "absent"]) == ["noise"]


def test_a_constant_response_is_refused():
    df = _ccd().assign(y=5.0)
    with pytest.raises(AnalysisError, match="every run"):
        rsm.fit(df, "y", rsm.space_from_ranges(["time", "temp"], [80, 170], [90, 180]))


def test_natural_units_passed_as_coded_are_refused():
    space = rsm.space_from_ranges(["time", "temp"], [-1, -1], [1, 1])
    with pytest.raises(AnalysisError, match="not in coded units"):
        rsm.fit(_ccd(), "y", space, coded=True)  # time runs from 77.9 to 92.1
    coded = _ccd().drop(columns=["time", "temp"]).rename(columns={"x1": "time", "x2": "temp"})
    assert rsm.fit(coded, "y", space, coded=True).warnings == ()  # Montgomery's CCD: axial points at 1.414


def test_a_model_that_predicts_worse_than_the_mean_comes_with_a_warning():
    # y is noise around a constant: a quadratic in two factors through 13 runs often predicts a left-out
    # run worse than the mean of the others (a negative predicted R²), and then only it warns
    space = rsm.space_from_ranges(["time", "temp"], [80, 170], [90, 180])
    rng = np.random.default_rng(5)
    fits = [rsm.fit(_ccd().assign(y=10 + rng.normal(0, 1, len(CCD))), "y", space) for _ in range(20)]
    weak = [f for f in fits if f.stats["pred_r2"] < 0]
    assert 3 <= len(weak) < 20
    assert [len(f.warnings) for f in fits] == [int(f.stats["pred_r2"] < 0) for f in fits]
    for f in weak:
        assert f"predicted R² is {f.stats['pred_r2']:.2f}" in f.warnings[0]
        assert f.warnings[0] in f.summary() and f.warnings[0] not in f.summary(show_warnings=False)
    assert rsm.fit(_ccd(), "y", space).warnings == ()


def test_an_outlier_is_named_and_clean_runs_rarely_are():
    # a Box-Behnken in 3 factors, noise sd 1, the full quadratic (7 residual df): one run 15 sd high is named
    # in most replicates (8, 10, 12 sd: 39, 64, 82 of 100, tried); without it a run is named in about 5 %
    # of them or fewer (a Bonferroni p over the 17 runs below 0.05)
    space = rsm.space_from_ranges(["a", "b", "c"], [0, 0, 0], [1, 1, 1])
    design = doe.box_behnken(space, center=5, seed=1)
    named, clean = [], []
    for s in range(100):
        y = 10 + 2 * design["a"] + np.random.default_rng(s).normal(0, 1, len(design))
        clean.append(any("studentised" in w for w in rsm.fit(design.assign(y=y), "y", space).warnings))
        y[6] += 15.0
        w = [w for w in rsm.fit(design.assign(y=y), "y", space).warnings if "studentised" in w]
        # (with 7 residual df a run can mirror the planted one, at the same |t|: both are named then)
        named.append(any(x.startswith("y: the run in row 7 of the data") for x in w) and len(w) <= 2)
    assert np.mean(named) > 0.85 and np.mean(clean) < 0.12, (np.mean(named), np.mean(clean))


def test_runs_far_from_the_stated_range_are_warned_of():
    right = rsm.space_from_ranges(["time", "temp"], [80, 170], [90, 180])
    assert not [w for w in rsm.fit(_ccd(), "y", right).warnings if "coded units" in w]
    wrong = rsm.space_from_ranges(["time", "temp"], [10, 170], [20, 180])  # time's range typed wrong
    (w,) = [w for w in rsm.fit(_ccd(), "y", wrong).warnings if "coded units" in w]
    # (85 -/+ 5 sqrt 2 - 15) / 5
    assert w.startswith("the runs' time spans 12.6 to 15.4 coded units of the range 10 to 20")
    # a range three times too wide puts the axial runs at +/-0.47: centred, inside; three times too narrow
    # puts them at +/-4.2, beyond 1.25 times a rotatable design's 1.41 (two factors)
    wide = rsm.space_from_ranges(["time", "temp"], [70, 170], [100, 180])
    assert not [w for w in rsm.fit(_ccd(), "y", wide).warnings if "coded units" in w]
    narrow = rsm.space_from_ranges(["time", "temp"], [83.33, 170], [86.67, 180])
    assert [w for w in rsm.fit(_ccd(), "y", narrow).warnings if "coded units" in w]
