"""The periodic ridge (yade_scripts/ridge.py with geometry.periodic) and the extension's ridge stage
(soilstudy/ridge_models.py): one period of an endless ridge, every model moulded alike on the same
specimen, a bonded ridge that stands and one that falls."""

import json
import shutil
from pathlib import Path

import pytest
from conftest import config_text, needs_yade

from soilstudy import extension, simulate

# half the field's ridge and scraper (0.3 m high, 0.6 m foot, a 0.7 m blade) on a 0.7 m period, with the
# smoke aggregates (5-7 cm): 655 aggregates, about 30 s of YADE a run
HALF = {"periodic": True, "length_m": 0.7, "height_m": 0.3, "top_width_m": 0.4, "bottom_width_m": 0.6,
        "scraper_length_m": 0.7, "scraper_height_m": 0.3, "scraper_radius_m": 0.2, "scraper_depth_m": 0.15,
        "anchored_base": True, "numerical_damping": 0.2}


def _ridge_script():
    import sys

    scripts = str(Path(simulate.SCRIPTS))
    if scripts not in sys.path:
        sys.path.insert(0, scripts)
    import ridge

    return ridge


@pytest.mark.parametrize("length", [1.2, 1.6])
def test_the_slot_holds_the_whole_blade_and_nothing_in_front_of_it(length):
    ridge = _ridge_script()
    g = {**simulate.build_params("ridge", "smoke", 1)["geometry"], "periodic": True, "length_m": length}
    x_lead, rad, d_max = -length / 2, 0.03, 0.07
    for side in (1, -1):
        pts = [q for row in ridge.blade_points(g, side, x_lead, n_len=28, n_arc=8) for q in row]
        # every point of the blade, its far end too (1.09 m behind the leading point, beyond half the period)
        assert all(ridge.in_slot(q, rad, g, d_max, x_lead) for q in pts)
        assert min(q[0] for q in pts) < x_lead - length / 2
        # and nothing a quarter of a metre ahead of the blade, or above it
        assert not any(ridge.in_slot((q[0] + 0.25, q[1], q[2]), rad, g, d_max, x_lead) for q in pts)
        assert not any(ridge.in_slot((q[0], q[1], q[2] + 0.2), rad, g, d_max, x_lead) for q in pts if q[2] > 0.55)


def test_a_period_too_short_for_the_blades_or_ends_to_anchor_are_refused():
    with pytest.raises(simulate.ParameterError, match=r"length_m \(its period\) must be at least 1.1"):
        simulate.build_params("ridge", "smoke", 1, overrides={"periodic": True, "length_m": 0.6})
    with pytest.raises(simulate.ParameterError, match="no ends to anchor"):
        simulate.build_params("ridge", "smoke", 1, overrides={"periodic": True, "length_m": 1.2,
                                                              "anchored_ends": True})
    doc = simulate.build_params("ridge", "smoke", 1, overrides={"periodic": True, "length_m": 1.2})
    assert doc["geometry"]["periodic"] is True


# aggregates resting on the periodic ridge's ground when the scene is built, as every model's ridge is
# rebuilt from its fill; 0.3 s later, how many went through it (with ridge.py's collider, or with the
# collider's own sort axis, x, which is the case the check must catch)
_GROUND_PROBE = r"""
import json, math, sys
sys.path.insert(0, sys.argv[1])
import contact, ridge
doc, axis = json.load(open(sys.argv[2])), int(sys.argv[3])
ns = contact.boot(1)
from yade import utils
sc = contact.Scene(ns, doc)
O, g = sc.O, doc["geometry"]
ridge._world(sc, doc, 0.07)
rad = 0.03
for i in range(int(g["length_m"] / (2.2 * rad))):
    for j in range(int(0.5 * g["bottom_width_m"] / (2.2 * rad))):
        c = (-g["length_m"] / 2 + (i + 0.5) * 2.2 * rad, -0.25 * g["bottom_width_m"] + (j + 0.5) * 2.2 * rad, 0.7 * rad)
        O.bodies.appendClumped([utils.sphere((c[0] + 0.3 * rad, c[1], c[2]), 0.7 * rad, material=sc.soil),
                                utils.sphere((c[0] - 0.3 * rad, c[1], c[2]), 0.7 * rad, material=sc.soil)])
made = sum(1 for b in O.bodies if b is not None and b.isClump)
ridge._engines(sc, True)
if axis >= 0:
    next(e for e in O.engines if type(e).__name__ == "InsertionSortCollider").sortAxis = axis
contact.advance(O, int(0.3 / sc.dt))
fell = sum(1 for b in O.bodies if b is not None and b.isClump and b.state.pos[2] < 0)
try:
    ridge._above_ground(O, "the probe")
    message = ""
except RuntimeError as exc:
    message = str(exc)
print(json.dumps({"aggregates": made, "fell": fell, "message": message}))
"""


@needs_yade
def test_no_aggregate_resting_on_the_periodic_ground_goes_through_it(tmp_path):
    import subprocess

    doc = simulate.build_params("ridge", "smoke", 1, overrides={**HALF, "length_m": 1.2})
    (tmp_path / "p.json").write_text(json.dumps(doc))
    (tmp_path / "probe.py").write_text(_GROUND_PROBE)

    def probe(axis):
        r = subprocess.run([simulate.YADE_PYTHON, str(tmp_path / "probe.py"), str(simulate.SCRIPTS),
                            str(tmp_path / "p.json"), str(axis)], capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        return json.loads(r.stdout.strip().splitlines()[-1])

    ours, default = probe(-1), probe(0)
    # 18 along the 1.2 m period, 4 across the middle half of the 0.6 m foot
    assert ours["aggregates"] == default["aggregates"] == 72
    assert ours["fell"] == 0 and ours["message"] == ""
    # the collider's default sort axis misses some of them, and the script's check says so
    assert default["fell"] > 0 and "went through the ground" in default["message"], default


@needs_yade
def test_the_ridge_stage_runs_three_models_and_a_sweep_on_shared_specimens(tmp_path):
    from soilstudy import ridge_models, study

    (tmp_path / "cfg.toml").write_text(config_text())
    cfg = study.load_config(tmp_path / "cfg.toml")
    runner = study.Runner(cfg, tmp_path / "study")
    geometry = {k: v for k, v in HALF.items() if k not in ("numerical_damping", "anchored_base")}
    rc = ridge_models.parse({"seeds": 2, "multiples": [0, 0.01, 1], "overrides": geometry}, "test")
    # the half ridge is 0.3 m high: a field height it can meet when its bonds hold. On the paper's contact
    # parameters, seeds 21 and 22, the linear law's and the hundredth bond's runs of seed 22 blew up (60.7 and
    # 89.6 m/s, one aggregate below the ground); on the tiny study's contact the bonded run of seed 22 did
    res = ridge_models.run(rc, runner, dict(simulate.PAPER_CONTACT), 3e5, extension.LINEAR_BASELINE_Pa, 0.2, True,
                           [21, 22], measured_m=0.29)
    t = res.runs
    assert len(t) == 2 * 4 and (t["status"] == "ok").all(), t["reason"].tolist()
    assert runner.stage_runs[ridge_models.STAGE]["runs"] == 8
    assert res.same_specimens and t.groupby("seed")["specimen_hash"].nunique().eq(1).all()
    assert t["specimen_hash"].nunique() == 2  # two seeds, two ridges
    # one fill kept per seed (the bonds are not part of the fill), and the later runs took it: all six
    # unless, on two workers, a seed's second run started before its first had finished its fill
    assert len(list((tmp_path / "study" / "fills").glob("ridge-fill-*.json"))) == 2
    took = ["the fill from" in (tmp_path / "study" / r / "yade.log").read_text() for r in t["run"]]
    assert sum(took) >= 4 and not any(took[:2]), took
    docs = [json.loads((tmp_path / "study" / r / "params.json").read_text()) for r in t["run"]]
    assert all(d["geometry"]["periodic"] and d["geometry"]["anchored_base"] and d["bonds"]["numerical_damping"] == 0.2
               for d in docs)
    assert sorted({d["bonds"]["bond_strength_Pa"] for d in docs}) == [0.0, extension.LINEAR_BASELINE_Pa, 3e3, 3e5]
    # one moulded height whatever the law; the stations inside the period, away from where the blades started
    for _, runs in t.groupby("seed"):
        assert runs["height_moulded_m"].max() - runs["height_moulded_m"].min() < 1e-3
    results = [json.loads((tmp_path / "study" / r / "result.json").read_text())["metrics"] for r in t["run"]]
    # the stations: the stretch where the blades cut the whole flank during the run, a margin from their start
    lo = -0.35 + max(0.1 * 0.7, 2 * 0.07)
    assert all(m["periodic"] == 1 and m["slot_clumps"] > 0 and lo <= m["stations_m"][0] < m["stations_m"][-1] < 0
               for m in results)
    # the unbonded laws slump and are cut down; a bond of 3e5 Pa keeps the ridge's height, one of a
    # hundredth of it does not: the verification can fail the bonded soil
    h0 = t["height_moulded_m"].mean()
    by = {s["multiple"]: s for s in res.sensitivity}
    assert by[1.0]["height_after_m_mean"] > 0.95 * h0
    assert by[1.0]["height_after_m_mean"] > by[0.01]["height_after_m_mean"] + 0.05
    strong = [m for m, d in zip(results, docs, strict=True) if d["bonds"]["bond_strength_Pa"] == 3e5]
    # about two bonds an aggregate, and the blades break some of them
    assert all(m["bonds_made"] > m["clumps"] and m["bonds_at_end"] < m["bonds_before_scraper"] <= m["bonds_made"]
               for m in strong)
    assert t[t["model"] == "hertz_mindlin"]["height_after_m"].max() < 0.8 * h0
    # the linear law without bonds is not asserted on: on these 5-7 cm aggregates (five across the height)
    # its two seeds kept 0.334 and 0.222 m of 0.305 (the height is the highest grain top near the axis,
    # and one run lifted an aggregate onto it)
    models = {m["model"]: m for m in res.models}
    assert models["bonded"]["seeds"] == 2 and models["bonded"]["error_pct_ci95"] is not None
    bonds_share = next(s for s in res.shares if s["share"] == "bonds")
    assert bonds_share["change_m"] == pytest.approx(models["bonded"]["height_after_m_mean"]
                                                    - models["linear"]["height_after_m_mean"])
    # the cross-section at the middle station: the scraper takes area off the Hertz-Mindlin ridge, and
    # the bonded one keeps more of it
    secs = {(m["model"], m["multiple"]): m for m in res.sections["models"]}
    hm, bonded = secs[("hertz_mindlin", None)], secs[("bonded", 1.0)]
    assert hm["seeds"] == 2 and hm["area_after_m2_mean"] < 0.9 * hm["area_before_m2_mean"]
    assert bonded["area_after_pct_of_moulded"] > hm["area_after_pct_of_moulded"]
    rec = res.record()
    assert set(rec["ridge_models"][0]) >= {"model", "seeds", "height_after_m_mean", "height_after_m_sd", "error_pct"}
    assert set(rec["ridge_sensitivity"][0]) >= {"strength_Pa", "seeds", "height_after_m_mean", "height_after_m_sd"}



@needs_yade
def test_a_run_that_takes_its_seeds_fill_is_the_run_that_made_it(tmp_path):
    """The fill kept for the other runs of a seed: the run that takes it is the run that made it, to the
    last digit (the tiny study's 0.1 m segment, 12 s a run). The stage's test shows the other models of
    a seed starting from it."""
    doc = simulate.build_params("ridge", "smoke", 4, overrides={"length_m": 0.1})
    fills = tmp_path / "fills"
    first = simulate.run("ridge", doc, run_dir=tmp_path / "a", fill_dir=fills)
    assert first.ok, first.reason
    assert len(list(fills.glob("ridge-fill-*.json"))) == 1
    again = simulate.run("ridge", doc, run_dir=tmp_path / "b", fill_dir=fills)
    assert again.ok, again.reason
    assert "the fill from" in (tmp_path / "b" / "yade.log").read_text()
    assert "the fill from" not in (tmp_path / "a" / "yade.log").read_text()
    assert again.metrics == first.metrics and again.steps == first.steps
    assert (tmp_path / "b" / "result.section.csv").read_text() == (tmp_path / "a" / "result.section.csv").read_text()
    # the specimen's hash is of the aggregates read: one moved by a millimetre is another specimen
    (kept,) = fills.glob("ridge-fill-*.json")
    fill = json.loads(kept.read_text())
    fill["clumps"][0][0][0][2] += 1e-3
    kept.write_text(json.dumps(fill))
    moved = simulate.run("ridge", doc, run_dir=tmp_path / "c", fill_dir=fills)
    assert moved.ok and moved.metrics["specimen_hash"] != first.metrics["specimen_hash"]
    # a kept fill cut short is filled again, and the new fill kept
    kept.write_text(kept.read_text()[:1000])
    refilled = simulate.run("ridge", doc, run_dir=tmp_path / "d", fill_dir=fills)
    assert refilled.ok and "unreadable" in (tmp_path / "d" / "yade.log").read_text()
    assert refilled.metrics == first.metrics  # the fill made again is the first one
    z = json.loads(kept.read_text())["clumps"][0][0][0][2]
    assert z == pytest.approx(fill["clumps"][0][0][0][2] - 1e-3, abs=1e-12)


def test_a_fill_kept_by_other_code_is_not_taken(tmp_path):
    """The fill's key holds the scripts' text and the YADE build as well as the document: a fill kept
    before a change to any script is not found after it (a key of the document alone would hand back a
    stale ridge)."""
    ridge = _ridge_script()
    doc = simulate.build_params("ridge", "smoke", 4, overrides={"length_m": 0.1})
    bonded = simulate.build_params("ridge", "smoke", 4, overrides={"length_m": 0.1, "bond_strength_Pa": 3e5})
    other_seed = simulate.build_params("ridge", "smoke", 5, overrides={"length_m": 0.1})
    v = "2023.02a"
    assert ridge.fill_key(doc, v) == ridge.fill_key(bonded, v) != ridge.fill_key(other_seed, v)
    key = ridge.fill_key(doc, v)
    assert ridge.fill_key(doc, "2024.1") != key  # another YADE build
    copy = tmp_path / "scripts"
    shutil.copytree(simulate.SCRIPTS, copy, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "bonds.py").write_text((copy / "bonds.py").read_text() + "\nSETTLE_TOL = 0.03\n")
    import importlib.util

    spec = importlib.util.spec_from_file_location("ridge_copy", copy / "ridge.py")
    moved = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(moved)
    assert moved.fill_key(doc, v) != key
