"""The study's YADE time is what its runs computed: a run that waits (stopped, or beside other work)
counts its CPU time, not its wall time. And a run started by a study under `nice` waits as the study
asked: its session has the study's nice value."""

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import config_text, needs_yade

from soilstudy import report, simulate, study

STOP_S = 3.0


def _cpu_s(pid: int) -> float:
    """The CPU time process ``pid`` has used so far (0 where it has ended)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def _pids(folder: Path) -> list[int]:
    """The processes (other than this one) whose command line names ``folder``: a run's, by its folder."""
    out = subprocess.run(["pgrep", "-f", f"{folder}/"], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out if int(p) != os.getpid()]


def _stop_while_it_runs(folder: Path, seconds: float):
    """SIGSTOP the YADE process whose command line names ``folder`` for ``seconds``, once it has
    used 0.2 s of CPU: by then its script has started the clock of its wall time (a stop while the
    interpreter starts would fall outside it); returns whether one was stopped."""
    t_end = time.time() + 60
    while time.time() < t_end:
        pids = _pids(folder)
        if pids and max(_cpu_s(p) for p in pids) >= 0.2:
            for p in pids:
                os.kill(p, signal.SIGSTOP)
            time.sleep(seconds)
            for p in pids:
                os.kill(p, signal.SIGCONT)
            return True
        time.sleep(0.05)
    return False


@needs_yade
def test_a_run_stopped_for_three_seconds_costs_its_cpu_time_not_its_wall_time(tmp_path):
    (tmp_path / "cfg.toml").write_text(config_text())
    runner = study.Runner(study.load_config(tmp_path / "cfg.toml"), tmp_path / "s")
    doc = runner.doc("contact", {}, seed=1)
    stopped = []
    t = threading.Thread(target=lambda: stopped.append(_stop_while_it_runs(runner.runs_dir, STOP_S)))
    t.start()
    (res,) = runner.results("accounting", [doc])
    t.join()
    runner.close()
    assert stopped == [True] and res.ok, res.reason
    assert res.cpu_s is not None and res.yade_s == res.cpu_s
    assert res.wall_time_s - res.cpu_s > STOP_S - 0.5  # the stop is in its wall time, not in its CPU time
    acc = runner.accounts()
    assert acc["executed"] == 1 and acc["yade_s"] == pytest.approx(res.cpu_s)
    assert acc["yade_wall_s"] == pytest.approx(res.wall_time_s)
    assert acc["used_yade_s"] == pytest.approx(res.cpu_s) == runner.stage_runs["accounting"]["yade_s"]
    start = json.loads((tmp_path / "s" / "starts.json").read_text())[-1]
    assert start["yade_s"] == pytest.approx(res.cpu_s) and start["yade_wall_s"] == pytest.approx(res.wall_time_s)
    # read again from its folder by a new start: the stored CPU time, not the wall time
    again = study.Runner(runner.cfg, tmp_path / "s")
    (hit,) = again.results("accounting", [doc])
    assert again.accounts()["executed"] == 0 and again.accounts()["used_yade_s"] == pytest.approx(res.cpu_s)
    assert hit.yade_s == pytest.approx(res.cpu_s)
    again.close()


@needs_yade
def test_a_run_two_stages_use_is_counted_once_under_the_first(tmp_path):
    # the joint calibration's design shares its column at the optimum's friction with the extension's
    # runs: the study's time is each run's once, and a start reuses a run once however many stages ask
    (tmp_path / "cfg.toml").write_text(config_text())
    runner = study.Runner(study.load_config(tmp_path / "cfg.toml"), tmp_path / "s")
    doc, other = runner.doc("contact", {}, seed=1), runner.doc("contact", {}, seed=2)
    (a,) = runner.results("first", [doc])
    runner.results("second", [doc, other, doc])
    assert runner.executed == 2 and runner.reused == 0
    assert runner.stage_runs["first"] == {"runs": 1, "yade_s": pytest.approx(a.yade_s)}
    assert runner.stage_runs["second"]["runs"] == 1  # the other run only
    acc = runner.accounts()
    assert acc["used_yade_s"] == pytest.approx(acc["yade_s"])  # no run's time counted twice
    runner.close()
    again = study.Runner(runner.cfg, tmp_path / "s")
    again.results("first", [doc])
    again.results("second", [doc, other])
    assert again.executed == 0 and again.reused == 2 and again.stage_runs["second"]["runs"] == 1
    again.close()


AUTOGROUP = Path("/proc/self/autogroup")


@needs_yade
@pytest.mark.skipif(not AUTOGROUP.exists(), reason="no autogroup scheduler: a session has no nice value of its own")
def test_a_run_started_under_nice_has_the_studys_nice_value_in_its_own_session(tmp_path):
    # each run is a session of its own (a stop kills its whole group), and the kernel weighs a session
    # by its group's nice value: under nice 7 a run without it would still compete at 0
    run_dir = tmp_path / "run"
    code = ("import os; from soilstudy import simulate; os.nice(7); "
            f"simulate.run('contact', simulate.build_params('contact', 'smoke', 1), timeout=120, run_dir={str(run_dir)!r})")
    parent = subprocess.Popen([sys.executable, "-c", code])
    seen = []
    try:
        t_end = time.time() + 60
        while time.time() < t_end and parent.poll() is None and not (seen and seen[-1][1] == "7"):
            for pid in _pids(run_dir):
                try:
                    group, _, nice = Path(f"/proc/{pid}/autogroup").read_text().split()  # "/autogroup-12 nice 7"
                    seen.append((group, nice))
                except OSError:  # ended between the two reads
                    pass
            time.sleep(0.02)
    finally:
        parent.kill()
        parent.wait()
    assert seen and seen[-1][1] == "7", seen
    # a group of its own, not the study's; the kernel prints nothing for a process in the root group
    # (one that no session start ever moved, as under some CI runners)
    assert seen[-1][0] != (AUTOGROUP.read_text().split() or ["the root group"])[0]


@pytest.mark.skipif(not AUTOGROUP.exists() or os.geteuid() != 0 or not shutil.which("setpriv"),
                    reason="needs autogroups, and root to become an unprivileged user")
def test_runs_started_together_by_an_unprivileged_user_all_get_the_nice_value():
    # the kernel lets an unprivileged user write one group's nice value in 0.1 s: two workers that
    # start their runs at once would leave the second at 0 without the retry
    code = ("import os, subprocess; from soilstudy import simulate; os.nice(5); "
            "ps = [subprocess.Popen(['sleep', '5'], start_new_session=True) for _ in range(3)]; "
            "[simulate.share_nice(p.pid) for p in ps]; "
            "print(' '.join(open(f'/proc/{p.pid}/autogroup').read().split()[-1] for p in ps)); "
            "[p.kill() for p in ps]")
    nobody = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", sys.executable, "-c"]
    if subprocess.run(nobody + ["import soilstudy"], capture_output=True, cwd="/", timeout=60).returncode:
        pytest.skip("an unprivileged user cannot read this checkout or its environment")
    out = subprocess.run(nobody + [code], capture_output=True, text=True, cwd="/", timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["5", "5", "5"], out.stdout


def test_a_run_stored_without_its_cpu_time_counts_its_wall_time():
    old = simulate.SimResult("ok", "", {}, [], {}, 12.5)
    assert old.cpu_s is None and old.yade_s == 12.5
    assert simulate.SimResult("ok", "", {}, [], {}, 12.5, cpu_s=3.0).yade_s == 3.0


def test_the_report_marks_the_starts_that_counted_wall_time():
    class Res:  # the fields of a StudyResult the block reads
        cfg = type("Cfg", (), {"workers": 2})()
        timings = {"screening": 600.0}
        runner_stats = {"executed": 2, "reused": 3, "yade_s": 100.0, "yade_wall_s": 400.0, "study_wall_s": 700.0,
                        "simulating_wall_s": 300.0, "pipeline_s": 5.0, "parallel_speedup": 400.0 / 300.0,
                        "used_yade_s": 250.0, "stage_runs": {"screening": {"runs": 5, "yade_s": 250.0}},
                        "starts": [{"started": "a", "wall_s": 60.0, "executed": 3, "yade_s": 900.0},
                                   {"started": "b", "wall_s": 700.0, "executed": 2, "yade_s": 100.0,
                                    "yade_wall_s": 400.0}]}
    text = "\n".join(report._accounting_block(Res()))
    assert "YADE time 4.2 min, of which this start's runs 1.7 min" in text
    assert "| a | 1.0 | 3 | 15.0 (wall) |" in text and "| b | 11.7 | 2 | 1.7 |" in text
    assert "(wall): 1 start(s) counted their runs' wall time" in text
