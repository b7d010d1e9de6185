"""The extended soil's joint calibration stage (soilstudy/joint_calibration.py): its design reuses the
extension's runs, its analysis decodes the planted soil, and on real runs it finds the point whose
responses it was asked for and confirms it on the same seeds."""

import json

import numpy as np
import pandas as pd
import pytest
from conftest import config_text, needs_yade

from soilstudy import extension, joint_calibration, study
from soilstudy.errors import ConfigError
from soilstudy.jsonio import jsonable

JC = joint_calibration.JointConfig((0.5, 0.75, 1.0), (5e5, 7e5, 9e5))


def _planted(rng, mu0=0.2, seeds=(1, 2, 3, 4, 5), curved=0.0):
    """Runs whose phi rises with the soil friction and falls with sigma_b, whose c rises with both, each
    seed with an offset of its own, and (``curved``) a square in the strength added to c."""
    rows = []
    for seed in seeds:
        u_phi, u_c = rng.normal(0, 0.8), rng.normal(0, 3.0)
        for s in JC.friction_scales:
            for b in JC.bond_strengths_Pa:
                mu, x = mu0 * s, (b - 7e5) / 2e5
                rows.append({"seed": seed, "friction_soil": mu, "bond_strength_Pa": b, "missing": "",
                             "specimen_hash": f"packing {seed}", "attempts": 1,
                             "friction_angle_deg": 20 + 60 * mu - 1.5 * x + u_phi + rng.normal(0, 0.4),
                             "cohesion_kPa": 30 + 20 * mu + 14 * x + curved * x**2 + u_c + rng.normal(0, 1.5)})
    return pd.DataFrame(rows)


CODERS = {"friction_soil": (0.15, 0.05), "bond_strength_Pa": (7e5, 2e5)}


def test_the_analysis_finds_the_planted_soil_in_natural_units_and_sees_a_planted_curvature():
    rng = np.random.default_rng(3)
    # the targets: the planted lines at mu = 0.13, sigma_b = 7.6e5 Pa (phi 27.35 deg, c 36.8 kPa)
    mu, x = 0.13, 0.3
    targets = {"friction_angle_deg": (20 + 60 * mu - 1.5 * x, 0.2), "cohesion_kPa": (30 + 20 * mu + 14 * x, 1.1)}
    res = joint_calibration.analyse(_planted(rng), CODERS, targets, [1, 2, 3, 4, 5], JC, rng=1)
    assert res.failed is None and res.inside
    lo, hi = res.interval["friction_soil"]
    assert lo < mu < hi and hi - lo < 0.05 and res.point["friction_soil"] == pytest.approx(mu, abs=0.015)
    lo, hi = res.interval["bond_strength_Pa"]
    assert lo < 7.6e5 < hi and res.point["bond_strength_Pa"] == pytest.approx(7.6e5, rel=0.05)
    assert res.curvature["cohesion_kPa"] > 0.01  # the planted lines are lines
    curved = joint_calibration.analyse(_planted(rng, curved=6.0), CODERS, targets, [1, 2, 3, 4, 5], JC, rng=1)
    assert curved.curvature["cohesion_kPa"] < 1e-3 and curved.curvature["friction_angle_deg"] > 0.01


def test_a_factorial_with_its_centre_tests_its_one_square_and_sees_a_planted_curvature():
    """A 2^2 design and its centre: the two squares are one column (1 at the corners, 0 at the centre),
    so the test keeps the interaction and one square, and finds a curvature planted at the centre."""
    rng = np.random.default_rng(11)
    corners = [(-1, -1), (-1, 1), (1, -1), (1, 1), (0, 0)]

    def runs(bump):
        rows = []
        for seed in range(1, 6):
            u = rng.normal(0, 2.0)
            for a, b in corners:
                c = 30 + 3 * a + 10 * b + u + rng.normal(0, 1.0) + (bump if (a, b) == (0, 0) else 0.0)
                rows.append({"seed": seed, "x_friction": float(a), "x_strength": float(b), "cohesion_kPa": c})
        return pd.DataFrame(rows)

    flat, curved = joint_calibration.curvature_p(runs(0.0), "cohesion_kPa"), \
        joint_calibration.curvature_p(runs(-8.0), "cohesion_kPa")
    assert flat is not None and flat > 0.01
    assert curved is not None and curved < 1e-3
    two_by_two = runs(0.0)
    two_by_two = two_by_two[(two_by_two["x_friction"] != 0)]  # no centre: the interaction alone
    assert joint_calibration.curvature_p(two_by_two, "cohesion_kPa") is not None


def test_a_point_retried_on_another_seed_is_another_specimen_and_left_out():
    rng = np.random.default_rng(5)
    runs = _planted(rng)
    targets = {"friction_angle_deg": (28.13, 0.2), "cohesion_kPa": (32.31, 1.1)}
    base = joint_calibration.analyse(runs, CODERS, targets, [1, 2, 3, 4, 5], JC, rng=1)
    retried = runs.copy()
    retried.loc[0, ["attempts", "specimen_hash", "cohesion_kPa"]] = [2, "the retry's packing", 500.0]
    res = joint_calibration.analyse(retried, CODERS, targets, [1, 2, 3, 4, 5], JC, rng=1)
    # the retry's response (an outlier here) does not move the surfaces more than dropping one run does
    assert res.point["bond_strength_Pa"] == pytest.approx(base.point["bond_strength_Pa"], rel=0.03)
    assert joint_calibration.one_specimen_per_seed(retried) is True  # its packing is not held against the seed
    assert joint_calibration.one_specimen_per_seed(runs.assign(specimen_hash=None)) is None  # the ring has none
    runs.loc[1, "specimen_hash"] = "another"
    assert joint_calibration.one_specimen_per_seed(runs) is False


def test_a_target_the_design_cannot_reach_is_reported_not_run():
    rng = np.random.default_rng(4)
    # a friction angle of 5 deg needs a negative soil friction on the planted lines
    res = joint_calibration.analyse(_planted(rng), CODERS, {"friction_angle_deg": (5.0, 0.2),
                                                           "cohesion_kPa": (32.31, 1.1)}, [1, 2, 3, 4, 5], JC)
    assert "friction_soil would be negative" in res.failed and not res.inside
    text = "\n".join(joint_calibration.lines(res))
    assert "**No joint calibration**" in text and "friction_soil would be negative" in text
    assert "none (the calibrated friction_soil" in joint_calibration.answer_line(res)


def test_the_design_at_the_optimums_friction_is_the_extensions_own_runs(tmp_path):
    (tmp_path / "cfg.toml").write_text(config_text())
    cfg = study.load_config(tmp_path / "cfg.toml")
    runner = study.Runner(cfg, tmp_path / "s")
    contact, seeds = study._contact(cfg, {}), [41, 42]
    ext = extension.ExtensionConfig([5e5, 9e5], 2, 0.2, True, True)
    ext_docs = runner.docs(extension.shear_points(ext, contact, seeds), (cfg.shear_test,))
    docs = runner.docs(joint_calibration.design(JC, contact, seeds, 0.2), (cfg.shear_test,))
    assert len(docs) == 18
    shared = [d for d in docs if d in ext_docs]
    # the strengths the two share, at the optimum's friction, on both seeds; nothing else
    assert len(shared) == 4 and {d["contact"]["friction_soil"] for d in shared} == {contact["friction_soil"]}
    # bonds made under load: the same design, every document with its activation section, none of them shared
    under = joint_calibration.JointConfig(JC.friction_scales, JC.bond_strengths_Pa, 1e5)
    adocs = runner.docs(joint_calibration.design(under, contact, seeds, 0.2), (cfg.shear_test,))
    assert all(d["activation"] == {"stress_Pa": 1e5, "period_steps": 20} for d in adocs)
    assert [{k: v for k, v in d.items() if k != "activation"} for d in adocs] == docs
    assert not {runner._run_dir(d) for d in adocs} & {runner._run_dir(d) for d in docs}
    runner.close()


def test_the_activated_joint_section_is_read_and_reported_as_its_own():
    cfg = joint_calibration.parse({"friction_scales": [0.5, 1.0], "bond_strengths_Pa": [5e5, 1e6],
                                   "activated": {"stress_Pa": 1e5, "friction_scales": [0.65, 0.85],
                                                 "bond_strengths_Pa": [4e5, 6e5]}}, "cfg")
    assert cfg.activation_Pa is None and cfg.activated.activation_Pa == 1e5
    assert cfg.activated.friction_scales == (0.65, 0.85) and cfg.activated.bond_strengths_Pa == (4e5, 6e5)
    assert cfg.activated.pour_max_sim_time_s is None  # the study's limit
    longer = joint_calibration.parse({"friction_scales": [0.5, 1.0], "bond_strengths_Pa": [5e5, 1e6], "activated": {
        "stress_Pa": 1e5, "friction_scales": [0.65, 0.85], "bond_strengths_Pa": [4e5, 6e5], "pour_max_sim_time_s": 8}},
        "cfg")
    assert longer.activated.pour_max_sim_time_s == 8.0
    rng = np.random.default_rng(3)
    targets = {"friction_angle_deg": (28.0, 0.3), "cohesion_kPa": (30.0, 1.0)}
    res = joint_calibration.analyse(_planted(rng), CODERS, targets, [1, 2, 3, 4, 5],
                                    joint_calibration.JointConfig(JC.friction_scales, JC.bond_strengths_Pa, 1e5), rng=1)
    text = "\n".join(joint_calibration.lines(res))
    assert text.startswith("### Bonds made under load (σ_a = 1e+05 Pa)") and "joint_activated_runs.csv" in text
    assert joint_calibration.answer_line(res).startswith("**The same with bonds made under load** (σ_a = 1e+05 Pa")


@pytest.mark.parametrize("text, message", [
    ("friction_scales = [1.0]\nbond_strengths_Pa = [5e5, 1e6]", "friction_scales must list at least two"),
    ("friction_scales = [1.0, 0.5]\nbond_strengths_Pa = [5e5, 1e6]", "ascending"),
    ("friction_scales = [0.5, 1.0]\nbond_strength_Pa = [5e5, 1e6]", "[joint] must be a table of"),
    ("friction_scales = [0.5, 1.0]\nbond_strengths_Pa = [5e5, 1e6]\n"
     "activated = { stress_Pa = -1, friction_scales = [0.5, 1.0], bond_strengths_Pa = [5e5, 1e6] }",
     "activated.stress_Pa must be a stress >= 0"),
    ("friction_scales = [0.5, 1.0]\nbond_strengths_Pa = [5e5, 1e6]\n"
     "activated = { stress_Pa = 1e5, friction_scales = [0.5, 1.0] }", "activated must be a table of"),
    ("friction_scales = [0.5, 1.0]\nbond_strengths_Pa = [5e5, 1e6]\n"
     "activated = { stress_Pa = 1e5, friction_scales = [1.0], bond_strengths_Pa = [5e5, 1e6] }",
     "friction_scales must list at least two"),
    ("friction_scales = [0.5, 1.0]\nbond_strengths_Pa = [5e5, 1e6]\n"
     "activated = { stress_Pa = 1e5, friction_scales = [0.5, 1.0], bond_strengths_Pa = [5e5, 1e6], "
     "pour_max_sim_time_s = 0 }", "pour_max_sim_time_s must be a time in s"),
])
def test_a_bad_joint_section_names_what_to_fix(tmp_path, text, message):
    (tmp_path / "cfg.toml").write_text(config_text() + "\n[joint]\n" + text + "\n")
    with pytest.raises(ConfigError, match=message.replace("[", r"\[")):
        study.load_config(tmp_path / "cfg.toml")


def test_a_joint_section_needs_the_extension(tmp_path):
    text = config_text()
    text = text[:text.index("[extension]")] + "[joint]\nfriction_scales = [0.5, 1.0]\nbond_strengths_Pa = [5e5, 1e6]\n"
    (tmp_path / "cfg.toml").write_text(text)
    with pytest.raises(ConfigError, match="add an \\[extension\\] section"):
        study.load_config(tmp_path / "cfg.toml")


@needs_yade
def test_on_real_runs_the_stage_finds_the_design_centre_when_asked_for_its_mean_and_confirms_it(tmp_path):
    # a balanced 2 x 2 design: each seed's linear surface passes through the seed's mean at the centre,
    # so targets at the design's grand mean put the calibrated point at the centre whatever the runs
    # gave; the confirmation then runs that soil on the same seeds
    (tmp_path / "cfg.toml").write_text(config_text())
    cfg = study.load_config(tmp_path / "cfg.toml")
    runner = study.Runner(cfg, tmp_path / "s")
    contact, seeds = study._contact(cfg, {}), [501, 502, 503]
    jc = joint_calibration.JointConfig((0.5, 1.0), (5e5, 1e6))
    done = runner.evaluate("design", joint_calibration.design(jc, contact, seeds, 0.2), tests=(cfg.shear_test,))
    runs = joint_calibration.table(done)
    assert len(runs) == 12 and not runs[list(joint_calibration.RESPONSES)].isna().any().any(), runs["missing"]
    targets = {r: t for r, t in cfg.targets.items()}
    for r in joint_calibration.RESPONSES:
        targets[r] = type(cfg.targets[r])(r, float(runs[r].mean()), 0.5, (0, 0), "", 1, "the design's mean")
    executed = runner.executed
    res = joint_calibration.run(jc, runner, contact, seeds, 0.2, targets, cfg.shear_test)
    assert runner.executed == executed + 3  # the design found stored, the confirmation run on each seed
    assert res.failed is None and res.inside
    assert res.point["friction_soil"] == pytest.approx(0.75 * contact["friction_soil"], rel=1e-6)
    assert res.point["bond_strength_Pa"] == pytest.approx(7.5e5, rel=1e-6)
    assert list(res.confirmation["seed"]) == seeds
    assert res.confirmation["bond_strength_Pa"].tolist() == pytest.approx([7.5e5] * 3)
    conf = res.confirmed()
    for r in joint_calibration.RESPONSES:
        assert conf[r]["n"] == 3 and conf[r]["mean"] == pytest.approx(res.confirmation[r].mean())
    d = json.loads(json.dumps(jsonable(res.to_dict())))
    assert d["runs"] == 12 and d["point"]["bond_strength_Pa"] == pytest.approx(7.5e5)
    text = "\n".join(joint_calibration.lines(res))
    assert d["same_specimens"] and "every run of a seed on the same prepared packing" in text
    res.confirmation.loc[0, "specimen_hash"] = "another"
    assert not joint_calibration.one_specimen_per_seed(res.runs, res.confirmation)
    assert "sigma_b **7.5e+05 Pa**" in text and "inside the design" in text and "(3 seeds)" in text
    runner.close()
