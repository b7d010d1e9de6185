"""The extension's ridge verification (soilstudy/ridge_models.py): planted heights that the analysis
must read back, and the config's errors."""


from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from conftest import config_text

from soilstudy import ridge_models, ridge_report, study
from soilstudy.errors import ConfigError

FIELD = 0.5695
SIGMA = 1e6


def _table(height_of, seeds=(1, 2, 3), noise=0.0, seed_effect=0.0, hashes=None, rng_seed=0):
    """Rows of ``ridge_models.runs`` with planted remaining heights: ``height_of(model, multiple)`` plus a
    seed effect shared by every model of a seed and independent noise."""
    rng = np.random.default_rng(rng_seed)
    cfg = ridge_models.RidgeConfig()
    plan = ridge_models.runs(cfg, SIGMA, 1e-6, list(seeds))
    effect = {s: seed_effect * rng.standard_normal() for s in seeds}
    rows = []
    for p in plan:
        h = height_of(p["model"], p["multiple"]) + effect[p["seed"]] + noise * rng.standard_normal()
        rows.append({**p, "status": "ok", "height_after_m": h,
                     "specimen_hash": (hashes or {}).get((p["model"], p["multiple"], p["seed"]), f"s{p['seed']}")})
    return pd.DataFrame(rows)


def _steep(model, multiple):
    """A ridge whose height rises with the bond strength and meets the field's at the calibrated one."""
    if model == "hertz_mindlin":
        return 0.20
    return {0.0: 0.25, 0.25: 0.35, 0.5: 0.45, 1.0: FIELD, 2.0: 0.60}[multiple]


def test_the_plan_differs_in_one_thing_at_a_time():
    plan = ridge_models.runs(ridge_models.RidgeConfig(), SIGMA, 1e-6, [7, 8, 9])
    assert len(plan) == 3 * 6
    by = {(p["model"], p["multiple"]) for p in plan}
    assert ("hertz_mindlin", None) in by and ("linear", 0.0) in by and ("bonded", 1.0) in by
    assert {p["bond_strength_Pa"] for p in plan if p["model"] == "sweep"} == {0.25 * SIGMA, 0.5 * SIGMA, 2 * SIGMA}
    assert {p["bond_strength_Pa"] for p in plan if p["model"] == "linear"} == {1e-6}


def test_a_steep_ridge_tells_the_calibrated_strength_apart():
    res = ridge_models.analyse(_table(_steep, noise=0.005, rng_seed=1), FIELD, SIGMA)
    met = [s["multiple"] for s in res.sensitivity if s["consistent"]]
    assert met == [1.0]
    assert "1 times" in res.verdict and "outside it" in res.verdict
    assert "tells the calibrated strength from 0.5 and 2 times it" in res.verdict
    by = {x["multiple"]: x for x in res.sensitivity}
    assert by[2.0]["minus_calibrated_m"] == pytest.approx(0.60 - FIELD, abs=0.01) and by[1.0]["told_apart"] is None
    bonded = next(m for m in res.models if m["model"] == "bonded")
    assert bonded["seeds"] == 3 and abs(bonded["error_pct"]) < 2
    lo, hi = bonded["error_pct_ci95"]
    assert lo < 0 < hi


def test_a_ridge_that_stands_at_every_strength_cannot_tell_them_apart():
    def flat(model, multiple):
        return 0.20 if model == "hertz_mindlin" else FIELD + 0.002
    res = ridge_models.analyse(_table(flat, noise=0.01, rng_seed=2), FIELD, SIGMA)
    assert all(s["consistent"] for s in res.sensitivity)
    assert "every strength of the sweep (0 to 2 times 1e+06 Pa)" in res.verdict
    assert "cannot tell the calibrated strength from 0.5 or 2 times it" in res.verdict
    assert "cannot discriminate" in res.verdict


def test_a_soil_that_misses_the_field_everywhere_fails():
    res = ridge_models.analyse(_table(lambda m, k: 0.10, noise=0.002, rng_seed=3), FIELD, SIGMA)
    assert not any(s["consistent"] for s in res.sensitivity)
    assert "fails this verification" in res.verdict and "cannot discriminate" in res.verdict


def test_shares_are_paired_by_seed_and_read_back_the_planted_changes():
    # a seed effect ten times the noise: paired differences see through it, unpaired sds would not
    res = ridge_models.analyse(_table(_steep, seeds=(1, 2, 3, 4, 5), noise=0.002, seed_effect=0.05, rng_seed=4),
                               FIELD, SIGMA)
    law, bonds = res.shares
    assert law["share"] == "contact law" and bonds["share"] == "bonds"
    for share, planted in ((law, 0.05), (bonds, FIELD - 0.25)):
        lo, hi = share["ci95_m"]
        assert lo < planted < hi
        assert hi - lo < 0.02
    lm = next(m for m in res.models if m["model"] == "linear")
    assert lm["height_after_m_sd"] > 0.02  # the seed effect is in each model's own scatter


def test_same_specimens_only_where_every_run_of_a_seed_shares_a_hash():
    assert ridge_models.analyse(_table(_steep), FIELD, SIGMA).same_specimens
    odd = _table(_steep, hashes={("bonded", 1.0, 2): "other"})
    assert not ridge_models.analyse(odd, FIELD, SIGMA).same_specimens


def test_failed_runs_are_kept_in_the_table_and_left_out_of_the_statistics():
    t = _table(_steep, noise=0.001)
    t.loc[(t["model"] == "bonded") & (t["seed"] == 3), ["status", "height_after_m"]] = ["failed", np.nan]
    res = ridge_models.analyse(t, FIELD, SIGMA)
    assert len(res.runs) == len(t) and (res.runs["status"] == "failed").sum() == 1
    assert next(m for m in res.models if m["model"] == "bonded")["seeds"] == 2


@pytest.mark.parametrize("table, fix", [
    ({"seeds": 1}, "at least 2"),
    ({"multiples": [0.5, 1.0]}, "with 0"),
    ({"multiples": [0.0, 2.0, 1.0]}, "ascending"),
    ({"overrides": 3}, "table of ridge parameters"),
    ({"seed": 3}, "must be a table of"),
    ({"check": {"fidelity": "standard", "seeds": 4}}, r"ridge.check must be \{ fidelity"),
    ({"check": {"fidelity": "fine"}}, r"ridge.check must be"),
    ({"check": {"fidelity": "standard", "seeds": 2, "grain": 1}}, r"may have modulus_factor"),
    ({"check": {"fidelity": "standard", "seeds": 2, "modulus_factor": 1.0}}, r"modulus_factor must be a number above 1"),
    ({"check": {"fidelity": "standard", "seeds": 2, "modulus_factor": "10"}}, r"modulus_factor must be a number"),
])
def test_config_errors_name_the_key(table, fix):
    with pytest.raises(ConfigError, match=fix):
        ridge_models.parse(table, "study.toml")


def test_a_ridge_level_of_its_own_is_checked():
    assert ridge_models.parse({"fidelity": "smoke"}, "study.toml").fidelity == "smoke"
    with pytest.raises(ConfigError, match="ridge.fidelity must be one of smoke, standard"):
        ridge_models.parse({"fidelity": "coarse"}, "study.toml")


def test_the_report_gives_the_models_the_sweep_and_the_verdict():
    from soilstudy import ridge_report

    rec = ridge_models.analyse(_table(_steep, noise=0.005, rng_seed=1), FIELD, SIGMA).record()
    section = "\n".join(ridge_report.section_lines(rec))
    assert rec["ridge_verdict"] in section
    assert "| bonded | 3 | n/a | n/a | 0.57" in section and "| 0.25 | 2.5e+05 | 3 | 0.35" in section and "| no | -0.2" in section
    assert "| bonds | linear law, no bonds | bonded | 3 | +0.319" in section
    answer = "\n".join(ridge_report.answer_lines(rec))
    assert "Hertz-Mindlin -64.9 %" in answer and "3 seeds" in answer
    one = ridge_models.analyse(_table(_steep, seeds=(1,)), FIELD, SIGMA).record()  # one seed: no interval, no verdict
    assert "n/a" in "\n".join(ridge_report.section_lines(one))
    assert "not put to the test" in one["ridge_verdict"]
    assert ridge_report.section_lines({}) == [] and ridge_report.answer_lines({}) == []


def _standard_study_text() -> str:
    """study.toml, its lab data found from anywhere."""
    return config_text("study.toml")


def test_a_ridge_stage_that_could_not_run_is_refused_when_the_study_loads(tmp_path):
    from soilstudy import study

    text = _standard_study_text()
    # the standard study runs the stage on a 1.2 m period
    assert "overrides = { periodic = true, length_m = 1.2 }" in text
    (tmp_path / "ok.toml").write_text(text)
    assert study.load_config(tmp_path / "ok.toml").extension.ridge.overrides["length_m"] == 1.2
    (tmp_path / "short.toml").write_text(text.replace("periodic = true, length_m = 1.2", "periodic = true, length_m = 0.6"))
    with pytest.raises(ConfigError, match=r"\[extension\] ridge: .*must be at least 1.1"):
        study.load_config(tmp_path / "short.toml")
    (tmp_path / "typo.toml").write_text(text.replace("periodic = true,", "periodc = true,"))
    with pytest.raises(ConfigError, match=r"\[extension\] ridge: unknown parameter 'periodc'"):
        study.load_config(tmp_path / "typo.toml")


def test_the_first_section_says_when_the_specimens_differ():
    from soilstudy import ridge_report

    rec = ridge_models.analyse(_table(_steep, hashes={("bonded", 1.0, 2): "other"}), FIELD, SIGMA).record()
    assert "**not the same moulded ridge for every model of a seed**" in "\n".join(ridge_report.answer_lines(rec))


def test_the_cross_sections_read_back_what_the_scraper_left(tmp_path):
    """Planted sections on the field's trapezoid (0.8 m top, 1.2 m foot, 0.6 m high): before the scraper
    the moulded ridge, after it Hertz-Mindlin keeps only the 0.3 m the blades leave between them
    (0.18 of 0.6 m²) and heaps 0.06 m² of spoil beside the foot, and the bonded soil keeps all of it.
    The section spans twice the foot, as the ridge script's does."""
    g = {"top_width_m": 0.8, "bottom_width_m": 1.2, "height_m": 0.6}
    y = -1.2 + 0.03 * (np.arange(80) + 0.5)
    table = _table(_steep)
    table["run"] = [f"r{i}" for i in range(len(table))]
    moulded = ridge_models.moulded_profile(y, g)
    profiles = {}
    for r, model in zip(table["run"], table["model"], strict=True):
        spoil = np.where((np.abs(y) > 0.6) & (np.abs(y) < 0.9), 0.1, 0.0)
        after = moulded if model != "hertz_mindlin" else np.where(np.abs(y) < 0.15, moulded, 0.0) + spoil
        profiles[r] = pd.DataFrame({"y_m": y, "z_before_m": moulded, "z_after_m": after})
    rec = ridge_models.analyse(table, FIELD, SIGMA, profiles, g).record()["ridge_sections"]
    assert rec["moulded_area_m2"] == pytest.approx(0.6, rel=0.01)
    by = {(m["model"], m["multiple"]): m for m in rec["models"]}
    hm, bonded = by[("hertz_mindlin", None)], by[("bonded", 1.0)]
    assert hm["area_after_m2_mean"] == pytest.approx(0.18, rel=1e-9) and hm["seeds"] == 3
    assert hm["area_after_pct_of_moulded"] == pytest.approx(30, abs=0.5)
    assert hm["spoil_after_m2_mean"] == pytest.approx(0.06, rel=1e-9) and hm["spoil_before_m2_mean"] == 0
    assert bonded["area_after_pct_of_moulded"] == pytest.approx(100, abs=1e-9) and bonded["area_after_m2_sd"] == 0
    assert len(rec["models"]) == 6 and max(rec["models"][0]["after_m"]) == pytest.approx(0.6)
    from soilstudy import plots, ridge_report

    lines = "\n".join(ridge_report.cross_section_lines(rec))
    assert "| Hertz-Mindlin | 3 | 0.60" in lines and "| 0.1800 | 0.0000 | 30 % | 0.0600 |" in lines
    assert plots.ridge_model_sections(rec, tmp_path / "s.png", FIELD).stat().st_size > 10_000
    # without the runs' sections there are none to report
    assert ridge_models.analyse(table, FIELD, SIGMA).record()["ridge_sections"] is None


def test_the_grain_size_check_says_which_models_moved_more_than_their_seed_scatter():
    from soilstudy import ridge_report

    cfg = ridge_models.parse({"fidelity": "smoke", "check": {"fidelity": "standard", "seeds": 2}}, "study.toml")
    plan = ridge_models.check_runs(cfg, SIGMA, [7, 8, 9])
    assert [(p["model"], p["seed"]) for p in plan] == [("hertz_mindlin", 7), ("hertz_mindlin", 8), ("bonded", 7),
                                                        ("bonded", 8)]
    assert {p["bond_strength_Pa"] for p in plan if p["model"] == "bonded"} == {SIGMA}
    # the stage: Hertz-Mindlin 0.19, 0.20, 0.21 m (sd 0.01), bonded 0.55, 0.57, 0.59 m (sd 0.02); finer
    # aggregates on seeds 7 and 8: Hertz-Mindlin 0.197 m (0.002 above those seeds' 0.195, inside its
    # scatter; 0.003 below the three seeds' mean), the bonded ridge 0.52 m (0.04 below their 0.56)
    main = pd.DataFrame([{"model": m, "seed": s, "status": "ok", "height_after_m": h}
                         for m, hs in (("hertz_mindlin", (0.19, 0.20, 0.21)), ("bonded", (0.55, 0.57, 0.59)),
                                       ("linear", (0.3, 0.3, 0.3)))
                         for s, h in zip((7, 8, 9), hs, strict=True)])
    check = pd.DataFrame([{**p, "status": "ok", "height_after_m": 0.197 if p["model"] == "hertz_mindlin" else 0.52}
                          for p in plan])
    rows = {r["model"]: r for r in ridge_models.convergence(main, check, "smoke", "standard")}
    hm, bonded = rows["hertz_mindlin"], rows["bonded"]
    assert hm["seeds"] == 3 and hm["check_seeds"] == 2 and hm["check_height_after_m_sd"] == 0
    assert hm["height_after_m_sd"] == pytest.approx(0.01) and hm["change_m"] == pytest.approx(0.002)
    assert hm["paired_seeds"] == 2
    assert hm["converged"] is True
    assert bonded["height_after_m_sd"] == pytest.approx(0.02) and bonded["change_m"] == pytest.approx(-0.04)
    assert bonded["converged"] is False
    lines = "\n".join(ridge_report.convergence_lines(list(rows.values())))
    assert "| bonded | grain size | smoke | 3 | 0.570 | 0.020 | standard | 2 | 0.520 | 0.000 | -0.040 | no |" in lines
    # a model whose check did not run gives no row; without a check, no lines
    assert [r["model"] for r in ridge_models.convergence(main, check[check["model"] == "bonded"], "smoke",
                                                          "standard")] == ["bonded"]
    assert ridge_report.convergence_lines(None) == []


def test_a_check_level_without_finer_aggregates_is_refused_when_the_study_loads(tmp_path):
    from soilstudy import study

    text = _standard_study_text()
    assert 'check = { fidelity = "standard", seeds = 2, modulus_factor = 10 }' in text
    (tmp_path / "ok.toml").write_text(text)
    assert study.load_config(tmp_path / "ok.toml").extension.ridge.check == {"fidelity": "standard", "seeds": 2,
                                                                             "modulus_factor": 10}
    # the stage's own aggregates, and, on a stage at the standard level, the fine level's (the ridge's fine
    # level has the standard aggregates): the check would rerun the same ridges under another name
    same = text.replace('check = { fidelity = "standard"', 'check = { fidelity = "smoke"')
    fine = text.replace('fidelity = "smoke", overrides', 'fidelity = "standard", overrides').replace(
        'check = { fidelity = "standard"', 'check = { fidelity = "fine"')
    for level, variant in (("smoke", same), ("fine", fine)):
        (tmp_path / "same.toml").write_text(variant)
        with pytest.raises(ConfigError, match=f"ridge.check.fidelity = '{level}' gives aggregates up to"):
            study.load_config(tmp_path / "same.toml")


def test_the_modulus_check_runs_the_stage_level_ten_times_stiffer_and_says_what_moved(tmp_path):
    from soilstudy import ridge_report, simulate, study

    (tmp_path / "cfg.toml").write_text(config_text())
    runner = study.Runner(study.load_config(tmp_path / "cfg.toml"), tmp_path / "study")
    cfg = ridge_models.parse({"seeds": 3, "multiples": [0, 1], "fidelity": "smoke",
                              "check": {"fidelity": "standard", "seeds": 2, "modulus_factor": 10}}, "study.toml")
    plan, checks, docs = ridge_models.documents(cfg, runner, dict(simulate.PAPER_CONTACT), SIGMA, 1e4, 0.2, True,
                                                [7, 8, 9])
    assert len(plan) == 9 and len(checks) == 8 and len(docs) == 17
    assert [(p["variant"], p["model"], p["seed"]) for p in checks[4:]] == [
        ("10 G", "hertz_mindlin", 7), ("10 G", "hertz_mindlin", 8), ("10 G", "bonded", 7), ("10 G", "bonded", 8)]
    g = docs[0]["material"]["shear_modulus_Pa"]
    assert all(d["material"]["shear_modulus_Pa"] == g and d["fidelity"] == "smoke" for d in docs[:9])
    # the grain-size runs: the standard aggregates at the standard level's modulus rule; the modulus runs:
    # the stage's smoke aggregates, ten times its modulus, the bonds and the damping of the stage
    assert all(d["fidelity"] == "standard" for d in docs[9:13])
    stiff = docs[13:]
    assert all(d["fidelity"] == "smoke" and d["material"]["shear_modulus_Pa"] == pytest.approx(10 * g) for d in stiff)
    assert [d["bonds"]["bond_strength_Pa"] for d in stiff] == [0.0, 0.0, SIGMA, SIGMA]
    assert all(d["bonds"]["numerical_damping"] == 0.2 for d in stiff)
    # Hertz-Mindlin 0.19-0.21 m at G, 0.235 m at 10 G on seeds 7 and 8 (0.040 above their 0.195): it moved by
    # more than its seed sd; the bonded soil 0.55-0.59 m and 0.575 m (0.015 above their 0.56): it did not
    main = pd.DataFrame([{"model": m, "seed": s, "status": "ok", "height_after_m": h}
                         for m, hs in (("hertz_mindlin", (0.19, 0.20, 0.21)), ("bonded", (0.55, 0.57, 0.59)))
                         for s, h in zip((7, 8, 9), hs, strict=True)])
    heights = {("grain size", "hertz_mindlin"): 0.2, ("grain size", "bonded"): 0.57,
               ("10 G", "hertz_mindlin"): 0.235, ("10 G", "bonded"): 0.575}
    check = pd.DataFrame([{**p, "status": "ok", "height_after_m": heights[p["variant"], p["model"]]} for p in checks])
    rows = {(r["variant"], r["model"]): r for r in ridge_models.convergence(main, check, "smoke", "standard")}
    assert rows["10 G", "hertz_mindlin"]["converged"] is False and rows["10 G", "bonded"]["converged"] is True
    assert rows["10 G", "hertz_mindlin"]["check_fidelity"] == "smoke" and rows["10 G", "bonded"]["modulus_factor"] == 10
    assert rows["grain size", "hertz_mindlin"]["converged"] is True
    lines = "\n".join(ridge_report.convergence_lines(list(rows.values())))
    assert "| Hertz-Mindlin | 10 G | smoke | 3 | 0.200 | 0.010 | smoke | 2 | 0.235 | 0.000 | +0.040 | no |" in lines
    # a check seed the stage lacks is not paired: seed 8's stage run failed
    failed = main.assign(status=np.where((main["seed"] == 8) & (main["model"] == "bonded"), "failed", "ok"))
    row = next(r for r in ridge_models.convergence(failed, check, "smoke", "standard")
               if r["variant"] == "10 G" and r["model"] == "bonded")
    assert row["paired_seeds"] == 1 and row["change_m"] == pytest.approx(0.575 - 0.55)


def test_the_ridge_verifies_the_jointly_calibrated_soil_and_the_cohesion_alone_only_without_one():
    opt = {"friction_soil": 0.19, "rolling_soil": 0.1}
    joint = SimpleNamespace(failed=None, point={"friction_soil": 0.159, "bond_strength_Pa": 6.66e5},
                            config=SimpleNamespace(activation_Pa=None),
                            interval={"friction_soil": (0.155, 0.165), "bond_strength_Pa": (6.0e5, 7.2e5)})
    route = SimpleNamespace(opt_contact=opt, res=SimpleNamespace(
        joint=joint, extension={"calibration": {"chosen_strength_Pa": 7.44e5}}))
    route.res.joint_activated = None
    contact, strength, on, under = study._bonded_soil(route)
    assert contact == {"friction_soil": 0.159, "rolling_soil": 0.1} and strength == 6.66e5 and "φ and c" in on
    assert under is None and opt["friction_soil"] == 0.19  # the optimum's contact is left as it was
    # bonds made under load, where that calibration gave a soil: it is the one verified
    route.res.joint_activated = SimpleNamespace(failed=None, point={"friction_soil": 0.144, "bond_strength_Pa": 5e5},
                                                config=SimpleNamespace(activation_Pa=1e5),
                                                interval={"friction_soil": (0.14, 0.15), "bond_strength_Pa": (4.5e5, 5.5e5)})
    assert study._bonded_soil(route)[1:] == (5e5, on, 1e5)
    route.res.joint_activated = SimpleNamespace(failed="outside", point={}, config=SimpleNamespace(activation_Pa=1e5))
    assert study._bonded_soil(route)[1] == 6.66e5
    for none in (None, SimpleNamespace(failed="outside", point={})):
        route.res.joint = none
        assert study._bonded_soil(route) == (opt, 7.44e5, "the cohesion alone", None)
    planted = _table(lambda m, k: 0.5).assign(height_moulded_m=0.608, height_before_m=0.55)
    res = ridge_models.analyse(planted, FIELD, SIGMA)
    res.soil = {"calibrated_on": "φ and c together", "friction_soil": 0.159, "bond_strength_Pa": 6.66e5}
    text = "\n".join(ridge_report.answer_lines(res.record()) + ridge_report.section_lines(res.record()))
    assert text.count("calibrated on φ and c together (soil friction 0.159, sigma_b 6.66e+05 Pa") == 2
    assert "| bonded | 3 | 0.608 | 0.550 | 0.500 |" in text.replace("bonded soil", "bonded")  # moulded, met, left


def test_under_load_only_the_bonded_soils_ridges_bond_so(tmp_path):
    (tmp_path / "cfg.toml").write_text(config_text())
    cfg = study.load_config(tmp_path / "cfg.toml")
    runner = study.Runner(cfg, tmp_path / "s")
    rc = ridge_models.RidgeConfig(seeds=2, multiples=[0.0, 1.0, 2.0], check={"fidelity": "smoke", "seeds": 2})
    plan, checks, docs = ridge_models.documents(rc, runner, study._contact(cfg, {}), 5e5, 1e-6, 0.2, True, [1, 2],
                                                activation_Pa=1e5)
    under = {(p["model"], p["multiple"]) for p, d in zip(plan + checks, docs, strict=True) if "activation" in d}
    assert under == {("bonded", 1.0), ("sweep", 2.0)}
    assert all(d["activation"]["stress_Pa"] == 1e5 for d in docs if "activation" in d)
    _, _, at_rest = ridge_models.documents(rc, runner, study._contact(cfg, {}), 5e5, 1e-6, 0.2, True, [1, 2])
    assert not any("activation" in d for d in at_rest)
    assert [{k: v for k, v in d.items() if k != "activation"} for d in docs] == at_rest  # nothing else differs
    runner.close()
