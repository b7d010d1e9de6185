"""The critical-state stage: the cell at the optimum sheared on, and a critical state claimed only where
every load has stopped dilating."""

import json
import math

import numpy as np
import pandas as pd
import pytest
from conftest import config_text, needs_yade, tiny_runner

from soilstudy import critical_state, material, simulate, study
from soilstudy.errors import ConfigError


@pytest.mark.parametrize("raw, shear_test, msg", [
    ({}, "shear", "needs the periodic cell"),
    ({"seeds": 1}, "simple-shear", "at least 2"),
    ({"shear_strain": 0}, "simple-shear", "a positive number"),
    ({"shear_strain": True}, "simple-shear", "a positive number"),
    ({"shear_stran": 1.0}, "simple-shear", "did you mean .shear_strain"),
])
def test_bad_critical_state_settings_are_refused(raw, shear_test, msg):
    with pytest.raises(ConfigError, match=msg):
        critical_state.parse(raw, "study.toml", shear_test)


def test_a_study_on_the_ring_with_the_section_is_told_to_remove_it(tmp_path):
    text = config_text().replace('shear_test = "simple-shear"', 'shear_test = "shear"')
    (tmp_path / "study.toml").write_text(text + "\n[critical_state]\nseeds = 3\n")
    with pytest.raises(ConfigError, match="Remove the section or change the shear test"):
        study.load_config(tmp_path / "study.toml")


def test_a_strain_the_script_refuses_is_refused_before_any_run(tmp_path):
    (tmp_path / "study.toml").write_text(config_text() + "\n[critical_state]\nseeds = 3\nshear_strain = 3.0\n")
    with pytest.raises(ConfigError, match=r"\[critical_state\]: geometry.shear_strain = 3.0 is above"):
        study.load_config(tmp_path / "study.toml")


def _run(seed, dilatancies=None, reason=""):
    """A finished cell run whose loads (100, 200, ... kPa) peak at tau = 10 + 0.6 sigma and end at
    tau = 0.45 sigma with the given dilatancies, or a failed run (``dilatancies`` None)."""
    if dilatancies is None:
        return simulate.SimResult("failed", reason, {}, [], {"seed": seed}, 1.0)
    sig = [100.0 * (k + 1) for k in range(len(dilatancies))]
    loads = [{"normal_stress_kPa": s, "peak_stress_ratio": (10 + 0.6 * s) / s, "strain_at_peak": 0.1,
              "peak_found": True, "critical_stress_ratio": 0.45, "dilatancy_critical": d,
              "coordination_critical": 4.1} for s, d in zip(sig, dilatancies, strict=True)]
    m = {"normal_stress_kPa": sig, "peak_shear_stress_kPa": [10 + 0.6 * s for s in sig],
         "critical_shear_stress_kPa": [0.45 * s for s in sig], "loads": loads}
    return simulate.SimResult("ok", "", m, [], {"seed": seed}, 1.0, steps=1000, cpu_s=1.0)


def _stage(runs):
    loads, envs = critical_state.tables(runs, "/tmp")
    return critical_state.CriticalState(critical_state.CriticalConfig(), [s for s, _ in runs], loads, envs, 0.25)


def test_a_critical_state_is_claimed_only_where_every_run_finished_and_every_load_stopped_dilating():
    steady = _stage([(1, _run(1, [0.05, -0.03, 0.0])), (2, _run(2, [0.01, 0.0, 0.02]))])
    assert steady.reached and steady.steady == (6, 6) and steady.shortfall == ""
    # the envelopes are those of the planted loads: tan(phi) 0.6 and c 10 kPa at the peak, 0.45 and 0 after
    env = steady.envelopes.set_index("seed")
    assert env.loc[1, "friction_angle_deg"] == pytest.approx(math.degrees(math.atan(0.6)))
    assert env.loc[1, "cohesion_kPa"] == pytest.approx(10.0)
    assert env.loc[2, "critical_friction_angle_deg"] == pytest.approx(math.degrees(math.atan(0.45)))
    assert "is the soil's critical state" in "\n".join(critical_state.lines(steady))
    assert critical_state.answer_line(steady).endswith(f"φ = {math.degrees(math.atan(0.45)):.1f} ± 0.0°, "
                                                       "c = 0.0 kPa on 2 seeds.")
    # one load still contracting is enough to withhold the claim
    contracting = _stage([(1, _run(1, [0.05, -0.08, 0.0])), (2, _run(2, [0.01, 0.0, 0.02]))])
    assert not contracting.reached and contracting.steady == (5, 6)
    assert "**1 of 6 loads still dilate or contract**" in "\n".join(critical_state.lines(contracting))
    assert "but not a critical state: 1 of 6 loads still dilate" in critical_state.answer_line(contracting)
    # a failed run keeps its row and its reason, and leaves too few seeds to claim anything
    failed = _stage([(1, _run(1, [0.05, -0.03, 0.0])), (2, _run(2, [0.01, 0.0, 0.02])), (3, _run(3, reason="jammed"))])
    assert not failed.reached and failed.shortfall == "only 2 of 3 runs finished"
    row = failed.envelopes.set_index("seed").loc[3]
    assert row["status"] == "failed" and row["reason"] == "jammed" and np.isnan(row["steps"])
    assert "- Failed: seed 3, jammed" in critical_state.lines(failed)
    assert not _stage([(1, _run(1, [0.0, 0.0, 0.0]))]).reached  # one seed: no scatter, no claim
    two = _stage([(1, _run(1, [0.0, 0.0])), (2, _run(2, [0.0, 0.0]))])  # two loads: no envelope, the loads kept
    assert two.envelopes["reason"].str.startswith("no envelope").all() and len(two.loads) == 4
    assert two.shortfall == "only 0 of 2 runs gave an envelope"
    none = _stage([(1, _run(1, reason="timeout")), (2, _run(2, reason="timeout"))])
    assert none.shortfall == "no run finished" and "**No run finished** (2 runs)" in "\n".join(critical_state.lines(none))
    assert json.dumps(none.to_dict(), allow_nan=False)
    assert critical_state.answer_line(none).endswith("none measured (no run finished).")


@needs_yade
def test_the_stage_shears_the_cell_on_and_reads_its_own_runs(tmp_path):
    # the smoke cell as the tiny study runs it (100 grains, sheared to 0.05), sheared by the stage to 0.08
    cfg, runner = tiny_runner(tmp_path)
    contact = study._contact(cfg, {"friction_soil": 0.5})
    try:
        out = critical_state.run(runner, contact, critical_state.CriticalConfig(seeds=2, shear_strain=0.08), [7, 8])
    finally:
        runner.close()
    env = out.envelopes.set_index("seed")
    assert (env["status"] == "ok").all(), env[["status", "reason"]]
    assert out.calibration_strain == 0.05  # the tiny study's own, which the stage's 0.08 replaced
    warned = 0
    for seed in (7, 8):
        folder = runner.folder / env.loc[seed, "run"]
        doc = json.loads((folder / "params.json").read_text())
        assert doc["seed"] == seed and doc["geometry"]["shear_strain"] == 0.08
        rj = json.loads((folder / "result.json").read_text())
        m = rj["metrics"]
        series = pd.read_csv(folder / "result.load100.csv")
        assert series["shear_strain"].max() == pytest.approx(0.08, abs=0.005)  # sheared to 0.08, not 0.05
        # the envelopes are those of the run's own peaks and critical stresses, fitted here by least squares
        for col, key in (("friction_angle_deg", "peak_shear_stress_kPa"),
                         ("critical_friction_angle_deg", "critical_shear_stress_kPa")):
            slope = np.polyfit(m["normal_stress_kPa"], m[key], 1)[0]
            assert env.loc[seed, col] == pytest.approx(math.degrees(math.atan(slope)), abs=1e-7)
        rows = out.loads[out.loads["seed"] == seed]
        assert list(rows["dilatancy_critical"]) == [ld["dilatancy_critical"] for ld in m["loads"]]
        warned += sum("no critical state" in w for w in rj["warnings"])
    # the stage's verdict agrees with the script's own flag, load by load; at 0.08 the cell still dilates
    k, n = out.steady
    assert n == 6 and n - k == warned and not out.reached
    text = "\n".join(critical_state.lines(out))
    assert f"**{n - k} of {n} loads still dilate or contract**" in text and "0.08 instead of the calibration's 0.05" in text
    summary = {"critical_state": out.to_dict()}
    assert json.dumps(summary, allow_nan=False)
    card = material.critical_state(summary)
    assert card["friction_angle_deg"][0] == pytest.approx(env["critical_friction_angle_deg"].mean())
    assert card["reached"] is False and card["steady_loads"] == [k, n]
