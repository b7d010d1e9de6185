"""The parameter document of one simulation: its schema and its validation.

Pure Python (no YADE): the YADE scripts use it to check the document they are given,
and ``soilstudy.simulate`` loads this same file to check a document before it starts a
process, so the keys are identical in both worlds and unknown keys are rejected on
both sides.

A document is a JSON object::

    {"test": "shear", "fidelity": "smoke", "seed": 1,
     "material": {...}, "contact": {...}, "geometry": {...}, "control": {...}}

material, contact and control are every test's sections (here); geometry, and any other
section of one test, are in that test's ``schema_<test>.py``. Every key of every section
is required; nothing has a hidden default. One section is optional, ``activation`` (bonds made
under load, below): without it a bonded soil bonds at rest.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os

TESTS = ("contact", "repose", "shear", "simple-shear", "ridge")
FIDELITIES = ("smoke", "standard", "fine")

# key: (kind, low, high); bounds are inclusive, None means unbounded
MATERIAL = {
    "particle_density_kg_m3": ("float", 100.0, 20000.0),
    "bulk_density_kg_m3": ("float", 100.0, 20000.0),
    "shear_modulus_Pa": ("float", 1e3, 1e12),
    "poisson": ("float", 0.0, 0.499),
    "steel_density_kg_m3": ("float", 100.0, 20000.0),
    "steel_shear_modulus_Pa": ("float", 1e3, 1e12),
    "steel_poisson": ("float", 0.0, 0.499),
    "psd_diameters_m": ("sizes", 1e-5, 1.0),
    "psd_cumulative": ("fractions", 0.0, 1.0),
}
CONTACT = {
    "restitution_soil": ("float", 0.01, 0.99),
    "restitution_soil_tangential": ("float", 0.01, 0.99),
    "friction_soil": ("float", 0.0, 10.0),
    "rolling_soil": ("float", 0.0, 1.0),
    "surface_energy_J_m2": ("float", 0.0, 1e4),
    "adhesion": ("bool", None, None),
    "restitution_steel": ("float", 0.01, 0.99),
    "friction_steel": ("float", 0.0, 10.0),
    "rolling_steel": ("float", 0.0, 1.0),
    "rolling_stiffness_factor": ("float", 0.0, 1.0),
}
CONTROL = {
    "timestep_safety": ("float", 0.01, 1.0),
    "max_sim_time_s": ("float", 1e-4, 1e4),
    "settle_speed_m_s": ("float", 0.0, 100.0),
    "threads": ("int", 1, 64),
    "vtk_dir": ("str_or_null", None, None),
    "vtk_period_s": ("float", 1e-6, 1e4),
}
SECTIONS = {"material": MATERIAL, "contact": CONTACT, "control": CONTROL}  # every test's
# The one optional section: bonds made under load (``activated_bonds.py``). A bonded soil whose contacts
# bond once pressed by ``stress_Pa`` r_min^2, read every ``period_steps`` steps; without the section the
# bonds are made at rest (``bonds.py``). Such a document is run by ``activated_bonds.py``, which sets
# ``ACTIVATION_RUNNER`` (as ``soilstudy.simulate`` does for the documents it will run so); a test's own
# script refuses it, since run alone it would bond at rest.
ACTIVATION = {"stress_Pa": ("float", 0.0, 1e9), "period_steps": ("int", 1, 100_000)}
ACTIVATION_TESTS = ("repose", "simple-shear", "shear", "ridge")
ACTIVATION_PERIOD_STEPS = 20  # the reading period where none is given
ACTIVATION_RUNNER = False
_SCHEMAS: dict = {}


def test_schema(test: str):
    """The module ``schema_<test>.py`` beside this file (a hyphen in the test's name an underscore
    in the file's): the test's own sections and checks."""
    if test not in _SCHEMAS:
        path = os.path.join(os.path.dirname(os.path.abspath(__file__)), f"schema_{test.replace('-', '_')}.py")
        spec = importlib.util.spec_from_file_location(f"soilstudy_schema_{test}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _SCHEMAS[test] = module
    return _SCHEMAS[test]


def test_sections(test: str) -> dict:
    """Every section of a ``test`` document (the common ones and the test's own) -> its schema."""
    return {**SECTIONS, **test_schema(test).SECTIONS}


class ParameterError(ValueError):
    """A parameter document that cannot be run; the message says which key and why."""


def _check(section: str, key: str, value, spec) -> None:
    kind, lo, hi = spec
    where = f"{section}.{key}"
    if kind == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"{where} must be true or false, not {value!r}")
        return
    if kind == "str_or_null":
        if value is not None and not isinstance(value, str):
            raise ParameterError(f"{where} must be a path or null")
        return
    if kind in ("sizes", "fractions", "stresses"):
        if not isinstance(value, list) or len(value) < (2 if kind != "stresses" else 1):
            raise ParameterError(f"{where} must be a list of numbers")
        for v in value:
            _check(section, key, v, ("float", lo, hi))
        if kind != "stresses" and any(b < a for a, b in zip(value, value[1:], strict=False)):
            raise ParameterError(f"{where} must be ascending")
        if kind == "fractions" and (value[0] != 0 or value[-1] != 1):
            raise ParameterError(f"{where} must start at 0 and end at 1")
        return
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{where} must be a number, not {value!r}")
    if kind == "int" and value != int(value):
        raise ParameterError(f"{where} must be a whole number, not {value!r}")
    if not math.isfinite(value):
        raise ParameterError(f"{where} must be finite")
    if lo is not None and value < lo:
        raise ParameterError(f"{where} = {value!r} is below its physical minimum {lo!r}")
    if hi is not None and value > hi:
        raise ParameterError(f"{where} = {value!r} is above its physical maximum {hi!r}")


def _check_section(doc: dict, section: str, schema: dict) -> None:
    sub = doc.get(section)
    if not isinstance(sub, dict):
        raise ParameterError(f"section '{section}' is missing or not an object")
    unknown = sorted(set(sub) - set(schema))
    if unknown:
        raise ParameterError(f"{section}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(schema))}")
    missing = sorted(set(schema) - set(sub))
    if missing:
        raise ParameterError(f"{section}: missing key(s) {', '.join(missing)}")
    for k, spec in schema.items():
        _check(section, k, sub[k], spec)


def validate(doc) -> dict:
    """Check a parameter document; return it unchanged or raise :class:`ParameterError`."""
    if not isinstance(doc, dict):
        raise ParameterError("the parameter document must be a JSON object")
    if "test" not in doc:
        raise ParameterError("missing top-level key 'test'")
    test = doc["test"]
    if test not in TESTS:
        raise ParameterError(f"test must be one of {', '.join(TESTS)}, not {test!r}")
    sections = test_sections(test)
    top = {"test", "fidelity", "seed", *sections}
    optional = {"activation"} if test in ACTIVATION_TESTS else set()
    unknown = sorted(set(doc) - top - optional)
    if unknown:
        raise ParameterError(f"unknown top-level key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(top | optional))}")
    missing = sorted(top - set(doc))
    if missing:
        raise ParameterError(f"missing top-level key(s) {', '.join(missing)}")
    if doc["fidelity"] not in FIDELITIES:
        raise ParameterError(f"fidelity must be one of {', '.join(FIDELITIES)}, not {doc['fidelity']!r}")
    _check("top", "seed", doc["seed"], ("int", 0, 2**31 - 1))
    for section, schema in sections.items():
        _check_section(doc, section, schema)
    if "activation" in doc:
        if not ACTIVATION_RUNNER:
            raise ParameterError("activation: bonds made under load are run by activated_bonds.py (soilstudy "
                                 "simulate runs it); this test's own script would bond at rest")
        _check_section(doc, "activation", ACTIVATION)
        if not doc["bonds"]["bond_strength_Pa"] > 0:
            raise ParameterError("activation: the document has no bonds (bonds.bond_strength_Pa = 0) to make")
    m = doc["material"]
    if len(m["psd_diameters_m"]) != len(m["psd_cumulative"]):
        raise ParameterError("material.psd_diameters_m and material.psd_cumulative must have equal length")
    problem = test_schema(test).check(doc)
    if problem:
        raise ParameterError(problem)
    return doc


def load(path: str) -> dict:
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except FileNotFoundError:
        raise ParameterError(f"{path}: parameter document not found") from None
    except json.JSONDecodeError as exc:
        raise ParameterError(f"{path}: not valid JSON ({exc})") from None
    return validate(doc)
