"""Pendular liquid bridges between soil grains: the capillary mechanism for a moist soil.

YADE's ``ViscElCapMat`` family (``Ip2_ViscElCapMat_ViscElCapMat_ViscElCapPhys``,
``Law2_ScGeom_ViscElCapPhys_Basic``): linear viscoelastic contacts with Coulomb friction and a
rolling resistance, and a liquid bridge made where two grains touch. In this YADE build:

- the bridge pulls only while its grains are apart (overlap < 0); touching grains feel the
  spring alone, so the bridges of a packing under load carry nothing until it opens;
- its pull at separation s is Willett's closed form (``Willett_analytic``),
  2 pi R gamma cos(theta) / (1 + 2.1 s+ + 10 s+^2) with s+ = (s / 2) / sqrt(V / R) and
  R = 2 r1 r2 / (r1 + r2): at most 2 pi R gamma, whatever the bridge's volume V;
- it breaks at Willett's rupture distance (1 + theta / 2)(V*^(1/3) + 0.1 V*^(2/3)) R,
  V* = V / R^3, and does not form again until the grains touch.

The water of a gravimetric moisture content w is shared between the bridges of the specimen's
contacts: V = 2 w (rho_s / rho_w) V_grain / Z per bridge, Z the coordination. The pendular
closed forms are fitted for V* up to about 0.1; a soil whose water would make larger bridges
is past the pendular regime, which :func:`bridge_volume` reports.

The contacts' normal stiffness is the bonded soil's (``bonds.py``): about E r, with the shear
to normal stiffness ratio ``SHEAR_TO_NORMAL``. They have no rolling resistance: this law's
(``mR``, both ``mRtype``) set the grains of a specimen at 20 kPa spinning within ten steps
(a grain at 8e24 m/s at the ninth) at the time step that is stable without it. Soil-steel contacts are not handled: the test
that uses this (``capillary_tension.py``) has no walls.
"""

from __future__ import annotations

import math

import contact

WATER_DENSITY = 998.0  # kg/m3 at 20 C
WATER_SURFACE_TENSION = 0.0728  # N/m at 20 C
SHEAR_TO_NORMAL = 0.3  # ks / kn, as the bonded soil's
PENDULAR_VSTAR = 0.1  # the largest V / R^3 the pendular closed forms are fitted for


def bridge_volume(moisture: float, particle_density: float, grain_volume: float, coordination: float,
                  radius: float) -> dict:
    """The volume of one bridge when all the water of ``moisture`` (mass of water per mass of
    solid) sits in the bridges of a packing of ``coordination`` contacts per grain."""
    water = moisture * particle_density / WATER_DENSITY * grain_volume  # per grain
    v = 2 * water / coordination
    return {"volume_m3": v, "vstar": v / radius ** 3, "pendular": v / radius ** 3 <= PENDULAR_VSTAR}


def saturation(moisture: float, particle_density: float, solid_fraction: float) -> float:
    """Degree of saturation of the pore space at ``moisture``."""
    return moisture * particle_density / WATER_DENSITY * solid_fraction / (1 - solid_fraction)


def wet_soil(sc, cap: dict, volume: float):
    """Replace the scene's soil material by a viscoelastic one with bridges of ``volume`` (before any
    grain is made); ``cap['surface_tension_N_m']`` = 0 gives the same soil dry."""
    ns, doc = sc.ns, sc.doc
    c, m = doc["contact"], doc["material"]
    wet = cap["surface_tension_N_m"] > 0
    # young: YADE's viscoelastic stiffness is E d per grain, harmonic-averaged; E / 2 gives E r
    sc.soil = sc.O.materials.append(ns["ViscElCapMat"](
        young=0.5 * contact.young(m["shear_modulus_Pa"], m["poisson"]), poisson=SHEAR_TO_NORMAL,
        en=c["restitution_soil"], et=1.0, density=m["particle_density_kg_m3"],
        frictionAngle=math.atan(c["friction_soil"]), mR=0.0,
        Capillar=wet, Vb=volume if wet else 0.0, gamma=cap["surface_tension_N_m"],
        theta=cap["contact_angle_deg"], CapillarType="Willett_analytic" if wet else "", label="wet_soil"))


def install(sc):
    """The viscoelastic-capillary law in the scene's engines (after ``sc.engines()``). The time step
    shrinks to half the P-wave step of the smallest grain when the linear contacts need it."""
    ns, O = sc.ns, sc.O
    loop = next(e for e in O.engines if type(e).__name__ == "InteractionLoop")
    loop.physDispatcher.functors = [*loop.physDispatcher.functors, ns["Ip2_ViscElCapMat_ViscElCapMat_ViscElCapPhys"]()]
    law = ns["Law2_ScGeom_ViscElCapPhys_Basic"](label="capillaryLaw")
    loop.lawDispatcher.functors = [*loop.lawDispatcher.functors, law]
    m = sc.doc["material"]
    dt_p = 0.5 * sc.r_min * math.sqrt(m["particle_density_kg_m3"] / contact.young(m["shear_modulus_Pa"], m["poisson"]))
    if dt_p < sc.dt:
        sc.dt = O.dt = dt_p
    return law


def contacts(grains, size) -> int:
    """Touching pairs among ``grains`` ((centre, radius)) in a periodic box of edge lengths ``size``."""
    n = 0
    for a in range(len(grains)):
        (ca, ra) = grains[a]
        for b in range(a + 1, len(grains)):
            (cb, rb) = grains[b]
            d2 = 0.0
            for k in range(3):
                x = cb[k] - ca[k]
                x -= size[k] * round(x / size[k])
                d2 += x * x
            n += d2 < (ra + rb) ** 2
    return n


def bridge_stress(O) -> float:
    """The mean stress the bridges of grains apart carry (tension positive), Love-Weber."""
    from yade.minieigenHP import Vector3

    total = 0.0
    h = O.cell.hSize
    for i in O.interactions:
        if not i.isReal or i.geom.penetrationDepth >= 0:
            continue
        p1, p2 = O.bodies[i.id1].state.pos, O.bodies[i.id2].state.pos
        branch = p2 + h * Vector3(*(float(k) for k in i.cellDist)) - p1
        f = i.phys.normalForce  # on grain 2, toward grain 1 for a bridge
        total -= f.dot(branch) / 3
    return total / O.cell.volume
