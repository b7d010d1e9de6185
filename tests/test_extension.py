"""The bonded soil's calibration on the cohesion (soilstudy.extension)."""

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import bonded_extension, config_text, needs_yade
from scipy import stats

from soilstudy import extension, study
from soilstudy.measured import Target

HERE = Path(__file__).resolve().parent
BONDS_SHARE_MIN_KPA = 10.0  # smoke cell, the tiny study's contact values and shear displacement


def test_a_planted_line_gives_back_its_bond_strength():
    s = np.array([1e4, 3e4, 1e5, 1e4, 3e4, 1e5])
    c = 5.0 + 4e-4 * s  # kPa: 4 kPa more cohesion per 10 kPa of bond strength
    cal = extension.calibrate(s, c, target_kPa=25.0)
    assert cal.strength_Pa == pytest.approx(5e4, rel=1e-9)
    assert cal.intercept_kPa == pytest.approx(5.0) and cal.slope_kPa_per_Pa == pytest.approx(4e-4)
    assert cal.interpolated and cal.strength_se_Pa == pytest.approx(0.0, abs=1e-3)
    assert cal.bracketed_strength_Pa == pytest.approx(5e4, rel=1e-9)  # on a straight line the two agree
    # the lab cohesion's own uncertainty: se(sigma_b) = se(c_lab) / slope when the line is exact
    assert extension.calibrate(s, c, 25.0, target_se_kPa=2.0).strength_se_Pa == pytest.approx(2.0 / 4e-4)
    assert not extension.calibrate(s, c, target_kPa=200.0).interpolated  # beyond 1e5 Pa: said so


def test_a_bent_response_is_read_between_its_neighbours_beside_the_line():
    # cohesion steeper below 3e5 Pa than above: the line through all four misses the lower pair
    s = [0.0, 3e5, 1e6, 3e6, 0.0, 3e5]
    c = [6.0, 42.0, 77.0, 189.0, 6.4, 40.8]
    cal = extension.calibrate(s, c, target_kPa=32.3)
    # by hand: the means at 0 and 3e5 Pa are 6.2 and 41.4 kPa; (32.3 - 6.2) / (41.4 - 6.2) * 3e5
    assert cal.bracketed_strength_Pa == pytest.approx(26.1 / 35.2 * 3e5, rel=1e-9)
    assert cal.strength_Pa > 1.1 * cal.bracketed_strength_Pa  # the line's answer differs: the form matters
    assert extension.calibrate(s, c, target_kPa=500.0).bracketed_strength_Pa is None  # no neighbours around it
    wavy = extension.calibrate([0, 1, 2, 3], [0.0, 10.0, 5.0, 20.0], target_kPa=7.0)
    assert wavy.bracketed_strength_Pa is None  # the means cross the target three times: no single answer
    on_a_mean = extension.calibrate([0, 1, 2], [0.0, 10.0, 20.0], target_kPa=10.0)
    assert on_a_mean.bracketed_strength_Pa == 1.0  # the target on a mean: that strength, met once


def _lack_of_fit_by_hand(s, c):
    """F of the line's lack of fit: (SSE - SS_pe) / (m - 2) over SS_pe / (n - m), m strengths, n runs."""
    s, c = np.asarray(s, float), np.asarray(c, float)
    X = np.column_stack([np.ones_like(s), s])
    sse = np.sum((c - X @ np.linalg.lstsq(X, c, rcond=None)[0]) ** 2)
    levels = np.unique(s)
    ss_pe = sum(np.sum((c[s == v] - c[s == v].mean()) ** 2) for v in levels)
    m, n = len(levels), len(s)
    return ((sse - ss_pe) / (m - 2)) / (ss_pe / (n - m)), m - 2, n - m


def test_a_cohesion_that_jumps_rejects_the_line_and_is_read_off_the_broken_line():
    # the standard study's bonded cell at its optimum (seeds 39 and 40, kPa, rounded): flat to 1 MPa, then a jump
    s = [0.0, 0.0, 1e5, 1e5, 3e5, 3e5, 1e6, 1e6, 3e6, 3e6]
    c = [7.2, -1.9, 4.1, 5.5, 11.7, 1.2, 11.7, 16.3, 115.9, 112.8]
    cal = extension.calibrate(s, c, target_kPa=32.31, target_se_kPa=1.13)
    F, df1, df2 = _lack_of_fit_by_hand(s, c)
    lof = cal.lack_of_fit
    assert (lof["df_lack_of_fit"], lof["df_pure_error"]) == (df1, df2) == (3, 5)
    assert lof["F"] == pytest.approx(F, rel=1e-9) and F > 10
    assert lof["p"] == pytest.approx(stats.f.sf(F, 3, 5), rel=1e-6) and lof["p"] < 0.01
    # the line puts sigma_b where the runs give about 14 kPa; the means at 1e6 and 3e6 Pa (14.0 and 114.35 kPa)
    # bracket the lab's 32.31 kPa, and the broken line meets it at 1e6 + (32.31 - 14.0) / 100.35 * 2e6
    assert cal.chosen_by == "broken line" and cal.bracket_Pa == (1e6, 3e6)
    assert [v for v, _ in cal.strength_means_kPa] == [0.0, 1e5, 3e5, 1e6, 3e6]
    assert [m for _, m in cal.strength_means_kPa] == pytest.approx([2.65, 4.8, 6.45, 14.0, 114.35])
    assert cal.chosen_strength_Pa == cal.bracketed_strength_Pa == pytest.approx(1e6 + 18.31 / 100.35 * 2e6)
    assert cal.strength_Pa < 1e6 < cal.chosen_strength_Pa
    assert "used: 1.365e+06 Pa (broken line)" in cal.summary() and "p = 0.00" in cal.summary()


def test_the_lack_of_fit_test_rejects_a_true_line_about_one_time_in_twenty():
    rng = np.random.default_rng(11)
    s = np.repeat([0.0, 1e5, 3e5, 1e6], 2)
    rejected = 0
    for _ in range(400):
        cal = extension.calibrate(s, 5.0 + 3e-5 * s + rng.normal(0, 4.0, s.size), target_kPa=20.0)
        rejected += cal.chosen_by != "line"
        assert (cal.lack_of_fit["p"] < extension.LACK_OF_FIT_ALPHA) == (cal.chosen_by == "broken line") \
            or cal.bracketed_strength_Pa is None
    assert 8 <= rejected <= 35  # 5 % of 400 is 20; binomial 99.9 % band about 7 to 36


def test_the_line_is_kept_where_its_form_cannot_be_tested():
    no_replicates = extension.calibrate([0.0, 1e5, 3e5, 1e6], [0.0, 1.0, 2.0, 80.0], target_kPa=40.0)
    assert no_replicates.lack_of_fit is None and no_replicates.chosen_by == "line"
    assert no_replicates.chosen_strength_Pa == no_replicates.strength_Pa
    exact = extension.calibrate([0.0, 0.0, 1e5, 1e5, 1e6, 1e6], [0.0, 0.0, 1.0, 1.0, 80.0, 80.0], target_kPa=40.0)
    assert exact.lack_of_fit is None and exact.chosen_by == "line"  # no pure error to test against
    two = extension.calibrate([0.0, 0.0, 1e5, 1e5], [0.0, 1.0, 9.0, 10.0], target_kPa=5.0)
    assert two.lack_of_fit is None and two.chosen_strength_Pa == pytest.approx(5e4)


def test_the_calibration_se_is_the_delta_method_of_the_least_squares_line():
    rng = np.random.default_rng(7)
    s = np.repeat([1e4, 4e4, 1e5], 4)
    c = 2.0 + 3e-4 * s + rng.normal(0, 1.5, s.size)
    cal = extension.calibrate(s, c, target_kPa=20.0, target_se_kPa=1.0)
    X = np.column_stack([np.ones_like(s), s])  # the line and its covariance, by hand
    beta, res, *_ = np.linalg.lstsq(X, c, rcond=None)
    cov = res[0] / (s.size - 2) * np.linalg.inv(X.T @ X)
    x0 = (20.0 - beta[0]) / beta[1]
    g = np.array([-1 / beta[1], -x0 / beta[1]])  # d x0 / d (a, b)
    se = np.sqrt(g @ cov @ g + (1.0 / beta[1]) ** 2)
    assert cal.strength_Pa == pytest.approx(x0, rel=1e-9)
    assert cal.strength_se_Pa == pytest.approx(se, rel=1e-6)


def test_fiellers_interval_covers_the_planted_strength_95_times_in_100():
    # the study's layout (the linear law at 0 and three strengths, two seeds) with a scatter that leaves
    # the slope known to about 20 %: the interval is bounded, and holds the true sigma_b at its level
    rng = np.random.default_rng(11)
    s = np.repeat([0.0, 1e5, 3e5, 1e6], 2)
    truth = (32.3 - 6.0) / 7e-5
    n, held, unbounded = 2000, 0, 0
    for _ in range(n):
        ci = extension.calibrate(s, 6.0 + 7e-5 * s + rng.normal(0, 15.0, s.size), 32.3).strength_ci95_Pa
        unbounded += ci is None
        held += ci is None or ci[0] <= truth <= ci[1]
    assert unbounded < 0.02 * n
    assert 0.935 <= held / n <= 0.965  # 3 binomial sd about 0.95; z instead of t on 6 df gives about 0.92


def test_fiellers_interval_is_unbounded_exactly_when_the_slope_is_not_significant():
    import statsmodels.api as sm
    rng = np.random.default_rng(3)
    s = np.repeat([0.0, 1e5, 3e5, 1e6], 2)
    seen = set()
    for _ in range(200):
        c = 6.0 + 7e-5 * s + rng.normal(0, 38.0, s.size)  # the bonded cell's specimen scatter
        if np.polyfit(s, c, 1)[0] <= 0:
            continue  # no rising line: no strength at all
        p = sm.OLS(c, sm.add_constant(s)).fit().pvalues[1]
        cal = extension.calibrate(s, c, 32.3, target_se_kPa=3.0)
        seen.add(p < 0.05)
        assert (cal.strength_ci95_Pa is None) == (p >= 0.05)
        if cal.strength_ci95_Pa is not None:
            lo, hi = cal.strength_ci95_Pa
            assert lo < cal.strength_Pa < hi
            narrower = extension.calibrate(s, c, 32.3).strength_ci95_Pa  # the lab's se widens it
            assert lo < narrower[0] and narrower[1] < hi
    assert seen == {True, False}  # both cases met
    assert extension.calibrate([0.0, 1e5], [6.0, 13.0], 10.0).strength_ci95_Pa is None  # two points: no residual


def test_the_report_gives_the_interval_or_says_the_runs_do_not_bound_the_strength(tmp_path):
    from types import SimpleNamespace

    from soilstudy import extension_report

    def block(cohesions_seed2, ridges=None):
        table, cal, ex = bonded_extension({1: [4.0, 6.2, 30.0, 41.4, 77.4], 2: cohesions_seed2})
        ex.update((ridges or {}).get("extension", {}))
        res = SimpleNamespace(extension=ex, tables={"extension_shear": table}, ridge=(ridges or {}).get("paper", {}))
        (tmp_path / "figures").mkdir(exist_ok=True)
        text = "\n".join(extension_report.section_lines(res, tmp_path, tmp_path / "figures"))
        if res.ridge:  # and the answer's account of the ridge
            target = SimpleNamespace(value=32.31, tolerance_pct=10.0)
            res.cfg = SimpleNamespace(targets={"cohesion_kPa": target, "friction_angle_deg": target})
            res.confirmation, res.weak = {}, {}
            text += "\n" + "\n".join(extension_report.answer_lines(res))
        return cal, text

    cal, text = block([5.0, 3.0, 20.0, 4.3, 70.0])  # a clear rise: the interval is bounded
    lo, hi = cal.strength_ci95_Pa
    assert 0 < lo < cal.strength_Pa < hi
    assert f"{lo:.3g} to {hi:.3g} Pa." in text and "no lower bound" not in text
    cal, text = block([5.0, 3.0, 60.0, 4.3, 20.0])  # seed 2 falls at the top: the slope is lost in the scatter
    assert cal.strength_ci95_Pa is None and "interval is unbounded" in text
    cal, text = block([5.0, 30.0, 35.0, 20.0, 80.0])  # linear runs near the lab: the lower end falls below 0
    assert cal.strength_ci95_Pa[0] < 0 and "no lower bound from the runs" in text
    assert cal.chosen_by == "line" and f"simulated with the line's sigma_b = {cal.strength_Pa:.4g} Pa" in text
    cal, text = block([4.0, 6.0, 31.0, 42.0, 78.0])  # seed 2 repeats seed 1's bend: the line's form is rejected
    lof = cal.lack_of_fit
    assert lof["p"] < 0.01 and f"F = {lof['F']:.3g} on (2, 4) df" in text and "is not a line in sigma_b" in text
    assert cal.bracket_Pa == (1e5, 3e5) and "(1e+05 and 3e+05 Pa, which bound sigma_b" in text
    assert f"simulated with the broken line's sigma_b = {cal.bracketed_strength_Pa:.4g} Pa" in text
    lo, hi = cal.bracketed_ci95_Pa
    assert lo < cal.bracketed_strength_Pa < hi and f", 95 % {lo:.3g} to {hi:.3g} Pa (the strengths at which" in text

    # the ridges: the paper's, the same held as the bonded one, the bonded one; the change in the error
    # of the remaining height split into the holding's share and the bonds'
    def ridge(after, **more):
        return {"status": "ok", "seed": 38, "measured_m": 0.5, "height_moulded_m": 0.6, "height_before_m": 0.5,
                "height_after_m": after, "relative_error_pct": 100 * abs(after - 0.5) / 0.5, "run_dir": "none", **more}

    bonded = ridge(0.55, bonds_made=10, bonds_before_scraper=9, bonds_at_end=8, anchored_clumps=7,
                   anchored_end_clumps=5)
    _, text = block([5.0, 3.0, 20.0, 4.3, 70.0], {"paper": ridge(0.2), "extension": {
        "ridge": bonded, extension.REFERENCE_RIDGE: ridge(0.3)}})
    assert "| Hertz-Mindlin, anchored base and ends | 0.600 | 0.500 | 0.300 | 0.500 | 40.0 % |" in text
    split = ("(+50.0 points; of the change, +20.0 points are the holding's (Hertz-Mindlin, anchored base and "
             "ends: 40.0 %) and +30.0 the bonds')")
    assert f"60.0 % with the Hertz-Mindlin soil, 10.0 % bonded, anchored base and ends {split}." in text
    assert f"an error of 10.0 % instead of 60.0 % {split}." in text  # the answer says it in the same words
    assert "7 aggregates anchored (5 of them at the ends)." in text
    _, text = block([5.0, 3.0, 20.0, 4.3, 70.0], {"paper": ridge(0.2), "extension": {
        "ridge": bonded, extension.REFERENCE_RIDGE: {"status": "failed", "reason": "timed out"}}})
    assert "held as the bonded one failed: timed out." in text and "(+50.0 points)." in text
    cal, text = block([4.0, 6.0, 31.0, 42.0, 78.0], {"paper": ridge(0.2), "extension": {"ridge": bonded}})
    assert f"| bonded, sigma_b = {cal.bracketed_strength_Pa:.4g} Pa, anchored base and ends |" in text


def test_a_ridge_record_keeps_its_keys_and_fills_in_only_what_older_scripts_lacked():
    from types import SimpleNamespace

    heights = {"height_moulded_m": 0.6, "height_before_m": 0.5, "height_after_m": 0.4}
    holds = {"bonds_made": 9, "bonds_before_scraper": 8, "bonds_at_end": 7, "anchored_clumps": 6}
    old = SimpleNamespace(status="ok", reason="", ok=True, run_dir="r", metrics={**heights, **holds})
    rec = extension.ridge_record(old, 0.5)
    assert rec["anchored_end_clumps"] == 0 and rec["bonds_at_end"] == 7  # an older script's run: none at the ends
    assert rec["relative_error_pct"] == pytest.approx(20.0)
    new = SimpleNamespace(**{**old.__dict__, "metrics": {**heights, **holds, "anchored_end_clumps": 4}})
    assert extension.ridge_record(new, 0.5)["anchored_end_clumps"] == 4
    assert set(extension.ridge_record(new, 0.5, extension.RIDGE_HEIGHTS)) == {
        "status", "reason", "measured_m", "run_dir", "relative_error_pct", *heights}  # the paper's ridge: heights only
    with pytest.raises(KeyError, match="bonds_made"):  # a metric without a default is not made up
        extension.ridge_record(SimpleNamespace(**{**old.__dict__, "metrics": heights}), 0.5)
    failed = extension.ridge_record(SimpleNamespace(status="failed", reason="timed out", ok=False, run_dir="r",
                                                    metrics={}), 0.5)
    assert failed == {"status": "failed", "reason": "timed out", "measured_m": 0.5, "run_dir": "r"}


def test_no_line_no_strength():
    with pytest.raises(ValueError, match="a line needs two"):
        extension.calibrate([3e4, 3e4], [10.0, 12.0], 20.0)
    with pytest.raises(ValueError, match="does not rise"):
        extension.calibrate([1e4, 1e5], [30.0, 10.0], 20.0)
    with pytest.raises(ValueError, match="a line needs two"):  # failed runs (NaN) are left out
        extension.calibrate([1e4, 1e5], [30.0, float("nan")], 20.0)


def test_shares_split_the_cohesion_into_the_law_and_the_bonds_seed_by_seed():
    import pandas as pd

    seeds = [11, 12, 13]
    hm, lin = [40.0, 44.0, 48.0], [60.0, 71.0, 69.0]  # the law adds 20, 27, 21 kPa
    rows = [{"model": "hertz_mindlin", "bond_strength_Pa": 0.0, "seed": s, "cohesion_kPa": c}
            for s, c in zip(seeds, hm, strict=True)]
    rows += [{"model": "linear", "bond_strength_Pa": extension.LINEAR_BASELINE_Pa, "seed": s, "cohesion_kPa": c}
             for s, c in zip(seeds, lin, strict=True)]
    rows += [{"model": "bonded", "bond_strength_Pa": 1e6, "seed": s, "cohesion_kPa": c + 10 * k}
             for k, (s, c) in enumerate(zip(seeds, lin, strict=True))]  # the bonds add 0, 10, 20 kPa
    rows += [{"model": "bonded", "bond_strength_Pa": 3e6, "seed": s, "cohesion_kPa": c}
             for s, c in zip(seeds, [100.0, float("nan"), 110.0], strict=True)]  # a failed run: left out of its pair
    sh = {(s["model"], s["bond_strength_Pa"]): s for s in extension.shares(pd.DataFrame(rows[::-1]))}
    assert sh["hertz_mindlin", 0.0]["cohesion_mean_kPa"] == pytest.approx(44.0)
    assert sh["hertz_mindlin", 0.0]["minus_reference_mean_kPa"] is None
    law = sh["linear", extension.LINEAR_BASELINE_Pa]
    assert law["minus_reference_mean_kPa"] == pytest.approx(68 / 3) and law["n"] == 3
    assert law["minus_reference_sd_kPa"] == pytest.approx(np.std([20, 27, 21], ddof=1))
    assert sh["bonded", 1e6]["minus_reference_mean_kPa"] == pytest.approx(10.0)
    assert sh["bonded", 1e6]["minus_reference_sd_kPa"] == pytest.approx(10.0)
    b3 = sh["bonded", 3e6]
    assert b3["n"] == 2 and b3["minus_reference_mean_kPa"] == pytest.approx(((100 - 60) + (110 - 69)) / 2)


def test_the_line_puts_the_linear_law_at_zero_and_leaves_hertz_mindlin_off_it():
    import pandas as pd

    table = pd.DataFrame([{"model": "hertz_mindlin", "bond_strength_Pa": 0.0, "cohesion_kPa": 5.0},
                          {"model": "linear", "bond_strength_Pa": extension.LINEAR_BASELINE_Pa, "cohesion_kPa": 6.0},
                          {"model": "bonded", "bond_strength_Pa": 3e5, "cohesion_kPa": 41.0},
                          {"model": "bonded", "bond_strength_Pa": 1e6, "cohesion_kPa": 77.0}])
    on = extension.line_points(table)
    assert list(on["model"]) == ["linear", "bonded", "bonded"]
    assert list(on["strength_Pa"]) == [0.0, 3e5, 1e6]
    assert list(table.columns) == ["model", "bond_strength_Pa", "cohesion_kPa"]  # the table itself is not changed


@needs_yade
def test_bonded_shear_runs_calibrate_a_ridge_that_stands(tmp_path):
    text = config_text()
    # three times the smoke cell's 100 grains: on one seed of 100 the bonds' share of the cohesion was
    # lost in the scatter (-5.3 kPa; the smoke study's five seeds: sd 14 kPa at 1 MPa)
    # (sheared to the smoke strain, 0.1, where the tiny study's other tests stop at 0.05)
    text = text.replace("simple-shear = { shear_strain = 0.05 }", "simple-shear = { n_particles = 300, shear_strain = 0.1 }")
    assert "n_particles = 300" in text
    # the tiny study's 0.1 m ridge: held at its base and its ends, the segment stands without bonds too (below)
    (tmp_path / "cfg.toml").write_text(text)
    cfg = study.load_config(tmp_path / "cfg.toml")
    runner = study.Runner(cfg, tmp_path / "study")

    def stage(target_kPa):  # the same seeds each time: the second call finds the shear runs done
        seeds = iter(range(500, 600))
        t = Target("cohesion_kPa", target_kPa, 1.0, (target_kPa - 2, target_kPa + 2), "kPa", 4, "test")
        return extension.run(cfg.extension, runner, study._contact(cfg, {}), lambda: next(seeds), None, t, 0.5695)

    rec, table = stage(-1e6)  # a cohesion no bond strength gives: calibrated, and no ridge
    (s_b,) = cfg.extension.bond_strengths_Pa
    assert list(table["model"]) == ["hertz_mindlin", "linear", "bonded"] and (table["missing"] == "").all()
    assert list(table["bond_strength_Pa"]) == [0.0, extension.LINEAR_BASELINE_Pa, s_b]
    hm, lin, bonded = table.to_dict("records")
    assert hm["bonds_made"] == 0 and lin["bonds_made"] > 0
    grains = {json.loads((d / "params.json").read_text())["bonds"]["bond_strength_Pa"]:
              json.loads((d / "result.json").read_text())["metrics"]["particles"]
              for d in (tmp_path / "study" / "runs").glob(f"{cfg.shear_test}-*")}
    # bonded at rest, about a bond per grain: the smoke cell's 100 grains at 20 kPa make 0.86 a grain,
    # the standard cell's 1000 1.9 (results/bench-simple-shear-bonded)
    assert bonded["bonds_made"] > 0.5 * grains[s_b]
    sh = {s["model"]: s for s in rec["shares"]}
    assert sh["bonded"]["minus_reference_mean_kPa"] == pytest.approx(bonded["cohesion_kPa"] - lin["cohesion_kPa"])
    assert sh["bonded"]["minus_reference_mean_kPa"] > BONDS_SHARE_MIN_KPA  # the bonds add a cohesion of their own
    assert "the soil without bonds is already as cohesive" in rec["calibration_failed"] and "ridge" not in rec
    executed = runner.executed
    # a cohesion between the linear law's and the bonded one's gives a strength below s_b, and a ridge that stands
    rec, _ = stage(0.5 * (lin["cohesion_kPa"] + bonded["cohesion_kPa"]))
    assert runner.executed == executed + 2  # only the ridges ran: the bonded one and its Hertz-Mindlin reference
    # the ridges are counted under a stage of their own, as in the study's time table; the shear runs (asked
    # for twice) once, under the extension's
    assert runner.stage_runs[extension.RIDGE_STAGE]["runs"] == 2 and runner.stage_runs["extension"]["runs"] == 3
    assert runner.stage_runs[extension.RIDGE_STAGE]["yade_s"] > 0
    cal = rec["calibration"]
    assert cal["n"] == 2 and 0 < cal["strength_Pa"] < s_b and cal["interpolated"]
    assert cal["strength_Pa"] == pytest.approx(0.5 * s_b, rel=1e-6)  # two points: the line halves it
    rb = rec["ridge"]
    assert rb["status"] == "ok", rb["reason"]
    assert rb["seed"] == 501  # the ridge had no seed of its own here: the next one
    doc = json.loads((Path(rb["run_dir"]) / "params.json").read_text())
    assert cal["chosen_by"] == "line" and cal["lack_of_fit"] is None  # one seed: nothing to test the line with
    assert doc["bonds"]["bond_strength_Pa"] == pytest.approx(cal["chosen_strength_Pa"])
    assert doc["geometry"]["anchored_base"] is True and doc["bonds"]["numerical_damping"] == 0.2
    assert doc["geometry"]["anchored_ends"] is True and rb["anchored_end_clumps"] > 0
    assert rb["height_before_m"] > 0.9 * doc["geometry"]["height_m"]  # bonded, it stands
    # the reference: the same ridge, seed and holding without bonds
    ref = rec[extension.REFERENCE_RIDGE]
    assert ref["status"] == "ok", ref["reason"]
    rdoc = json.loads((Path(ref["run_dir"]) / "params.json").read_text())
    assert rdoc["seed"] == doc["seed"] and rdoc["bonds"]["bond_strength_Pa"] == 0.0 and ref["bonds_made"] == 0
    assert rdoc["geometry"] == doc["geometry"] and rdoc["contact"] == doc["contact"]
    assert ref["anchored_end_clumps"] > 0
    # and it stands as high as the bonded one (0.607048 against 0.607051 m at 0.1 m, 0.600375 against 0.600379
    # at 0.15 m): a segment held at its base and ends cannot tell the bonds apart. The periodic ridge of the
    # ridge models can (tests/test_ridge_periodic.py; free, the same segment slumps, tests/test_bonds.py).
    assert abs(ref["height_before_m"] - rb["height_before_m"]) < 1e-3


def test_the_broken_lines_interval_by_hand():
    # means 10, 50, 90 kPa at 0, 1e5, 2e5 Pa, two runs each 1 kPa either side: pure error 6 on 3 df, s2 = 2;
    # the lab's 30 kPa is met at w = 0.5 of the first segment, m(w) = 10 + 40 w, var(m) = s2 / 2 ((1 - w)^2 + w^2);
    # (40 w - 20)^2 = t^2 ((1 - w)^2 + w^2) is A w^2 - A w + C = 0 with A = 1600 - 2 t^2, C = 400 - t^2
    s = [0.0, 0.0, 1e5, 1e5, 2e5, 2e5]
    c = [9.0, 11.0, 49.0, 51.0, 89.0, 91.0]
    cal = extension.calibrate(s, c, target_kPa=30.0)
    t2 = stats.t.ppf(0.975, 3) ** 2
    a, cc = 1600 - 2 * t2, 400 - t2
    w = np.sort(np.roots([a, -a, cc]))
    assert cal.bracketed_strength_Pa == pytest.approx(5e4)
    assert cal.bracketed_ci95_Pa == pytest.approx(tuple(1e5 * w), abs=1e5 / 4000)
    assert "(95 % 4.44e+04 to 5.56e+04 Pa)" in cal.summary()
    # scatter as large as the rise: the set runs past the first strength, so the runs give no lower bound
    wide = extension.calibrate(s, [10.0, 30.0, 49.0, 51.0, 89.0, 91.0], target_kPa=25.0)
    assert wide.bracketed_ci95_Pa[0] is None and wide.bracketed_ci95_Pa[1] > wide.bracketed_strength_Pa
    assert "95 % below the strengths simulated to " in wide.summary()
    assert extension.calibrate([0.0, 1e5, 2e5], [10.0, 50.0, 90.0], 30.0).bracketed_ci95_Pa is None  # no pure error


def test_the_broken_lines_interval_covers_the_planted_strength_95_times_in_100():
    # a cohesion that bends (0, 10, 40, 110 kPa at 0-3 MPa, straight between the strengths), two runs a
    # strength with sd 5 kPa: the lab's 25 kPa is met at 1.5 MPa
    rng = np.random.default_rng(11)
    s = np.repeat([0.0, 1e6, 2e6, 3e6], 2)
    truth = np.repeat([0.0, 10.0, 40.0, 110.0], 2)
    covered = tried = 0
    for _ in range(400):
        ci = extension.calibrate(s, truth + rng.normal(0, 5.0, s.size), target_kPa=25.0).bracketed_ci95_Pa
        if ci is None:
            continue
        tried += 1
        covered += (ci[0] is None or ci[0] <= 1.5e6) and (ci[1] is None or 1.5e6 <= ci[1])
    assert tried > 390 and 0.91 <= covered / tried <= 0.985


def test_the_report_says_same_specimens_only_where_each_seeds_runs_share_one():
    import pandas as pd

    from soilstudy import extension_report

    def table(hashes):
        return pd.DataFrame([{"model": "bonded", "bond_strength_Pa": s, "seed": seed, "specimen_hash": h}
                             for (seed, s), h in zip([(1, 1e5), (1, 1e6), (2, 1e5), (2, 1e6)], hashes, strict=True)])

    cell = table(["a", "a", "b", "b"])  # the periodic cell: one packing per seed, bonded at each strength
    assert extension.same_specimens(cell)
    assert not extension.same_specimens(table(["a", "c", "b", "b"]))  # seed 1 was prepared twice
    assert not extension.same_specimens(table([None] * 4))  # the ring records no specimen hash
    assert not extension.same_specimens(cell.drop(columns="specimen_hash"))
    same = extension_report.specimens_text({"seeds": [1, 2], "same_specimens": True})
    other = extension_report.specimens_text({"seeds": [1, 2], "same_specimens": False})
    assert same.startswith("on the same specimens") and "not on the same specimens" in other


@pytest.mark.parametrize("offset_sd, pooled_at_most", [(0.0, None), (10.0, 0.9)], ids=["no seed effect", "seed effect"])
def test_the_seeds_broken_lines_cover_the_planted_strength_with_unequal_scatter_and_any_seed_effect(offset_sd,
                                                                                                  pooled_at_most):
    # the study's strengths and five seeds, the cohesion bending as the standard cells gave it and meeting the
    # lab's 32.3 kPa (drawn with its se, 1.13 kPa) at 7.88e5 Pa; the scatter 1 to 12 kPa from strength to
    # strength and, with a seed effect, an offset shared by a seed's strengths. The pooled pure error takes
    # that offset for independent scatter at both ends of a segment and undercovers (measured 0.83); the
    # seeds' own broken lines hold their level (measured 0.99 and 0.96)
    rng = np.random.default_rng(5)
    levels = np.array([0.0, 1e5, 2e5, 3e5, 5e5, 7e5, 8.5e5, 1e6, 2e6])
    mean = np.array([4.6, 4.2, 4.5, 5.5, 12.7, 28.5, 41.5, 58.8, 144.2])
    noise = np.array([1.0, 1.0, 1.5, 2.0, 2.0, 3.0, 7.0, 4.0, 12.0])
    truth = 7e5 + (32.3 - 28.5) / (41.5 - 28.5) * 1.5e5
    seeds, s = np.repeat(np.arange(5), len(levels)), np.tile(levels, 5)
    held, n = {"pooled": 0, "seeds": 0}, 400
    for _ in range(n):
        c = np.tile(mean, 5) + np.repeat(rng.normal(0, offset_sd, 5), len(levels)) + rng.normal(0, np.tile(noise, 5))
        lab = 32.3 + rng.normal(0, 1.13)
        for how, by in (("pooled", None), ("seeds", seeds)):
            ci = extension.calibrate(s, c, lab, 1.13, seeds=by).bracketed_ci95_Pa
            held[how] += ci is not None and (ci[0] is None or ci[0] <= truth) and (ci[1] is None or truth <= ci[1])
    assert 0.93 <= held["seeds"] / n <= 0.995, held
    if pooled_at_most is not None:
        assert held["pooled"] / n < pooled_at_most, held
