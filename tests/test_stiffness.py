"""One stiffness rule: every test of a level at the same dimensionless stiffness at its own largest stress."""

import pytest

from soilstudy import simulate, stiffness

TESTS = ("repose", "shear", "simple-shear", "ridge")


def test_every_smoke_test_runs_at_one_kappa():
    kappas = {}
    for test in TESTS:
        doc = simulate.build_params(test, "smoke", 1)
        m, g = doc["material"], doc["geometry"]
        # the stress the grains carry, worked out here from each test's geometry
        p = {"repose": m["bulk_density_kg_m3"] * 9.81 * g.get("outlet_height_m", 0),
             "ridge": m["bulk_density_kg_m3"] * 9.81 * g.get("height_m", 0)}.get(test)
        p = p or 1e3 * max(g["normal_stresses_kPa"])
        young = 2 * m["shear_modulus_Pa"] * (1 + m["poisson"])
        kappas[test] = (young / ((1 - m["poisson"] ** 2) * p)) ** (2 / 3)
    assert max(kappas.values()) == pytest.approx(min(kappas.values()), rel=1e-9), kappas
    assert kappas["repose"] == pytest.approx(simulate.KAPPA["smoke"])
    # and the moduli themselves differ by the tests' stresses: a heap under 0.65 kPa, a cell under 400
    g = {t: simulate.build_params(t, "smoke", 1)["material"]["shear_modulus_Pa"] for t in TESTS}
    assert g["shear"] / g["repose"] > 100


def test_the_rule_follows_the_stress_a_document_sets_and_gives_way_to_an_explicit_modulus():
    base = simulate.build_params("simple-shear", "smoke", 1)
    low = simulate.build_params("simple-shear", "smoke", 1, overrides={"normal_stresses_kPa": [50, 100, 200]})
    assert low["material"]["shear_modulus_Pa"] == pytest.approx(0.5 * base["material"]["shear_modulus_Pa"])
    fixed = simulate.build_params("simple-shear", "smoke", 1, overrides={"shear_modulus_Pa": 1e8})
    assert fixed["material"]["shear_modulus_Pa"] == 1e8
    assert stiffness.of_doc(fixed)["kappa"] > simulate.KAPPA["smoke"]
