import numpy as np
import pytest

from soilstudy import doe
from soilstudy.errors import ConfigError


@pytest.fixture
def space(root):
    return doe.load_factor_space(root / "study.toml")


def test_factor_space_is_table_2_but_the_surface_energy(space, root):
    import pandas as pd

    from soilstudy.paper import paper_space

    t2 = pd.read_csv(root / "data/paper/table2_ranges.csv")
    printed = paper_space()
    for _, row in t2.iterrows():
        assert (printed[row["symbol"]].low, printed[row["symbol"]].high) == (row["low"], row["high"])
        f = space[row["symbol"]]
        if row["symbol"] == "X4":  # study.toml says why: 5-20 J/m2 glues coarse grains into a lump
            assert (f.low, f.high) == (0.0, 1.0)
        else:
            assert (f.low, f.high) == (row["low"], row["high"])


def test_plackett_burman_12_runs(space):
    d = doe.plackett_burman(space, seed=1)
    coded = d[[f"X{i}" for i in range(1, 12)]].to_numpy()
    assert coded.shape == (12, 11)
    assert np.allclose(coded.T @ coded, 12 * np.eye(11))
    assert set(d["run_order"]) == set(range(1, 13))
    assert d.loc[d["X2"] == 1, "friction_soil"].eq(0.90).all()
    assert d.loc[d["X2"] == -1, "friction_soil"].eq(0.20).all()
    # seeded: same seed, same order; another seed, another order
    assert doe.plackett_burman(space, seed=1)["run_order"].tolist() == d["run_order"].tolist()
    assert doe.plackett_burman(space, seed=2)["run_order"].tolist() != d["run_order"].tolist()


def test_box_behnken_17_runs(space):
    sub = space.subset(["X1", "X2", "X3"])
    d = doe.box_behnken(sub, center=5)
    assert len(d) == 17
    centre = (d[["X1", "X2", "X3"]] == 0).all(axis=1)
    assert centre.sum() == 5
    # every edge run has exactly one factor at 0
    assert ((d.loc[~centre, ["X1", "X2", "X3"]] == 0).sum(axis=1) == 1).all()
    assert d["restitution_soil"].min() == 0.15 and d["restitution_soil"].max() == 0.75


def test_central_composite(space):
    d = doe.central_composite(space.subset(["X1", "X2"]), center=(2, 2), alpha="rotatable")
    assert len(d) == 4 + 4 + 4
    assert np.isclose(d["X1"].abs().max(), np.sqrt(2))


def test_steepest_path_rule(space):
    path = doe.steepest_path({"X1": 2.0, "X2": 4.0, "X3": -1.0}, space, step=0.5, n_steps=3)
    assert path["X2"].tolist() == [0, 0.5, 1.0, 1.5]
    assert path["X1"].tolist() == [0, 0.25, 0.5, 0.75]
    assert path["X3"].tolist() == pytest.approx([0, -0.125, -0.25, -0.375])
    assert path.loc[2, "friction_soil"] == pytest.approx(0.55 + 1.0 * 0.35)
    down = doe.steepest_path({"X1": 2.0, "X2": 4.0}, space, direction="descent", n_steps=10,
                             limits={"friction_soil": (0.0, 2.0)})
    assert down["friction_soil"].min() >= 0  # stops before friction goes negative
    assert len(down) < 11


@pytest.mark.parametrize("body,msg", [
    ("[factors.a]\nsymbol='X1'\nlow=1\nhigh=0\n", "must be below"),
    ("[factors.a]\nsymbol='X1'\nlow=0\nhigh=1\ncolour='red'\n", "unknown key"),
    ("[factors.a]\nsymbol='X1'\nhigh=1\n", "'low' is missing"),
    ("[factors.a]\nsymbol='X1'\nlow='x'\nhigh=1\n", "not a number"),
    ("[factors.a]\nsymbol='X1'\nlow=0\nhigh=1\n[factors.b]\nsymbol='X1'\nlow=0\nhigh=1\n", "used twice"),
    ("title = 'no factors'\n", "missing or empty"),
    ("[factors\n", "not valid TOML"),
])
def test_bad_config(tmp_path, body, msg):
    p = tmp_path / "study.toml"
    p.write_text(body)
    with pytest.raises(ConfigError, match=msg):
        doe.load_factor_space(p)
