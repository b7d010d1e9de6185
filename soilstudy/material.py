"""The material card: what a calibration hands over, and a YADE snippet that builds it.

:func:`card` turns a finished study's ``summary.json`` into ``material.json``: every parameter
the calibrated soil needs in YADE (the contact law and its parameters per pair of materials,
each test's modulus, its dimensionless stiffness at its largest stress (``soilstudy.stiffness``) and grain sizes, Poisson's ratio, density, the coarse-graining factor of
each test's grains against the measured grading, the bonds if any with their stretch to
failure), the engine constants each test's runs used (the damping ratios that give the
restitution coefficients in this build, the time step, the rolling stiffness; measured by
``yade_scripts/engine_constants.py`` from the test's own document), the tests the soil was
checked on with their errors against the lab, and where the card is not one material.
:func:`yade_snippet` writes the Python lines that create those materials and laws in a YADE
scene of one's own.
"""

from __future__ import annotations

import json
import math
import subprocess
import tempfile
from pathlib import Path

from soilstudy import measured, stiffness
from soilstudy.errors import DataError

FORMAT = "soilstudy-material/1"
# shear/normal stiffness ratio and rolling stiffness factor of the bonded contacts (yade_scripts/bonds.py)
BOND_SHEAR_TO_NORMAL = 0.3
BOND_ROLLING_STIFFNESS = 1.0


def d50(sizes, cum) -> float:
    """The mass median diameter, interpolated in log size."""
    for k in range(1, len(cum)):
        if cum[k] >= 0.5:
            f = (0.5 - cum[k - 1]) / (cum[k] - cum[k - 1])
            return math.exp(math.log(sizes[k - 1]) + f * (math.log(sizes[k]) - math.log(sizes[k - 1])))
    return sizes[-1]


def engine_constants(doc: dict) -> dict:
    """The damping ratios, time step and rolling stiffness a run of ``doc`` uses (one short YADE process)."""
    from soilstudy import simulate

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "params.json"
        p.write_text(json.dumps(doc))
        r = subprocess.run([simulate.YADE_PYTHON, str(simulate.SCRIPTS / "engine_constants.py"), str(p)],
                           capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        raise DataError(f"the engine constants of the {doc['test']} document could not be measured: "
                        f"{(r.stderr.strip().splitlines() or ['(no output)'])[-1]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_document(summary: dict, test: str) -> dict:
    """A parameter document of ``test`` with the card's contact parameters and that test's material."""
    from soilstudy import simulate

    mat = summary["material"]
    doc = simulate.build_params(test, summary["fidelity"], 1, contact=mat["contact"])
    doc["material"].update({k: v for k, v in mat["by_test"][test].items() if k in doc["material"]})
    return simulate.validate(doc)


def card(summary: dict, measured_dir: Path, constants=engine_constants) -> dict:
    """The material card of a finished study (its ``summary.json``); ``constants(doc)`` measures a
    test's engine constants (None: leave them out)."""
    mat = summary.get("material")
    if not mat:
        raise DataError("summary.json has no 'material': the study did not reach its optimum; finish it first")
    soil = measured.load_soil(measured_dir)
    lab_sizes, lab_cum = soil.psd_cumulative()
    lab_d50 = d50(lab_sizes, lab_cum) / 1000  # the grading is in mm
    contact = mat["contact"]
    tests = {}
    for test, m in mat["by_test"].items():
        g, nu = m["shear_modulus_Pa"], m["poisson"]
        t = {"shear_modulus_Pa": g, "poisson": nu, "young_Pa": 2 * g * (1 + nu),
             "particle_density_kg_m3": m["particle_density_kg_m3"], "psd_diameters_m": m["psd_diameters_m"],
             "psd_cumulative": m["psd_cumulative"],
             "coarse_graining_factor": d50(m["psd_diameters_m"], m["psd_cumulative"]) / lab_d50}
        if "simulated_particle_density_kg_m3" in m:
            # the run's grains had another density than the one its scene (and time step) was built with: the
            # split ring rescales their masses once it is filled, to reach the measured bulk density
            t["particle_density_kg_m3"] = m["simulated_particle_density_kg_m3"]
            t["scene_particle_density_kg_m3"] = m["particle_density_kg_m3"]
        doc = test_document(summary, test)
        st = stiffness.of_doc(doc)  # the overlap the test's largest stress gives its grains
        t["confining_stress_Pa"], t["kappa"] = st["confining_stress_Pa"], st["kappa"]
        if constants is not None:
            t["engine"] = constants(doc)
        tests[test] = t
    bonds = None
    if mat.get("bond_strength_Pa"):
        s = mat["bond_strength_Pa"]
        bonds = {"law": "YADE CohFrictMat, Ip2_CohFrictMat_CohFrictMat_CohFrictPhys, "
                        "Law2_ScGeom6D_CohFrictPhys_CohesionMoment: linear springs, brittle bonds",
                 "strength_Pa": s, "chosen_by": mat.get("bond_strength_chosen_by"),
                 "strength_ci95_Pa": mat.get("bond_strength_ci95_Pa"), "numerical_damping": mat.get("numerical_damping"),
                 "shear_to_normal_stiffness": BOND_SHEAR_TO_NORMAL, "rolling_stiffness_factor": BOND_ROLLING_STIFFNESS,
                 # a bond breaks once its normal stress reaches s, at a stretch of about s / E of the radius
                 "stretch_to_failure": {test: s / t["young_Pa"] for test, t in tests.items()}}
    handed = mat.get("bonded_soil")  # calibrated on phi and c together: its own friction, and perhaps bonds under load
    if handed:
        s = handed["bond_strength_Pa"]
        bonds = {**(bonds or {"law": "YADE CohFrictMat, Ip2_CohFrictMat_CohFrictMat_CohFrictPhys, "
                                    "Law2_ScGeom6D_CohFrictPhys_CohesionMoment: linear springs, brittle bonds",
                              "numerical_damping": mat.get("numerical_damping"),
                              "shear_to_normal_stiffness": BOND_SHEAR_TO_NORMAL,
                              "rolling_stiffness_factor": BOND_ROLLING_STIFFNESS}),
                 "strength_Pa": s, "chosen_by": handed["calibrated_on"], "strength_ci95_Pa": handed["bond_strength_ci95_Pa"],
                 "soil_friction": handed["friction_soil"], "soil_friction_ci95": handed["friction_soil_ci95"],
                 # None: bonds made at rest on every contact; else a contact bonds once pressed by this times r_min^2,
                 # as yade_scripts/activated_bonds.py makes them
                 "activation_Pa": handed["activation_Pa"],
                 "stretch_to_failure": {test: s / t["young_Pa"] for test, t in tests.items()}}
    return {
        "format": FORMAT, "study": summary.get("study"), "fidelity": summary.get("fidelity"),
        "contact_law": "Hertz-Mindlin (no slip), YADE Ip2_FrictMat_FrictMat_MindlinPhys + "
                       "Law2_ScGeom_MindlinPhys_Mindlin, rolling resistance (includeMoment) and DMT adhesion",
        "pairs": {
            "soil-soil": {"restitution": contact["restitution_soil"],
                          "restitution_tangential": contact["restitution_soil_tangential"],
                          "friction": contact["friction_soil"], "rolling_friction": contact["rolling_soil"],
                          "surface_energy_JKR_J_m2": contact["surface_energy_J_m2"] if contact["adhesion"] else 0.0},
            "soil-steel": {"restitution": contact["restitution_steel"], "friction": contact["friction_steel"],
                           "rolling_friction": contact["rolling_steel"]}},
        "rolling_stiffness_factor": contact["rolling_stiffness_factor"],
        "steel": {k: v for k, v in next(iter(mat["by_test"].values())).items() if k.startswith("steel_")},
        "calibrated": mat.get("calibrated", {}), "fixed": mat.get("fixed", {}),
        "tests": tests, "bonds": bonds, "checks": checks(summary), "not_one_material": differences(tests, bonds),
        "critical_state": critical_state(summary),
    }


def critical_state(summary: dict) -> dict | None:
    """The soil's critical-state envelope at the optimum (the study's critical-state stage), [mean, sd, seeds];
    ``reached`` False where the stage claimed none (a load still dilating at the end, a failed run, a single
    seed): then it is the end of the shear, not a critical state."""
    cs = summary.get("critical_state")
    if not cs:
        return None
    return {"test": "simple-shear", "shear_strain": cs["shear_strain"], "reached": cs["reached"],
            "steady_loads": [cs["steady_loads"], cs["loads"]],
            "friction_angle_deg": cs["critical_friction_angle_deg"], "cohesion_kPa": cs["critical_cohesion_kPa"]}


def checks(summary: dict) -> list[dict]:
    """Each test the calibrated soil was simulated in, against the lab."""
    out = []
    for r, c in (summary.get("confirmation") or {}).items():
        out.append({"check": r, "model": "hertz-mindlin", "lab": c["target"], "simulated_mean": c["mean"],
                    "simulated_sd": c["sd"], "seeds": c["n"],
                    "error_pct": None if c["mean"] is None else 100 * (c["mean"] - c["target"]) / c["target"]})
    ridges = [("hertz-mindlin", summary.get("ridge"))]
    ext = summary.get("extension") or {}
    ridges.append(("bonded", ext.get("ridge")))
    for model, rd in ridges:
        if rd and rd.get("status") == "ok":
            out.append({"check": "ridge_height_after_m", "model": model, "lab": rd["measured_m"],
                        "simulated_mean": rd["height_after_m"], "simulated_sd": None, "seeds": 1,
                        "error_pct": 100 * (rd["height_after_m"] - rd["measured_m"]) / rd["measured_m"]})
    return out


def differences(tests: dict, bonds: dict | None) -> list[str]:
    """Where the tests did not simulate one material (a card should have none)."""
    out = []
    vals = {t: v["particle_density_kg_m3"] for t, v in tests.items()}
    if len(set(vals.values())) > 1:
        out.append("the particle density differs between tests: " + ", ".join(f"{t} {v:g}" for t, v in vals.items()))
    # one stiffness rule: the same kappa at each test's largest stress (soilstudy.stiffness), within 10 %
    k = {t: v["kappa"] for t, v in tests.items() if "kappa" in v}
    if k and max(k.values()) > 1.1 * min(k.values()):
        out.append("the dimensionless stiffness (E / ((1 - nu^2) p))^(2/3) at each test's largest stress differs "
                   "between tests: " + ", ".join(f"{t} {v:.0f} (G {tests[t]['shear_modulus_Pa']:g} Pa at "
                                                 f"{tests[t]['confining_stress_Pa'] / 1e3:.3g} kPa)"
                                                 for t, v in k.items()))
    if bonds and len({round(math.log10(v), 1) for v in bonds["stretch_to_failure"].values()}) > 1:
        out.append("a bond's stretch to failure differs between tests: "
                   + ", ".join(f"{t} {v:.2g}" for t, v in bonds["stretch_to_failure"].items()))
    return out


def load(folder: Path) -> dict:
    """The card of a study folder: its ``material.json``."""
    p = Path(folder) / "material.json"
    if not p.exists():
        raise DataError(f"{p} not found: give a finished study's folder (results/<study>), or write its card "
                        "with `soilstudy material FOLDER --write`")
    return json.loads(p.read_text())


def yade_snippet(c: dict, test: str) -> str:
    """Python lines that create the card's soil and steel and the Hertz-Mindlin law as ``test`` ran them
    (its modulus, density and engine constants), for a YADE scene of one's own."""
    if test not in c["tests"]:
        raise DataError(f"the card has no test {test!r}; it has {', '.join(c['tests'])}")
    t, ss, st, steel = c["tests"][test], c["pairs"]["soil-soil"], c["pairs"]["soil-steel"], c["steel"]
    e = t.get("engine")
    if not e:
        raise DataError("the card holds no engine constants (damping ratios, time step): write it again with YADE "
                        "installed (`soilstudy material FOLDER --write`)")
    b = e["beta"]
    gamma = 0.375 * ss["surface_energy_JKR_J_m2"]  # this build's DMT pull-off 4 pi R gamma = JKR's 1.5 pi R gamma_JKR
    lines = [
        f"# soilstudy material card: study {c['study']!r} ({c['fidelity']}), the Hertz-Mindlin soil as its "
        f"{test} test ran it",
        f"# soil-soil: e {ss['restitution']:g}, friction {ss['friction']:.6g}, rolling {ss['rolling_friction']:.6g}, "
        f"JKR surface energy {ss['surface_energy_JKR_J_m2']:.6g} J/m2; soil-steel: e {st['restitution']:g}, "
        f"friction {st['friction']:g}, rolling {st['rolling_friction']:g}",
        "# grains: " + ", ".join(f"{d * 1e3:.4g}" for d in t["psd_diameters_m"]) + " mm at cumulative mass "
        + ", ".join(f"{f:.4g}" for f in t["psd_cumulative"]) + f" (coarse-graining factor {t['coarse_graining_factor']:.3g})",
        *([f"# the test built its scene at {t['scene_particle_density_kg_m3']:g} kg/m3 (its time step's) and then gave "
           f"its grains {t['particle_density_kg_m3']:.6g} kg/m3, to reach the measured bulk density"]
          if "scene_particle_density_kg_m3" in t else []),
        "import math",
        "from yade.wrapper import (FrictMat, Ip2_FrictMat_FrictMat_MindlinPhys, Law2_ScGeom_MindlinPhys_Mindlin,",
        "                          MatchMaker, Omega)",
        "O = Omega()",
        f"soil = O.materials.append(FrictMat(young={t['young_Pa']!r}, poisson={t['poisson']!r}, "
        f"density={t.get('scene_particle_density_kg_m3', t['particle_density_kg_m3'])!r}, "
        f"frictionAngle=math.atan({ss['friction']!r}), label='soil'))",
        f"steel = O.materials.append(FrictMat(young={2 * steel['steel_shear_modulus_Pa'] * (1 + steel['steel_poisson'])!r}, "
        f"poisson={steel['steel_poisson']!r}, density={steel['steel_density_kg_m3']!r}, "
        f"frictionAngle=math.atan({st['friction']!r}), label='steel'))",
        "",
        "def pairs(soil_soil, soil_steel):",
        "    return MatchMaker(matches=((soil, soil, soil_soil), (soil, steel, soil_steel), (steel, steel, soil_steel)))",
        "",
        "# damping ratios that give the restitution coefficients in this build at this time step",
        f"contact_physics = Ip2_FrictMat_FrictMat_MindlinPhys(betan=pairs({b['restitution_soil']!r}, "
        f"{b['restitution_steel']!r}), betas=pairs({b['tangential_soil']!r}, {b['tangential_steel']!r}), "
        f"frictAngle=pairs(math.atan({ss['friction']!r}), math.atan({st['friction']!r})), krot={e['krot']!r}, "
        f"eta={ss['rolling_friction']!r}, gamma={gamma!r})",
        f"contact_law = Law2_ScGeom_MindlinPhys_Mindlin(includeMoment=True, includeAdhesion={gamma > 0})",
        f"O.dt = {e['timestep_s']!r}  # the time step of the {test} runs (its krot and damping ratios belong to it)",
        "# use them in your InteractionLoop([...geometry functors...], [contact_physics], [contact_law]) with",
        "# NewtonIntegrator(damping=0); soil-steel rolling resistance: set i.phys.maxBendPl = "
        f"{st['rolling_friction']!r} * sphere radius",
        "# on the interactions of your steel bodies every few steps (YADE's eta is one number for every pair)",
    ]
    return "\n".join(lines) + "\n"
