"""The study report's material: every parameter of the calibrated soil, read from the run documents
of the runs at the optimum, as a table (the answer's first part) and as ``summary.json``'s
``material``."""

from __future__ import annotations

import json
import math
from pathlib import Path

from soilstudy import confirmation, doe_report, extension_report, joint_calibration
from soilstudy.desirability import GOAL_SET_D


def run_docs(res, out: Path) -> dict[str, dict]:
    """The parameter documents of the material's runs, by test: the confirmation's repose and shear runs,
    the bonded ridge (or, without it, the Hertz-Mindlin ridge); each with the run it is read from under
    ``"_from"``."""
    docs = {}
    for t, v in confirmation.optimum_runs(res, out).items():
        if v:
            seed, rj = next(iter(sorted(v.items())))
            docs[t] = run_doc(rj, f"the confirmation's {t} run on seed {seed}")
    for rec, what in ((res.extension.get("ridge") if res.extension else None, "the bonded ridge"),
                      (res.ridge, "the Hertz-Mindlin ridge")):
        if rec and rec.get("status") == "ok" and rec.get("run_dir"):
            try:
                docs["ridge"] = run_doc(json.loads((out / rec["run_dir"] / "result.json").read_text()), what)
                break
            except (OSError, ValueError, KeyError):
                continue
    return docs


SIMULATED_DENSITY = "simulated_particle_density_kg_m3"


def run_doc(rj: dict, source: str) -> dict:
    """A material run's parameter document (``source``: which run, under ``"_from"``), its material section
    with the particle density the run simulated where that differs from the document's (the split ring
    rescales it to reach the measured bulk density)."""
    doc = {**rj["params"], "_from": source}
    m = doc.get("material") or {}
    rho = (rj.get("metrics") or {}).get("particle_density_kg_m3")
    if rho is not None and "particle_density_kg_m3" in m and not math.isclose(rho, m["particle_density_kg_m3"]):
        doc["material"] = {**m, SIMULATED_DENSITY: rho}
    return doc


UNIT_SUFFIX = (("_kg_m3", "kg/m3"), ("_J_m2", "J/m2"), ("_Pa", "Pa"), ("_m", "m"))


MATERIAL_WORDS = {
    "particle_density_kg_m3": "particle (solids) density", "bulk_density_kg_m3": "bulk density of the sample",
    "shear_modulus_Pa": "particle shear modulus", "poisson": "particle Poisson's ratio",
    "steel_density_kg_m3": "steel density", "steel_shear_modulus_Pa": "steel shear modulus",
    "steel_poisson": "steel Poisson's ratio", "psd_diameters_m": "particle diameters (the grading's class bounds)",
    "psd_cumulative": "cumulative mass fraction at those diameters",
    "restitution_soil_tangential": "soil-soil tangential restitution", "adhesion": "JKR adhesion on",
    "rolling_stiffness_factor": "rolling stiffness factor", "bond_strength_Pa": "bond strength sigma_b",
    "numerical_damping": "numerical (Cundall local) damping", SIMULATED_DENSITY: "particle density as simulated",
}


# how a material property of the run documents is set (``soilstudy/simulate.py``)
MATERIAL_HOW = {
    "particle_density_kg_m3": "fixed: quartz",
    "bulk_density_kg_m3": "measured (`soil.csv`); with the particle density it fixes the porosity",
    "shear_modulus_Pa": "fixed per test by its fidelity: scaled down from the soil's for a tractable time step",
    "psd_diameters_m": "per test by its fidelity: the measured grading's class bounds mapped onto the test's sizes",
    "psd_cumulative": "measured grading (`particle_size.csv`)",
    "steel_density_kg_m3": "fixed: the paper's Q235 steel", "steel_shear_modulus_Pa": "fixed: the paper's Q235 steel",
    "steel_poisson": "fixed: the paper's Q235 steel",
    SIMULATED_DENSITY: "the run's own: the split ring rescales it until the specimen has the measured bulk density "
                       "(`yade_scripts/shear.py`)",
}


def _unit(key: str) -> str:
    return next((u for suffix, u in UNIT_SUFFIX if key.endswith(suffix)), "-")


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, list):
        if all(isinstance(x, float | int) for x in v) and len(v) > 2 and v == sorted(v) and v[0] > 0 and v[-1] < 1:
            return f"{v[0] * 1e3:.4g} to {v[-1] * 1e3:.4g} mm"
        return ", ".join(_fmt(x) for x in v)
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _per_test(docs: dict[str, dict], section: str, key: str) -> str:
    """A parameter's value, one for every test when every test has it and the tests agree, else each test's."""
    vals = {t: d.get(section, {}).get(key) for t, d in docs.items() if key in d.get(section, {})}
    shown = {t: (_fmt(v) if key != "psd_diameters_m" else f"{v[0] * 1e3:.4g} to {v[-1] * 1e3:.4g} mm")
             for t, v in vals.items()}
    if len(set(shown.values())) <= 1 and len(vals) == len(docs):
        return next(iter(shown.values()), "-")
    by_value: dict[str, list[str]] = {}
    for t, v in shown.items():
        by_value.setdefault(v, []).append(t)
    return "; ".join(f"{v} ({', '.join(ts)})" for v, ts in by_value.items())


def material(res, out: Path) -> dict | None:
    """The calibrated material for the summary: the optimum, the fixed factors, every contact parameter of
    the runs at the optimum, the bond strength used (with its interval) and the material section of each
    test's run document (they differ where a test's fidelity scales a property)."""
    if res.optimum is None:
        return None
    docs = run_docs(res, out)
    fixed = {k: v for k, v in res.cfg.fixed.items() if k not in res.optimum.natural}
    contact = next((d["contact"] for t, d in docs.items() if t != "ridge"), None)
    bonds = extension_report.chosen_strength(res)
    final = joint_calibration.final(getattr(res, "joint_activated", None), getattr(res, "joint", None))
    return {"calibrated": dict(res.optimum.natural), "fixed": fixed, "contact": contact,
            # the bonded soil the study hands over: calibrated on phi and c together (its own soil friction, and
            # bonds made under load where that calibration ran), which the ridge models verify
            "bonded_soil": joint_calibration.soil(final) if final else None,
            "bond_strength_Pa": bonds["bond_strength_Pa"] if bonds else None,
            "bond_strength_chosen_by": bonds["chosen_by"] if bonds else None,
            "bond_strength_ci95_Pa": bonds["ci95_Pa"] if bonds else None,
            "numerical_damping": bonds["numerical_damping"] if bonds else None,
            "by_test": {t: d.get("material") for t, d in docs.items()},
            "read_from": {t: d["_from"] for t, d in docs.items()}}


def handed_row(js: dict) -> str:
    """The material table's row of the bonded soil handed over (``joint_calibration.soil``)."""
    under = "" if js["activation_Pa"] is None else f", bonds made under {js['activation_Pa']:.3g} Pa r_min²"
    ci_f, ci_b = js["friction_soil_ci95"], js["bond_strength_ci95_Pa"]
    return (f"| the bonded soil handed over{under}: soil friction, sigma_b | **{js['friction_soil']:.4g}**, "
            f"**{js['bond_strength_Pa']:.4g} Pa** | -, Pa | calibrated on {js['calibrated_on']}; the ridge models "
            f"verify it | {ci_f[0]:.3g} to {ci_f[1]:.3g}; {ci_b[0]:.3g} to {ci_b[1]:.3g} Pa |")


def _named(name: str, description: str) -> str:
    """A factor's name, with its description where the config gives one."""
    return f"{name} ({description})" if description else name


def lines(res, out: Path) -> list[str]:
    cfg, o = res.cfg, res.optimum
    docs = run_docs(res, out)
    gs = res.tables.get("goal_set")
    weak = ", ".join(res.weak) if res.weak else ""
    others = ", ".join(r for r in o.d if r not in res.weak) if o else ""
    edge = doe_report.on_edge(o)
    open_ = doe_report.edge_left_open(res)
    L = ["### The material", "",
         "Every parameter of the soil the study hands over. The contact parameters are those of the runs at the "
         "optimum (section 4); the material properties are those of each test's run documents, which differ "
         "where a test's fidelity scales them (the modulus and the grain size).", ""]
    head = "| parameter | value | unit | how it was set | range the calibration allows |"
    L += [head, "|---|---|---|---|---|"]
    space = {f.name: f for f in cfg.space.factors}
    rs = {f.name: f for f in res.surface_space.factors} if res.surface_space else {}
    for name, v in o.natural.items():
        f = space[name]
        how = "calibrated: the optimum of the target desirability (section 4)"
        if name in edge:
            how += ", on the edge of the region" + (" (the angles leave it open: the weak model's scatter put it "
                                                   "there)" if name in open_ else "")
        span = "-"
        if gs is not None and len(gs) and name in gs:
            span = (f"{gs[name].min():.4g} to {gs[name].max():.4g} (where {others} are met at d ≥ {GOAL_SET_D:g}; "
                    f"region {rs[name].low:.4g} to {rs[name].high:.4g})")
        L.append(f"| {_named(name, f.description)} | {v:.4g} | {f.unit} | {how} | {span} |")
    for name, v in cfg.fixed.items():
        if name in o.natural:
            continue
        f = space.get(name)
        screened = name in cfg.screen_factors
        how = ("fixed: screened, not carried forward (`[screening] fixed`)" if screened else
               "fixed (`[screening] fixed`)")
        L.append(f"| {_named(name, f.description if f else '')} | {v:.4g} | {f.unit if f else '-'} | {how} | - |")
    factor_keys = {k for k in (docs.get(cfg.shear_test) or docs.get("repose") or {}).get("contact", {})
                   for n in list(o.natural) + list(cfg.fixed) if k == n or k.startswith(n + "_")}
    for key in (docs.get(cfg.shear_test) or docs.get("repose") or {}).get("contact", {}):
        if key in factor_keys:
            continue
        how = {"restitution_soil_tangential": "the soil-soil restitution's (the scripts)",
               "adhesion": "on where the surface energy is above 0 (the scripts)"}.get(key, "fixed by the scripts")
        L.append(f"| {MATERIAL_WORDS.get(key, key)} (`{key}`) | {_per_test(docs, 'contact', key)} | {_unit(key)} | "
                 f"{how} | - |")
    b = extension_report.chosen_strength(res)
    ex = res.extension or {}
    if b:
        rejected = (f"; the least-squares line's {b['line_strength_Pa']:.4g} Pa is rejected by its lack of fit "
                    f"(p = {b['lack_of_fit_p']:.2g})" if b["line_rejected"] else "")
        how = (f"calibrated on the lab's cohesion: the {b['chosen_by']}"
               + (f" through the mean cohesions at {b['bracket_Pa'][0]:.4g} and {b['bracket_Pa'][1]:.4g} Pa"
                  if b["line_rejected"] and b.get("bracket_Pa") else " through the bonded runs")
               + f" (section 7){rejected}")
        L.append(f"| bond strength sigma_b (bonded soil) | **{b['bond_strength_Pa']:.4g} Pa** | Pa | {how} | "
                 f"{extension_report.ci_text(b['ci95_Pa'])} |")
        L.append(f"| numerical damping (bonded soil) | {b['numerical_damping']:g} | - | fixed (`[extension]`): a linear "
                 "bond has no viscous damping | - |")
    final = joint_calibration.final(getattr(res, "joint_activated", None), getattr(res, "joint", None))
    if final:
        L.append(handed_row(joint_calibration.soil(final)))
    if not b and ex:
        L.append(f"| bond strength sigma_b (bonded soil) | none | Pa | not calibrated: "
                 f"{ex.get('calibration_failed', 'no calibration')} | - |")
    mkeys = list(dict.fromkeys(k for d in docs.values() for k in d.get("material", {})))
    for key in mkeys:
        how = MATERIAL_HOW.get(key, "fixed by the test's fidelity")
        L.append(f"| {MATERIAL_WORDS.get(key, key)} (`{key}`) | {_per_test(docs, 'material', key)} | {_unit(key)} | "
                 f"{how}{'' if '`' in how else ' (`soilstudy/simulate.py`)'} | - |")
    law = ("Contact laws: the Hertz-Mindlin soil of the paper (with JKR adhesion where the surface energy is above 0) "
           "in the confirmation and the paper's ridge")
    if b:
        law += (f"; the bonded soil, YADE's cohesive-frictional (linear) soil-soil law with brittle bonds of strength "
                f"sigma_b and numerical damping {b['numerical_damping']:g}, in the extension's shear runs and its ridge")
    if docs:
        L += ["", law + ". Read from the run documents of " + ", ".join(d["_from"] for d in docs.values())
              + " (`runs/`); `summary.json` holds the same under `material`."]
    else:
        L += ["", "No run at the optimum has finished: the contact laws' other parameters and the material properties "
              "are those its runs will be given (`soilstudy/simulate.py`)."]
    if weak:
        L += ["", f"The goal{'s' * (len(res.weak) > 1)} of {weak} calibrate{'s' * (len(res.weak) == 1)} nothing "
              "here: its model predicts no better than the mean of its runs (section 4)."]
    return L + [""]
