"""Does the periodic cell reach a critical state? The cell at the ring study's optimum sheared to a
strain of 1 instead of the standard 0.25, at 100 and 400 kPa, on seeds 1..S: the stress ratio and
the dilatancy over the window a standard run calls its critical state (the last 40 % of 0.25, γ
0.15–0.25) against the window 0.6–1.0, and the envelopes through them.

A run whose folder already holds the result of the same document is read, not run again.

Usage: .venv/bin/python bench/critical_state.py [--seeds 3] [--strain 1.0] [--out results/critical-state]
"""

import argparse
import json
import math
import statistics
from pathlib import Path

import numpy as np
import pandas as pd

from soilstudy import simulate

# the ring study's optimum as the benchmarks run it ($OPT of docs/benchmarks.md)
OPT = {"friction_soil": 0.18750153286908672, "rolling_soil": 0.05577759024352094,
       "surface_energy_J_m2": 0.5381030853349613, "adhesion": True, "restitution_soil": 0.45,
       "restitution_soil_tangential": 0.45, "restitution_steel": 0.6, "friction_steel": 0.38, "rolling_steel": 0.37}
LOADS = [100, 400]
WINDOWS = {"0.15-0.25": (0.15, 0.25), "0.6-1.0": (0.6, 1.0)}


def document(seed: int, contact: dict = OPT, **geometry) -> dict:
    """The standard cell's document at ``contact`` on ``seed``, its geometry changed by ``geometry``."""
    doc = simulate.build_params("simple-shear", "standard", seed, contact=contact)
    doc["geometry"].update(geometry)
    return simulate.validate(doc)


def run(doc: dict, folder: Path) -> simulate.SimResult:
    """The run of ``doc`` in ``folder``: read when the folder holds the same document's result."""
    if (folder / "result.json").exists() and json.loads((folder / "params.json").read_text()) == doc:
        return simulate.load_result(folder, doc)
    return simulate.run("simple-shear", doc, run_dir=folder, timeout=7200)


def windows(res: simulate.SimResult) -> dict:
    """Each window's mean stress ratio and dilatancy (the slope of volumetric on shear strain) by load,
    and the envelope (phi, c) through the loads' mean ratios."""
    out = {}
    for name, (a, b) in WINDOWS.items():
        ratio, dil = {}, {}
        for load in LOADS:
            x = pd.read_csv(Path(res.run_dir) / f"result.load{load}.csv")
            w = x[(x.shear_strain >= a) & (x.shear_strain <= b)]
            ratio[load] = float(w.stress_ratio.mean())
            dil[load] = float(np.polyfit(w.shear_strain, w.volumetric_strain, 1)[0])
        slope, c = np.polyfit(LOADS, [ratio[s] * s for s in LOADS], 1)
        out[name] = {"ratio": ratio, "dilatancy": dil, "phi_deg": math.degrees(math.atan(slope)), "c_kPa": float(c)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--strain", type=float, default=1.0)
    ap.add_argument("--out", default="results/critical-state")
    a = ap.parse_args()
    out = Path(a.out)
    rows = []
    for seed in range(1, a.seeds + 1):
        res = run(document(seed, normal_stresses_kPa=LOADS, shear_strain=a.strain), out / f"seed-{seed}")
        if not res.ok:
            rows.append({"seed": seed, "status": res.status, "reason": res.reason})
            continue
        loads = res.metrics["loads"]
        rows.append({"seed": seed, "status": "ok", "steps": res.steps, "cpu_s": res.cpu_s,
                     "strain_at_peak": [ld["strain_at_peak"] for ld in loads], "windows": windows(res)})
    ok = [r for r in rows if r["status"] == "ok"]
    lines = [f"The cell at the ring study's optimum sheared to γ = {a.strain:g} at {LOADS} kPa, {len(ok)} seeds "
             f"(`bench/critical_state.py`).", "",
             "| window of γ | φ (°), mean ± sd | c (kPa), mean | dε_v/dγ, range |", "|---|---|---|---|"]
    summary = {}
    for name in WINDOWS:
        phis = [r["windows"][name]["phi_deg"] for r in ok]
        cs = [r["windows"][name]["c_kPa"] for r in ok]
        dils = [d for r in ok for d in r["windows"][name]["dilatancy"].values()]
        summary[name] = {"phi_deg": [statistics.mean(phis), statistics.stdev(phis) if len(phis) > 1 else None],
                         "c_kPa": statistics.mean(cs), "dilatancy": [min(dils), max(dils)]}
        sd = f" ± {summary[name]['phi_deg'][1]:.1f}" if len(phis) > 1 else ""
        lines.append(f"| {name} | {summary[name]['phi_deg'][0]:.1f}{sd} | {summary[name]['c_kPa']:.1f} | "
                     f"{min(dils):.3f} to {max(dils):.3f} |")
    diffs = [r["windows"]["0.15-0.25"]["phi_deg"] - r["windows"]["0.6-1.0"]["phi_deg"] for r in ok]
    if len(diffs) > 1:
        lines += ["", f"Paired by seed, the window 0.15–0.25 is {statistics.mean(diffs):.1f} ± "
                      f"{statistics.stdev(diffs):.1f}° above 0.6–1.0."]
    (out / "critical_state.json").write_text(json.dumps({"strain": a.strain, "loads_kPa": LOADS, "runs": rows,
                                                         "summary": summary}, indent=2))
    (out / "critical_state.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
