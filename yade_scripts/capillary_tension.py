"""Isotropic tension of a moist soil in a periodic cell: the strength its liquid bridges give it.

The lab's cohesion (32.3 kPa, an intercept of shear strengths at 100-400 kPa) is what a
moist soil's capillary bridges would have to carry if they were its source. The bridges'
pull is a force per grain of about 2 pi r gamma, so the stress they carry falls as
1 / grain size; this test measures it on the model's own grains, with no boundary:

1. The seed's specimen of the periodic shear test (``simple_shear.specimen``: the same grains
   at the same places as every shear run of the seed) gets the wet soil of ``capillary.py``:
   the water of ``moisture`` shared between the bridges of its contacts.
2. Its cell is held for ``RELAX_STEPS`` with Cundall's damping 0.5: every contact of the
   specimen now has its bridge.
3. The cell is stretched isotropically at a constant rate: the peak of the mean tensile stress
   (the maximum of an 11-sample moving average) is the isotropic tensile strength, the one
   Rumpf's estimate gives. The rate is the one that gives ``inertial_number`` at the capillary
   stress scale gamma / d50 (of water, for the soil dry); the inertial number at the peak,
   with the strength found, is reported.

The same test with a surface tension of 0 is the same soil dry: it must find no strength.

Usage: /usr/bin/python3 capillary_tension.py PARAMS.json RESULT.json, with PARAMS
``{"shear": <a simple-shear parameter document>, "capillary": {...}}`` (``CAPILLARY`` below).
"""

import json
import math
import os
import sys
import time
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import capillary  # noqa: E402
import contact  # noqa: E402
import params  # noqa: E402
import simple_shear  # noqa: E402

CAPILLARY = {  # key: (low, high), inclusive
    "surface_tension_N_m": (0.0, 1e3),  # 0: the soil dry; water: capillary.WATER_SURFACE_TENSION
    "contact_angle_deg": (0.0, 89.0),
    "moisture": (0.0, 1.0),  # mass of water per mass of solid
    "tensile_strain": (1e-3, 1.0),  # the volumetric strain / 3 the cell is stretched to
    "inertial_number": (1e-5, 0.05),  # rate d50 sqrt(rho d50 / gamma): the stretching rate
    "numerical_damping": (0.0, 0.9),  # Cundall's local damping while stretched
}
SAMPLES = 400
RELAX_STEPS = 2000  # the specimen under the wet law, its cell held, before it is stretched


def mean_stress(utils) -> float:
    """The cell's mean stress, tension positive (Love-Weber, as YADE's ``utils.getStress``)."""
    s = simple_shear.stress(utils)
    return (s[0][0] + s[1][1] + s[2][2]) / 3


def check(cap) -> str | None:
    if not isinstance(cap, dict):
        return "capillary: must be an object"
    for k in set(cap) - set(CAPILLARY):
        return f"capillary: unknown key {k!r}"
    for k, (lo, hi) in CAPILLARY.items():
        v = cap.get(k)
        if isinstance(v, bool) or not isinstance(v, int | float) or not lo <= v <= hi:
            return f"capillary.{k}: must be a number in [{lo:g}, {hi:g}], got {v!r}"
    return None


def stretch(O, utils, n_steps, grains):
    """Stretch the cell isotropically; per sample the strain (a third of the volumetric), the mean
    tensile stress, the bridges' share of it and the bridges per grain."""
    every = max(1, n_steps // SAMPLES)
    i0, v0 = O.iter, O.cell.volume
    out = {"strain": [], "tensile_stress_Pa": [], "bridge_stress_Pa": [], "bridges_per_grain": []}
    while O.iter - i0 < n_steps:
        contact.advance(O, every)
        out["strain"].append(math.log(O.cell.volume / v0) / 3)
        out["tensile_stress_Pa"].append(mean_stress(utils))
        out["bridge_stress_Pa"].append(capillary.bridge_stress(O))
        out["bridges_per_grain"].append(2 * sum(1 for i in O.interactions if i.isReal and i.geom.penetrationDepth < 0)
                                        / len(grains))
    return out


def run(ns, doc, cap):
    from yade import utils
    from yade.minieigenHP import Matrix3

    m = doc["material"]
    warnings = []
    grains0, cell0, specimen_steps, specimen_hash = simple_shear.specimen(ns, doc, warnings)
    size = [cell0[k, k] for k in range(3)]
    coordination = 2 * capillary.contacts(grains0, size) / len(grains0)
    rho, d = m["particle_density_kg_m3"], m["psd_diameters_m"]
    d50 = 0.5 * (d[0] + d[-1])
    grain_volume = sum(4 / 3 * math.pi * r ** 3 for _, r in grains0) / len(grains0)
    r_mean = sum(r for _, r in grains0) / len(grains0)
    bridge = capillary.bridge_volume(cap["moisture"], rho, grain_volume, max(coordination, 1.0), r_mean)
    if cap["surface_tension_N_m"] > 0 and not bridge["pendular"]:
        warnings.append(f"the water makes bridges of V/R^3 = {bridge['vstar']:.2f}, past the pendular regime "
                        f"(<= {capillary.PENDULAR_VSTAR:g}) the bridge law is fitted for")
    sc = contact.Scene(ns, doc)
    O = sc.O
    warnings += sc.warnings
    capillary.wet_soil(sc, cap, bridge["volume_m3"])
    O.periodic = True
    O.cell.hSize = cell0
    ids = list(O.bodies.append([utils.sphere(cen, rad, material=sc.soil) for cen, rad in grains0]))
    sc.engines(gravity=(0, 0, 0))
    capillary.install(sc)
    newton = O.engines[-1]
    newton.damping = simple_shear.PREP_DAMPING
    contact.advance(O, RELAX_STEPS)  # the cell held: every contact of the specimen gets its bridge
    relaxed = mean_stress(utils)
    solid_fraction = sum(4 / 3 * math.pi * O.bodies[i].shape.radius ** 3 for i in ids) / O.cell.volume
    prep_steps = O.iter
    newton.damping = cap["numerical_damping"]
    gamma = cap["surface_tension_N_m"]
    scale = gamma / d50 if gamma > 0 else capillary.WATER_SURFACE_TENSION / d50  # the stress the rate is set by
    rate = cap["inertial_number"] / (d50 * math.sqrt(rho / scale))
    O.cell.velGrad = Matrix3(rate, 0, 0, 0, rate, 0, 0, 0, rate)
    n_steps = int(cap["tensile_strain"] / (rate * sc.dt))
    print(f"stretching {len(ids)} grains to a strain of {cap['tensile_strain']:g} in {n_steps} steps",
          file=sys.stderr, flush=True)
    series = stretch(O, utils, n_steps, ids)
    smooth = simple_shear.moving_average(series["tensile_stress_Pa"])
    k = max(range(len(smooth)), key=lambda j: smooth[j])
    strength = max(smooth[k], 0.0)
    if k >= len(smooth) - simple_shear.SMOOTH:
        warnings.append(f"the tensile stress still rises at a strain of {cap['tensile_strain']:g}")
    inertial = rate * d50 * math.sqrt(rho / strength) if strength > 0 else float("inf")
    metrics = {
        "tensile_strength_Pa": strength, "strain_at_peak": series["strain"][k],
        "bridge_stress_at_peak_Pa": series["bridge_stress_Pa"][k],
        "bridges_per_grain_at_peak": series["bridges_per_grain"][k],
        "coordination_specimen": coordination, "relaxed_stress_Pa": relaxed, "solid_fraction": solid_fraction, "d50_m": d50,
        "mean_radius_m": r_mean, "bridge_volume_m3": bridge["volume_m3"], "bridge_vstar": bridge["vstar"],
        "pendular": bridge["pendular"], "saturation": capillary.saturation(cap["moisture"], rho, solid_fraction),
        "stretch_rate_1_s": rate, "inertial_number_at_peak": min(inertial, 1e9), "particles": len(ids),
        "specimen_hash": specimen_hash, "timestep_s": sc.dt,
    }
    counts = {"steps": specimen_steps + O.iter, "sim_time_s": O.time, "preparation_steps": prep_steps}
    return metrics, series, warnings, counts


def main() -> None:
    if len(sys.argv) != 3:
        print("usage: capillary_tension.py PARAMS.json RESULT.json", file=sys.stderr)
        sys.exit(2)
    t0, rfile = time.time(), sys.argv[2]
    result = {"status": "failed", "reason": "", "metrics": {}, "warnings": [], "steps": 0,
              "script": os.path.basename(__file__),
              "script_hash": contact.script_hash([__file__, capillary.__file__, simple_shear.__file__,
                                                  contact.__file__, params.__file__])}
    try:
        with open(sys.argv[1], encoding="utf-8") as fh:
            both = json.load(fh)
        doc = params.validate(both["shear"])
        if doc["test"] != "simple-shear":
            raise params.ParameterError(f"shear: a simple-shear document is needed, not {doc['test']!r}")
        msg = check(both.get("capillary"))
        if msg:
            raise params.ParameterError(msg)
    except (OSError, ValueError, KeyError, TypeError, params.ParameterError) as exc:
        print(f"bad parameter document: {exc}", file=sys.stderr)
        result["reason"] = f"bad parameter document: {exc}"
        result["wall_time_s"] = time.time() - t0
        contact._atomic_write(rfile, json.dumps(result, indent=2))
        sys.exit(2)
    result["params"] = both
    code = 1
    try:
        ns = contact.boot(doc["control"]["threads"])
        metrics, series, warnings, counts = run(ns, doc, both["capillary"])
        result.update(counts, metrics=metrics, warnings=warnings)
        base = rfile[:-5] if rfile.endswith(".json") else rfile
        contact.write_series(f"{base}.stretch.csv", series)
        result["status"], code = "ok", 0
    except Exception as exc:  # a failed simulation is recorded, not dropped
        result["reason"] = f"{type(exc).__name__}: {exc}"
        traceback.print_exc()
    finally:
        result["wall_time_s"] = time.time() - t0
        contact._atomic_write(rfile, json.dumps(result, indent=2))
    sys.exit(code)


if __name__ == "__main__":
    main()
