import itertools

import numpy as np
import pandas as pd
import pytest

from soilstudy import doe, screening
from soilstudy.errors import AnalysisError

# Montgomery, Design and Analysis of Experiments, Example 6.2 (filtration rate, 2^4, standard
# order): the published effects are A 21.625, B 3.125, C 9.875, D 14.625, AC -18.125, AD 16.625.
FILTRATION = [45, 71, 48, 65, 68, 60, 80, 65, 43, 100, 45, 104, 75, 86, 70, 96]


def _filtration():
    base = np.array(list(itertools.product([-1, 1], repeat=4)))[:, ::-1]  # A varies fastest
    cols = {}
    for r in range(1, 5):
        for combo in itertools.combinations(range(4), r):
            cols["".join("ABCD"[i] for i in combo)] = base[:, list(combo)].prod(axis=1)
    df = pd.DataFrame(cols)
    df["y"] = FILTRATION
    return df


def test_textbook_effects_and_lenth():
    df = _filtration()
    terms = [c for c in df.columns if c != "y"]
    res = screening.screen(df, "y", terms)
    eff = res.effects["effect"]
    for term, value in {"A": 21.625, "B": 3.125, "C": 9.875, "D": 14.625, "AC": -18.125, "AD": 16.625,
                        "AB": 0.125, "ABCD": 1.375}.items():
        assert eff[term] == pytest.approx(value)
    # Lenth by hand: median |effect| = 2.625 -> s0 = 3.9375; effects below 2.5 s0 = 9.84 are the
    # ten smallest, whose median is (1.625 + 1.875) / 2 = 1.75 -> PSE = 2.625
    assert res.lenth.pse == pytest.approx(2.625)
    assert res.lenth.df == pytest.approx(5.0)
    assert res.lenth.margin_of_error == pytest.approx(2.5706 * 2.625, rel=1e-4)
    assert sorted(res.significant) == ["A", "AC", "AD", "C", "D"]  # Montgomery's conclusion


def test_paper_tables_4_to_6(root):
    df = pd.read_csv(root / "data/paper/table3_plackett_burman.csv")
    f = [f"X{i}" for i in range(1, 8)]
    d = [f"X{i}" for i in range(8, 12)]
    printed = {
        "repose_angle_deg": {"Model": 489.841, "X1": 91.135, "X2": 296.709, "X4": 24.168, "Residual": 18.007},
        "friction_angle_deg": {"Model": 251.398, "X2": 173.812, "X6": 15.572, "Residual": 11.827},
        "cohesion_kPa": {"Model": 245.716, "X1": 27.210, "X3": 29.862, "Residual": 12.007},
    }
    for resp, rows in printed.items():
        res = screening.screen(df, resp, f, d)
        for src, ss in rows.items():
            assert round(res.anova.loc[src, "sum_sq"], 3) == pytest.approx(ss, abs=1e-9)
        assert res.anova.loc["Residual", "df"] == 4
        assert sorted(res.significant) == ["X1", "X2", "X3"]
    res = screening.screen(df, "repose_angle_deg", f, d)
    assert res.anova.loc["X2", "F"] == pytest.approx(65.9105, abs=5e-4)  # printed 65.9105
    assert round(res.anova.loc["Model", "p"], 4) == 0.0093


def _pb_frame(seed, effect):
    space = doe.load_factor_space(doe.Path(__file__).resolve().parent.parent / "study.toml")
    d = doe.plackett_burman(space, seed=seed)
    rng = np.random.default_rng(seed)
    d["y"] = 30 + effect * d["X3"] / 2 + rng.normal(0, 1.0, len(d))
    return d, space


def test_planted_effect_found():
    hits = 0
    for seed in range(40):
        d, space = _pb_frame(seed, effect=5.0)
        res = screening.screen(d, "y", space.symbols, ["X8", "X9", "X10", "X11"])
        hits += "X3" in res.significant
        assert res.effects["effect"].abs().idxmax() == "X3"
    assert hits >= 38


def test_null_false_positive_rate():
    # 7 factors tested at 5 % on pure noise: about 5 % of the factor tests come out significant
    flags = []
    for seed in range(150):
        d, space = _pb_frame(1000 + seed, effect=0.0)
        res = screening.screen(d, "y", space.symbols, ["X8", "X9", "X10", "X11"])
        flags += [f in res.significant for f in space.symbols]
    rate = np.mean(flags)
    assert 0.025 < rate < 0.08  # 1050 tests: binomial sd 0.7 %


def test_rejects_unbalanced_or_non_two_level():
    df = _filtration()
    with pytest.raises(AnalysisError, match="two-level"):
        screening.screen(df.assign(A=df["A"] * 0.5), "y", ["A", "B"])
    with pytest.raises(AnalysisError, match="orthogonal"):
        screening.screen(df.iloc[1:], "y", ["A", "B"])
    with pytest.raises(AnalysisError, match="not in the data"):
        screening.screen(df, "y", ["Q"])


def test_factor_at_one_level_is_refused_by_name():
    df = _filtration().iloc[::2]  # the runs with A at -1 only (A varies fastest)
    with pytest.raises(AnalysisError, match="A take one level only"):
        screening.screen(df, "y", ["A", "B", "C"], require_orthogonal=False)


@pytest.mark.parametrize("factors,dummies,msg", [
    (["A", "A", "B"], [], "listed twice"),
    (["A", "B"], ["C", "C"], "listed twice"),
    (["A", "y"], [], "also listed"),
    (["A", "B"], ["y"], "also listed"),
])
def test_a_column_named_twice_is_refused(factors, dummies, msg):
    df = _filtration()
    with pytest.raises(AnalysisError, match=msg):
        screening.screen(df, "y", factors, dummies)


def test_a_constant_response_is_refused():
    with pytest.raises(AnalysisError, match="every run"):
        screening.screen(_filtration().assign(y=3.0), "y", ["A", "B"])


def test_the_effects_of_an_orthogonal_design_are_exact():
    # y = 1 + x_A / 8 + x_B / 1024: sums of powers of two, exact in binary, so b and SS are too
    df = _filtration()
    df["y"] = 1 + df["A"] / 8 + df["B"] / 1024
    res = screening.screen(df, "y", ["A", "B", "C"])
    assert res.effects.loc["A", "coefficient"] == 0.125 and res.effects.loc["B", "coefficient"] == 1 / 1024
    assert res.effects.loc["C", "coefficient"] == 0.0
    assert res.anova.loc["A", "sum_sq"] == 16 * 0.125 ** 2
