"""Liquid bridges between the model's grains (``yade_scripts/capillary.py``), measured by the
isotropic tension of the periodic shear test's specimen (``yade_scripts/capillary_tension.py``)."""

from conftest import needs_yade

from soilstudy import capillary

WATER = capillary.WATER_SURFACE_TENSION


def tension(tmp_path, surface_tension, seed=1, **cap):
    return capillary.tension(capillary.document(surface_tension, seed, **cap), tmp_path, f"g{surface_tension}-{seed}")


@needs_yade
def test_water_bridges_give_the_grains_a_tensile_strength_below_rumpfs_and_dry_grains_none(tmp_path):
    assert capillary.document(WATER)["capillary"]["moisture"] == 0.0929  # the lab's 9.29 %
    _, dry = tension(tmp_path, 0.0)
    _, wet = tension(tmp_path, WATER)
    _, strong = tension(tmp_path, 100 * WATER)
    assert dry["status"] == wet["status"] == strong["status"] == "ok", (dry["reason"], wet["reason"])
    d, w, s = dry["metrics"], wet["metrics"], strong["metrics"]
    assert d["specimen_hash"] == w["specimen_hash"] == s["specimen_hash"]  # the same grains at the same places
    # Rumpf: every bridge of a packing of solid fraction phi and coordination Z at its largest pull,
    # pi d gamma for two grains of diameter d, gives phi Z gamma / d; the bridges cannot all pull at once
    rumpf = w["solid_fraction"] * w["coordination_specimen"] * WATER / w["d50_m"]
    assert 0.5 * rumpf < w["tensile_strength_Pa"] < rumpf, (w["tensile_strength_Pa"], rumpf)
    assert d["tensile_strength_Pa"] < 0.02 * w["tensile_strength_Pa"]
    assert d["bridges_per_grain_at_peak"] == 0 < w["bridges_per_grain_at_peak"]
    # the bridges carry the strength, and it grows with the surface tension
    assert w["bridge_stress_at_peak_Pa"] >= w["tensile_strength_Pa"]
    assert 70 < s["tensile_strength_Pa"] / w["tensile_strength_Pa"] < 110
    # quasi-static at the peak, and the soil's water makes bridges past the pendular regime, which it says
    assert w["inertial_number_at_peak"] < 1e-2
    assert not w["pendular"] and any("pendular" in x for x in wet["warnings"])


def test_a_bad_capillary_block_is_refused_in_one_line_before_yade_starts(tmp_path):
    code, res = tension(tmp_path, WATER, colour=1)
    assert code == 2
    assert res["status"] == "failed" and "unknown key 'colour'" in res["reason"]
    log = (tmp_path / f"g{WATER}-1.log").read_text()
    assert "\n" not in res["reason"] and "Traceback" not in log and "colour" in log
    code, res = tension(tmp_path, -1.0)
    assert code == 2 and "surface_tension_N_m" in res["reason"]
