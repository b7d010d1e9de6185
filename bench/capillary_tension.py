"""The tensile strength of the model's moist soil against the surface tension of its bridges.

Runs ``yade_scripts/capillary_tension.py`` on the periodic shear test's specimens (seeds 1..S)
with the lab's moisture, water's surface tension times each multiple (0: dry), and prints the
mean and seed sd of the strength next to what the lab's envelope asks: its apex c / tan(phi),
the isotropic tension at which a Mohr-Coulomb soil of the lab's c and phi fails.

Usage: .venv/bin/python bench/capillary_tension.py [--fidelity standard] [--seeds 3] [--out DIR]
       [--multiples 0 1 10 100 1000] [--inertial-number 0.01]
"""

import argparse
import json
import math
import statistics
from pathlib import Path

from soilstudy import capillary, measured, mohr_coulomb

MULTIPLES = (0, 1, 10, 100, 1000)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fidelity", default="standard")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", default="results/capillary-tension")
    ap.add_argument("--multiples", type=float, nargs="+", default=list(MULTIPLES))
    ap.add_argument("--inertial-number", type=float, default=1e-2, help="the stretching rate's (the script's)")
    a = ap.parse_args()
    out = Path(a.out)
    shear = measured.load_direct_shear(measured.DEFAULT_DIR / "direct_shear.csv")
    lab = mohr_coulomb.fit(shear.normal_stress_kPa, shear.shear_stress_kPa)
    apex = lab.cohesion_kPa * 1e3 / lab.slope
    rows = []
    for k in a.multiples:
        k = int(k) if k == int(k) else k
        gamma = k * capillary.WATER_SURFACE_TENSION
        runs = []
        for seed in range(1, a.seeds + 1):
            name = f"{a.fidelity}-x{k}-seed{seed}" + ("" if a.inertial_number == 1e-2 else f"-I{a.inertial_number:g}")
            done = out / f"{name}.json"
            res = json.loads(done.read_text()) if done.exists() else \
                capillary.tension(capillary.document(gamma, seed, a.fidelity, inertial_number=a.inertial_number),
                                  out, name)[1]
            if res["status"] != "ok":
                print(f"x{k} seed {seed}: failed: {res['reason']}")
                continue
            runs.append(res)
        s = [r["metrics"]["tensile_strength_Pa"] for r in runs]
        rows.append({"multiple": k, "surface_tension_N_m": gamma, "seeds": len(s),
                     "tensile_strength_Pa_mean": statistics.fmean(s) if s else math.nan,
                     "tensile_strength_Pa_sd": statistics.stdev(s) if len(s) > 1 else math.nan,
                     "bridges_per_grain_at_peak": statistics.fmean(r["metrics"]["bridges_per_grain_at_peak"]
                                                                   for r in runs) if runs else math.nan,
                     "inertial_number_at_peak": max((r["metrics"]["inertial_number_at_peak"] for r in runs),
                                                    default=math.nan),
                     "wall_s": sum(r["wall_time_s"] for r in runs), "particles": runs[0]["metrics"]["particles"]
                     if runs else 0})
    (out / "summary.json").write_text(json.dumps({"lab_apex_Pa": apex, "lab_cohesion_kPa": lab.cohesion_kPa,
                                                  "lab_tan_phi": lab.slope, "rows": rows}, indent=2))
    print(f"lab: c = {lab.cohesion_kPa:.1f} kPa, tan phi = {lab.slope:.3f}: apex c / tan phi = {apex / 1e3:.1f} kPa")
    print("| gamma / water | seeds | tensile strength (Pa) | seed sd (Pa) | share of the apex | bridges/grain |"
          " I at peak |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['multiple']} | {r['seeds']} | {r['tensile_strength_Pa_mean']:.4g} | "
              f"{r['tensile_strength_Pa_sd']:.2g} | {r['tensile_strength_Pa_mean'] / apex:.2g} | "
              f"{r['bridges_per_grain_at_peak']:.2f} | "
              f"{'-' if r['multiple'] == 0 else format(r['inertial_number_at_peak'], '.2g')} |")


if __name__ == "__main__":
    main()
