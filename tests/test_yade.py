"""Real YADE simulations at the smoke level (Debian's yade package)."""

import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import YADE_MISSING

from soilstudy import mohr_coulomb, simulate
from soilstudy.errors import ParameterError

pytestmark = [pytest.mark.yade, YADE_MISSING]


def _run(test, seed=1, contact=None, overrides=None, tmp=None, fidelity="smoke"):
    doc = simulate.build_params(test, fidelity, seed, contact=contact, overrides=overrides)
    res = simulate.run(test, doc, timeout=900, run_dir=tmp)
    assert res.ok, f"{test} failed: {res.reason} (log {res.log})"
    return res


def _parallel(jobs):
    with ThreadPoolExecutor(max_workers=2) as ex:
        return list(ex.map(lambda kw: _run(**kw), jobs))


def test_contact_law_on_every_wall_kind():
    res = _run("contact", contact={"restitution_steel": 0.6, "rolling_steel": 0.37})
    m = res.metrics
    for kind in ("wall", "box", "facet"):
        # rebound to e^2 of the drop height (mean over 8 contact phases)
        assert m[f"rebound_ratio_{kind}"] == pytest.approx(0.36, rel=0.02), kind
        # rolling on the body decelerates at 5 mu_r g / 7
        assert m[f"rolling_decel_{kind}"] == pytest.approx(5 * 0.37 * 9.81 / 7, rel=0.02), kind


def test_same_seed_same_result_other_seed_other_packing(tmp_path):
    # a third of the smoke segment: about 400 aggregates, 12-13 s of YADE each against 35-39 s at 0.15 m. The
    # Hertz-Mindlin ridge slumps at either length (to 0.15 m here, 0.17 m at 0.15 m) and the scraper still cuts it
    short = {"length_m": 0.1}
    a, b, c = _parallel([dict(test="ridge", seed=3, overrides=short, tmp=tmp_path / "a"),
                         dict(test="ridge", seed=3, overrides=short, tmp=tmp_path / "b"),
                         dict(test="ridge", seed=4, overrides=short, tmp=tmp_path / "c")])
    assert a.metrics == b.metrics  # to the last digit
    assert a.metrics["heights_before_m"] != c.metrics["heights_before_m"]
    assert (tmp_path / "a" / "result.section.csv").read_text() == (tmp_path / "b" / "result.section.csv").read_text()


def test_repose_rises_with_sliding_and_rolling_friction():
    # the former smoke level's 1500 grains (at 1000 the low-friction heap was 13 mm high and had no flank in 5
    # of its 8 sectors), at the stiffness rule's modulus for them (3.99e5 Pa). Three runs, the middle one in
    # both comparisons. Seed 1: 3.2, 22.1 and 37.3 deg (se 0.6, 1.1, 1.9)
    soft = {"n_particles": 1500}
    low_mu, high_mu, high_mur = _parallel([
        dict(test="repose", contact={"friction_soil": 0.1, "rolling_soil": 0.05}, overrides=soft),
        dict(test="repose", contact={"friction_soil": 0.9, "rolling_soil": 0.05}, overrides=soft),
        dict(test="repose", contact={"friction_soil": 0.9, "rolling_soil": 0.5}, overrides=soft),
    ])
    a = {k: r.metrics["repose_angle_deg"] for k, r in
         zip(("low_mu", "high_mu", "high_mur"), (low_mu, high_mu, high_mur), strict=True)}
    se = {k: r.metrics["repose_angle_se_deg"] for k, r in
          zip(("low_mu", "high_mu", "high_mur"), (low_mu, high_mu, high_mur), strict=True)}
    assert a["high_mu"] - a["low_mu"] > 2 * np.hypot(se["high_mu"], se["low_mu"]), (a, se)
    # sliding friction 0.9 with rolling friction 0.05 (high_mu) against the same with 0.5
    assert a["high_mur"] - a["high_mu"] > 2 * np.hypot(se["high_mur"], se["high_mu"]), (a, se)


def test_grains_hanging_under_a_jammed_funnel_are_not_heap(tmp_path):
    # at 1 J/m2 the smoke funnel keeps about 390 grains, and a few hang under its outlet from them:
    # counted as heap, they made the outlet's height the heap's (40.1 mm against 31.1 mm, seed 1)
    res = _run("repose", contact={"surface_energy_J_m2": 1.0, "adhesion": True}, tmp=tmp_path)
    m, g = res.metrics, res.params["geometry"]
    d_max = max(res.params["material"]["psd_diameters_m"])
    assert m["particles_in_funnel"] > 0 and m["particles_apart"] > 0, m
    assert m["heap_height_m"] < g["outlet_height_m"] - 0.5 * d_max, m
    tops = pd.read_csv(res.series["profile"]).filter(like="_z_m").max().max()
    assert tops == pytest.approx(m["heap_height_m"])  # the profiles are the heap's alone


# The standard level's grains and stiffness in a 50 mm ring: one run for the two tests below, at about a
# third of the standard cell's cost (10 of the largest grains across instead of 12; about 600 grains
# instead of 950; sheared twice as fast). At the smoke level (soft grains, 2.5 mm of shear, no peak) a
# cohesionless material has an intercept of about 40 kPa whose confidence interval excludes 0 (make
# bench), and so has the small study's 32 mm ring sheared past its peaks (seven loads, seed 1: 38 kPa,
# CI 15 to 61 kPa; six grains across, the envelope bends): the check below can fail. In this ring every
# load passed its peak and the cohesionless intercept's interval held 0 (seeds 1, 2, 3: 13 kPa, CI -22
# to 48; 20, CI -92 to 132; -16, CI -57 to 25). At 0.12 m/s the inertial number is 2e-3 at 100 kPa: the
# cohesionless peaks of seed 1 came out within 1 % of those at the standard 0.06 m/s (130, 249, 354, 482
# kPa against 128, 247, 354, 485); at 0.24 m/s 20 % above them (158, 293, 443, 577). That adhesion
# raises the intercept is tested in the periodic cell, whose contact law is the same module
# (tests/test_simple_shear.py; in this ring 1000 J/m2 gave 173, 153 and 184 kPa on seeds 1, 2, 3).
RING = {"box_diameter_m": 0.05, "shear_velocity_m_s": 0.12}


@pytest.fixture(scope="module")
def ring():
    return _run("shear", fidelity="standard", overrides=RING)


def test_shear_peak_rises_with_vertical_stress(ring):
    loads = ring.metrics["loads"]
    peaks = [ld["peak_shear_stress_kPa"] for ld in loads]
    assert [ld["normal_stress_kPa"] for ld in loads] == ring.params["geometry"]["normal_stresses_kPa"]
    assert len(loads) >= 3
    assert all(b > a for a, b in zip(peaks, peaks[1:], strict=False))
    for ld in loads:  # the platen held the vertical stress
        assert ld["mean_normal_stress_kPa"] == pytest.approx(ld["normal_stress_kPa"], rel=0.02)
    assert ring.metrics["bulk_density_kg_m3"] == pytest.approx(1655, rel=1e-6)
    fit = mohr_coulomb.fit([ld["normal_stress_kPa"] for ld in loads], peaks)
    assert 10 < fit.friction_angle_deg < 60


def test_cohesionless_intercept_is_zero(ring):
    plain = ring  # without adhesion
    f0 = mohr_coulomb.fit(plain.metrics["normal_stress_kPa"], plain.metrics["peak_shear_stress_kPa"])
    assert all(ld["peak_found"] for ld in plain.metrics["loads"])
    # the loads whose peak was behind them stopped early, a millimetre or more past it
    stopped = [ld for ld in plain.metrics["loads"] if ld["stopped_after_peak"]]
    assert stopped, plain.metrics["loads"]
    g = plain.params["geometry"]
    assert g["stop_after_peak_m"] >= 1e-3
    for ld in stopped:
        assert ld["displacement_at_peak_m"] + g["stop_after_peak_m"] <= ld["displacement_sheared_m"] \
            < g["shear_displacement_m"]
    assert f0.cohesion_ci95[0] <= 0 <= f0.cohesion_ci95[1], f0.summary()


@pytest.mark.parametrize("edit,msg", [
    (lambda d: d["contact"].pop("friction_soil"), "missing key"),
    (lambda d: d["contact"].update(glue=1), "unknown key"),
    (lambda d: d["contact"].update(friction_soil=-0.1), "below its physical minimum"),
    (lambda d: d["contact"].update(restitution_soil=1.2), "above its physical maximum"),
    (lambda d: d["geometry"].update(funnel_outlet_diameter_m=0.3), "narrower than its top"),
    (lambda d: d["geometry"].update(funnel_outlet_diameter_m=0.01), "jams"),
    (lambda d: d.update(seed="x"), "must be a number"),
])
def test_bad_parameter_documents_fail_before_yade(tmp_path, edit, msg):
    doc = simulate.build_params("repose", "smoke", 1)
    edit(doc)
    t0 = time.time()
    with pytest.raises(ParameterError, match=msg):
        simulate.run("repose", doc, run_dir=tmp_path)
    assert not (tmp_path / "yade.log").exists()  # no process was started
    assert time.time() - t0 < 2


def test_script_rejects_bad_document_itself(tmp_path):
    doc = simulate.build_params("shear", "smoke", 1)
    doc["contact"]["glue"] = 1
    p = tmp_path / "p.json"
    p.write_text(json.dumps(doc))
    r = subprocess.run([simulate.YADE_PYTHON, str(simulate.SCRIPTS / "shear.py"), str(p), str(tmp_path / "r.json")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "unknown key" in r.stderr
    assert json.loads((tmp_path / "r.json").read_text())["status"] == "failed"


def _kill_when_running(marker: str, after: float):
    """Kill -9 the process whose command line contains ``marker`` once it has run ``after`` seconds."""
    t0 = time.time()
    while time.time() - t0 < 60:
        for pid in os.listdir("/proc"):
            if not pid.isdigit():
                continue
            try:
                cmd = open(f"/proc/{pid}/cmdline", "rb").read().decode(errors="replace")
            except OSError:
                continue
            if marker in cmd and "repose.py" in cmd:
                time.sleep(after)
                os.kill(int(pid), 9)
                return True
        time.sleep(0.1)
    return False


def test_crash_and_timeout_are_recorded(tmp_path):
    doc = simulate.build_params("shear", "smoke", 1)
    res = simulate.run("shear", doc, timeout=3, run_dir=tmp_path / "t")
    assert res.status == "failed" and "timeout" in res.reason
    # a crash: the YADE process killed from outside in the middle of its run
    doc = simulate.build_params("repose", "smoke", 1)
    with ThreadPoolExecutor(max_workers=1) as ex:
        killer = ex.submit(_kill_when_running, str(tmp_path / "c"), 2.0)
        res = simulate.run("repose", doc, timeout=300, run_dir=tmp_path / "c")
        assert killer.result()
    assert res.status == "failed" and "signal 9" in res.reason
    assert not (tmp_path / "c" / "result.json").exists()  # nothing half-written passes for a result


def test_stopping_kills_the_running_simulation_and_starts_no_new_one(tmp_path):
    doc = simulate.build_params("repose", "smoke", 1)
    with ThreadPoolExecutor(max_workers=1) as ex:
        running = ex.submit(simulate.run, "repose", doc, 300, tmp_path / "a")
        t0 = time.time()
        while not simulate._LIVE and time.time() - t0 < 60:
            time.sleep(0.05)
        try:
            assert simulate.stop_runs() == 1
            first = running.result(timeout=30)
            late = simulate.run("repose", doc, run_dir=tmp_path / "b")  # a worker that comes after the stop
        finally:
            simulate.allow_runs()
    assert first.status == "failed" and "signal 9" in first.reason
    assert late.status == "failed" and "not started" in late.reason
    assert (tmp_path / "b" / "yade.log").read_text() == ""  # no process was started for it
    assert not simulate._LIVE
    assert simulate.run("contact", simulate.build_params("contact", "smoke", 1), run_dir=tmp_path / "c").ok


def _listening_inodes() -> set[str]:
    out = set()
    for f in ("/proc/net/tcp", "/proc/net/tcp6"):
        if os.path.exists(f):
            for line in open(f).read().splitlines()[1:]:
                parts = line.split()
                if parts[3] == "0A":  # LISTEN
                    out.add(parts[9])
    return out


def _sockets_of(pid: int) -> set[str]:
    inodes = set()
    try:
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    except FileNotFoundError:
        pass
    return inodes


def _watch(cmd, seconds, until_seen=False) -> tuple[set, int]:
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    seen = set()
    t0 = time.time()
    while time.time() - t0 < seconds and proc.poll() is None and not (until_seen and seen):
        seen |= _sockets_of(proc.pid) & _listening_inodes()
        time.sleep(0.2)
    proc.kill()
    proc.wait()
    return seen, proc.pid


def test_simulation_opens_no_listening_socket(tmp_path):
    doc = simulate.build_params("repose", "smoke", 1)
    p = tmp_path / "p.json"
    p.write_text(json.dumps(doc))
    seen, _ = _watch([simulate.YADE_PYTHON, str(simulate.SCRIPTS / "repose.py"), str(p), str(tmp_path / "r.json")], 8)
    assert seen == set()
    # control: the detector does see the sockets that the yade launcher opens
    script = tmp_path / "sleep.py"
    script.write_text("import time\ntime.sleep(30)\n")
    # (up to 30 s: on a loaded machine the launcher took more than 8 s to open them)
    seen, _ = _watch(["yade", "-n", "-x", str(script)], 30, until_seen=True)
    assert seen, "the socket detector saw nothing from `yade -n -x`, which opens ports 9000 and 21000"


def test_cli_simulate_runs_and_reports(tmp_path):
    r = subprocess.run([sys.executable, "-m", "soilstudy", "simulate", "contact", "--json", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["status"] == "ok" and d["yade_version"].startswith("2023")
    r = subprocess.run([sys.executable, "-m", "soilstudy", "simulate", "repose", "--set", "friction=-1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "friction_soil" in r.stderr


def test_relative_run_folder(tmp_path, monkeypatch):
    # the YADE process runs inside its run folder: a relative folder must still receive the result
    monkeypatch.chdir(tmp_path)
    res = _run("contact", tmp=Path("runs") / "one")
    assert (tmp_path / "runs" / "one" / "result.json").exists()
    assert Path(res.run_dir).is_absolute()
