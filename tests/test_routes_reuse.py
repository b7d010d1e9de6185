"""The route comparison's runner reads a study's finished runs instead of running them again
(``bench/compare_routes.py --reuse``), and counts their YADE time in the route's."""

import json
import sys
from pathlib import Path

from conftest import ROOT, config_text

sys.path.insert(0, str(ROOT / "bench"))
import routes_common as rc  # noqa: E402

from soilstudy import study  # noqa: E402


def _stored(folder: Path, name: str, status: str, cpu_s: float):
    d = folder / "runs" / name
    d.mkdir(parents=True)
    (d / "result.json").write_text(json.dumps({"status": status, "cpu_s": cpu_s}))
    return d


def test_only_the_finished_runs_of_the_study_are_linked_and_its_own_are_kept(tmp_path):
    (tmp_path / "cfg.toml").write_text(config_text())
    cfg = study.load_config(tmp_path / "cfg.toml")
    done = _stored(tmp_path / "study", "repose-aaaa", "ok", 100.0)
    _stored(tmp_path / "study", "repose-bbbb", "failed", 5.0)
    _stored(tmp_path / "route", "repose-aaaa", "ok", 7.0)  # the route ran it first: its run stays
    rc.runner_for("yade", cfg, tmp_path / "route", tmp_path / "study")
    runs = tmp_path / "route" / "runs"
    assert not (runs / "repose-bbbb").exists()  # a failed run is run again by the route, not read
    assert not (runs / "repose-aaaa").is_symlink() and json.loads((runs / "repose-aaaa" / "result.json").read_text())["cpu_s"] == 7.0
    fresh = rc.runner_for("yade", cfg, tmp_path / "other", tmp_path / "study")
    assert (tmp_path / "other" / "runs" / "repose-aaaa").resolve() == done.resolve()
    assert rc.yade_h(fresh) == 0.0  # nothing used yet


def test_the_planted_soil_costs_no_yade_time():
    assert rc.yade_h(rc.runner_for("planted", None, Path("unused"))) == 0.0


def test_a_route_that_reads_a_study_run_counts_its_cpu_time(tmp_path):
    (tmp_path / "cfg.toml").write_text(config_text())
    cfg = study.load_config(tmp_path / "cfg.toml")
    maker = study.Runner(cfg, tmp_path / "study")  # where the study keeps the run of this document
    doc = maker.doc("contact", {}, seed=3)
    d = maker.store.folder(doc)
    d.mkdir(parents=True)
    (d / "params.json").write_text(json.dumps(doc))
    (d / "result.json").write_text(json.dumps({"status": "ok", "metrics": {}, "cpu_s": 1800.0, "wall_time_s": 9000.0}))
    maker.close()
    route = rc.runner_for("yade", cfg, tmp_path / "route", tmp_path / "study")
    route._submit = lambda doc: (_ for _ in ()).throw(AssertionError("the route ran a run the study had"))
    (res,) = route.results("screening", [doc])
    assert res.ok and route.accounts()["executed"] == 0 and route.accounts()["reused"] == 1
    assert rc.yade_h(route) == 0.5  # the run's 1800 s of CPU, not its 9000 s of wall time
    route.close()
