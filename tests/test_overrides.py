"""`--set` and study overrides of a parameter document (no YADE run)."""

from soilstudy import simulate


def test_a_surface_energy_override_switches_adhesion_on_unless_told_otherwise():
    base = simulate.build_params("repose", "smoke", 1)
    assert base["contact"]["adhesion"] is False
    on = simulate.apply_overrides(base, {"surface_energy": 2.0})
    assert on["contact"]["surface_energy_J_m2"] == 2.0 and on["contact"]["adhesion"] is True
    off = simulate.apply_overrides(base, {"surface_energy": 2.0, "adhesion": False})
    assert off["contact"]["adhesion"] is False
    assert simulate.apply_overrides(base, {"surface_energy": 0.0})["contact"]["adhesion"] is False
