"""The study's shear test is chosen in its config: the split ring or the periodic cell."""

from pathlib import Path

import pytest
from conftest import ROOT, needs_yade

from soilstudy import study
from soilstudy.errors import ConfigError

TINY = ROOT / "tests" / "data" / "tiny_study.toml"


def _config(tmp_path: Path, line: str, overrides: str = "") -> Path:
    text = "\n".join(x for x in TINY.read_text().splitlines() if not x.startswith("shear_test"))  # the line's own
    text = text.replace("[study]\n", f"[study]\n{line}\n", 1)
    text = text.replace("../../data/measured", str(ROOT / "data" / "measured"))
    if overrides:  # in place of the tiny study's line for the same test
        key = overrides.split("=")[0].strip()
        text = "\n".join(x for x in text.splitlines() if not x.startswith(f"{key} ="))
        text = text.replace("[overrides]\n", f"[overrides]\n{overrides}\n", 1)
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


def test_the_ring_is_the_default_and_an_unknown_shear_test_is_refused(tmp_path):
    assert study.load_config(TINY).shear_test == "simple-shear"
    assert study.load_config(_config(tmp_path, "")).shear_test == "shear"  # without the line
    with pytest.raises(ConfigError, match="shear_test = 'ring' is not one of shear, simple-shear"):
        study.load_config(_config(tmp_path, 'shear_test = "ring"'))


@needs_yade
def test_a_study_on_the_periodic_cell_takes_its_friction_angle_and_cohesion_from_it(tmp_path):
    cfg = study.load_config(_config(tmp_path, 'shear_test = "simple-shear"',
                                    'simple-shear = { n_particles = 150, shear_strain = 0.1 }'))
    runner = study.Runner(cfg, tmp_path / "s")
    point = study.Point("p", {"friction_soil": 0.5, "rolling_soil": 0.1, "restitution_soil": 0.5}, 3)
    docs = runner.docs([point])
    assert [d["test"] for d in docs] == ["repose", "simple-shear"]
    assert docs[1]["geometry"]["n_particles"] == 150  # the config's overrides reach the periodic cell
    try:
        (res,) = runner.evaluate("surface", [point], tests=("simple-shear",))
    finally:
        runner.close()
    run = res.runs["simple-shear"]
    assert run.ok and run.params["test"] == "simple-shear"
    assert 10 < res.responses["friction_angle_deg"] < 50
    assert res.responses["cohesion_kPa"] == pytest.approx(res.responses["cohesion_kPa"])  # a number, not NaN
    assert not res.missing


def test_the_comparison_leans_on_the_factor_the_friction_angle_model_weighs_most():
    import numpy as np
    import pandas as pd

    from soilstudy import doe, rsm, shear_bias

    space = doe.FactorSpace((doe.Factor("friction_soil", "X2", 0.1, 0.5), doe.Factor("rolling_soil", "X3", 0.05, 0.2)))
    coded = pd.DataFrame([(a, b) for a in (-1.0, 0.0, 1.0) for b in (-1.0, 0.0, 1.0)], columns=["X2", "X3"])
    rng = np.random.default_rng(0)
    y = 28 + 1.0 * coded["X2"] + 4.0 * coded["X3"] + rng.normal(0, 0.1, len(coded))
    fit = rsm.fit(pd.concat([space.natural(coded), y.rename("phi")], axis=1), "phi", space, order="linear")
    assert shear_bias.leaning_factor(fit) == "X3"


@needs_yade
def test_the_ring_and_the_periodic_cell_run_on_the_same_parameters_and_seeds(tmp_path):
    from soilstudy import shear_bias

    cfg = study.load_config(_config(tmp_path, "", 'simple-shear = { n_particles = 150, shear_strain = 0.1 }'))
    runner = study.Runner(cfg, tmp_path / "s")
    contact = study._contact(cfg, {"friction_soil": 0.5})
    try:
        out = shear_bias.run(runner, [("optimum", contact)], [5, 6])
    finally:
        runner.close()
    runs = out["runs"]
    assert sorted(zip(runs["test"], runs["seed"], strict=True)) == [("shear", 5), ("shear", 6), ("simple-shear", 5),
                                                                     ("simple-shear", 6)]
    assert (runs["status"] == "ok").all() and runs["friction_angle_deg"].between(5, 60).all()
    for run in runs["run"]:  # each run's document has the same contact parameters
        doc = __import__("json").loads((tmp_path / "s" / run / "params.json").read_text())
        assert doc["contact"]["friction_soil"] == 0.5
    comp = out["comparison"].set_index("response").loc["friction_angle_deg"]
    assert comp["ring_n"] == comp["periodic_n"] == 2 and comp["ci_low"] < comp["difference"] < comp["ci_high"]
