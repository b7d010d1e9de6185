"""The study pipeline: config checks (fast), and the whole chain, resume, failure and Dask
with real YADE runs at smoke fidelity on a small study (tests/data/tiny_study.toml)."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pytest
from conftest import config_text, needs_yade

from soilstudy import simulate, study
from soilstudy.errors import ConfigError, SoilstudyError
from soilstudy.runner import RETRY_SEED_SHIFT

HERE = Path(__file__).resolve().parent


def _variant(tmp_path, edit, name="cfg.toml"):
    text = config_text()
    text = edit(text)
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("edit,msg", [
    (lambda t: t.replace("[path]\n", "[path]\ncolour = 1\n"), "unknown key"),
    (lambda t: t + "\n[extras]\nx = 1\n", "unknown section"),
    (lambda t: t.replace("low = 0.3\nhigh = 0.7", "low = 0.7\nhigh = 0.3"), "must be below"),
    (lambda t: t.replace("repose_angle_deg = { low = 10.0, high = 50.0 }",
                         "repose_angle_deg = { low = 10.0, high = 95.0 }"), "low < high <= 90"),
    (lambda t: t.replace("repose_angle_deg = { low = 10.0, high = 50.0 }",
                         "repose_angle_deg = { low = 40.0, high = 50.0 }"), "outside its goal limits"),
    (lambda t: t.replace('measured_dir = "', 'measured_dir = "/nonexistent'), "is missing"),
    (lambda t: t.replace("n_particles = 750", "n_particles = -5"), "overrides"),
    (lambda t: t.replace("n_particles = 750", "particle_count = 750"), "unknown parameter"),
    (lambda t: t.replace("high = 0.9", "high = 7.0"), "physical limits"),
    (lambda t: t.replace('fidelity = "smoke"', 'fidelity = "ultra"'), "fidelity"),
    (lambda t: t.replace("max_factors = 2", "max_factors = 0"), "max_factors must be at least 1"),
    (lambda t: t.replace("max_factors = 2\n", ""), "'max_factors' is missing"),
    (lambda t: t.replace("bond_strengths_Pa = [1e6]", "bond_strengths_Pa = [1e6, 3e4]"), "ascending"),
    (lambda t: t.replace("numerical_damping = 0.2", "numerical_damping = 2"), r"numerical_damping must lie in \[0, 0.9\]"),
    (lambda t: t.replace("anchored_base = true\n", ""), r"\[extension\]: missing key\(s\) anchored_base"),
    (lambda t: "extension = 3\n" + t[:t.index("[extension]")], r"\[extension\] must be a table"),
    (lambda t: t.replace("bond_strengths_Pa = [1e6]", "bond_strengths_Pa = [1e-6, 3e4]"), "above 0.001 Pa"),
    (lambda t: t.replace("repose_seeds = 1", "repose_seeds = -1"), "repose_seeds must be a whole number"),
])
def test_bad_config_fails_before_any_run(tmp_path, edit, msg):
    p = _variant(tmp_path, edit)
    t0 = time.time()
    with pytest.raises(ConfigError, match=msg):
        study.load_config(p)
    assert time.time() - t0 < 5
    assert not (tmp_path / "runs").exists()


def test_carry_forward_keeps_the_smallest_p_values():
    # two responses, four planted effects of sizes 10 > 6 > 3 > 1.5 with the same noise in both
    # responses (one residual mean square), so the p-values rank as the effects do
    import numpy as np

    from soilstudy import doe, screening
    space = doe.load_factor_space(HERE.parent / "study.toml")
    for seed in range(20):
        d = doe.plackett_burman(space, seed=seed)
        e = np.random.default_rng(seed).normal(0, 0.3, len(d))
        d["a"] = 30 + 10 * d["X2"] + 3 * d["X6"] + e
        d["b"] = 20 + 6 * d["X5"] + 1.5 * d["X1"] + e
        screens = {r: screening.screen(d, r, space.symbols, ["X8", "X9", "X10", "X11"]) for r in ("a", "b")}
        assert {"X1", "X2", "X5", "X6"} <= set(screens["a"].significant + screens["b"].significant)
        kept, dropped = study.carry_forward(screens, space.symbols, 3)
        assert kept == ["X2", "X5", "X6"] and "X1" in dropped
        assert study.carry_forward(screens, space.symbols, 1)[0] == ["X2"]
        kept, dropped = study.carry_forward(screens, space.symbols, 7)
        assert {"X1", "X2", "X5", "X6"} <= set(kept) and dropped == []


def test_progress_estimate_ignores_reused_runs(tmp_path):
    import io

    p = study.Progress(tmp_path, workers=2, stream=io.StringIO())
    p.start("screening", 10)
    for _ in range(4):  # found in the folder: no time
        p.tick(None, True)
    def strict(text):  # NaN is not JSON: jq and JavaScript refuse it
        return json.loads(text, parse_constant=lambda c: pytest.fail(f"progress.json holds {c}"))

    assert strict((tmp_path / "progress.json").read_text())["stage_left_s"] is None
    p.tick(300.0, True)
    p.tick(100.0, False)
    info = strict((tmp_path / "progress.json").read_text())
    assert (info["done"], info["failed"]) == (6, 1)
    assert info["stage_left_s"] == pytest.approx(2 * 200.0)  # 4 runs left on 2 workers at 200 s each


def test_cli_bad_config_exits_2(tmp_path):
    p = _variant(tmp_path, lambda t: t.replace("[path]\n", "[path]\ncolour = 1\n"))
    r = subprocess.run([sys.executable, "-m", "soilstudy", "study", "--config", str(p), "--out", str(tmp_path / "s")],
                       capture_output=True, text=True, timeout=300)  # a guard against a hang (loaded, it took over 60 s)
    assert r.returncode == 2 and "unknown key" in r.stderr and "Traceback" not in r.stderr


def test_lock_refuses_a_second_study(tmp_path):
    import fcntl

    cfg = study.load_config(_variant(tmp_path, lambda t: t))
    folder = tmp_path / "s"
    folder.mkdir()
    with open(folder / ".lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(SoilstudyError, match="another study"):
            study.run_study(cfg, folder)


@dataclass
class Chain:
    cfg_path: Path
    folder: Path
    res: study.StudyResult  # the start that finished the study
    finished: dict  # result.json -> its mtime, of the runs the killed start had finished
    status: dict  # result.json -> its status
    orphans: list  # YADE processes of the killed start still running after it died


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """The whole chain on the small study, started as `soilstudy study` and killed after four finished
    runs (like a power cut: the study and its YADE processes die at once), then started again here."""
    folder = tmp_path_factory.mktemp("chain")
    # the cell at the optimum sheared on, to a strain other than the tiny study's 0.05 (the last stage)
    # and the joint calibration on the extension's one seed: its four runs, and its refusal (three seeds needed)
    cfg_path = _variant(folder, lambda t: t + "\n[critical_state]\nseeds = 2\nshear_strain = 0.08\n"
                        "\n[joint]\nfriction_scales = [0.5, 1.0]\nbond_strengths_Pa = [5e5, 1e6]\n")
    out = folder / "study"
    finished, status, orphans = _kill_after_four_runs(cfg_path, out)
    res = study.run_study(study.load_config(cfg_path), out)
    return Chain(cfg_path, out, res, finished, status, orphans)


@needs_yade
def test_whole_chain_at_smoke(chain):
    folder, res = chain.folder, chain.res
    s = json.loads((folder / "summary.json").read_text())
    assert (folder / "report.md").exists() and (folder / "report.html").exists()
    for name in ("plackett_burman", "path", "surface", "confirmation"):
        assert (folder / f"{name}.csv").exists()
    assert len(res.tables["plackett_burman"]) == 8
    runs = s["runs"]  # two workers: process time over in-flight time lies in (1, 2]
    assert 1.0 < runs["parallel_speedup"] <= 2.05
    assert 0 <= runs["pipeline_s"] < runs["study_wall_s"]
    assert 1 <= len(s["significant"]) <= 3
    assert 0 <= s["desirability"] <= 1
    for f in res.surface_space.factors:  # the optimum lies in the surface's region
        assert f.low - 1e-9 <= s["optimum"][f.name] <= f.high + 1e-9
    for r in study.RESPONSES:
        c = s["confirmation"][r]
        assert c["n"] == 1 and c["mean"] is not None
    assert 0 < s["confirmation"]["repose_angle_deg"]["mean"] < 90
    assert s["ridge"]["status"] == "ok" and 0 < s["ridge"]["height_after_m"] < 1
    ex = s["extension"]  # Hertz-Mindlin, the linear law and the bonded soil on one seed, then the ridge on its seed
    models = list(res.tables["extension_shear"]["model"])
    assert models == ["hertz_mindlin", "linear"] + ["bonded"] * len(ex["bond_strengths_Pa"])
    assert (folder / "extension_shear.csv").exists() and (folder / "figures" / "bond_calibration.png").exists()
    assert [sh["model"] for sh in ex["shares"]] == models
    assert "calibration" in ex or "calibration_failed" in ex
    if "ridge" in ex:
        assert ex["ridge"]["seed"] == s["ridge"]["seed"]
        # a calibrated strength is poured through the funnel, on a seed of its own: an angle, or why none
        rep = ex["repose"]
        assert rep["bond_strength_Pa"] == ex["calibration"]["chosen_strength_Pa"] and len(rep["runs"]) == 1
        (run,) = rep["runs"]
        assert run["seed"] not in {s["ridge"]["seed"], *ex["seeds"]}
        doc = json.loads((folder / run["run"] / "params.json").read_text())
        assert doc["bonds"]["bond_strength_Pa"] == rep["bond_strength_Pa"] and doc["test"] == "repose"
        assert (run["repose_angle_deg"] is None) == (run["status"] != "ok") and (run["reason"] == "") == (run["status"] == "ok")
        assert "The bonded soil in the funnel at sigma_b" in (folder / "report.md").read_text()
    text = (folder / "report.md").read_text()
    for heading in ("Plackett-Burman", "Path", "Response surfaces", "Optimum", "Confirmation", "ridge",
                    "Extension: a bonded soil", "11. The critical state at the optimum"):
        assert heading in text
    # the critical state: the optimum's contact, sheared to 0.08 on two seeds no other stage used
    cs = s["critical_state"]
    cs_runs = set(res.tables["critical_state"]["run"])
    assert cs["shear_strain"] == 0.08 and len(cs["seeds"]) == 2 == len(cs_runs)
    assert cs["critical_friction_angle_deg"][2] == 2
    others = {json.loads((d / "params.json").read_text())["seed"] for d in (folder / "runs").iterdir()
              if f"runs/{d.name}" not in cs_runs}
    assert not set(cs["seeds"]) & others
    for run in cs_runs:
        doc = json.loads((folder / run / "params.json").read_text())
        assert doc["test"] == "simple-shear" and doc["geometry"]["shear_strain"] == 0.08
        for name, v in s["optimum"].items():
            assert doc["contact"][study.CONTACT_KEY[name]] == pytest.approx(v)
    assert "**Critical state** (the cell at the optimum sheared to γ = 0.08, section 11): φ = " in text
    card = json.loads((folder / "material.json").read_text())["critical_state"]
    assert card["friction_angle_deg"] == cs["critical_friction_angle_deg"] and card["reached"] == cs["reached"]
    # the joint calibration ran its design on the extension's seed, and refused to calibrate on one seed
    jt = s["extension"]["joint"]
    assert jt["seeds"] == s["extension"]["seeds"] and jt["runs"] == 4 == len(res.tables["joint_runs"])
    assert "1 seeds: the specimen's scatter needs at least three" in jt["failed"] and jt["confirmation"] == {}
    assert "## 12. The extended soil calibrated on φ and c together" in text and "**No joint calibration**" in text
    assert (folder / "joint_runs.csv").exists()


@needs_yade
def test_a_point_that_fails_twice_is_recorded_and_reported(chain):
    """Two of the tiny study's screening funnels (friction 0.2, rolling 0.02) spread their grains into a
    heap with no flank: a real failure of the run, retried once on another seed, then a missing point."""
    folder, res = chain.folder, chain.res
    assert res.missing, "no point failed: the test did not exercise the failure path"
    failed = set()  # (contact, seed) of the failed runs
    for p in (folder / "runs").glob("*/result.json"):
        r = json.loads(p.read_text())
        if r["status"] == "failed":
            assert r["reason"], p  # a failed run says why
            failed.add((json.dumps(r["params"]["contact"], sort_keys=True), r["params"]["seed"]))
    # the first attempt and its retry on the point's seed + RETRY_SEED_SHIFT, both kept
    twice = [(c, seed) for c, seed in failed if (c, seed + RETRY_SEED_SHIFT) in failed]
    assert len(twice) >= len(res.missing)
    text = (folder / "report.md").read_text()
    for m in res.missing:
        assert f"- missing: {m}" in text
    pb = res.tables["plackett_burman"]
    screening = [m for m in res.missing if m.startswith("Plackett-Burman")]
    assert screening and (pb["missing"] != "").sum() == len(screening)
    # the analysis went on without them: the screening's ANOVA has fewer runs than the design
    assert res.screening["repose_angle_deg"].anova.loc["Total", "df"] == len(pb) - 1 - len(screening)


@needs_yade
def test_the_runs_at_the_optimum_keep_both_workers_busy(chain):
    # the ridge (and the bonded ridge) used to run alone, one worker idle; now the runs at the optimum
    # start together, so another run is in flight for most of a ridge's time (params.json is written
    # when a run starts, result.json when it ends)
    folder = chain.folder
    s = json.loads((folder / "summary.json").read_text())
    spans = {d.name: ((d / "params.json").stat().st_mtime, (d / "result.json").stat().st_mtime)
             for d in (folder / "runs").iterdir() if (d / "result.json").exists()}
    ridges = [s["ridge"]["run_dir"]] + ([s["extension"]["ridge"]["run_dir"]] if "ridge" in s["extension"] else [])
    for run in ridges:
        name = Path(run).name
        a, b = spans[name]
        beside = [max(0.0, min(b, d) - max(a, c)) for n, (c, d) in spans.items() if n != name]
        assert sum(beside) > 0.5 * (b - a), f"{name} ran alone for more than half its time"


@needs_yade
def test_every_warning_of_the_runs_used_is_in_the_report(chain):
    import csv

    folder = chain.folder
    runs = {d: json.loads((d / "result.json").read_text()) for d in (folder / "runs").iterdir()}

    def key(rj, seed_shift=0):
        p = rj["params"]
        return p["test"], json.dumps(p["contact"], sort_keys=True), p["seed"] + seed_shift

    # a failed run whose point was retried (the retry's seed is the first seed + 100000) is not used
    retried = {key(rj, -100_000) for rj in runs.values()}
    used = {d: rj for d, rj in runs.items() if rj["status"] == "ok" or key(rj) not in retried}
    stored = sorted((os.path.relpath(d, folder), w) for d, rj in used.items() for w in rj["warnings"])
    with open(folder / "run_warnings.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted((r["run"], r["warning"]) for r in rows) == stored
    text = (folder / "report.md").read_text()
    if stored:
        assert f"{len(stored)} warnings from {len({d for d, _ in stored})} of the runs used" in text
    else:
        assert "No run used by the analysis raised a warning." in text


def test_warning_kinds_hide_the_numbers_only():
    from soilstudy.report import warning_kind

    a = warning_kind("1258 particles left in the funnel: the funnel jammed (heap 53 mm high, outlet at 100 mm)")
    b = warning_kind("2 particles left in the funnel: the funnel jammed (heap 7.5 mm high, outlet at 40 mm)")
    assert a == b == "# particles left in the funnel: the funnel jammed (heap # mm high, outlet at # mm)"
    assert warning_kind("soil-soil contacts: e = 0.45, not 1e-3") == "soil-soil contacts: e = #, not #"
    assert warning_kind("heap 5 mm high") != warning_kind("heap 5 mm wide")


@needs_yade
def test_cli_stop_after_reports_the_stages_done_from_the_stored_runs(chain, tmp_path):
    cfg_path, folder = chain.cfg_path, chain.folder
    copy = tmp_path / "copy"
    shutil.copytree(folder / "runs", copy / "runs")  # the runs alone: the report is written afresh
    out = subprocess.run([sys.executable, "-m", "soilstudy", "study", "--config", str(cfg_path), "--out", str(copy),
                          "--stop-after", "path"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "stopped after the path" in out.stdout
    s = json.loads((copy / "summary.json").read_text())
    assert s["runs"]["executed"] == 0 and s["runs"]["reused"] > 0  # nothing simulated again
    assert (copy / "path.csv").exists() and not (copy / "surface.csv").exists()
    bad = subprocess.run([sys.executable, "-m", "soilstudy", "study", "--config", str(cfg_path), "--out", str(copy),
                          "--stop-after", "optimum"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--stop-after" in bad.stderr and "Traceback" not in bad.stderr


@needs_yade
def test_study_notebook_redoes_the_figures_from_the_folder(chain):
    from conftest import execute_notebook

    folder = chain.folder
    assert execute_notebook("study.ipynb", SOILSTUDY_STUDY=str(folder)) == 4


@needs_yade
def test_rerun_reuses_every_finished_point(chain):
    cfg_path, folder, first = chain.cfg_path, chain.folder, chain.res
    before = {p: p.stat().st_mtime for p in (folder / "runs").glob("*/result.json")}
    res = study.run_study(study.load_config(cfg_path), folder)
    assert res.runner_stats["executed"] == 0
    assert res.runner_stats["reused"] == first.runner_stats["executed"] + first.runner_stats["reused"]
    assert {p: p.stat().st_mtime for p in (folder / "runs").glob("*/result.json")} == before
    assert res.optimum.natural == first.optimum.natural
    # each stage used the same runs, with their stored YADE time; the starts are accounted for
    assert res.runner_stats["stage_runs"] == first.runner_stats["stage_runs"]
    assert sum(s["runs"] for s in res.runner_stats["stage_runs"].values()) == res.runner_stats["reused"]
    # three starts: the killed one (it counted the runs whose end it saw), the one that finished, this one
    starts = json.loads((folder / "starts.json").read_text())
    assert [s["executed"] for s in starts[1:]] == [first.runner_stats["executed"], 0]
    assert starts[0]["executed"] <= len(chain.finished)
    # their CPU time; a run whose study was killed before it reaped the process has only its wall time
    killed_yade_s = sum(simulate.load_result(p.parent).yade_s for p in chain.finished)
    assert starts[1]["yade_s"] + killed_yade_s == pytest.approx(
        sum(s["yade_s"] for s in res.runner_stats["stage_runs"].values()))
    assert res.runner_stats["used_yade_s"] == pytest.approx(starts[1]["yade_s"] + killed_yade_s)
    assert "started 3 times" in (folder / "report.md").read_text()


def _screening_only(text):
    """Stop after the screening, with smaller funnels (600 grains, 1 s): these tests are about what the
    pipeline does with runs, not about the runs' numbers."""
    return (text.replace("seed = 11\n", 'seed = 11\nstop_after = "screening"\n')
            .replace("n_particles = 750, max_sim_time_s = 1.6", "n_particles = 600, max_sim_time_s = 1.0"))


def _yade_left(folder, wait_s=10.0):
    """The YADE processes still running in the study folder after ``wait_s`` (their command lines name it)."""
    t0 = time.time()
    while True:
        out = subprocess.run(["pgrep", "-f", f"{folder}/runs/"], capture_output=True, text=True).stdout.split()
        if not out or time.time() - t0 > wait_s:
            return out
        time.sleep(0.2)


def _screening_cfg(tmp_path, name):
    return _variant(tmp_path, _screening_only, name)


def _kill_after_four_runs(cfg, folder):
    """Start `soilstudy study` on ``cfg`` and kill it and its YADE processes at once (kill -9 of its
    process group) as soon as four runs have finished; the finished runs' result.json with their
    mtimes and statuses, and the YADE processes left running."""
    proc = subprocess.Popen([sys.executable, "-m", "soilstudy", "study", "--config", str(cfg), "--out", str(folder)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    t0 = time.time()
    while time.time() - t0 < 900:
        done = list((folder / "runs").glob("*/result.json")) if (folder / "runs").exists() else []
        if len(done) >= 4:
            break
        time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    orphans = _yade_left(folder)
    finished = {p: p.stat().st_mtime for p in (folder / "runs").glob("*/result.json")}
    return finished, {p: json.loads(p.read_text())["status"] for p in finished}, orphans


@needs_yade
def test_interrupted_study_resumes_without_rerunning(chain):
    # the chain's first start was killed in the screening (16 runs) after four finished runs
    finished, status, res = chain.finished, chain.status, chain.res
    assert chain.orphans == []  # the YADE processes died with the study (they run in sessions of their own)
    assert 4 <= len(finished) < 16
    assert set(status.values()) <= {"ok", "failed"}  # nothing half-written passes for a result
    assert res.runner_stats["reused"] == len(finished)
    # everything else ran once: the runs that were missing, and the retries of failed runs (which
    # have seeds of their own)
    stored = list(chain.folder.glob("runs/*/result.json"))
    assert res.runner_stats["executed"] == len(stored) - len(finished)
    for p, m in finished.items():
        assert p.stat().st_mtime == m


def _screening_of_the_chain(tmp_path, chain):
    """A copy of the chain's folder and the small study's config stopped after the screening."""
    cfg = study.load_config(_variant(tmp_path, lambda t: t.replace("seed = 11\n", 'seed = 11\nstop_after = "screening"\n'),
                                     "screen.toml"))
    copy = tmp_path / "copy"
    shutil.copytree(chain.folder, copy, ignore=shutil.ignore_patterns(".lock"))
    return cfg, copy


@needs_yade
def test_cli_study_that_stops_after_the_screening(chain, tmp_path):
    cfg, copy = _screening_of_the_chain(tmp_path, chain)  # every run is in the folder: nothing is simulated
    out = subprocess.run([sys.executable, "-m", "soilstudy", "study", "--config", str(tmp_path / "screen.toml"),
                          "--out", str(copy)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "stopped after the screening" in out.stdout and "Traceback" not in out.stderr
    assert json.loads((copy / "summary.json").read_text())["runs"]["executed"] == 0


@needs_yade
def test_dask_gives_the_same_results_as_local(tmp_path, chain):
    """Two of the chain's screening runs (a funnel and a shear cell, one on each Dask worker), removed
    from a copy of its folder, are run again on a Dask cluster: each comes back with the same status,
    steps and metrics, and the screening table with the same responses.

    To the last digit, mostly; but once (fresh clone of 3265063) a funnel of the chain, run by its
    resumed start beside three other YADE processes, came out 2.6e-7 off in its angle (8.0613107 deg
    against 8.0613128) in the same 8931 steps, and its document rerun four times (two environments,
    each core alone) gave 8.0613128 every time. The cause is not found, so the numbers are compared to
    1e-5 of their size: far below any seed's scatter, far above that difference."""
    from distributed import Client, LocalCluster

    cfg, copy = _screening_of_the_chain(tmp_path, chain)
    points = len(chain.res.tables["plackett_burman"])  # the screening's seeds follow the study's seed
    first = [p for p in sorted((copy / "runs").glob("*/result.json"))
             if cfg.seed < json.loads(p.read_text())["params"]["seed"] <= cfg.seed + points]
    removed = [p for t in ("repose", "simple-shear") for p in [q for q in first if q.parent.name.startswith(t)][:1]]
    local_results = {p.parent.name: json.loads(p.read_text()) for p in removed}
    for p in removed:
        shutil.rmtree(p.parent)
    environ = dict(os.environ)  # a LocalCluster sets OMP_NUM_THREADS=1 and others in this process for good
    try:
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
                Client(cl) as client:
            dask = study.run_study(cfg, copy, client=client)
    finally:
        os.environ.clear()
        os.environ.update(environ)
    assert dask.runner_stats["executed"] == len(removed) == 2
    for name, before in local_results.items():
        again = json.loads((copy / "runs" / name / "result.json").read_text())
        assert (again["status"], again["steps"]) == (before["status"], before["steps"]), name
        assert _same(again["metrics"], before["metrics"]), (name, again["metrics"], before["metrics"])
    cols = list(study.RESPONSES)
    pd.testing.assert_frame_equal(dask.tables["plackett_burman"][cols], chain.res.tables["plackett_burman"][cols],
                                  check_exact=False, rtol=1e-5)


def _same(a, b, rel=1e-5) -> bool:
    """``a`` and ``b`` alike: numbers within ``rel`` of their size, everything else equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k], rel) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y, rel) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float | int) and not isinstance(b, bool):
        return a == pytest.approx(b, rel=rel, abs=1e-12)
    return a == b and type(a) is type(b)


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as nohup, or a shell's background job, starts a command


@needs_yade
@pytest.mark.parametrize("parent", ["default", "ignores SIGINT"])
def test_ctrl_c_ends_the_study_and_its_simulations(tmp_path, parent):
    cfg = _screening_cfg(tmp_path, "ctrlc.toml")
    folder = tmp_path / "s"
    # a study started by a parent that ignores SIGINT inherits that, and (before it set its own
    # handler) ran on to its end after Ctrl-C
    proc = subprocess.Popen([sys.executable, "-m", "soilstudy", "study", "--config", str(cfg), "--out", str(folder)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_ignore_sigint if parent != "default" else None)
    t0 = time.time()
    while not list(folder.glob("runs/*/yade.log")) and time.time() - t0 < 120:
        time.sleep(0.2)
    time.sleep(2.0)  # both workers have a simulation under way
    assert len(_yade_left(folder, wait_s=0)) >= 1
    proc.send_signal(signal.SIGINT)
    t1 = time.time()
    _, err = proc.communicate(timeout=60)
    assert time.time() - t1 < 15  # not after the stage's remaining runs
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    assert _yade_left(folder, wait_s=2.0) == []
    for p in folder.glob("runs/*/result.json"):  # a killed run leaves nothing that passes for a result
        assert json.loads(p.read_text())["status"] in ("ok", "failed")


def test_the_surface_spans_one_path_step_in_every_factor_so_a_minor_factor_shows():
    # a path led by soil friction that barely moves surface energy (the standard study's moved it
    # 0.022 coded units a step against soil friction's 0.5); a planted surface-energy effect of 12 deg
    # over the screening range, in the Box-Behnken's noise of 1.5 deg (the study's pure error)
    import numpy as np

    from soilstudy import doe, rsm
    cfg = study.load_config(HERE.parent / "study.toml")
    screen = cfg.space.subset(["friction_soil", "rolling_soil", "surface_energy"])
    path = doe.steepest_path({"X2": -20.0, "X3": -8.0, "X4": 0.9}, screen, step=0.5, n_steps=2, limits=study.LIMITS)
    centre = {n: float(path.loc[2, n]) for n in screen.names}
    region = study.surface_space(screen, screen.names, centre, 0.5)
    for f in region.factors:  # a path step (0.5 coded) either side: half the screening's width
        g = screen[f.name]
        assert f.high - f.low == pytest.approx((g.high - g.low) / 2, rel=1e-9)
        assert (f.low + f.high) / 2 == pytest.approx(centre[f.name], rel=1e-9)
    friction = region["friction_soil"]  # the path's step 2: 0.55 - 2 * 0.175
    assert friction.low == pytest.approx(0.025) and friction.high == pytest.approx(0.375)
    wide = study.surface_space(screen, ["friction_soil"], {"friction_soil": 0.1}, 1.0)["friction_soil"]
    assert (wide.low, wide.high) == (0.0, pytest.approx(0.45))  # cut at the physical limit, not moved

    design = doe.box_behnken(region, center=5, seed=1)
    per_j = 12.0 / (screen["surface_energy"].high - screen["surface_energy"].low)
    found = 0
    for seed in range(40):
        noise = np.random.default_rng(seed).normal(0, 1.5, len(design))
        y = 30 + 40 * design["friction_soil"] + per_j * design["surface_energy"] + noise
        fit = rsm.fit(design.assign(repose=y), "repose", region, order="quadratic")
        found += fit.anova.loc["C", "p"] < 0.05
    # surface energy spans 0.5 J/m2 here: its 6 deg shows in nearly every replicate; across the
    # path's own increment (0.045 coded units, 0.0225 J/m2: 0.27 deg) it showed in 3 of the 40 (tried)
    assert found >= 36


def test_the_report_says_which_goal_rests_on_scatter_and_which_factors_the_others_leave_open():
    from types import SimpleNamespace

    import numpy as np

    from soilstudy import desirability, doe, doe_report, rsm

    space = rsm.space_from_ranges(["a", "b", "c"], [0, 0, 0], [1, 1, 1])
    design = doe.box_behnken(space, center=5)
    x = space.coded(design)[space.symbols].to_numpy()
    rng = np.random.default_rng(3)
    table = design.assign(effect=5 + 4 * x[:, 0] + rng.normal(0, 0.3, len(x)), noise=rng.normal(0, 1, len(x)))
    fits = {r: rsm.fit(table, r, space) for r in ("effect", "noise")}
    goals = [desirability.Goal("effect", "target", 0, 10, target=6), desirability.Goal("noise", "target", -3, 3, target=0)]

    def to_nat(v):
        return {f.name: float(f.to_natural(u)) for f, u in zip(space.factors, v, strict=True)}

    models = {r: f.predict_coded for r, f in fits.items()}
    opt = desirability.optimize_desirability(models, goals, space.symbols, to_nat)
    gs = desirability.goal_set(models, goals[:1], space.symbols, to_nat)
    weak = rsm.weak_models(fits, list(opt.d))
    res = SimpleNamespace(optimum=opt, fits=fits, weak=weak, tables={"goal_set": gs}, surface_space=space)
    text = "\n".join(doe_report.weak_lines(res, table))
    assert "The model of noise predicts no better than the mean" in text and "The model of effect" not in text
    # effect = 6 pins a near coded 0.25 (natural 0.625; the fitted model's terms in b, c and the squares,
    # all scatter, widen the band), and b and c are left open over their whole range
    a_lo, a_hi = (float(v) for v in re.search(r"a (\S+) to (\S+) \(of 0 to 1\)", text).groups())
    assert a_lo < 0.625 < a_hi and a_hi - a_lo < 0.25
    for f in ("b", "c"):
        lo, hi = (float(v) for v in re.search(rf"; {f} (\S+) to (\S+) \(of 0 to 1\)", text).groups())
        assert lo < 0.05 and hi > 0.95
    assert "Without the weak goals" not in "\n".join(doe_report.weak_lines(
        SimpleNamespace(optimum=opt, fits=fits, weak=weak, tables={}, surface_space=space), table))
    # an optimum on the edge of a (pinned by effect = 6 to a band of about 0.5 coded units) is a finding;
    # on the edge of b, which effect's goal leaves open, it is the noise's choice
    edged = desirability.Optimum(coded={"A": 1.0, "B": 1.0, "C": 0.2}, natural=to_nat([1.0, 1.0, 0.2]),
                                 predictions=opt.predictions, d=opt.d, D=opt.D, region="cube", n_starts=1)
    res = SimpleNamespace(optimum=edged, fits=fits, weak=weak, tables={"goal_set": gs}, surface_space=space)
    assert doe_report.edge_left_open(res) == ["b"]
    text = "\n".join(doe_report.edge_lines(res))
    assert "2 of 3 factors at the edge" in text and "For a the search stopped at the boundary" in text
    assert re.search(r"For b the edge is not a finding: .*\(b 0\.0\d* to 0\.9\d*;", text)
    assert doe_report.edge_left_open(SimpleNamespace(optimum=edged, tables={}, surface_space=space)) == []
