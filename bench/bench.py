"""`make bench`: cost and precision of each virtual test, and YADE's bare throughput.

For each test and fidelity level: particles, steps, wall time, particle-steps per
second, and the scatter of the test's result over seeds (the calibration's noise
floor). Two runs at a time, one thread each (the fastest layout here, measured below).
Writes results/bench/bench.md and bench.json.

With ``--modulus K`` it also runs each test at the smoke level with the shear modulus
multiplied by K (``--modulus-seeds`` seeds each), the benchmark behind the modulus
scaling. With ``--study DIR`` it reads a finished study folder: wall time per stage, YADE
process time, the parallel speed-up, and the pipeline's own cost, measured by running the
study again in a copy of the folder where every simulation is reused.

With ``--set KEY=VALUE`` every run gets that parameter where its test has it (the study's
optimum, a bond strength), and ``--sizes N1,N2`` runs the periodic simple-shear test at
each number of grains (the cost and scatter of its cell size). A run whose folder already
holds the result of the same document under the same scripts (its ``key.txt``) is read, not run
again: a long bench resumes.

Usage: python bench/bench.py [--levels smoke,standard] [--seeds 5] [--tests repose,shear,ridge]
                             [--modulus 10 --modulus-seeds 3] [--study results/smoke]
                             [--set friction_soil=0.19 ...] [--sizes 500,1000,2000]
"""

import argparse
import json
import shutil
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


def _envelope(ok, stress_key):
    fits = [mohr_coulomb.fit(r.metrics["normal_stress_kPa"], r.metrics[stress_key]) for r in ok]
    return [f.friction_angle_deg for f in fits], [f.cohesion_kPa for f in fits]


def _mean_sd(vals):
    return statistics.mean(vals), statistics.stdev(vals) if len(vals) > 1 else None


def summary(test, results):
    ok = [r for r in results if r.ok]
    row = {"test": test, "runs": len(results), "failed": len(results) - len(ok)}
    if not ok:
        return row
    row["particles"] = int(statistics.mean(particles(r) for r in ok))
    row["steps"] = int(statistics.mean(r.steps for r in ok))
    row["wall_s"] = statistics.mean(r.wall_time_s for r in ok)
    cpu = [r.cpu_s for r in ok if r.cpu_s is not None]  # runs made before it was measured lack it
    if cpu:
        row["cpu_s"] = statistics.mean(cpu)
    row["particle_steps_per_s"] = statistics.mean(particles(r) * r.steps / r.wall_time_s for r in ok)
    if test == "repose":
        vals = [r.metrics["repose_angle_deg"] for r in ok]
        row["result"] = {"repose_angle_deg": (statistics.mean(vals), statistics.stdev(vals) if len(vals) > 1 else None)}
    elif test in ("shear", "simple-shear"):
        phi, c = _envelope(ok, "peak_shear_stress_kPa")
        row["result"] = {"friction_angle_deg": _mean_sd(phi), "cohesion_kPa": _mean_sd(c)}
        if test == "simple-shear":
            phi_cs, c_cs = _envelope(ok, "critical_shear_stress_kPa")
            row["result"].update(critical_friction_angle_deg=_mean_sd(phi_cs), critical_cohesion_kPa=_mean_sd(c_cs))
    elif test == "ridge":
        b = [r.metrics["height_before_m"] for r in ok]
        a = [r.metrics["height_after_m"] for r in ok]
        row["result"] = {"height_before_m": (statistics.mean(b), statistics.stdev(b) if len(b) > 1 else None),
                         "height_after_m": (statistics.mean(a), statistics.stdev(a) if len(a) > 1 else None)}
    return row


# rough relative cost of one run, only to order the jobs: wall time per smoke run measured by
# this bench (results/bench/bench.md: repose 57 s, shear 87 s, ridge 23 s); a standard run
# costs several smoke runs
COST = {"repose": 0.65, "shear": 1.0, "simple-shear": 1.5, "ridge": 0.26, "contact": 0.1}
LEVEL_COST = {"smoke": 1, "standard": 5, "fine": 25}


def modulus(test, level):
    """The shear modulus of ``test`` at ``level`` (the stiffness rule's where the level sets none)."""
    return simulate.build_params(test, level, 1)["material"]["shear_modulus_Pa"]


def cost(test, level, seed, g, n=None, scale=None):
    """Relative cost: the step count grows as the square root of the modulus; a step as the grains
    (smaller grains in a cell of a fixed number of grains cost the same steps at one inertial number)."""
    stiffer = (g / modulus(test, level)) ** 0.5 if g else 1.0
    bigger = n / simulate.FIDELITY[test][level]["geometry"]["n_particles"] if n else 1.0
    return COST[test] * LEVEL_COST[level] * stiffer * bigger


def job_key(test, level, seed, g=None, n=None, scale=None):
    return (test, level, seed, g, n, scale)


def applicable(test, level, sets):
    """The ``--set`` overrides that the documents of ``test`` have (a bond strength is no repose key)."""
    doc = simulate.build_params(test, level, 1)
    out = {}
    for key, value in sets.items():
        try:
            simulate.apply_overrides(doc, {key: value})
        except simulate.ParameterError:
            continue
        out[key] = value
    return out


def run_jobs(keys, out, sets=None):
    """Run (test, level, seed, G or None, grains or None) jobs two at a time, in one pool; results
    by key. A folder holding the result of the same document is read instead."""
    def one(key):
        test, level, seed, g, n, scale = key
        over = applicable(test, level, sets or {})
        if g is not None:
            over["material.shear_modulus_Pa"] = g
        if n is not None:
            over["geometry.n_particles"] = n
        if scale is not None:
            d = simulate.build_params(test, level, seed)["material"]["psd_diameters_m"]
            over["material.psd_diameters_m"] = [x * scale for x in d]
        doc = simulate.build_params(test, level, seed, overrides=over)
        tag = (f"-G{g:.3g}" if g is not None else "") + (f"-n{n}" if n is not None else "") + \
            (f"-d{scale:g}" if scale is not None else "")
        run_dir = out / "runs" / f"{test}-{level}{tag}-{seed}"
        key = simulate.params_hash(doc)  # the document and the version of the scripts it runs
        stamp = run_dir / "key.txt"
        if (run_dir / "result.json").exists() and stamp.exists() and stamp.read_text().strip() == key:
            done = simulate.load_result(run_dir)
            if done.ok:
                return done
        res = simulate.run(test, doc, timeout=7200, run_dir=run_dir)
        stamp.write_text(key + "\n")
        return res

    # a job asked for twice (the modulus baseline) runs once; the dearest start first, so
    # that the two workers finish together
    keys = sorted(dict.fromkeys(keys), key=lambda k: -cost(*k))
    with ThreadPoolExecutor(2) as ex:
        return dict(zip(keys, ex.map(one, keys), strict=True))


def level_keys(levels, tests, seeds, sizes=()):
    """Each test at each level; the simple-shear test at each of ``sizes`` (grains) when given."""
    return [job_key(t, lv, s, None, n) for lv in levels for t in tests if lv in simulate.FIDELITY[t]
            for n in (sizes if t == "simple-shear" and sizes else [None]) for s in range(1, seeds + 1)]


def modulus_keys(tests, factor, seeds, level="smoke"):
    keys = []
    for test in tests:
        g0 = modulus(test, level)
        keys += [job_key(test, level, s) for s in range(1, seeds + 1)]
        keys += [job_key(test, level, s, g0 * factor) for s in range(1, seeds + 1)]
    return keys


def grain_keys(tests, scale, seeds, level="standard"):
    """The shear tests at ``level`` with every grain ``scale`` times its size (and the baseline)."""
    return [job_key(t, level, s, None, None, sc) for t in tests if t in ("shear", "simple-shear")
            for sc in (None, scale) for s in range(1, seeds + 1)]


def grain_rows(tests, scale, seeds, results, level="standard"):
    return [row_of(t, [results[job_key(t, level, s, None, None, sc)] for s in range(1, seeds + 1)],
                   level=level, grain_scale=sc or 1.0)
            for t in tests if t in ("shear", "simple-shear") for sc in (None, scale)]


def row_of(test, res, **extra):
    """One table row: the summary over seeds, what the row is, and why any run failed."""
    return {**summary(test, res), **extra, "failures": [r.reason for r in res if not r.ok]}


def level_rows(levels, tests, seeds, results, sizes=()):
    rows = []
    for level in levels:
        for test in tests:
            if level not in simulate.FIDELITY[test]:
                continue
            for n in (sizes if test == "simple-shear" and sizes else [None]):
                rows.append(row_of(test, [results[job_key(test, level, s, None, n)] for s in range(1, seeds + 1)],
                                   level=level))
    return rows


def modulus_rows(tests, factor, seeds, results, level="smoke"):
    rows = []
    for test in tests:
        g0 = modulus(test, level)
        for g in (None, g0 * factor):
            rows.append(row_of(test, [results[job_key(test, level, s, g)] for s in range(1, seeds + 1)],
                               level=level, shear_modulus_Pa=g or g0))
    return rows


def study_rows(folder: Path, out: Path, config: Path) -> dict:
    """A finished study's time budget, and the pipeline's own cost from a fully cached rerun.

    A study run in one start accounts for that start. A study resumed over several starts (each
    start's wall time and YADE time are in ``summary.json``'s ``runs.starts``) accounts for the
    starts that ran simulations: their YADE time over their wall time is the workers' occupancy,
    and the YADE time of the runs each stage used (``runs.stage_runs``) is the stage's cost."""
    from soilstudy import study

    s = json.loads((folder / "summary.json").read_text())
    runs = s["runs"]
    ran = [st for st in runs.get("starts", []) if st["executed"]]
    if not runs["yade_wall_s"] and not ran:
        sys.exit(f"{folder}/summary.json holds no YADE time to account for: no start of it ran a simulation")
    copy = out / "study-rerun"
    shutil.rmtree(copy, ignore_errors=True)
    copy.mkdir(parents=True)
    (copy / "runs").symlink_to((folder / "runs").resolve())
    cfg = study.load_config(config, fidelity=s["fidelity"], name=s["study"])
    t0 = time.time()
    res = study.run_study(cfg, copy, log=lambda _m: None)
    rerun = time.time() - t0
    if runs["yade_wall_s"]:  # one start ran it all
        yade, wall, executed, n_starts = runs["yade_wall_s"], runs["study_wall_s"], runs["executed"], 1
        speedup = runs.get("parallel_speedup") or yade / wall
        basis = "in-flight time" if runs.get("parallel_speedup") else "whole study wall time"
    else:
        yade, wall = sum(st["yade_s"] for st in ran), sum(st["wall_s"] for st in ran)
        executed, n_starts, speedup, basis = sum(st["executed"] for st in ran), len(ran), yade / wall, \
            f"YADE time over wall time of the {len(ran)} starts that ran simulations"
    return {"study": s["study"], "fidelity": s["fidelity"], "stages_s": s["timings_s"],
            "stage_yade_s": {k: v["yade_s"] for k, v in runs.get("stage_runs", {}).items()},
            "stage_runs": {k: v["runs"] for k, v in runs.get("stage_runs", {}).items()},
            "executed": executed, "starts": n_starts, "reused": runs["reused"], "yade_wall_s": yade,
            "study_wall_s": wall, "speedup": speedup, "speedup_basis": basis,
            "cached_rerun_s": rerun, "cached_rerun_executed": res.runner_stats["executed"],
            "pipeline_share_pct": 100 * rerun / yade}


def fmt(v):
    mean, sd = v
    return f"{mean:.3g}" + (f" ± {sd:.2g}" if sd is not None else "")


def result_text(row):
    """A row's results over seeds, as its table cell."""
    return "; ".join(f"{k} {fmt(v)}" for k, v in row.get("result", {}).items())


def cpu_text(row):
    return f"{row['cpu_s']:.0f}" if "cpu_s" in row else "-"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--levels", default="smoke,standard")
    ap.add_argument("--tests", default="repose,shear,ridge")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", default=str(ROOT / "results" / "bench"))
    ap.add_argument("--no-throughput", action="store_true")
    ap.add_argument("--modulus", type=float, help="also run each test at the smoke level with G times this")
    ap.add_argument("--modulus-seeds", type=int, default=3)
    ap.add_argument("--modulus-level", default="smoke", help="the level at which G and G times --modulus run")
    ap.add_argument("--study", help="a finished study folder to account for")
    ap.add_argument("--study-config", default=str(ROOT / "study.toml"), help="the config that study was run with")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a parameter of every run whose test has it, e.g. friction_soil=0.1875 (repeat)")
    ap.add_argument("--grain-scale", type=float,
                    help="also run the shear tests at --modulus-level with every grain this times its size")
    ap.add_argument("--sizes", help="grains of the periodic simple-shear cell, comma-separated: one row each")
    args = ap.parse_args()
    sets = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    sizes = [int(x) for x in args.sizes.split(",")] if args.sizes else []
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = {"date": time.strftime("%Y-%m-%d %H:%M"), "rows": []}
    (out / "runs").mkdir(exist_ok=True)
    if not args.no_throughput:
        report["throughput"] = throughput()
        print(json.dumps(report["throughput"]), flush=True)
    levels, tests = args.levels.split(","), args.tests.split(",")
    keys = level_keys(levels, tests, args.seeds, sizes)
    if args.modulus:
        keys += modulus_keys(tests, args.modulus, args.modulus_seeds, args.modulus_level)
    if args.grain_scale:
        keys += grain_keys(tests, args.grain_scale, args.modulus_seeds, args.modulus_level)
    t0 = time.time()
    results = run_jobs(keys, out, sets)
    report["simulations"] = {"runs": len(results), "wall_s": time.time() - t0,
                             "process_s": sum(r.wall_time_s or 0 for r in results.values())}
    report["rows"] = level_rows(levels, tests, args.seeds, results, sizes)
    report["set"] = sets
    if args.modulus:
        report["modulus"] = modulus_rows(tests, args.modulus, args.modulus_seeds, results, args.modulus_level)
    if args.grain_scale:
        report["grain_scale"] = grain_rows(tests, args.grain_scale, args.modulus_seeds, results, args.modulus_level)
    (out / "bench.json").write_text(json.dumps(report, indent=2))
    if args.study:
        report["study"] = study_rows(Path(args.study), out, Path(args.study_config))
        print(json.dumps(report["study"]), flush=True)
        (out / "bench.json").write_text(json.dumps(report, indent=2))
    sims = report["simulations"]
    lines = [f"Measured {report['date']} on this 2-core machine; {args.seeds} seeds per row, two runs at a time: "
             f"{sims['runs']} simulations, {sims['process_s'] / 60:.1f} min of YADE process time in "
             f"{sims['wall_s'] / 60:.1f} min of wall time.", ""]
    if "throughput" in report:
        t = report["throughput"]
        lines += [f"Bare YADE, Hertz-Mindlin deposition of {t['particles']} spheres (particle-steps/s): "
                  f"one process one thread {t['one_process_one_thread']:.3g}; one process two threads "
                  f"{t['one_process_two_threads']:.3g}; two processes side by side {t['two_processes_one_thread_each']:.3g} "
                  f"(ratio {t['two_processes_one_thread_each'] / t['one_process_two_threads']:.2f} against two threads).", ""]
    if report["rows"]:
        lines += ["| test | level | particles | steps | wall per run (s) | CPU per run (s) | particle-steps/s | "
                  "result over seeds (mean ± sd) | failed |", "|---|---|---|---|---|---|---|---|---|"]
    for r in report["rows"]:
        lines.append(f"| {r['test']} | {r['level']} | {r.get('particles', '-')} | {r.get('steps', '-')} | "
                     f"{r.get('wall_s', float('nan')):.0f} | {cpu_text(r)} | "
                     f"{r.get('particle_steps_per_s', float('nan')):.3g} | {result_text(r)} | {r['failed']}/{r['runs']} |")
    if report.get("modulus"):
        lines += ["", f"Shear modulus scaling ({args.modulus_level} level, {args.modulus_seeds} seeds each):", "",
                  "| test | G (Pa) | steps | wall per run (s) | result over seeds (mean ± sd) | failed |",
                  "|---|---|---|---|---|---|"]
        for r in report["modulus"]:
            lines.append(f"| {r['test']} | {r['shear_modulus_Pa']:.3g} | {r.get('steps', '-')} | "
                         f"{r.get('wall_s', float('nan')):.0f} | {result_text(r)} | {r['failed']}/{r['runs']} |")
    if report.get("grain_scale"):
        lines += ["", f"Grain size ({args.modulus_level} level, {args.modulus_seeds} seeds each):", "",
                  "| test | grains x | particles | steps | CPU per run (s) | result over seeds (mean ± sd) | failed |",
                  "|---|---|---|---|---|---|---|"]
        for r in report["grain_scale"]:
            lines.append(f"| {r['test']} | {r['grain_scale']:g} | {r.get('particles', '-')} | {r.get('steps', '-')} | "
                         f"{cpu_text(r)} | {result_text(r)} | {r['failed']}/{r['runs']} |")
    if report.get("study"):
        st = report["study"]
        lines += ["", f"Study `{st['study']}` ({st['fidelity']}): {st['executed']} simulations in {st['starts']} "
                  f"start(s), YADE process time "
                  f"{st['yade_wall_s'] / 60:.1f} min, study wall time {st['study_wall_s'] / 60:.1f} min, speed-up "
                  f"{st['speedup']:.2f} on two workers ({st['speedup_basis']}). A rerun with every simulation "
                  f"reused took {st['cached_rerun_s']:.1f} s ({st['cached_rerun_executed']} run): the pipeline's own "
                  f"work is {st['pipeline_share_pct']:.2f} % of the YADE time.", ""]
        if st.get("stage_yade_s"):
            lines += ["| stage | runs used | YADE time of those runs (min) | analysis in the rerun (s) |",
                      "|---|---|---|---|"] + \
                     [f"| {k} | {st['stage_runs'][k]} | {v / 60:.1f} | {st['stages_s'].get(k, float('nan')):.2f} |"
                      for k, v in st["stage_yade_s"].items()]
        else:
            lines += ["| stage | wall time (min) |", "|---|---|"] + \
                     [f"| {k} | {v / 60:.1f} |" for k, v in st["stages_s"].items()]
    (out / "bench.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
