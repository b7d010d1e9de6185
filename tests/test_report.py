"""The report's reading of an optimum."""

from soilstudy.desirability import Optimum
from soilstudy.report import on_edge


def test_on_edge_names_the_factors_on_the_cube_boundary():
    opt = Optimum(coded={"A": 1.0, "B": 0.26, "C": -0.995}, natural={"restitution": 0.54, "friction": 0.6, "rolling": 0.1},
                  predictions={}, d={}, D=0.9, region="cube", n_starts=1)
    assert on_edge(opt) == ["restitution", "rolling"]
    assert on_edge(opt, tol=1.0) == ["restitution"]
    assert on_edge(None) == []
    in_sphere = Optimum(coded={"A": 1.0, "B": 0.0}, natural={"restitution": 0.54, "friction": 0.6},
                        predictions={}, d={}, D=0.9, region="sphere r=1.41", n_starts=1)
    assert on_edge(in_sphere) == []  # coded 1.0 is inside a sphere of radius 1.41
