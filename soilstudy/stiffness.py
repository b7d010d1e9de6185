"""One stiffness rule for every test: the same dimensionless stiffness at each test's own stress.

The particle modulus is scaled down from the soil's (G = 2.89e10 Pa measured) so that a run's
time step is tractable. What the grains then feel is not G but how much they overlap under the
stresses of the test: for Hertz contacts the overlap over the diameter scales as 1 / kappa, with

    kappa = (E / ((1 - nu^2) p)) ** (2 / 3)          (Agnolin and Roux, Phys. Rev. E 76, 2007)

E = 2 G (1 + nu) the Young's modulus and p the confining stress. Two tests at very different
stresses (a funnel's heap under about a kPa, a shear cell under hundreds) simulate the same
soil if they run at the same kappa, not at the same G. ``confining_stress`` is each test's
largest vertical stress in the state it measures, where its grains overlap most: the base of the
heap (the heap stays below the funnel's outlet, so the outlet's height bounds its weight), the
largest normal stress of a shear test, the base of the carved ridge. It is a vertical stress, not
the mean pressure of Agnolin and Roux: the same measure in every test, and the larger of the two.
Transients are left out: the grains' impact in the funnel, the mould's fill before the ridge is
carved (about 1.3 times its height), the scraper's push.
"""

from __future__ import annotations

GRAVITY = 9.81


def confining_stress(doc: dict) -> float:
    """The largest stress (Pa) the grains of a run of ``doc`` carry, from its geometry."""
    test, g, m = doc["test"], doc["geometry"], doc["material"]
    rho_b = m["bulk_density_kg_m3"]
    if test == "repose":
        return rho_b * GRAVITY * g["outlet_height_m"]
    if test in ("shear", "simple-shear"):
        return 1e3 * max(g["normal_stresses_kPa"])
    if test == "ridge":
        return rho_b * GRAVITY * g["height_m"]
    raise ValueError(f"no confining stress for test {test!r}")


def kappa(shear_modulus_Pa: float, poisson: float, stress_Pa: float) -> float:
    """The dimensionless stiffness (E / ((1 - nu^2) p))^(2/3)."""
    young = 2 * shear_modulus_Pa * (1 + poisson)
    return (young / ((1 - poisson ** 2) * stress_Pa)) ** (2 / 3)


def shear_modulus(kappa_: float, poisson: float, stress_Pa: float) -> float:
    """The shear modulus that gives ``kappa_`` at ``stress_Pa``: the inverse of :func:`kappa`."""
    return kappa_ ** 1.5 * (1 - poisson ** 2) * stress_Pa / (2 * (1 + poisson))


def of_doc(doc: dict) -> dict:
    """A run's stiffness: its G, its confining stress and its kappa."""
    m = doc["material"]
    p = confining_stress(doc)
    return {"shear_modulus_Pa": m["shear_modulus_Pa"], "confining_stress_Pa": p,
            "kappa": kappa(m["shear_modulus_Pa"], m["poisson"], p)}
