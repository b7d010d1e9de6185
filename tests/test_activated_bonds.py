"""Bonds made under load (``yade_scripts/activated_bonds.py``): the bonded soil's funnel and periodic
shear test with bonds only where a contact has carried the activation stress times r_min^2."""

import json
import subprocess

from conftest import needs_yade

from soilstudy import mohr_coulomb, simulate

SCRIPT = simulate.SCRIPTS / "activated_bonds.py"
SOIL = {"friction_soil": 0.159, "rolling_soil": 0.106}  # about the jointly calibrated bonded soil's
BONDS = {"bonds.bond_strength_Pa": 6.66e5, "bonds.numerical_damping": 0.2}


def run(tmp_path, test, activation, seed=1):
    doc = simulate.build_params(test, "smoke", seed, contact=SOIL, overrides=BONDS)
    p, r = tmp_path / f"{test}-{activation}.params.json", tmp_path / f"{test}-{activation}.json"
    p.write_text(json.dumps(doc))
    proc = subprocess.run([simulate.YADE_PYTHON, str(SCRIPT), str(activation), str(p), str(r)],
                          capture_output=True, text=True, timeout=1200)
    return proc, json.loads(r.read_text())


def envelope(res):
    loads = res["metrics"]["loads"]
    return mohr_coulomb.fit([x["normal_stress_kPa"] for x in loads], [x["peak_shear_stress_kPa"] for x in loads])


@needs_yade
def test_bonds_made_under_load_give_the_cell_a_cohesion_and_none_form_below_the_activation(tmp_path):
    _, never = run(tmp_path, "simple-shear", 1e12)  # no contact of the cell carries 1e12 r^2
    # the study's way: the stress in the document's activation section, which simulate runs by the wrapper
    doc = simulate.build_params("simple-shear", "smoke", 1, contact=SOIL, overrides={**BONDS, "activation_Pa": 1e5})
    assert simulate.params_hash(doc) != simulate.params_hash({k: v for k, v in doc.items() if k != "activation"})
    sim = simulate.run("simple-shear", doc, run_dir=tmp_path / "loaded")
    loaded = {"status": sim.status, "reason": sim.reason, "metrics": sim.metrics}
    assert never["status"] == loaded["status"] == "ok", (never["reason"], loaded["reason"])
    n, m = never["metrics"], loaded["metrics"]
    assert (m["activation_Pa"], m["activation_period_steps"], n["activation_Pa"]) == (1e5, 20, 1e12)
    _, by_argv = run(tmp_path, "simple-shear", 1e5)  # the same stress on the command line: the same simulation
    assert by_argv["steps"] == sim.steps and by_argv["metrics"] == m
    assert n["specimen_hash"] == m["specimen_hash"]  # the same grains at the same places
    assert n["bonds_made"] == n["bonds_activated"] == 0
    assert all(x["bonds_at_end"] == 0 for x in n["loads"])
    # at 100-400 kPa contacts carry more than 1e5 Pa r^2: they bond while consolidated and sheared
    assert m["bonds_activated"] > m["particles"]
    assert all(x["bonds_at_end"] > 0 for x in m["loads"])
    assert envelope(loaded).cohesion_kPa > envelope(never).cohesion_kPa + 20


@needs_yade
def test_a_funnel_charge_pours_when_its_bonds_need_a_load_and_jams_when_every_contact_bonds(tmp_path):
    _, touch = run(tmp_path, "repose", 0.0)  # every contact bonds as soon as it touches
    _, loaded = run(tmp_path, "repose", 1e5)
    assert touch["status"] == "failed" and "left in the funnel" in touch["reason"]
    assert loaded["status"] == "ok", loaded["reason"]
    m = loaded["metrics"]
    assert m["particles_in_funnel"] < 0.1 * m["particles"]
    assert m["bonds_activated"] < 0.01 * m["particles"]  # the pour's contacts carry far less than 1e5 Pa r^2
    assert 20 < m["repose_angle_deg"] < 50


def test_a_bad_activation_stress_is_refused_in_one_line_and_recorded(tmp_path):
    doc = tmp_path / "doc.json"
    doc.write_text(json.dumps(simulate.build_params("simple-shear", "smoke", 1, overrides=BONDS)))
    for bad, words in (("-1", "stress >= 0"), ("soft", "stress >= 0")):
        r = tmp_path / f"{bad}.json"
        proc = subprocess.run([simulate.YADE_PYTHON, str(SCRIPT), bad, str(doc), str(r)], capture_output=True,
                              text=True, timeout=120)
        assert proc.returncode == 2 and words in proc.stderr and "Traceback" not in proc.stderr
        res = json.loads(r.read_text())
        assert res["status"] == "failed" and words in res["reason"] and "\n" not in res["reason"]
    r = tmp_path / "period.json"
    proc = subprocess.run([simulate.YADE_PYTHON, str(SCRIPT), "1e5", "0", str(doc), str(r)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and "bad period '0'" in json.loads(r.read_text())["reason"]
    # a document with bonds made under load: its own script refuses it (it would bond at rest); the wrapper
    # takes the stress from the section or from the command line, not from both
    sectioned = tmp_path / "sectioned.json"
    sectioned.write_text(json.dumps({**json.loads(doc.read_text()), "activation": {"stress_Pa": 1e5, "period_steps": 20}}))
    for argv, words in (([str(simulate.SCRIPTS / "simple_shear.py"), str(sectioned)], "run by activated_bonds.py"),
                        ([str(SCRIPT), "1e5", str(sectioned)], "give no stress on the command line"),
                        ([str(SCRIPT), str(doc)], "no activation section")):
        r = tmp_path / "refused.json"
        proc = subprocess.run([simulate.YADE_PYTHON, *argv, str(r)], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2 and words in json.loads(r.read_text())["reason"], (argv, proc.stderr[-300:])
        assert "Traceback" not in proc.stderr
    r = tmp_path / "other.json"
    other = tmp_path / "other-doc.json"
    other.write_text(json.dumps({**json.loads(doc.read_text()), "test": "triaxial"}))
    proc = subprocess.run([simulate.YADE_PYTHON, str(SCRIPT), "1e5", str(other), str(r)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and "not 'triaxial'" in json.loads(r.read_text())["reason"]


def test_a_stored_bench_run_is_reused_only_while_the_files_it_ran_are_unchanged(tmp_path):
    import shutil
    import sys

    sys.path.insert(0, str(simulate.SCRIPTS.parent / "bench"))
    import activated_bonds as bench

    stored = simulate.SCRIPTS.parent / "results" / "activated-bonds"
    rest, loaded = tmp_path / "rest", tmp_path / "loaded"
    shutil.copytree(stored / "repose-smoke-seed1-at-rest", rest)
    shutil.copytree(stored / "repose-smoke-seed1-activated-100000", loaded)
    for folder, activation in ((rest, None), (loaded, 1e5)):
        doc = json.loads((folder / "params.json").read_text())
        kept, now = json.loads((folder / "versions.json").read_text()), bench.versions(doc, activation, None)
        assert bench._same(kept, now, "repose")  # its own versions, or earlier ones of the same simulation
        for k in kept:
            assert not bench._same({**kept, k: "0" * 16}, now, "repose"), k  # another file, another period
    earlier = next(v for v, test in bench.EARLIER["test"].items() if test == "repose")
    now = bench.versions(doc, 1e5, None)
    assert bench._same({**now, "test": earlier}, now, "repose")
    assert not bench._same({**now, "test": earlier}, now, "simple-shear")  # an earlier version of another test's files
    assert not bench._same({**now, "period": 5}, now, "repose")
    assert bench.run(json.loads((loaded / "params.json").read_text()), 1e5, tmp_path, "loaded") == \
        json.loads((stored / "repose-smoke-seed1-activated-100000" / "result.json").read_text())  # reused, not run
    assert json.loads((loaded / "versions.json").read_text()) == bench.versions(
        json.loads((loaded / "params.json").read_text()), 1e5, None)  # carried over to the files of now
    doc = json.loads((rest / "params.json").read_text())
    assert bench.versions(doc, None, None) != bench.versions(doc, 1e5, 20) != bench.versions(doc, 1e5, 5)
