"""The convergence stage: each test again with a stiffer modulus and smaller grains, against its scatter."""

import json
import math

import numpy as np
import pandas as pd
import pytest
from conftest import needs_yade, tiny_runner

from soilstudy import convergence, study
from soilstudy.errors import ConfigError

TESTS = ("repose", "shear", "simple-shear", "ridge")


def _planted(change: float, scatter: float, seed_sd: float = 0.5) -> pd.DataFrame:
    """Three seeds of a baseline and a stiffer variant that moves every seed by ``change`` (+- ``scatter``)."""
    rng = np.random.default_rng(1)
    base = 30 + rng.normal(0, seed_sd, 3)
    rows = [{"test": "repose", "variant": "baseline", "seed": s, "G_Pa": 1e6, "d50_m": 0.005, "steps": 100,
             "cpu_s": 10.0, "repose_angle_deg": b} for s, b in zip((1, 2, 3), base, strict=True)]
    rows += [{"test": "repose", "variant": "10 G", "seed": s, "G_Pa": 1e7, "d50_m": 0.005, "steps": 316,
              "cpu_s": 31.0, "repose_angle_deg": b + change + e}
             for s, b, e in zip((1, 2, 3), base, rng.normal(0, scatter, 3), strict=True)]
    return pd.DataFrame(rows), base


def test_a_change_larger_than_the_seed_scatter_is_not_converged_and_a_small_one_is():
    runs, base = _planted(change=2.0, scatter=0.05)
    row = convergence.compare(runs).set_index("variant").loc["10 G"]
    assert row["seed_sd"] == pytest.approx(np.std(base, ddof=1))
    assert row["change"] == pytest.approx(2.0, abs=0.1)
    assert not row["converged"]
    assert row["change_ci_low"] > 1.5  # paired by seed: the seeds' own scatter cancels
    runs, _ = _planted(change=0.1, scatter=0.05)
    row = convergence.compare(runs).set_index("variant").loc["10 G"]
    assert row["converged"] and row["change"] == pytest.approx(0.1, abs=0.1)


def test_a_variant_without_two_paired_seeds_gets_no_verdict_and_says_so():
    runs, _ = _planted(change=10.0, scatter=0.05)
    runs.loc[(runs["variant"] == "10 G") & (runs["seed"] > 1), "repose_angle_deg"] = np.nan  # two runs failed
    table = convergence.compare(runs)
    row = table.set_index("variant").loc["10 G"]
    assert row["paired"] == 1 and pd.isna(row["converged"])
    assert row["change"] == pytest.approx(10.0, abs=0.2)  # the one seed's own difference, not a mean of others
    (note,) = convergence.verdicts(table)
    assert "no verdict" in note and "1 seed(s) where both ran" in note
    runs.loc[runs["variant"] == "10 G", "repose_angle_deg"] = np.nan  # every run of the variant failed
    (note,) = convergence.verdicts(convergence.compare(runs))
    assert "no verdict (0 seed(s)" in note


@pytest.mark.parametrize("raw, msg", [
    ({"seeds": 1}, "at least 2"),
    ({"modulus_factor": 0.5}, "above 1"),
    ({"grain_scale": 0}, "above 0"),
    ({"rate_factor": 1.0}, "between 0 and 1"),
    ({"rate_factor": True}, "between 0 and 1"),
    ({"tests": ["funnel"]}, "each one of"),
    ({"colour": 1}, "unknown key"),
])
def test_bad_convergence_settings_are_refused(raw, msg):
    with pytest.raises(ConfigError, match=msg):
        convergence.parse(raw, "study.toml", TESTS)


@needs_yade
def test_the_variants_run_stiffer_finer_and_slower_on_the_same_seeds(tmp_path):
    # the smoke cell as the tiny study runs it: 100 grains to a shear strain of 0.05
    cfg, runner = tiny_runner(tmp_path)
    conv_cfg = convergence.parse({"seeds": 2, "tests": ["simple-shear"], "rate_factor": 0.5}, "test", TESTS)
    try:
        out = convergence.run(runner, study._contact(cfg, {"friction_soil": 0.5}), conv_cfg, [7, 8])
    finally:
        runner.close()
    runs = out.runs
    assert (runs["status"] == "ok").all(), runs[["test", "variant", "status"]]
    by = {(r.variant, r.seed): r for r in runs.itertuples()}
    assert set(by) == {(v, s) for v in ("baseline", "10 G", "0.7 d", "0.5 I") for s in (7, 8)}

    def metrics(row):
        return json.loads((runner.folder / row.run / "result.json").read_text())["metrics"]

    for seed in (7, 8):
        base, stiff, fine, slow = (metrics(by[(v, seed)]) for v in ("baseline", "10 G", "0.7 d", "0.5 I"))
        assert by[("10 G", seed)].G_Pa == pytest.approx(10 * by[("baseline", seed)].G_Pa)
        # the stiffer run really ran stiffer: its time step is sqrt(10) times shorter
        assert base["timestep_s"] / stiff["timestep_s"] == pytest.approx(math.sqrt(10), rel=0.02)
        # and the finer one on grains 0.7 times the size: the same number of grains in a cell 0.7 times as wide
        assert fine["particles"] == base["particles"]
        assert fine["cell_size_m"] == pytest.approx(0.7 * base["cell_size_m"], rel=0.05)
        # and the slower one on the same specimen, at half the strain rate and inertial number of each load
        assert slow["specimen_hash"] == base["specimen_hash"]
        for b, sl in zip(base["loads"], slow["loads"], strict=True):
            assert sl["shear_rate_1_s"] == pytest.approx(0.5 * b["shear_rate_1_s"], rel=1e-9)
            assert sl["inertial_number"] == pytest.approx(0.5 * b["inertial_number"], rel=0.1)
    # the table's means are those of the runs' own peaks, fitted here by least squares
    t = out.table.set_index(["variant", "response"])
    for v in ("baseline", "10 G", "0.7 d", "0.5 I"):
        phis = []
        for s in (7, 8):
            m = metrics(by[(v, s)])
            slope = np.polyfit(m["normal_stress_kPa"], m["peak_shear_stress_kPa"], 1)[0]
            phis.append(math.degrees(math.atan(slope)))
        # (to the 10 digits mohr_coulomb.fit keeps)
        assert t.loc[(v, "friction_angle_deg"), "mean"] == pytest.approx(np.mean(phis), abs=1e-7)
    # and its change is each seed's own difference, averaged: worked out here from the runs
    base = [math.degrees(math.atan(np.polyfit(metrics(by[("baseline", s)])["normal_stress_kPa"],
                                              metrics(by[("baseline", s)])["peak_shear_stress_kPa"], 1)[0]))
            for s in (7, 8)]
    stiff = [math.degrees(math.atan(np.polyfit(metrics(by[("10 G", s)])["normal_stress_kPa"],
                                               metrics(by[("10 G", s)])["peak_shear_stress_kPa"], 1)[0]))
             for s in (7, 8)]
    row = t.loc[("10 G", "friction_angle_deg")]
    assert row["change"] == pytest.approx(np.mean(np.subtract(stiff, base)), abs=1e-7)
    assert row["seed_sd"] == pytest.approx(np.std(base, ddof=1), abs=1e-7)
    from soilstudy import report

    text = "\n".join(report.convergence_lines(out))
    assert "## 10. Converged in the modulus, the grain size and the rate?" in text
    assert text.count("| simple-shear | 10 G |") == 3  # friction angle, cohesion, critical-state angle
    assert "it is the end of the shear, not a critical state" in text  # the cell's end-of-shear angle, named
    assert json.dumps(out.to_dict(), allow_nan=False)  # summary.json takes it as it is


def test_the_report_names_what_is_not_converged():
    from soilstudy import report

    runs, _ = _planted(change=2.0, scatter=0.05)
    cfg = convergence.ConvergenceConfig(tests=("repose",))
    table = convergence.compare(runs)
    conv = convergence.Convergence(runs, table, [1, 2, 3], cfg, convergence.verdicts(table))
    text = "\n".join(report.convergence_lines(conv))
    assert "| repose | 10 G |" in text and "**no**" in text
    assert "Not converged, or no verdict: repose repose_angle_deg, 10 G: moves it by +2" in text
    assert "nan" not in text
    assert "not a critical state" not in text  # the funnel alone has no critical-state angle to explain
