"""Brittle cohesive bonds between soil grains: the model's extension for a cohesive soil.

YADE's Hertz-Mindlin law has no force once two grains part (its DMT adhesion acts only
while they overlap), so no surface energy gives a soil a tensile strength with a reach of
its own: a cohesionless or adhesive ridge slumps. With ``bonds.bond_strength_Pa`` > 0 the
soil-soil contacts become YADE's cohesive-frictional contacts (``CohFrictMat``,
``Ip2_CohFrictMat_CohFrictMat_CohFrictPhys``, ``Law2_ScGeom6D_CohFrictPhys_CohesionMoment``):
linear springs (normal stiffness about E r, shear/normal stiffness ratio
``SHEAR_TO_NORMAL``), Coulomb friction ``friction_soil`` and an elastic-plastic rolling
moment limited to ``rolling_soil`` r Fn, as in the Hertz-Mindlin model. The contacts that
exist when the test calls :func:`bond_now` (a ridge when moulded, a shear specimen when
filled) are bonded: normal and shear strength ``bond_strength_Pa`` times the smaller radius
squared, brittle (a broken bond does not heal; contacts made later are frictional only).
A bond stress, unlike a surface energy, gives a bulk strength that does not depend on the
grain size, which is what lets a strength found in the shear cell carry to the ridge's
larger aggregates. Soil-steel contacts stay Hertz-Mindlin.

A linear bond has no viscous damping; ``bonds.numerical_damping`` (set by the test script,
bonded or not) is Cundall's local (non-viscous) damping of every grain's motion, which a
bonded model needs to come to rest. With ``bond_strength_Pa`` = 0 nothing here runs and, at
zero damping, the test is the Hertz-Mindlin one.
"""

from __future__ import annotations

import math

import contact

SHEAR_TO_NORMAL = 0.3  # ks / kn of the bonded contacts
ROLLING_STIFFNESS = 1.0  # kr = ROLLING_STIFFNESS * ks * r^2


def active(doc: dict) -> bool:
    return doc.get("bonds", {}).get("bond_strength_Pa", 0.0) > 0


def bonded_soil(sc) -> None:
    """Replace the scene's soil material by a cohesive-frictional one (before any grain is made)."""
    ns, doc = sc.ns, sc.doc
    old = sc.O.materials[sc.soil]
    s = doc["bonds"]["bond_strength_Pa"]
    sc.soil = sc.O.materials.append(ns["CohFrictMat"](
        young=old.young, poisson=SHEAR_TO_NORMAL, density=old.density, frictionAngle=old.frictionAngle,
        isCohesive=True, normalCohesion=s, shearCohesion=s, momentRotationLaw=True,
        etaRoll=doc["contact"]["rolling_soil"], alphaKr=ROLLING_STIFFNESS, fragile=True, label="bonded_soil"))


def install(sc):
    """Bonded soil-soil contacts in the scene's engines (after ``sc.engines()``); returns the Ip2 functor.

    The time step shrinks to half the P-wave step of the smallest grain when the linear
    contacts need it (they are stiffer than Hertz contacts at small overlaps).
    """
    ns, O = sc.ns, sc.O
    loop = next(e for e in O.engines if type(e).__name__ == "InteractionLoop")
    loop.geomDispatcher.functors = [ns["Ig2_Sphere_Sphere_ScGeom6D"](), ns["Ig2_Facet_Sphere_ScGeom"](),
                                    ns["Ig2_Wall_Sphere_ScGeom"](), ns["Ig2_Box_Sphere_ScGeom"]()]
    ip2 = ns["Ip2_CohFrictMat_CohFrictMat_CohFrictPhys"](label="bondIp2")
    loop.physDispatcher.functors = [*loop.physDispatcher.functors, ip2]
    loop.lawDispatcher.functors = [*loop.lawDispatcher.functors,
                                   ns["Law2_ScGeom6D_CohFrictPhys_CohesionMoment"](useIncrementalForm=True,
                                                                                   always_use_moment_law=True)]
    m = sc.doc["material"]
    dt_p = 0.5 * sc.r_min * math.sqrt(m["particle_density_kg_m3"] / contact.young(m["shear_modulus_Pa"], m["poisson"]))
    if dt_p < sc.dt:
        sc.dt = O.dt = dt_p
    return ip2


SETTLE_CHUNK = 500  # steps between two counts of the contacts while a packing settles
SETTLE_TOL = 0.02  # settled: the soil-soil contacts changed by less than this share over a chunk
SETTLE_MAX_CHUNKS = 40


def contacts(O, grains: set) -> int:
    """The real contacts between two of ``grains``."""
    return sum(1 for i in O.interactions if i.isReal and i.id1 in grains and i.id2 in grains)


def settle(O, grains: set) -> tuple[int, int]:
    """Step until the contacts among ``grains`` stop changing; returns (steps, contacts).

    A packing just disturbed (the shear specimen, trimmed after its filling under 10 g) rings:
    bonded at once, the smoke specimen had 255 soil-soil contacts among 924 grains, 2000 steps
    later 1460, so six in seven of its later contacts were never bonded.
    """
    i0, n = O.iter, contacts(O, grains)
    for k in range(SETTLE_MAX_CHUNKS):
        contact.advance(O, SETTLE_CHUNK)
        n, last = contacts(O, grains), n
        if k >= 3 and abs(n - last) <= SETTLE_TOL * max(n, 1):
            break
    return O.iter - i0, n


def bond_now(O, ip2) -> int:
    """Bond every soil-soil contact that exists now; returns the number of bonds made."""
    ip2.setCohesionNow = True
    for _ in range(2):  # the flag is applied, and cleared, by the next step's interaction loop
        O.step()
    return intact(O)


def intact(O) -> int:
    """The bonds that have not broken."""
    return sum(1 for i in O.interactions
               if i.isReal and type(i.phys).__name__ == "CohFrictPhys" and not i.phys.cohesionBroken)
