"""Bonds that a contact earns under load: a test of a bonded soil (the funnel, the periodic shear
test, the split ring or the ridge) whose contacts bond only once they have carried a normal force
of ``activation_Pa`` times the smaller radius squared.

The brittle bonds of ``bonds.py`` are made at rest on every contact of the placed soil. Made so,
a strength that carries the lab's cohesion at 100-400 kPa also holds a loose charge in the
funnel at 1.6 kPa (every bonded charge above 3e3 Pa jammed there). A soil's cohesion can instead
come from its consolidation: grains pressed together flatten and stick, loose ones do not. Here
the test's own script runs unchanged but for the moment it bonds (``bonds.bond_now``): from then
on, every ``PERIOD`` steps, each soil-soil contact that is compressed by at least
``activation_Pa`` r_min^2 and has not bonded before becomes a bond of the soil's strength
(``bonds.bond_strength_Pa`` r_min^2 in tension and in shear, brittle, as in ``bonds.py``). With
``activation_Pa`` = 0 every contact bonds as soon as it touches.

The flag that a contact has bonded belongs to the interaction: a bond broken in shear stays broken
while its grains touch, but once they part (or a bond breaks in tension, which erases the
interaction) the pair is a new contact and bonds again when pressed. Bonds made so re-form under
load, unlike those of ``bonds.py``.

The contact force is read every ``PERIOD`` steps (or every ``PERIOD`` of the command line), not
every step: a collision shorter than that may pass unseen. The result's metrics carry the
activation stress, the period, the bonds made after the first (``bonds_activated``, summed over
every load of a shear run) and the hash of the test's own files (``test_script_hash``).

In the ridge (``ridge.py``) the moulded aggregates' contacts are read when the mould is full and
from then on; a contact between two grains of one aggregate is no contact (a clump's members do
not interact).

Usage: /usr/bin/python3 activated_bonds.py PARAMS.json RESULT.json, with PARAMS the document of a
bonded ``repose``, ``simple-shear``, ``shear`` (the split ring) or ``ridge`` run whose ``activation``
section gives the stress and the period (``params.py``; ``soilstudy simulate`` runs such a document
so); or ``activated_bonds.py ACTIVATION_PA [PERIOD] PARAMS.json RESULT.json`` with a document
without that section, the stress and the period on the command line.
"""

import builtins
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bonds  # noqa: E402
import contact  # noqa: E402
import params  # noqa: E402

PERIOD = params.ACTIVATION_PERIOD_STEPS  # steps between two readings of the contact forces
TESTS = ("repose", "simple-shear", "shear", "ridge")  # the tests whose script bonds by bonds.bond_now
BONDED = 1.0  # CohFrictPhys.creep_viscosity of a contact that has bonded (unused by a law without creep)


def activation(O, stress: float, strength: float) -> int:
    """Bond each compressed soil-soil contact that carries at least ``stress`` r_min^2 and has not
    bonded before; returns how many it bonded."""
    B, made = O.bodies, 0
    for i in O.interactions:
        if not i.isReal:
            continue
        p = i.phys
        if type(p).__name__ != "CohFrictPhys" or p.creep_viscosity == BONDED:
            continue
        r = min(B[i.id1].shape.radius, B[i.id2].shape.radius)
        if i.geom.penetrationDepth > 0 and p.normalForce.norm() >= stress * r * r:
            p.cohesionBroken, p.fragile, p.creep_viscosity = False, True, BONDED
            p.normalAdhesion = p.shearAdhesion = strength * r * r
            made += 1
    return made


def activated(stress: float, period: int, counts: dict):
    """``bonds.bond_now`` for bonds made under load: the contacts pressed enough now, and a PyRunner
    that bonds those pressed later (it is saved and restored with the scene)."""
    def bond_now(O, ip2) -> int:
        from yade import PyRunner

        def sweep():
            counts["activated"] += activation(O, stress, counts["strength"])

        builtins.activated_bonds = sweep  # PyRunner commands run in __main__/builtins scope
        runner = PyRunner(command="activated_bonds()", iterPeriod=period, label="activation")
        O.engines = [*O.engines[:-1], runner, O.engines[-1]]  # before the integrator
        return activation(O, stress, counts["strength"])

    return bond_now


def refuse(reason: str) -> None:
    """A bad command line: the reason on stderr and in a failed result (if one was named), exit 2."""
    print(reason, file=sys.stderr)
    if len(sys.argv) in (3, 4, 5):
        contact._atomic_write(sys.argv[-1], json.dumps({"status": "failed", "reason": reason, "metrics": {},
                                                       "warnings": [], "script": os.path.basename(__file__)}))
    sys.exit(2)


def main() -> None:
    if len(sys.argv) not in (3, 4, 5):
        refuse("usage: activated_bonds.py [ACTIVATION_PA [PERIOD]] PARAMS.json RESULT.json")
    try:
        with open(sys.argv[-2], encoding="utf-8") as fh:
            raw = json.load(fh)
        test, section = raw["test"], raw.get("activation")
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        refuse(f"bad parameter document: {exc}")
    if len(sys.argv) == 3:  # the document's own activation section
        if not isinstance(section, dict) or not {"stress_Pa", "period_steps"} <= set(section):
            refuse("bad parameter document: no activation section (stress_Pa, period_steps): give the stress on "
                   "the command line, or the section in the document")
        stress, period = section["stress_Pa"], section["period_steps"]
    else:
        if section is not None:
            refuse("bad parameter document: it has an activation section; give no stress on the command line")
        try:
            stress = float(sys.argv[1])
        except ValueError:
            stress = -1.0
        if not stress >= 0:
            refuse(f"bad activation stress {sys.argv[1]!r}: give a stress >= 0 in Pa")
        period = PERIOD
        if len(sys.argv) == 5:
            period = int(sys.argv[2]) if sys.argv[2].isdigit() else 0
            if period < 1:
                refuse(f"bad period {sys.argv[2]!r}: give the steps between two readings, a whole number >= 1")
            sys.argv.pop(2)
        sys.argv.pop(1)
    if test not in TESTS:
        refuse(f"bad parameter document: activated bonds run a {', '.join(TESTS)} test, not {test!r}")
    params.ACTIVATION_RUNNER = True  # the document's activation section (if any) is this script's to run
    script = __import__(test.replace("-", "_"))
    counts = {"activated": 0, "strength": 0.0}
    bonds.bond_now = activated(stress, period, counts)

    def run(ns, doc):
        if not bonds.active(doc):
            raise ValueError("the document has no bonds (bonds.bond_strength_Pa = 0)")
        counts["strength"] = doc["bonds"]["bond_strength_Pa"]
        metrics, series, warnings, extra = script.run(ns, doc)
        metrics.update(activation_Pa=stress, activation_period_steps=period, bonds_activated=counts["activated"],
                       test_script=os.path.basename(script.__file__),
                       test_script_hash=contact.script_hash([script.__file__, bonds.__file__]))
        return metrics, series, warnings, extra

    contact.main(run, __file__)


if __name__ == "__main__":
    main()
