"""One stiffness rule: every test's G gives the same dimensionless stiffness at its own stress."""

import pytest

from soilstudy import simulate, stiffness


def _kappa_by_hand(doc: dict) -> float:
    m, g = doc["material"], doc["geometry"]
    if doc["test"] in ("shear", "simple-shear"):
        p = 1e3 * max(g["normal_stresses_kPa"])
    else:  # the weight of soil over the funnel's outlet height, or over the ridge's height
        h = g["outlet_height_m"] if doc["test"] == "repose" else g["height_m"]
        p = m["bulk_density_kg_m3"] * 9.81 * h
    e_star = 2 * m["shear_modulus_Pa"] * (1 + m["poisson"]) / (1 - m["poisson"] ** 2)
    return (e_star / p) ** (2 / 3)


@pytest.mark.parametrize("fidelity", ["smoke", "standard", "fine"])
@pytest.mark.parametrize("test", ["repose", "shear", "simple-shear", "ridge"])
def test_every_test_runs_at_the_rules_kappa_at_its_own_stress(test, fidelity):
    doc = simulate.build_params(test, fidelity, 1)
    assert _kappa_by_hand(doc) == pytest.approx(simulate.KAPPA[fidelity], rel=1e-9)


def test_the_standard_moduli_span_the_tests_stresses():
    # the heap's base under a kPa, the cell at 400 kPa: G differs by 400 / 1.62, the kappa not at all
    g = {t: simulate.build_params(t, "standard", 1)["material"]["shear_modulus_Pa"]
         for t in ("repose", "simple-shear", "ridge")}
    assert g["repose"] == pytest.approx(9.99e5, rel=2e-3)
    assert g["simple-shear"] == pytest.approx(2.46e8, rel=2e-3)
    assert g["ridge"] == pytest.approx(5.99e6, rel=2e-3)


def test_the_rule_follows_an_overridden_stress_and_yields_to_an_overridden_modulus():
    low = simulate.build_params("simple-shear", "standard", 1, overrides={"normal_stresses_kPa": [50, 100]})
    assert low["material"]["shear_modulus_Pa"] == pytest.approx(2.46e8 / 4, rel=2e-3)
    assert _kappa_by_hand(low) == pytest.approx(153.0, rel=1e-9)
    fixed = simulate.build_params("simple-shear", "standard", 1, overrides={"shear_modulus_Pa": 5e8})
    assert fixed["material"]["shear_modulus_Pa"] == 5e8
    rule = simulate.build_params("simple-shear", "standard", 1)["material"]["shear_modulus_Pa"]
    assert stiffness.of_doc(fixed)["kappa"] == pytest.approx(153.0 * (5e8 / rule) ** (2 / 3), rel=1e-9)
