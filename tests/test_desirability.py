import numpy as np
import pandas as pd
import pytest

from soilstudy import desirability as ds
from soilstudy.errors import AnalysisError


def test_d_functions_by_hand():
    g = ds.Goal("y", "maximize", 10, 20)
    assert g.d([5, 10, 15, 20, 25]).tolist() == [0, 0, 0.5, 1, 1]
    g = ds.Goal("y", "maximize", 10, 20, weight=2)
    assert g.d(15) == pytest.approx(0.25)
    g = ds.Goal("y", "minimize", 10, 20)
    assert g.d([10, 12.5, 20]).tolist() == [1, 0.75, 0]
    g = ds.Goal("y", "target", 20, 40, target=30)
    assert g.d([15, 20, 25, 30, 35, 40, 45]).tolist() == [0, 0, 0.5, 1, 0.5, 0, 0]
    g = ds.Goal("y", "target", 20, 40, target=30, weight=2, weight_upper=0.5)
    assert g.d(25) == pytest.approx(0.25)
    assert g.d(35) == pytest.approx(np.sqrt(0.5))


def test_overall_weighted_geometric_mean():
    # (0.5^1 * 0.8^3)^(1/4)
    assert ds.overall([[0.5], [0.8]], [1, 3])[0] == pytest.approx((0.5 * 0.8 ** 3) ** 0.25)
    assert ds.overall([[0.0], [1.0]])[0] == 0


def test_paper_index_eq8_by_hand():
    df = pd.DataFrame({"a": [1.0, 2.0, 3.0], "b": [10.0, 30.0, 20.0]})
    # d_a = 0, .5, 1; d_b = 0, 1, .5; Y = sqrt(d_a d_b)
    assert ds.paper_index(df, ["a", "b"]).tolist() == pytest.approx([0, np.sqrt(0.5), np.sqrt(0.5)])


def test_optimizer_finds_known_target_in_cube_and_sphere():
    # y1 = 10 + 3 x1, y2 = 5 - 2 x2 + x1 x2: target y1 = 11.5 (x1 = 0.5), y2 = 6 -> x2 = -1/1.5
    models = {"y1": lambda x: 10 + 3 * x[:, 0], "y2": lambda x: 5 - 2 * x[:, 1] + x[:, 0] * x[:, 1]}
    goals = [ds.Goal("y1", "target", 7, 13, 11.5), ds.Goal("y2", "target", 2, 8, 6)]
    opt = ds.optimize_desirability(models, goals, ["x1", "x2"], lambda x: {"x1": x[0], "x2": x[1]})
    assert opt.D == pytest.approx(1, abs=1e-6)
    assert opt.coded["x1"] == pytest.approx(0.5, abs=1e-3)
    assert opt.coded["x2"] == pytest.approx(-1 / 1.5, abs=1e-3)
    # a target outside the sphere of radius 0.5: the optimum sits on the sphere
    goals = [ds.Goal("y1", "maximize", 7, 13)]
    opt = ds.optimize_desirability(models, goals, ["x1", "x2"], lambda x: {"x1": x[0], "x2": x[1]},
                                   region="sphere", radius=0.5)
    assert np.hypot(opt.coded["x1"], opt.coded["x2"]) == pytest.approx(0.5, abs=1e-6)
    assert opt.coded["x1"] == pytest.approx(0.5, abs=1e-3)


@pytest.mark.parametrize("text,msg", [
    ("Y=target:30:20:40", "strictly between"),
    ("Y=max:5:1", "below"),
    ("Y=huge:1:2", "unknown kind"),
    ("Y", "write COL="),
    ("Y=target:1:2", "LOW:TARGET:HIGH"),
])
def test_bad_goals(text, msg):
    with pytest.raises(AnalysisError, match=msg):
        ds.parse_goal(text)


def test_the_goal_set_pins_the_factors_the_goals_see_and_leaves_the_others_open():
    # y1 sees only A, y2 only B; C is in neither, so two target goals at 0 leave C free over the cube
    models = {"y1": lambda x: 10 * x[:, 0], "y2": lambda x: 10 * x[:, 1], "y3": lambda x: 5 + x[:, 2]}
    goals = [ds.Goal("y1", "target", -10, 10, target=0), ds.Goal("y2", "target", -10, 10, target=0)]
    gs = ds.goal_set(models, goals, ["A", "B", "C"], lambda x: {"a": 2 * x[0], "b": x[1], "c": x[2]})
    # d >= 0.95 is |y| <= 0.5: |A|, |B| <= 0.05 (0.25 % of the cube's 16384 points: about 41)
    assert 20 < len(gs) < 80
    assert gs["A_coded"].abs().max() <= 0.05 and gs["B_coded"].abs().max() <= 0.05
    assert gs["C_coded"].min() < -0.8 and gs["C_coded"].max() > 0.8
    assert np.allclose(gs["a"], 2 * gs["A_coded"]) and np.allclose(gs["y3"], 5 + gs["C_coded"])  # every model's prediction
    assert len(ds.goal_set(models, goals + [ds.Goal("y3", "target", 4, 8, target=7.9)], ["A", "B", "C"],
                           lambda x: {"a": x[0], "b": x[1], "c": x[2]})) == 0  # y3 <= 6 in the cube: none


def _linear():
    # y1 = 10 + 3 x1 spans 7 to 13 over the cube
    return {"y1": lambda x: 10 + 3 * x[:, 0]}


def test_the_reach_of_each_model_over_the_region():
    opt = ds.optimize_desirability(_linear(), [ds.Goal("y1", "maximize", 7, 13)], ["x1", "x2"],
                                   lambda x: {"x1": x[0], "x2": x[1]})
    assert opt.reach["y1"] == pytest.approx((7, 13), abs=1e-6)
    assert opt.warnings == () and opt.unreachable == ()
    opt = ds.optimize_desirability(_linear(), [ds.Goal("y1", "maximize", 7, 13)], ["x1", "x2"],
                                   lambda x: {"x1": x[0], "x2": x[1]}, region="sphere", radius=0.5)
    assert opt.reach["y1"] == pytest.approx((8.5, 11.5), abs=1e-5)  # SLSQP's tolerance


@pytest.mark.parametrize("goal,unreachable,phrase", [
    (ds.Goal("y1", "maximize", 14, 20), True, "out of reach"),
    (ds.Goal("y1", "minimize", 1, 6.5), True, "out of reach"),
    (ds.Goal("y1", "target", 12, 20, target=15), False, "target 15"),
])
def test_a_goal_out_of_reach_is_named(goal, unreachable, phrase):
    opt = ds.optimize_desirability(_linear(), [goal], ["x1", "x2"], lambda x: {"x1": x[0], "x2": x[1]})
    assert (opt.unreachable == ("y1",)) is unreachable
    assert (opt.D == 0) is unreachable
    assert len(opt.warnings) == 1 and phrase in opt.warnings[0]
    if not unreachable:  # the target lies beyond 13: the optimum is the edge x1 = 1
        assert opt.coded["x1"] == pytest.approx(1, abs=1e-6)


def test_the_polish_reaches_a_target_to_its_tolerance():
    # D has a kink at the target: y1 = 11.5 at x1 = 0.5
    goals = [ds.Goal("y1", "target", 7, 13, 11.5)]
    opt = ds.optimize_desirability(_linear(), goals, ["x1", "x2"], lambda x: {"x1": x[0], "x2": x[1]}, tol=1e-12)
    assert opt.coded["x1"] == pytest.approx(0.5, abs=1e-9)
