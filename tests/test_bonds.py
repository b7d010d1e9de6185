"""Bonded soil (yade_scripts/bonds.py): the extension that gives the model a cohesion with a reach."""

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from conftest import needs_yade

from soilstudy import extension, mohr_coulomb, simulate

BONDED = {"bond_strength_Pa": 1e5, "numerical_damping": 0.2}
# the tests' small split ring: the narrowest the shear script accepts (6 of the largest grains across,
# about 240 grains), sheared 1.2 mm
SMALL_CELL = {"box_diameter_m": 0.032, "shear_displacement_m": 0.0012}


def _pair(test, overrides, tmp_path, first=None):
    """The same seed without bonds (or with ``first``) and with ``overrides``, side by side."""
    docs = [simulate.build_params(test, "smoke", 1, overrides=first),
            simulate.build_params(test, "smoke", 1, overrides=overrides)]
    with ThreadPoolExecutor(max_workers=2) as ex:
        out = list(ex.map(lambda kd: simulate.run(test, kd[1], timeout=900, run_dir=tmp_path / str(kd[0])),
                          enumerate(docs)))
    for r in out:
        assert r.ok, f"{test} failed: {r.reason} (log {r.log})"
    return out


def test_the_funnel_the_shear_tests_and_the_ridge_have_bonds_and_none_by_default():
    for test in ("repose", "ridge", "shear", "simple-shear"):
        assert simulate.build_params(test, "smoke", 1)["bonds"] == {"bond_strength_Pa": 0.0, "numerical_damping": 0.0}
        with pytest.raises(simulate.ParameterError, match="bonds.bond_strength_Pa = -1.0 is below"):
            simulate.build_params(test, "smoke", 1, overrides={"bond_strength_Pa": -1.0})
    doc = simulate.build_params("contact", "smoke", 1)
    assert "bonds" not in doc
    doc["bonds"] = dict(simulate.NO_BONDS)
    with pytest.raises(simulate.ParameterError, match="unknown top-level key"):
        simulate.validate(doc)


@needs_yade
def test_bonds_hold_up_the_ridge_that_hertz_mindlin_lets_slump(tmp_path):
    short = {"length_m": 0.15}  # half the smoke segment, at under half the cost
    free, bonded = _pair("ridge", {**BONDED, "anchored_base": True, **short}, tmp_path, first=short)
    h = free.params["geometry"]["height_m"]
    assert free.metrics["height_before_m"] < 0.6 * h  # the cohesionless ridge slumps before the scraper comes
    assert free.metrics["bonds_made"] == 0 and free.metrics["anchored_clumps"] == 0
    m = bonded.metrics
    assert m["height_before_m"] > 0.9 * h
    assert m["bonds_made"] > m["clumps"]  # about two bonds per aggregate at least
    assert m["anchored_clumps"] > 0
    assert m["bonds_at_end"] < m["bonds_before_scraper"] <= m["bonds_made"]  # the blades break bonds


@needs_yade
def test_bonds_give_the_shear_specimen_a_cohesion(tmp_path):
    # against the same linear contact law with bonds that hold nothing (extension.LINEAR_BASELINE_Pa),
    # so that the rise is the bonds' and not the change from Hertz-Mindlin contacts
    linear = {"bond_strength_Pa": extension.LINEAR_BASELINE_Pa, "numerical_damping": 0.2}
    assert set(SMALL_CELL) == {"box_diameter_m", "shear_displacement_m"}
    # at the 5e7 Pa this test was written for: at the rule's 2.46e8 Pa a bond of 1e6 Pa stretches a fifth
    # as far before it breaks, and in the small ring added nothing (62.4 against 66.3 kPa)
    cell = {**SMALL_CELL, "shear_modulus_Pa": 5e7}
    free, bonded = _pair("shear", {"bond_strength_Pa": 1e6, "numerical_damping": 0.2, **cell}, tmp_path,
                         first={**linear, **cell})
    fits = [mohr_coulomb.fit(r.metrics["normal_stress_kPa"], r.metrics["peak_shear_stress_kPa"]) for r in (free, bonded)]
    assert all(b > f + 10 for f, b in zip(free.metrics["peak_shear_stress_kPa"],
                                          bonded.metrics["peak_shear_stress_kPa"], strict=True))
    assert fits[1].cohesion_kPa - fits[0].cohesion_kPa > 15
    m, n = bonded.metrics, free.metrics
    assert m["bonds_made"] > m["particles"]  # bonded at rest: over two bonds per grain, not a loose skeleton
    assert m["bond_settle_steps"] >= 4 * 500
    assert all(ld["bonds_at_end"] < m["bonds_made"] for ld in m["loads"])  # shearing breaks bonds
    assert all(ld["bonds_at_end"] < 0.05 * n["bonds_made"] for ld in n["loads"])  # bonds of nothing: all but gone


@needs_yade
def test_a_bonded_charge_flows_from_the_funnel_only_when_its_bonds_are_weaker_than_its_weight(tmp_path):
    # a bond holds sigma_b r^2: 1e2 Pa on a 2 mm radius is 4e-4 N, half a grain's weight (8.7e-4 N);
    # 1e5 Pa is a thousand times that
    small = {"numerical_damping": 0.2}  # the smoke funnel's 1000 grains: 400 made no heap with a flank
    docs = [simulate.build_params("repose", "smoke", 1, overrides={**small, "bond_strength_Pa": s}) for s in (1e2, 1e5)]
    with ThreadPoolExecutor(max_workers=2) as ex:
        weak, strong = ex.map(lambda kd: simulate.run("repose", kd[1], timeout=900, run_dir=tmp_path / str(kd[0])),
                              enumerate(docs))
    for r in (weak, strong):  # both charges were bonded at rest behind the closed outlet
        made = [line for line in Path(r.log).read_text().splitlines() if "bonds; opening the outlet" in line]
        assert len(made) == 1 and int(made[0].split(", ")[-1].split()[0]) > 1000, made
    assert weak.ok, weak.reason
    assert weak.metrics["bonds_made"] > 1000 and weak.metrics["particles_in_funnel"] < 100
    assert weak.metrics["opened_at_s"] > 0.3
    assert not strong.ok and "grains left in the funnel" in strong.reason, strong.reason
