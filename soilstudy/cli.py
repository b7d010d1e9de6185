"""The ``soilstudy`` command line: parse arguments, call the package, print.

Bad input ends with one line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import sys
from pathlib import Path

import pandas as pd

from soilstudy import desirability, measured, mohr_coulomb, rsm, screening
from soilstudy.errors import SoilstudyError
from soilstudy.jsonio import jsonable
from soilstudy.tables import Column, header_of, read_table


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse's own convention)
        self.exit(2, f"{self.prog}: error: {message}\n")


def _emit(args, obj, text: str) -> None:
    if args.json:
        print(json.dumps(jsonable(obj), indent=2))
    else:
        print(text)


def _split(s: str | None) -> list[str]:
    return [x.strip() for x in s.split(",") if x.strip()] if s else []


def _floats(s: str, what: str) -> list[float]:
    try:
        return [float(x) for x in _split(s)]
    except ValueError:
        raise SoilstudyError(f"{what}: give comma-separated numbers, e.g. 0.45,0.55,0.125") from None


def _read_numeric(path: str, columns: list[str]) -> pd.DataFrame:
    return read_table(path, [Column(c) for c in columns])


def cmd_mc_fit(args) -> int:
    df = measured.load_direct_shear(args.file)
    fit = mohr_coulomb.fit(df["normal_stress_kPa"], df["shear_stress_kPa"], alpha=args.alpha)
    _emit(args, fit, fit.summary())
    return 0


def cmd_screen(args) -> int:
    header = header_of(args.file)
    factors = _split(args.factors)
    dummies = _split(args.dummies)
    if not factors:
        factors = [c for c in header if c not in (args.response, *dummies)
                   and c.upper().startswith("X") and c[1:].isdigit()]
        if not factors:
            raise SoilstudyError("give --factors (no columns named X1, X2, ... found)")
    df = _read_numeric(args.file, [args.response, *factors, *dummies])
    res = screening.screen(df, args.response, factors, dummies, alpha=args.alpha)
    if args.plot:
        from soilstudy import plots

        plots.pareto(res, args.plot)
    _emit(args, res, res.summary())
    return 0


def _space(args, df: pd.DataFrame, factors: list[str]):
    if args.coded:
        return rsm.space_from_ranges(factors, [-1.0] * len(factors), [1.0] * len(factors))
    if args.low or args.high:
        if not (args.low and args.high):
            raise SoilstudyError("give both --low and --high (one value per factor)")
        return rsm.space_from_ranges(factors, _floats(args.low, "--low"), _floats(args.high, "--high"))
    return rsm.space_from_data(df, factors)


def cmd_rsm(args) -> int:
    factors = _split(args.factors)
    if not factors:
        raise SoilstudyError("give --factors A,B,C: the factor columns of the file")
    cols = [args.response, *factors]
    schema = [Column(c) for c in cols] + ([Column(args.block, "text")] if args.block else [])
    df = read_table(args.file, schema)
    fit = rsm.fit(df, args.response, _space(args, df, factors), order=args.order, block=args.block,
                  coded=args.coded)
    _emit(args, fit, fit.summary())
    return 0


def _keyed(values: list[str], what: str) -> dict[str, float]:
    out = {}
    for v in values or []:
        try:
            k, x = v.split("=", 1)
            out[k] = float(x)
        except ValueError:
            raise SoilstudyError(f"{what} {v!r}: write COL=NUMBER") from None
    return out


def cmd_optimize(args) -> int:
    factors = _split(args.factors)
    if not factors:
        raise SoilstudyError("give --factors A,B,C: the factor columns of the file")
    if not args.goal:
        raise SoilstudyError("give at least one --goal, e.g. --goal 'Y=target:28:32.3:36'")
    goals = [desirability.parse_goal(g) for g in args.goal]
    weights = _keyed(args.weight, "--weight")
    imps = _keyed(args.importance, "--importance")
    for k in [*weights, *imps]:
        if k not in [g.response for g in goals]:
            raise SoilstudyError(f"--weight/--importance for {k!r}, which has no --goal")
    goals = [dataclasses.replace(g, weight=weights.get(g.response, g.weight),
                                 importance=imps.get(g.response, g.importance)) for g in goals]
    df = _read_numeric(args.file, [*factors, *[g.response for g in goals]])
    space = _space(args, df, factors)
    fits = {g.response: rsm.fit(df, g.response, space, order=args.order, coded=args.coded) for g in goals}

    def to_nat(x):
        return {f.name: float(f.to_natural(v)) for f, v in zip(space.factors, x, strict=True)}

    opt = desirability.optimize_desirability({r: f.predict_coded for r, f in fits.items()}, goals,
                                             space.symbols, to_nat, region=args.region, seed=args.seed)
    obj = {**opt.to_dict(), "goals": [dataclasses.asdict(g) for g in goals],
           "models": {r: {"r2": f.stats["r2"], "adj_r2": f.stats["adj_r2"], "pred_r2": f.stats["pred_r2"]}
                      for r, f in fits.items()}}
    _emit(args, obj, "\n".join([*(g.describe() for g in goals), opt.summary()]))
    return 0


def cmd_paper(args) -> int:
    from soilstudy import paper, report

    a = paper.analyse(args.paper_dir, args.measured_dir, args.config)
    path = report.paper_report(a, args.out)
    if args.json:
        print(json.dumps(jsonable(a.to_dict()), indent=2))
    else:
        width = max(len(i.topic) for i in a.items)
        for i in a.items:
            print(f"{i.topic:<{width}}  {i.verdict}")
        print(f"\nreport: {path}")
    return 0


def _parse_set(items: list[str] | None) -> dict:
    out = {}
    for item in items or []:
        if "=" not in item:
            raise SoilstudyError(f"--set {item!r}: write KEY=VALUE, e.g. friction=0.7")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = json.loads(v)
        except json.JSONDecodeError:
            out[k.strip()] = v
    return out


def cmd_simulate(args) -> int:
    from soilstudy import simulate

    overrides = _parse_set(args.set)
    if args.vtk:
        overrides["control.vtk_dir"] = str(Path(args.vtk).resolve())
    doc = simulate.build_params(args.test, args.fidelity, args.seed, overrides=overrides)
    res = simulate.run(args.test, doc, timeout=args.timeout, run_dir=args.out)
    if args.plot and res.ok:
        from soilstudy import plots

        for p in plots.simulation_figures(res, Path(res.run_dir)):
            print(f"figure: {p}", file=sys.stderr)
    if args.json:
        print(json.dumps(jsonable(res.to_dict()), indent=2))
    else:
        print(f"{args.test} ({args.fidelity}, seed {args.seed}): {res.status}"
              + (f" - {res.reason}" if res.reason else ""))
        for k, v in res.metrics.items():
            if isinstance(v, float | int):
                print(f"  {k:<34} {v:.6g}")
            elif isinstance(v, str):
                print(f"  {k:<34} {v}")
            elif isinstance(v, list) and v and all(isinstance(x, float | int) for x in v):
                print(f"  {k:<34} " + ", ".join(f"{x:.4g}" for x in v))
        for w in res.warnings:
            print(f"  warning: {w}")
        print(f"  steps {res.steps}, simulated {res.sim_time_s:.3f} s, wall {res.wall_time_s:.1f} s; run folder "
              f"{res.run_dir}")
    return 0 if res.ok else 1


def cmd_batch_table(args) -> int:
    from soilstudy import batch

    path = Path(args.design)
    if not path.is_file():
        raise SoilstudyError(f"{path}: no such design file; give a CSV with one row per job")
    try:
        design = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise SoilstudyError(f"{path}: not a readable CSV ({str(exc).splitlines()[0]})") from None
    table = batch.write_table(args.test, design, args.out, fidelity=args.fidelity, seed=args.seed)
    command = batch.command(table)
    _emit(args, {"table": str(table), "jobs": len(design), "command": command},
          f"{table}: {len(design)} jobs\nrun them with: {command}")
    return 0


def cmd_rekey(args) -> int:
    import fcntl
    import tempfile

    from soilstudy import rekey

    folder = Path(args.folder)
    if not (folder / "runs").is_dir():
        raise SoilstudyError(f"{folder}: not a study folder (no runs/ in it)")
    with open(folder / ".lock", "w") as lock, tempfile.TemporaryDirectory() as tmp:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SoilstudyError(f"{folder}: a study is running in this folder; stop it first") from None
        out = rekey.rekey(folder / "runs", rekey.scripts_at(args.since, Path(tmp)), dry_run=args.dry_run)
    moved = [o for o in out if o.new]
    left: dict[str, int] = {}
    for o in out:
        if not o.new:
            left[o.reason] = left.get(o.reason, 0) + 1
    verb = "would be renamed" if args.dry_run else "renamed"
    _emit(args, {"renamed": {o.run: o.new for o in moved}, "left": left, "dry_run": args.dry_run},
          "\n".join([f"{o.run} -> {o.new}" for o in moved] + [f"{len(moved)} runs {verb}"]
                    + [f"{n} left: {r}" for r, n in sorted(left.items())]))
    return 0


def cmd_study(args) -> int:
    from soilstudy import study

    cfg = study.load_config(args.config, fidelity=args.fidelity, name=args.name)
    if args.stop_after:
        cfg.stop_after = args.stop_after
    if args.check:
        print(f"{args.config}: ok ({len(cfg.space.factors)} factors, fidelity {cfg.fidelity}, "
              f"stops after the {cfg.stop_after}, results in results/{cfg.name})")
        return 0
    def stop(signum, frame):  # kill PID or a closed terminal ends the study as Ctrl-C does
        raise KeyboardInterrupt

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, stop)
    res = study.run_study(cfg, args.out, scheduler=args.scheduler)
    if args.json:
        print((Path(res.folder) / "summary.json").read_text())
    else:
        print(f"report: {Path(res.folder) / 'report.md'}")
        print(res.optimum.summary() if res.optimum is not None else f"stopped after the {cfg.stop_after} (stop_after)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="soilstudy", description="DEM soil calibration: lab data, designs, response surfaces")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def add(name, func, help_):
        sp = sub.add_parser(name, help=help_, description=help_)
        sp.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        sp.set_defaults(func=func)
        return sp

    sp = add("mc-fit", cmd_mc_fit, "Mohr-Coulomb envelope of direct-shear data")
    sp.add_argument("file", help="CSV: normal_stress_kPa and shear_stress_kPa, or ring_coefficient and dial_reading")
    sp.add_argument("--alpha", type=float, default=0.05)

    sp = add("screen", cmd_screen, "Plackett-Burman (two-level) screening: effects and ANOVA")
    sp.add_argument("file")
    sp.add_argument("--response", required=True)
    sp.add_argument("--factors", help="comma-separated coded factor columns (default: X1, X2, ...)")
    sp.add_argument("--dummies", help="comma-separated dummy columns pooled as error")
    sp.add_argument("--alpha", type=float, default=0.05)
    sp.add_argument("--plot", help="write a Pareto chart to this PNG file")

    for name, func, help_ in (("rsm", cmd_rsm, "Response surface: ANOVA, fit statistics, canonical analysis"),
                              ("optimize", cmd_optimize, "Derringer desirability optimum of fitted surfaces")):
        sp = add(name, func, help_)
        sp.add_argument("file")
        sp.add_argument("--factors", required=True)
        sp.add_argument("--order", choices=rsm.ORDERS, default="quadratic")
        g = sp.add_mutually_exclusive_group()
        g.add_argument("--coded", action="store_true", help="factor columns are already coded (-1..1)")
        g.add_argument("--low", help="natural value at coded -1, per factor (default: data minimum)")
        sp.add_argument("--high", help="natural value at coded +1, per factor (default: data maximum)")
        if name == "rsm":
            sp.add_argument("--response", required=True)
            sp.add_argument("--block", help="block column")
        else:
            sp.add_argument("--goal", action="append",
                            help="COL=target:LOW:TARGET:HIGH, COL=max:LOW:HIGH or COL=min:LOW:HIGH (repeat)")
            sp.add_argument("--weight", action="append", help="COL=W shape exponent (repeat)")
            sp.add_argument("--importance", action="append", help="COL=R importance (repeat)")
            sp.add_argument("--region", choices=("cube", "sphere"), default="cube")
            sp.add_argument("--seed", type=int, default=0)

    sp = add("simulate", cmd_simulate, "Run one YADE simulation (headless, no listening socket)")
    sp.add_argument("test", choices=("repose", "shear", "ridge", "contact"))
    sp.add_argument("--fidelity", choices=("smoke", "standard", "fine"), default="smoke")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a parameter, e.g. friction=0.7 or material.shear_modulus_Pa=1e8 (repeat)")
    sp.add_argument("--vtk", metavar="DIR", help="write ParaView files to DIR")
    sp.add_argument("--out", help="run folder (default: a new temporary folder)")
    sp.add_argument("--timeout", type=float, default=3600.0)
    sp.add_argument("--plot", action="store_true", help="draw the test's figures into the run folder")

    sp = add("batch-table", cmd_batch_table, "Write a yade-batch parameter table from a design CSV")
    sp.add_argument("test", choices=("repose", "shear", "ridge", "contact"))
    sp.add_argument("design", help="CSV: one row per job; columns are --set keys, optional seed, description")
    sp.add_argument("--out", required=True, help="folder for <test>.table, base.json and the runs")
    sp.add_argument("--fidelity", choices=("smoke", "standard", "fine"), default="smoke")
    sp.add_argument("--seed", type=int, default=1, help="seed of the first row without a seed column")

    sp = add("study", cmd_study, "Run the whole calibration study (resumable)")
    sp.add_argument("--config", default=str(Path(__file__).resolve().parent.parent / "study.toml"))
    sp.add_argument("--fidelity", choices=("smoke", "standard", "fine"))
    sp.add_argument("--name", help="study name (results/<name>/); default from the config")
    sp.add_argument("--out", help="study folder (default results/<name>)")
    sp.add_argument("--scheduler", help="address of a Dask distributed scheduler (default: local processes)")
    sp.add_argument("--check", action="store_true", help="check the config and the data, run nothing")
    from soilstudy.study import STAGES

    sp.add_argument("--stop-after", choices=STAGES,
                    help="end (and report) after this stage; default from the config, else the ridge. On a "
                         "copy of an unfinished study's runs it reports the stages done (a run missing from "
                         "them is simulated)")

    sp = add("rekey", cmd_rekey, "Carry a study's stored runs over to the keys of the current scripts, where a "
                                 "change since REV touched only the validation (params.py, schema_*.py)")
    sp.add_argument("folder", help="study folder (holding runs/)")
    sp.add_argument("--since", required=True, metavar="REV", help="git revision the runs were keyed under")
    sp.add_argument("--dry-run", action="store_true", help="say what would be renamed, rename nothing")

    sp = add("paper", cmd_paper, "Reproduce and audit the paper from its own tables")
    root = Path(__file__).resolve().parent.parent
    sp.add_argument("--paper-dir", default=str(root / "data" / "paper"))
    sp.add_argument("--measured-dir", default=str(root / "data" / "measured"))
    sp.add_argument("--config", default=str(root / "study.toml"))
    sp.add_argument("--out", default="results/paper")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except SoilstudyError as exc:
        print(f"soilstudy: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("soilstudy: interrupted; finished runs are kept, and a new start runs only what is missing",
              file=sys.stderr)
        return 130
