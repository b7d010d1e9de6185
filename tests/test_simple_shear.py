"""The periodic simple-shear test (yade_scripts/simple_shear.py): real YADE runs in a small cell."""

import re
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from conftest import needs_yade

from soilstudy import mohr_coulomb, simulate
from soilstudy.errors import ParameterError

# a small cell: 150 grains, the smoke level's three loads and stiffness, sheared to gamma = 0.15
SMALL = {"n_particles": 150, "shear_strain": 0.15}


def _run(tmp, seed=1, **over):
    doc = simulate.build_params("simple-shear", "smoke", seed, overrides={**SMALL, **over})
    res = simulate.run("simple-shear", doc, timeout=900, run_dir=tmp)
    assert res.ok, f"simple-shear failed: {res.reason} (log {res.log})"
    return res


def _pair(tmp, a: dict, b: dict):
    """Two runs side by side (one per core), ``a`` and ``b`` holding each run's folder name and overrides."""
    with ThreadPoolExecutor(2) as ex:
        return list(ex.map(lambda kw: _run(tmp / kw.pop("name"), **kw), [dict(a), dict(b)]))


@pytest.mark.parametrize("edit, msg", [
    ({"prep_stress_kPa": 150.0}, "must not exceed the smallest normal stress"),
    ({"inertial_number": 5e-3}, "not be quasi-static"),
    ({"n_particles": 10}, "below its physical minimum"),
    ({"critical_state_from": 1.0}, "above its physical maximum"),
])
def test_bad_simple_shear_documents_fail_before_yade(tmp_path, edit, msg):
    doc = simulate.build_params("simple-shear", "smoke", 1)
    doc["geometry"].update(edit)
    t0 = time.time()
    with pytest.raises(ParameterError, match=msg):
        simulate.run("simple-shear", doc, run_dir=tmp_path)
    assert not (tmp_path / "yade.log").exists()
    assert time.time() - t0 < 2


@needs_yade
def test_periodic_cell_holds_its_load_and_its_width_and_sees_the_friction_and_the_adhesion(tmp_path):
    # the smooth grains also have the screening's low soil-steel restitution, which sets a smaller time step
    rough, smooth = _pair(tmp_path, {"name": "rough", "friction_soil": 0.8},
                          {"name": "smooth", "friction_soil": 0.1, "restitution_steel": 0.25})
    assert smooth.params["contact"]["restitution_steel"] == 0.25
    assert rough.metrics["specimen_hash"] == smooth.metrics["specimen_hash"]  # the same specimen
    for res in (rough, smooth):
        m = res.metrics
        assert m["particles"] == 150 and 0.58 < m["solid_fraction"] < 0.68  # a dense, frictionless preparation
        for load in m["loads"]:
            # constant normal stress, fixed lateral size, quasi-static
            assert load["mean_normal_stress_kPa"] == pytest.approx(load["normal_stress_kPa"], rel=0.02)
            assert load["lateral_strain"] < 1e-6
            assert load["inertial_number"] == pytest.approx(1e-3, rel=1e-6)
            assert load["critical_stress_ratio"] <= load["peak_stress_ratio"] + 1e-12
            assert 3.0 < load["coordination_critical"] < 7.0
        assert (Path(res.run_dir) / "result.load100.csv").exists()
    # 1000 J/m2, far above Table 2's range, on the rough grains: the adhesive pull-off is a large share of the
    # contact forces at 100-400 kPa. Seeds 1, 2, 3: intercepts 303, 280, 350 kPa (CI from 157, 107, 266)
    # against the rough grains' 29, 30, 36 (CI from -51, -118, -291)
    other, sticky = _pair(tmp_path, {"name": "seed2", "seed": 2, "friction_soil": 0.8, "shear_strain": 0.02},
                          {"name": "sticky", "friction_soil": 0.8, "adhesion": True, "surface_energy_J_m2": 1000.0})
    assert other.metrics["specimen_hash"] != rough.metrics["specimen_hash"]  # and another seed, another one
    assert sticky.metrics["specimen_hash"] == rough.metrics["specimen_hash"]  # prepared without adhesion
    fits = {k: mohr_coulomb.fit(r.metrics["normal_stress_kPa"], r.metrics["peak_shear_stress_kPa"])
            for k, r in (("rough", rough), ("sticky", sticky))}
    assert fits["sticky"].cohesion_ci95[0] > 0, fits["sticky"].summary()
    assert fits["sticky"].cohesion_kPa > fits["rough"].cohesion_kPa + 150
    # the friction between grains shows in the soil's, at every load: 0.1 gives a loose sand's stress
    # ratio, 0.8 a far larger one (the envelope's intercept is left alone here: in this soft cell, at
    # the smoke level's modulus, the ratio falls with the load, a stiffness effect)
    for lr, ls in zip(rough.metrics["loads"], smooth.metrics["loads"], strict=True):
        assert lr["peak_stress_ratio"] > ls["peak_stress_ratio"] + 0.2
        assert 0.3 < ls["peak_stress_ratio"] < 0.6
    # rough grains dilate at the peak, smooth ones much less
    dil = {k: sum(ld["dilatancy_at_peak"] for ld in r.metrics["loads"]) / 3 for k, r in (("rough", rough), ("smooth", smooth))}
    assert dil["rough"] > dil["smooth"] + 0.05


@needs_yade
def test_bonds_give_the_periodic_soil_a_cohesion_that_the_unbonded_soil_lacks(tmp_path):
    free, bonded = _pair(tmp_path, {"name": "free", "bonds.numerical_damping": 0.2},
                         {"name": "bonded", "bonds.bond_strength_Pa": 3e6, "bonds.numerical_damping": 0.2})
    # one specimen per seed: the same grains at the same places before either law takes it over
    assert free.metrics["specimen_hash"] == bonded.metrics["specimen_hash"]
    assert free.metrics["particles"] == bonded.metrics["particles"]
    assert bonded.metrics["bonds_made"] > 150  # most contacts of the prepared specimen
    c = {k: mohr_coulomb.fit(r.metrics["normal_stress_kPa"], r.metrics["peak_shear_stress_kPa"]).cohesion_kPa
         for k, r in (("free", free), ("bonded", bonded))}
    assert c["bonded"] > c["free"] + 20
    # the bonds break as the soil shears: fewer at the end than made
    assert all(ld["bonds_at_end"] < bonded.metrics["bonds_made"] for ld in bonded.metrics["loads"])


class _Recorder:
    """A text stream that notes when each line reached it."""

    def __init__(self):
        self.lines = []

    def write(self, text):
        for line in text.splitlines():
            if line.strip():
                self.lines.append((time.time(), line))

    def flush(self):
        pass


@needs_yade
def test_a_run_relays_its_progress_while_it_runs(tmp_path):
    echo = _Recorder()
    doc = simulate.build_params("simple-shear", "smoke", 1,
                                overrides={**SMALL, "normal_stresses_kPa": [100.0], "prep_stress_kPa": 20.0})
    res = simulate.run("simple-shear", doc, timeout=900, run_dir=tmp_path, echo=echo)
    end = time.time()
    assert res.ok, res.reason
    text = [line for _, line in echo.lines]
    assert any("preparing 150 grains" in line for line in text)
    assert any("100 kPa: gamma" in line for line in text)
    assert not any("Using python version" in line for line in text)  # the interpreter's banner is not progress
    assert all(line.startswith("[") and " s] " in line for line in text)
    # the lines came as the run went, not all at its end
    assert echo.lines[0][0] < end - 2
    # and what reached the stream is the log, line for line
    log = [line for line in Path(res.log).read_text().splitlines() if line.strip() and "Using python" not in line]
    assert [re.sub(r" \(~\d+ s left( at most)?\)$", "", line.split(" s] ", 1)[1]) for line in text] == log
    # and the shearing's lines after its first say how long it has left (lines read together share a time,
    # and the first of them has no rate yet)
    gammas = [line for line in text if "100 kPa: gamma" in line]
    assert len(gammas) >= 3 and "s left)" not in gammas[0] and "s left)" not in gammas[-1]  # at its end: none
    assert any(re.search(r"\(~\d+ s left\)$", g) for g in gammas[1:-1]), gammas


def test_time_left_is_the_stage_rate_since_its_first_line():
    left = simulate.TimeLeft()
    assert left("200 kPa: gamma 0.025 of 0.25, tau/sigma 0.5", 10.0) == ""  # the stage's first line: no rate yet
    # 0.025 more in 5 s: 0.2 to go at 0.005 a second
    assert left("200 kPa: gamma 0.050 of 0.25, tau/sigma 0.6", 15.0) == " (~40 s left)"
    assert left("300 kPa: gamma 0.025 of 0.25, tau/sigma 0.5", 60.0) == ""  # another load, another stage
    assert left("300 kPa: gamma 0.100 of 0.25, tau/sigma 0.5", 90.0) == " (~60 s left)"
    # the funnel's flow ends when the heap is still, before its limit: an upper bound
    left("funnel: t = 0.26 of at most 5 s, 4977 of 6000 grains above the outlet", 100.0)
    assert left("funnel: t = 0.52 of at most 5 s, 4016 of 6000 grains above the outlet", 200.0) == " (~1723 s left at most)"
    for line in ("preparing 100 grains in a periodic cell 20.0 mm wide", "x: stress 10.0, 12.0 of 20 kPa, unbalanced 0.2",
                 "x: stress 15.0, 16.0 of 20 kPa, unbalanced 0.1", "200 kPa: gamma 0.250 of 0.25, tau/sigma 0.6"):
        assert left(line, 300.0) == ""  # no advance, a stress climbing to its goal, a stage at its end
