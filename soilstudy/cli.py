"""The ``soilstudy`` command line: parse arguments, call the package, print.

Bad input ends with one line on stderr and exit status 2, never a traceback. Numbers
that are legal but suspicious are printed with a warning on stderr (one line each,
``soilstudy: warning: FILE: ...``), after the result.

The statistics libraries (statsmodels, scipy, pandas, matplotlib) are imported inside
the commands, not here, so that ``soilstudy --help`` answers at once.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import re
import signal
import sys
import threading
from pathlib import Path

from soilstudy import __version__, paths
from soilstudy.errors import AnalysisError, SoilstudyError

ROOT = Path(__file__).resolve().parent.parent
# The choices of the options, written out here so that building the parser imports no module of the
# analysis; tests/test_cli_checks.py checks them against rsm.ORDERS, study.STAGES and simulate.TESTS.
ORDERS = ("linear", "interaction", "quadratic")
STAGES = ("screening", "path", "surface", "confirmation", "ridge", "extension")
TESTS = ("repose", "shear", "simple-shear", "ridge", "contact")
FIDELITIES = ("smoke", "standard", "fine")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse's own convention)
        self.exit(2, f"{self.prog}: error: {message}\n")


# ------------------------------------------------------------------------------ option types

def _alpha(text: str) -> float:
    try:
        a = float(text)
    except ValueError:
        a = float("nan")
    if not 0 < a < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a significance level: give a number between 0 and 1, "
                                         "e.g. 0.05")
    return a


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = -1
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: give a whole number 0 or above")
    return v


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{text!r}: give a number of seconds above 0")
    return v


# ------------------------------------------------------------------------------ helpers

def _emit(args, obj, text: str) -> None:
    if args.json:
        from soilstudy.jsonio import jsonable

        print(json.dumps(jsonable(obj), indent=2))
    else:
        print(text)


def _warn(where, messages) -> None:
    for m in messages:
        print(f"soilstudy: warning: {where}: {m}", file=sys.stderr)


@contextlib.contextmanager
def _about(where):
    """An analysis error of the data of ``where`` names it."""
    try:
        yield
    except AnalysisError as exc:
        raise AnalysisError(f"{where}: {exc}") from None


def _split(s: str | None) -> list[str]:
    return [x.strip() for x in s.split(",") if x.strip()] if s else []


def _names(s: str | None, option: str) -> list[str]:
    names = _split(s)
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise SoilstudyError(f"{option}: {', '.join(twice)} listed twice; list each column once")
    return names


def _disjoint(named: dict[str, list[str]]) -> None:
    """No column in two of the options (e.g. --response and --factors)."""
    opts = list(named)
    for i, a in enumerate(opts):
        for b in opts[i + 1:]:
            both = [c for c in named[a] if c in named[b]]
            if both:
                raise SoilstudyError(f"{a} and {b} both name {', '.join(both)}: a column is one or the other; "
                                     f"remove it from one of them")


def _floats(s: str, what: str) -> list[float]:
    try:
        return [float(x) for x in _split(s)]
    except ValueError:
        raise SoilstudyError(f"{what}: give comma-separated numbers, e.g. 0.45,0.55,0.125") from None


# ------------------------------------------------------------------------------ commands

def cmd_mc_fit(args) -> int:
    from soilstudy import measured, mohr_coulomb

    df = measured.load_direct_shear(args.file)
    with _about(args.file):
        fit = mohr_coulomb.fit(df["normal_stress_kPa"], df["shear_stress_kPa"], alpha=args.alpha,
                               point_names=[f"line {n}" for n in df.attrs["lines"]])
    _emit(args, fit, fit.summary(show_warnings=False))
    _warn(args.file, fit.warnings)
    return 0


def cmd_screen(args) -> int:
    from soilstudy import screening
    from soilstudy.tables import Column, header_of, read_table

    factors = _names(args.factors, "--factors")
    dummies = _names(args.dummies, "--dummies")
    _disjoint({"--response": [args.response], "--factors": factors, "--dummies": dummies})
    if not factors:
        factors = [c for c in header_of(args.file) if c not in (args.response, *dummies)
                   and c.upper().startswith("X") and c[1:].isdigit()]
        if not factors:
            raise SoilstudyError(f"{args.file}: no columns named X1, X2, ...; give --factors")
    df = read_table(args.file, [Column(c) for c in [args.response, *factors, *dummies]])
    with _about(args.file):
        res = screening.screen(df, args.response, factors, dummies, alpha=args.alpha)
    if args.plot:
        from soilstudy import plots

        plots.pareto(res, args.plot)
    _emit(args, res, res.summary())
    return 0


def _check_surface_options(args, factors: list[str]) -> None:
    if not factors:
        raise SoilstudyError("give --factors A,B,C: the factor columns of the file")
    if args.coded and (args.low or args.high):
        raise SoilstudyError("--coded says the factor columns are already coded, so they have no natural range: "
                             "give either --coded or --low/--high, not both")
    if bool(args.low) != bool(args.high):
        raise SoilstudyError("give both --low and --high (one value per factor)")


def _space(args, df, factors: list[str]):
    from soilstudy import rsm

    if args.coded:
        why = rsm.not_coded(df, factors)
        if why:
            raise SoilstudyError(f"--coded: {args.file}: {why}, so it is in natural units; drop --coded (each "
                                 "factor is then coded over its range in the data) or give --low/--high")
        return rsm.space_from_ranges(factors, [-1.0] * len(factors), [1.0] * len(factors))
    if args.low:
        low, high = _floats(args.low, "--low"), _floats(args.high, "--high")
        for opt, vals in (("--low", low), ("--high", high)):
            if len(vals) != len(factors):
                raise SoilstudyError(f"{opt}: {len(vals)} value(s) for {len(factors)} factors; give one per factor, "
                                     f"in the order of --factors")
        try:
            return rsm.space_from_ranges(factors, low, high)
        except AnalysisError as exc:
            raise SoilstudyError(f"--low/--high: {exc}") from None
    return rsm.space_from_data(df, factors)


def _coded_only(d: dict) -> dict:
    """A fit's JSON without its natural-unit parts, which coded data do not have."""
    d = dict(d)
    d.pop("equation_natural", None)
    d["coefficients"] = {k: v for k, v in d["coefficients"].items() if k != "natural"}
    if "stationary_point" in d:
        d["stationary_point"] = {k: v for k, v in d["stationary_point"].items() if k != "natural"}
    return d


def cmd_rsm(args) -> int:
    from soilstudy import rsm
    from soilstudy.tables import Column, read_table

    factors = _names(args.factors, "--factors")
    _check_surface_options(args, factors)
    _disjoint({"--response": [args.response], "--factors": factors, "--block": _split(args.block)})
    schema = [Column(c) for c in [args.response, *factors]] + ([Column(args.block, "text")] if args.block else [])
    df = read_table(args.file, schema)
    space = _space(args, df, factors)
    with _about(args.file):
        fit = rsm.fit(df, args.response, space, order=args.order, block=args.block, coded=args.coded)
    obj = _coded_only(fit.to_dict()) if args.coded else fit
    _emit(args, obj, fit.summary(natural=not args.coded, show_warnings=False))
    _warn(args.file, fit.warnings)
    return 0


def _keyed(values: list[str], what: str) -> dict[str, float]:
    out = {}
    for v in values or []:
        try:
            k, x = v.split("=", 1)
            out[k.strip()] = float(x)
        except ValueError:
            raise SoilstudyError(f"{what} {v!r}: write COL=NUMBER") from None
    return out


def _goals(args):
    from soilstudy import desirability

    goals, texts = [], {}
    for text in args.goal:
        try:
            g = desirability.parse_goal(text)
        except AnalysisError as exc:
            raise SoilstudyError(f"--goal {text!r}: {str(exc).split(': ', 1)[-1]}") from None
        if g.response in texts:
            raise SoilstudyError(f"--goal: two goals for {g.response} ({texts[g.response]!r} and {text!r}); "
                                 "give one per response")
        goals.append(g)
        texts[g.response] = text
    for opt, given in (("--weight", _keyed(args.weight, "--weight")),
                       ("--importance", _keyed(args.importance, "--importance"))):
        for k, v in given.items():
            if k not in texts:
                raise SoilstudyError(f"{opt} {k}={v:g}: {k} has no --goal; the goals are for {', '.join(texts)}")
            if not v > 0:
                raise SoilstudyError(f"{opt} {k}={v:g}: give a number above 0")
        key = "weight" if opt == "--weight" else "importance"
        goals = [dataclasses.replace(g, **{key: given[g.response]}) if g.response in given else g for g in goals]
    return goals, texts


def cmd_optimize(args) -> int:
    from soilstudy import desirability, rsm
    from soilstudy.tables import Column, read_table

    factors = _names(args.factors, "--factors")
    if not args.goal:
        raise SoilstudyError("give at least one --goal, e.g. --goal 'Y=target:28:32.3:36'")
    goals, texts = _goals(args)
    _check_surface_options(args, factors)
    _disjoint({"--factors": factors, "--goal": list(texts)})
    df = read_table(args.file, [Column(c) for c in [*factors, *texts]])
    space = _space(args, df, factors)
    with _about(args.file):
        fits = {g.response: rsm.fit(df, g.response, space, order=args.order, coded=args.coded) for g in goals}

    def to_nat(x):
        return {f.name: float(f.to_natural(v)) for f, v in zip(space.factors, x, strict=True)}

    opt = desirability.optimize_desirability({r: f.predict_coded for r, f in fits.items()}, goals,
                                             space.symbols, to_nat, region=args.region, seed=args.seed)
    where = "cube" if args.region == "cube" else opt.region.replace("sphere r=", "sphere of radius ")
    if opt.unreachable:
        r = opt.unreachable[0]
        lo, hi = opt.reach[r]
        raise SoilstudyError(f"--goal {texts[r]!r} is out of reach: the model of {r} ({args.file}) gives "
                             f"{lo:.4g} to {hi:.4g} over the {where}, so no setting has d > 0; set the goal's "
                             "limits to overlap that range")
    if opt.D == 0:
        raise SoilstudyError(f"the goals ({', '.join(texts.values())}) cannot be met at once over the {where} "
                             f"of {args.file}: D = 0 everywhere; widen their limits")
    obj = {**opt.to_dict(), "goals": [dataclasses.asdict(g) for g in goals],
           "models": {r: {"r2": f.stats["r2"], "adj_r2": f.stats["adj_r2"], "pred_r2": f.stats["pred_r2"],
                          "warnings": list(f.warnings)} for r, f in fits.items()}}
    _emit(args, obj, "\n".join([*(g.describe() for g in goals), opt.summary(show_warnings=False)]))
    _warn(args.file, [w for f in fits.values() for w in f.warnings])
    _warn(args.file, opt.warnings)
    weak = [r for r, f in fits.items() if not f.stats["pred_r2"] >= 0]
    if weak:
        _warn(args.file, [f"D = {opt.D:.3f} rests on {len(weak)} of {len(fits)} models that predict new runs worse "
                          f"than their mean ({', '.join(weak)}): confirm the optimum by new runs before using it"])
    return 0


def cmd_paper(args) -> int:
    from soilstudy import paper, paper_report

    a = paper.analyse(args.paper_dir, args.measured_dir, args.config)
    path = paper_report.write(a, args.out)
    if args.json:
        from soilstudy.jsonio import jsonable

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
    from soilstudy.jsonio import jsonable

    overrides = _parse_set(args.set)
    if args.vtk:
        overrides["control.vtk_dir"] = str(Path(args.vtk).resolve())
    doc = simulate.build_params(args.test, args.fidelity, args.seed, overrides=overrides)
    res = simulate.run(args.test, doc, timeout=args.timeout, run_dir=args.out,
                       echo=None if args.quiet else sys.stderr)
    if args.plot and res.ok:
        from soilstudy import plots

        for p in plots.simulation_figures(res, Path(res.run_dir)):
            print(f"figure: {p}", file=sys.stderr)
    if args.json:
        print(json.dumps(jsonable(res.to_dict()), indent=2))
    else:
        print(f"{args.test} ({args.fidelity}, seed {args.seed}): {res.status}"
              + (f" - {res.reason}" if res.reason else ""))
        for w in res.warnings:  # a load that missed its peak, first: its stress is not a peak
            if "no peak" in w:
                print(f"  NOTE: {w}")
        for line in _envelope_lines(res.metrics):
            print(line)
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


def _envelope_lines(metrics: dict) -> list[str]:
    """The Mohr-Coulomb envelopes of a shear run's loads: the peak's, and the critical state's where recorded."""
    from soilstudy import mohr_coulomb

    out = []
    sig = metrics.get("normal_stress_kPa")
    for key, what in (("peak_shear_stress_kPa", "peak"), ("critical_shear_stress_kPa", "critical state")):
        if not sig or key not in metrics:
            continue
        try:
            fit = mohr_coulomb.fit(sig, metrics[key])
        except SoilstudyError as exc:
            out.append(f"  Mohr-Coulomb ({what}): none ({exc})")
            continue
        out.append(f"  Mohr-Coulomb ({what}): friction angle {fit.friction_angle_deg:.2f} deg, cohesion "
                   f"{fit.cohesion_kPa:.2f} kPa, R^2 {fit.r2:.4f} over {len(sig)} loads")
        out += [f"  warning: Mohr-Coulomb ({what}): {w}" for w in fit.warnings]
    return out


def cmd_material(args) -> int:
    from soilstudy import material, study

    folder = Path(args.folder)
    if args.write:
        if not (folder / "summary.json").exists():
            raise SoilstudyError(f"{folder}: no summary.json; give a finished study's folder (results/<study>)")
        study.write_material_card(folder, study.load_config(args.config).measured_dir)
        print(f"material card: {folder / 'material.json'}", file=sys.stderr)
    card = material.load(folder)
    if args.yade:
        print(material.yade_snippet(card, args.test), end="")
    elif args.json:
        print(json.dumps(card, indent=2))
    else:
        ss = card["pairs"]["soil-soil"]
        print(f"material of study {card['study']!r} ({card['fidelity']}): soil-soil friction {ss['friction']:.4g}, "
              f"rolling {ss['rolling_friction']:.4g}, restitution {ss['restitution']:g}, JKR surface energy "
              f"{ss['surface_energy_JKR_J_m2']:.4g} J/m2" + (f"; bonds {card['bonds']['strength_Pa']:.4g} Pa"
                                                             if card.get("bonds") else ""))
        for k in card["checks"]:
            err = "-" if k["error_pct"] is None else f"{k['error_pct']:+.1f} %"
            print(f"  {k['check']:<24} {k['model']:<14} lab {k['lab']:.4g}, simulated {k['simulated_mean']:.4g} "
                  f"({k['seeds']} seed{'s' * (k['seeds'] != 1)}): {err}")
        cs = card.get("critical_state")
        if cs and cs["friction_angle_deg"][0] is not None:
            m, sd, n = cs["friction_angle_deg"]
            print(f"  critical state           periodic cell to gamma {cs['shear_strain']:g}: phi {m:.4g}"
                  + ("" if sd is None else f" ± {sd:.2g}") + f" deg ({n} seeds)"
                  + ("" if cs["reached"] else "; not reached: the end of the shear, not a critical state"))
        for d in card["not_one_material"]:
            print(f"  not one material: {d}")
    return 0


def cmd_batch_table(args) -> int:
    import pandas as pd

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
    from soilstudy import simulate, study

    cfg = study.load_config(args.config, fidelity=args.fidelity, name=args.name)
    if args.stop_after:
        cfg.stop_after = args.stop_after
    if args.method:
        cfg.method = args.method
    if args.check:
        route = (f"sequential route over {', '.join(cfg.sequential['factors'])}" if cfg.method == "sequential"
                 else f"doe route, stops after the {cfg.stop_after}")
        out = Path(args.out) if args.out else ROOT / "results" / cfg.name
        print(f"{paths.shown(args.config)}: ok ({len(cfg.space.factors)} factors, fidelity {cfg.fidelity}, {route}, "
              f"results in {paths.shown(out)})")
        return 0

    def stop(signum, frame):  # Ctrl-C, kill PID or a closed terminal end the study alike
        simulate.interrupt()
        raise KeyboardInterrupt

    # installed, not inherited: a parent that ignores or blocks SIGINT (a test runner, nohup) would
    # otherwise leave the study deaf to it
    signals = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    main = threading.current_thread() is threading.main_thread()  # only there can handlers be set
    before = {sig: signal.signal(sig, stop) for sig in signals} if main else {}
    signal.pthread_sigmask(signal.SIG_UNBLOCK, signals)
    simulate.clear_interrupt()
    try:
        res = study.run_study(cfg, args.out, scheduler=args.scheduler)
    finally:  # the handlers of a caller that runs the command in its own process are given back
        for sig, h in before.items():
            signal.signal(sig, h)
    if args.json:
        print((Path(res.folder) / "summary.json").read_text())
    else:
        print(f"report: {Path(res.folder) / 'report.md'}")
        if isinstance(res, study.SequentialStudy):
            print(res.summary())
        else:
            print(res.optimum.summary() if res.optimum is not None else f"stopped after the {cfg.stop_after} (stop_after)")
    return 0


# ------------------------------------------------------------------------------ the parser

def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="soilstudy", description="DEM soil calibration: lab data, designs, response surfaces")
    p.add_argument("--version", action="version", version=f"soilstudy {__version__}",
                   help="print the version and exit")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND",
                           help="one of these; soilstudy COMMAND --help gives its options")

    def add(name, func, help_):
        sp = sub.add_parser(name, help=help_, description=help_)
        sp.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        sp.set_defaults(func=func)
        return sp

    alpha_help = "significance level of the tests, between 0 and 1 (default 0.05)"

    sp = add("mc-fit", cmd_mc_fit, "Mohr-Coulomb envelope of direct-shear data")
    sp.add_argument("file", help="CSV: normal_stress_kPa and shear_stress_kPa, or ring_coefficient and dial_reading")
    sp.add_argument("--alpha", type=_alpha, default=0.05, help=alpha_help)

    sp = add("screen", cmd_screen, "Plackett-Burman (two-level) screening: effects and ANOVA")
    sp.add_argument("file", help="CSV: the design in coded units (-1, +1) and the response, one row per run")
    sp.add_argument("--response", required=True, metavar="COL", help="the response column")
    sp.add_argument("--factors", metavar="A,B,...", help="comma-separated coded factor columns (default: X1, X2, ...)")
    sp.add_argument("--dummies", metavar="A,B,...", help="comma-separated dummy columns pooled as error")
    sp.add_argument("--alpha", type=_alpha, default=0.05, help=alpha_help)
    sp.add_argument("--plot", metavar="PNG", help="write a Pareto chart to this PNG file")

    for name, func, help_ in (("rsm", cmd_rsm, "Response surface: ANOVA, fit statistics, canonical analysis"),
                              ("optimize", cmd_optimize, "Derringer desirability optimum of fitted surfaces")):
        sp = add(name, func, help_)
        sp.add_argument("file", help="CSV: the factor columns and the response column(s), one row per run")
        sp.add_argument("--factors", required=True, metavar="A,B,...",
                        help="comma-separated factor columns, in natural units unless --coded")
        sp.add_argument("--order", choices=ORDERS, default="quadratic",
                        help="the model: linear, interaction (linear plus two-factor products) or quadratic "
                             "(default: the full second-order model)")
        sp.add_argument("--coded", action="store_true",
                        help="the factor columns are already coded (levels symmetric about 0, e.g. -1, 0, 1)")
        sp.add_argument("--low", metavar="X,Y,...",
                        help="natural value at coded -1, one per factor (default: the data's minimum)")
        sp.add_argument("--high", metavar="X,Y,...",
                        help="natural value at coded +1, one per factor (default: the data's maximum)")
        if name == "rsm":
            sp.add_argument("--response", required=True, metavar="COL", help="the response column")
            sp.add_argument("--block", metavar="COL", help="block column (its levels are fitted as block effects)")
        else:
            sp.add_argument("--goal", action="append",
                            help="COL=target:LOW:TARGET:HIGH, COL=max:LOW:HIGH or COL=min:LOW:HIGH (repeat)")
            sp.add_argument("--weight", action="append", metavar="COL=W", help="shape exponent of COL's d (repeat)")
            sp.add_argument("--importance", action="append", metavar="COL=R", help="importance of COL in D (repeat)")
            sp.add_argument("--region", choices=("cube", "sphere"), default="cube",
                            help="search within the coded cube (default) or the sphere of radius sqrt(2)")
            sp.add_argument("--seed", type=_seed, default=0,
                            help="seed of the random starts of the search (default 0)")

    sp = add("simulate", cmd_simulate, "Run one YADE simulation (headless, no listening socket)")
    sp.add_argument("test", choices=TESTS, help="the virtual lab test")
    sp.add_argument("--fidelity", choices=FIDELITIES, default="smoke",
                    help="cell size, grain count and rate: smoke (fast, default), standard or fine")
    sp.add_argument("--seed", type=_seed, default=0, help="seed of the particle packing (default 0)")
    sp.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a parameter, e.g. friction=0.7 or material.shear_modulus_Pa=1e8 (repeat)")
    sp.add_argument("--vtk", metavar="DIR", help="write ParaView files to DIR")
    sp.add_argument("--out", metavar="DIR", help="run folder (default: a new temporary folder)")
    sp.add_argument("--timeout", type=_positive, default=3600.0, metavar="S",
                    help="stop the run after this many seconds of wall time (default 3600)")
    sp.add_argument("--plot", action="store_true", help="draw the test's figures into the run folder")
    sp.add_argument("--quiet", action="store_true", help="print no progress lines on stderr while it runs")

    sp = add("batch-table", cmd_batch_table, "Write a yade-batch parameter table from a design CSV")
    sp.add_argument("test", choices=TESTS, help="the virtual lab test of every job")
    sp.add_argument("design", help="CSV: one row per job; columns are --set keys, optional seed, description")
    sp.add_argument("--out", required=True, metavar="DIR", help="folder for <test>.table, base.json and the runs")
    sp.add_argument("--fidelity", choices=FIDELITIES, default="smoke",
                    help="fidelity of every job: smoke (default), standard or fine")
    sp.add_argument("--seed", type=_seed, default=1, help="seed of the first row without a seed column (default 1)")

    sp = add("study", cmd_study, "Run the whole calibration study (resumable)")
    sp.add_argument("--config", default=str(ROOT / "study.toml"), metavar="TOML",
                    help="the study's configuration (default: study.toml of the project)")
    sp.add_argument("--fidelity", choices=FIDELITIES, help="fidelity of the simulations (default from the config)")
    sp.add_argument("--name", help="study name (results/<name>/); default from the config")
    sp.add_argument("--out", metavar="DIR", help="study folder (default results/<name>)")
    sp.add_argument("--scheduler", metavar="ADDRESS",
                    help="address of a Dask distributed scheduler (default: local processes)")
    sp.add_argument("--check", action="store_true", help="check the config and the data, run nothing")
    sp.add_argument("--stop-after", choices=STAGES,
                    help="end (and report) after this stage; default from the config, else the ridge. On a "
                         "copy of an unfinished study's runs it reports the stages done (a run missing from "
                         "them is simulated)")
    sp.add_argument("--method", choices=("doe", "sequential"),
                    help="the calibration's route: the paper's designs (doe) or a sequential Bayesian calibration "
                         "over Gaussian-process surrogates (sequential); default from the config's [calibration], "
                         "else doe")

    sp = add("rekey", cmd_rekey, "Carry a study's stored runs over to the keys of the current scripts, where a "
                                 "change since REV touched only the validation (params.py, schema_*.py)")
    sp.add_argument("folder", help="study folder (holding runs/)")
    sp.add_argument("--since", required=True, metavar="REV", help="git revision the runs were keyed under")
    sp.add_argument("--dry-run", action="store_true", help="say what would be renamed, rename nothing")

    sp = add("material", cmd_material, "The calibrated soil of a finished study: its card, or a YADE snippet of it")
    sp.add_argument("folder", help="a finished study's folder, results/<study>")
    sp.add_argument("--yade", action="store_true", help="print Python lines that create its materials and law in YADE")
    sp.add_argument("--test", choices=TESTS, default="shear",
                    help="whose modulus, grains and engine constants the snippet takes (default shear)")
    sp.add_argument("--write", action="store_true", help="write the folder's material.json first (needs YADE)")
    sp.add_argument("--config", default=str(Path(__file__).resolve().parent.parent / "study.toml"),
                    help="the config the study ran with (for --write; default study.toml)")

    sp = add("paper", cmd_paper, "Reproduce and audit the paper from its own tables")
    sp.add_argument("--paper-dir", default=str(ROOT / "data" / "paper"), metavar="DIR",
                    help="the paper's tables as CSV (default: data/paper)")
    sp.add_argument("--measured-dir", default=str(ROOT / "data" / "measured"), metavar="DIR",
                    help="the measured lab data (default: data/measured)")
    sp.add_argument("--config", default=str(ROOT / "study.toml"), metavar="TOML",
                    help="study config that names the factors (default: study.toml)")
    sp.add_argument("--out", default="results/paper", metavar="DIR",
                    help="folder for report.md, audit.json and the figures (default: results/paper)")
    return p


_NUMBERS = re.compile(r"-[0-9.][0-9.eE+-]*(,[-+]?[0-9.][0-9.eE+-]*)*")


def _joined_negatives(argv: list[str]) -> list[str]:
    """``--low -1,-1`` as ``--low=-1,-1``: argparse takes a value that starts with '-' for an option."""
    out = []
    for a in argv:
        if out and out[-1] in ("--low", "--high") and _NUMBERS.fullmatch(a):
            out[-1] = f"{out[-1]}={a}"
        else:
            out.append(a)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(_joined_negatives(list(sys.argv[1:] if argv is None else argv)))
    try:
        return args.func(args)
    except SoilstudyError as exc:
        print(f"soilstudy: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("soilstudy: interrupted; finished runs are kept, and a new start runs only what is missing",
              file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (soilstudy ... | head): stop quietly, as SIGPIPE would
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing left to flush at exit
        return 141
