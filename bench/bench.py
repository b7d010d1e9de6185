"""`make bench`: cost and precision of each virtual test, and YADE's bare throughput.

For each test and fidelity level: particles, steps, wall time, particle-steps per
second, and the scatter of the test's result over seeds (the calibration's noise
floor). Two runs at a time, one thread each (the fastest layout here, measured below).
Writes results/bench/bench.md and bench.json.

Usage: python bench/bench.py [--levels smoke,standard] [--seeds 5] [--tests repose,shear,ridge]
"""

import argparse
import json
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from soilstudy import mohr_coulomb, simulate

ROOT = Path(__file__).resolve().parent.parent


def throughput(n=8000, steps=1500):
    cmd = [simulate.YADE_PYTHON, str(ROOT / "bench" / "throughput.py"), str(n), str(steps)]

    def one(threads):
        out = subprocess.run(cmd + [str(threads)], capture_output=True, text=True, check=True).stdout
        return float(out.strip().splitlines()[-1])

    single = one(1)
    two_threads = one(2)
    with ThreadPoolExecutor(2) as ex:
        pair = list(ex.map(one, [1, 1]))
    return {"particles": n, "one_process_one_thread": single, "one_process_two_threads": two_threads,
            "two_processes_one_thread_each": sum(pair)}


def particles(res):
    m = res.metrics
    return m.get("particles") or m.get("clumps") or 1


def summary(test, results):
    ok = [r for r in results if r.ok]
    row = {"test": test, "runs": len(results), "failed": len(results) - len(ok)}
    if not ok:
        return row
    row["particles"] = int(statistics.mean(particles(r) for r in ok))
    row["steps"] = int(statistics.mean(r.steps for r in ok))
    row["wall_s"] = statistics.mean(r.wall_time_s for r in ok)
    row["particle_steps_per_s"] = statistics.mean(particles(r) * r.steps / r.wall_time_s for r in ok)
    if test == "repose":
        vals = [r.metrics["repose_angle_deg"] for r in ok]
        row["result"] = {"repose_angle_deg": (statistics.mean(vals), statistics.stdev(vals) if len(vals) > 1 else None)}
    elif test == "shear":
        fits = [mohr_coulomb.fit(r.metrics["normal_stress_kPa"], r.metrics["peak_shear_stress_kPa"]) for r in ok]
        phi = [f.friction_angle_deg for f in fits]
        c = [f.cohesion_kPa for f in fits]
        row["result"] = {"friction_angle_deg": (statistics.mean(phi), statistics.stdev(phi) if len(phi) > 1 else None),
                         "cohesion_kPa": (statistics.mean(c), statistics.stdev(c) if len(c) > 1 else None)}
    elif test == "ridge":
        b = [r.metrics["height_before_m"] for r in ok]
        a = [r.metrics["height_after_m"] for r in ok]
        row["result"] = {"height_before_m": (statistics.mean(b), statistics.stdev(b) if len(b) > 1 else None),
                         "height_after_m": (statistics.mean(a), statistics.stdev(a) if len(a) > 1 else None)}
    return row


def fmt(v):
    mean, sd = v
    return f"{mean:.3g}" + (f" ± {sd:.2g}" if sd is not None else "")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--levels", default="smoke,standard")
    ap.add_argument("--tests", default="repose,shear,ridge")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", default=str(ROOT / "results" / "bench"))
    ap.add_argument("--no-throughput", action="store_true")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = {"date": time.strftime("%Y-%m-%d %H:%M"), "rows": []}
    if not args.no_throughput:
        report["throughput"] = throughput()
        print(json.dumps(report["throughput"]), flush=True)
    for level in args.levels.split(","):
        for test in args.tests.split(","):
            if level not in simulate.FIDELITY[test]:
                continue
            jobs = [(test, level, seed) for seed in range(1, args.seeds + 1)]
            t0 = time.time()
            with ThreadPoolExecutor(2) as ex:
                results = list(ex.map(lambda j: simulate.run(j[0], fidelity=j[1], seed=j[2], timeout=7200,
                                                             run_dir=out / "runs" / f"{j[0]}-{j[1]}-{j[2]}"), jobs))
            row = summary(test, results)
            row.update({"level": level, "batch_wall_s": time.time() - t0,
                        "failures": [r.reason for r in results if not r.ok]})
            report["rows"].append(row)
            print(json.dumps(row), flush=True)
            (out / "bench.json").write_text(json.dumps(report, indent=2))
    lines = [f"Measured {report['date']} on this 2-core machine; {args.seeds} seeds per row, two runs at a time.", ""]
    if "throughput" in report:
        t = report["throughput"]
        lines += [f"Bare YADE, Hertz-Mindlin deposition of {t['particles']} spheres (particle-steps/s): "
                  f"one process one thread {t['one_process_one_thread']:.3g}; one process two threads "
                  f"{t['one_process_two_threads']:.3g}; two processes side by side {t['two_processes_one_thread_each']:.3g} "
                  f"(ratio {t['two_processes_one_thread_each'] / t['one_process_two_threads']:.2f} against two threads).", ""]
    lines += ["| test | level | particles | steps | wall per run (s) | particle-steps/s | result over seeds (mean ± sd) | failed |",
              "|---|---|---|---|---|---|---|---|"]
    for r in report["rows"]:
        res = "; ".join(f"{k} {fmt(v)}" for k, v in r.get("result", {}).items())
        lines.append(f"| {r['test']} | {r['level']} | {r.get('particles', '-')} | {r.get('steps', '-')} | "
                     f"{r.get('wall_s', float('nan')):.0f} | {r.get('particle_steps_per_s', float('nan')):.3g} | {res} | "
                     f"{r['failed']}/{r['runs']} |")
    (out / "bench.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
