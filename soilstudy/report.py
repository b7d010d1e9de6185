"""Markdown reports. ``paper_report`` writes the reproduction and audit of the paper."""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd

from soilstudy import (
    critical_state,
    desirability,
    paths,
    plots,
    posterior_report,
    ridge_models,
    ridge_report,
    rsm,
)
from soilstudy.desirability import GOAL_SET_D, GOAL_SET_N
from soilstudy.extension import LACK_OF_FIT_ALPHA, REFERENCE_RIDGE, RIDGE_STAGE, interval_text
from soilstudy.paper import BBD_LETTERS, RESPONSE_LABEL, RESPONSES, PaperAnalysis
from soilstudy.screening import format_anova

VERDICT_MARK = {"reproduced": "reproduced", "differs": "**differs**", "inconsistent": "**inconsistent**",
                "method": "method"}


def on_edge(opt, tol: float = 0.99) -> list[str]:
    """Factors of an optimum at the edge of the coded cube (|coded| >= tol). Only the cube has
    per-factor edges: an optimum found in a sphere (coded values up to its radius) gives none."""
    if not opt or opt.region != "cube":
        return []
    return [k for k, c in zip(opt.natural, opt.coded.values(), strict=True) if abs(c) >= tol]


EDGE_OPEN_SPAN = 1.0  # a factor the predicting goals leave open: its goal set spans half its coded range


def edge_left_open(res) -> list[str]:
    """The factors of the optimum on the edge (``on_edge``) that the goals of the models that predict leave
    open: their values in the study's ``goal_set`` span at least half of the coded range, so the weak goals'
    scatter, not an effect, put the optimum on that edge."""
    gs = res.tables.get("goal_set")
    if gs is None or not len(gs):
        return []
    symbol = {f.name: f.symbol for f in res.surface_space.factors}
    return [n for n in on_edge(res.optimum) if np.ptp(gs[f"{symbol[n]}_coded"]) >= EDGE_OPEN_SPAN]


def _edge_lines(res) -> list[str]:
    o, edge = res.optimum, on_edge(res.optimum)
    if not edge:
        return []
    left_open = edge_left_open(res)
    pinned = [n for n in edge if n not in left_open]
    L = [f"{len(edge)} of {len(o.coded)} factors at the edge of the design region ({', '.join(edge)})."]
    if pinned:
        L.append(f"For {', '.join(pinned)} the search stopped at the boundary, so a better setting may lie outside "
                 "the region explored; a design moved or widened in that direction is the next experiment.")
    if left_open:
        gs = res.tables["goal_set"]
        span = ", ".join(f"{n} {gs[n].min():.4g} to {gs[n].max():.4g}" for n in left_open)
        L.append(f"For {', '.join(left_open)} the edge is not a finding: the goals whose models predict are met "
                 f"across most of its range ({span}; `goal_set.csv`), and the weak models' scatter (below) picked "
                 "the edge. A wider design would not calibrate it; a test that responds to it would.")
    return [" ".join(L), ""]


def _weak_lines(res, table: pd.DataFrame) -> list[str]:
    """What the optimum's d is worth for a goal whose model is weak, and which settings the other goals
    leave open (the study's ``goal_set`` table)."""
    o, weak = res.optimum, res.weak
    L = []
    for r in weak:
        f, y = res.fits[r], table[r].dropna()
        L += [f"The model of {r} predicts no better than the mean of its runs (model p = "
              f"{f.anova.loc['Model', 'p']:.3g}, predicted R² {f.stats['pred_r2']:.3g}; its {len(y)} runs "
              f"{y.min():.4g} to {y.max():.4g}, mean {y.mean():.4g}, residual std. dev. {f.stats['std_dev']:.3g}). "
              f"Its predicted {o.predictions[r]:.4g} at the optimum (d = {o.d[r]:.3f}) is the fit of the runs' "
              "scatter, not an effect of the factors: where the other goals are met along a line or a surface "
              "of settings, this goal picks the point on it by that scatter. Its value at the optimum is "
              "for the confirmation runs to tell.", ""]
    gs = res.tables.get("goal_set")
    if not weak or gs is None:
        return L
    others = ", ".join(r for r in o.d if r not in weak)
    if not len(gs):
        return L + [f"Without the weak goals, no setting of the {GOAL_SET_N} sampled meets the others ({others}) "
                    f"at d ≥ {GOAL_SET_D:g}.", ""]
    span = "; ".join(f"{f.name} {gs[f.name].min():.4g} to {gs[f.name].max():.4g} (of {f.low:.4g} to {f.high:.4g})"
                     for f in res.surface_space.factors)
    there = "; ".join(f"{r} is predicted {gs[r].min():.4g} to {gs[r].max():.4g} there" for r in weak)
    return L + [f"Without the weak goals, the others ({others}) are met, each at d ≥ {GOAL_SET_D:g}, at {len(gs)} of "
                f"the {GOAL_SET_N} settings sampled (`goal_set.csv`): {span}. A factor that spans most of its "
                f"range there is not calibrated by these goals; {there}.", ""]


def _near_words(rs: dict) -> str:
    n = rs.get("reused_near", 0)
    if not n:
        return ""
    return (f" {n} of the reused runs were stored for settings that differ from the ones computed here in their "
            f"last digits (at most {rs['reused_near_max_rel']:.1g} relative; `soilstudy.runstore`).")


def md_table(df: pd.DataFrame, floatfmt: str = ".4g", index: bool = False) -> str:
    """A Markdown table of ``df``: its columns, without those that hold nothing (every cell empty or
    NaN, such as a ``missing`` column of a design whose runs all succeeded); the index only when
    ``index``, under its name ("term" when it has none)."""
    def blank(v) -> bool:
        return v is None or (isinstance(v, str) and not v.strip()) or (
            isinstance(v, float | np.floating) and not np.isfinite(v))

    keep = [c for c in df.columns if not all(blank(v) for v in df[c])]
    df = df[keep]
    head = ([str(df.index.name or "term")] if index else []) + [str(c) for c in df.columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for idx, row in df.iterrows():
        cells = [str(idx)] if index else []
        for v in row:
            if isinstance(v, float | np.floating):
                cells.append("" if not np.isfinite(v) else format(v, floatfmt))
            else:
                cells.append(str(v).replace("|", "/"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cell(v) -> str:
    if isinstance(v, dict):
        return ", ".join(f"{k}: {x}" for k, x in v.items())
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v).replace("|", "/")


def paper_report(a: PaperAnalysis, out: str | Path) -> Path:
    out = Path(out)
    fig = out / "figures"
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    labels = {f.symbol: f"{f.symbol} {f.name}" for f in a.space.factors} if a.space else None
    for r, s in a.screening.items():
        paths[f"pareto_{r}"] = plots.pareto(s, fig / f"pareto_{r}.png", labels=labels)
    tg = {k: v.value for k, v in a.targets.items()}
    design = a.bbd_space.coded(a.tables["table8"].rename(columns=BBD_LETTERS))  # Table 8's runs
    optimum = a.extra.get("target_optimum", {}).get("optimum_coded")  # the target goals' optimum
    for r, f in a.bbd_fits.items():
        paths[f"contour_{r}"] = plots.contours(f, fig / f"contour_{r}.png", target=tg.get(r), design=design,
                                               optimum=optimum, optimum_label="target goals' optimum")
    counts = pd.Series([i.verdict for i in a.items]).value_counts()
    L = ["# The paper reproduced from its own tables, and audited", "",
         "Source: `data/paper/` (Tables 2, 3, 7, 8 as printed; Tables 4-6, 9 and the published results).",
         "Every number below is recomputed by `soilstudy paper`; nothing is copied from the paper except the "
         "'published' column.", "",
         "Verdicts: " + ", ".join(f"{n} {v}" for v, n in counts.items()) + ".", "",
         "## Audit", "",
         "| # | what | published | recomputed | difference | verdict |", "|---|---|---|---|---|---|"]
    for n, i in enumerate(a.items, 1):
        L.append(f"| {n} | {i.topic} | {_cell(i.published)} | {_cell(i.recomputed)} | {_cell(i.difference)} | "
                 f"{VERDICT_MARK.get(i.verdict, i.verdict)} |")
    L += ["", "### Notes", ""]
    for n, i in enumerate(a.items, 1):
        if i.note:
            L.append(f"{n}. **{i.topic}.** {i.note}")
    L += ["", "## Targets from the measured data (`data/measured/`)", "",
          "| target | value | se | 95 % CI | n | source |", "|---|---|---|---|---|---|"]
    for t in a.targets.values():
        L.append(f"| {t.name} | {t.value:.2f} {t.unit} | {t.se:.3f} | {t.ci95[0]:.2f} to {t.ci95[1]:.2f} | "
                 f"{t.n} | {t.source} |")
    L += ["", "The direct-shear readings and the repose replicates are reconstructed from the published "
          "summaries (see `data/README.md`): the targets equal the paper's by construction, and their "
          "uncertainties illustrate the method, not this soil.", "",
          "## Plackett-Burman screening (Tables 4-6 from Table 3)", ""]
    for r, s in a.screening.items():
        L += [f"### {RESPONSE_LABEL[r]}", "", "```", format_anova(s.anova), "```", "",
              md_table(s.effects.round(4), index=True), "",
              f"Lenth over all 11 columns: PSE {s.lenth.pse:.3f}, ME {s.lenth.margin_of_error:.3f}, "
              f"SME {s.lenth.simultaneous_margin_of_error:.3f}.", "",
              f"![Pareto chart of {r}]({paths[f'pareto_{r}'].relative_to(out)})", ""]
    L += ["## Box-Behnken response surfaces (Table 9 and the equation from Table 8)", ""]
    for r, f in a.bbd_fits.items():
        L += [f"### {RESPONSE_LABEL[r]}", "", "```", f.summary(), "```", "",
              f"![contours of {r}: Table 8's runs and the target goals' optimum (star), the factor not drawn held "
              f"there]({paths[f'contour_{r}'].relative_to(out)})", ""]
    opt = a.extra.get("target_optimum")
    if opt:
        L += ["## Target desirability on the paper's own surfaces", "",
              "Goals: each response at its measured value, limits the range observed over Table 8.", "",
              "| | " + " | ".join(opt["optimum"]) + " | D |", "|---|" + "---|" * (len(opt["optimum"]) + 1),
              "| optimum | " + " | ".join(f"{v:.4f}" for v in opt["optimum"].values()) + f" | {opt['desirability']:.4f} |",
              "", "| response | predicted | target | d |", "|---|---|---|---|"]
        for r in RESPONSES:
            # two decimals, as the targets: the repose angle's prediction is 32.1735 to ten digits, and
            # its third decimal flipped between BLAS kernels (one thread, Prescott against the default)
            L.append(f"| {RESPONSE_LABEL[r]} | {opt['predictions'][r]:.2f} | {tg[r]:.2f} | {opt['d'][r]:.4f} |")
        weak = rsm.weak_models(a.bbd_fits, RESPONSES)
        L += [""] + [f"Warning: {w}" for w in opt.get("warnings", [])]
        if weak:
            L.append(f"Warning: D = {opt['desirability']:.3f} rests on {len(weak)} of {len(RESPONSES)} models that "
                     f"predict no better than the mean of their runs ({', '.join(weak)}): the optimum is the "
                     "surfaces', not the soil's, until new runs confirm it.")
    text = "\n".join(L) + "\n"
    (out / "report.md").write_text(text, encoding="utf-8")
    (out / "audit.json").write_text(json.dumps([asdict(i) for i in a.items], indent=2, default=str),
                                    encoding="utf-8")
    return out / "report.md"


def _anova_block(anova, names: dict[str, str] | None = None) -> list[str]:
    """An ANOVA as text, its sources named by ``names`` (a factor's symbol -> its name)."""
    if not names:
        return ["```", format_anova(anova), "```"]
    a = anova.rename(index=lambda k: f"{k} {names[k]}" if k in names else k)
    w = max(14, max(len(str(k)) for k in a.index) + 2)
    text = format_anova(a.rename(index=lambda k: f"{k:<{w}}"[:w]))
    return ["```", text.replace(f"{'Source':<14}", f"{'Source':<{w}}", 1), "```"]


def study_report(res) -> Path:
    """Write results/<study>/report.md, report.html, summary.json and the CSVs behind every table.

    The report leads with the answer (the targets, the calibrated material with every parameter,
    its confirmation against the lab and the warnings of those runs, what the model gets wrong and
    what the extension gains), then the design tables, ANOVAs and figures of each stage, then every
    run's warnings, and ends with the accounting of the runs and their time."""

    cfg, out = res.cfg, Path(res.folder)
    fig = out / "figures"
    fig.mkdir(parents=True, exist_ok=True)
    for name, table in res.tables.items():
        table.to_csv(out / f"{name}.csv", index=False)
    tg = {k: v.value for k, v in cfg.targets.items()}
    L = [f"# Calibration study `{cfg.name}` ({cfg.fidelity} fidelity)", "",
         f"Config `{cfg.path.name}`, measured data `{paths.shown(cfg.measured_dir)}`. The answer first; then each stage's "
         "design, responses, ANOVA and figures (sections 1 to 7), the split ring against the periodic cell where it ran (8), what the targets identify (9), the convergence checks (10) and the critical state (11) where they ran; then the warnings of every run used; the "
         "accounting of the runs and their time last.", ""]
    if cfg.at_fidelity:
        L += [f"At {cfg.fidelity} fidelity the config's `[{cfg.fidelity}]` table changed: "
              + "; ".join(f"[{sec}] " + ("left out" if v is False else ", ".join(f"{k} = {x}" for k, x in v.items()))
                          for sec, v in cfg.at_fidelity.items()) + ".", ""]
    L += answer_section(res, out, fig)
    if res.missing or res.notes:
        L += ["## Missing points and notes", ""] + [f"- missing: {m}" for m in res.missing] + \
             [f"- {n}" for n in res.notes] + [""]
    names = {f.symbol: f.name for f in cfg.space.factors}
    L += ["## 1. Plackett-Burman screening", "", md_table(res.tables["plackett_burman"].round(4)), ""]
    for r, s in res.screening.items():
        p = plots.pareto(s, fig / f"pareto_{r}.png", labels={k: f"{k} {v}" for k, v in names.items()})
        L += [f"### {r}", ""] + _anova_block(s.anova, names) + ["", f"![Pareto chart of {r}]({p.relative_to(out)})", ""]
    L += [f"Carried forward (p < {cfg.alpha} for any response, at most {cfg.max_factors}, the smallest p first): "
          f"**{', '.join(res.significant)}**; the others fixed at "
          + ", ".join(f"{k} = {v:g}" for k, v in cfg.fixed.items() if k not in res.significant) + ".", ""]
    if "path" in res.tables:
        L += _path_and_surface(res, out, fig, tg)
    L += shear_bias_lines(res)
    L += posterior_report.lines(getattr(res, "posterior", {}), out, fig)
    L += convergence_lines(getattr(res, "convergence", None))
    L += critical_state.lines(getattr(res, "critical_state", None))
    L += _warnings_block(res)
    L += _accounting_block(res)
    return _write_study(res, out, L)


def shear_bias_lines(res) -> list[str]:
    """The split ring against the periodic cell: each design point's friction angle and cohesion in both."""
    sb = getattr(res, "shear_bias", None)
    if not sb:
        return []
    L = ["## 8. The split ring against the periodic cell", "",
         f"Both shear tests on the same contact parameters, seeds {', '.join(str(s) for s in sb['seeds'])} in each "
         "(the specimens differ between the tests): the difference periodic - ring with its 95 % confidence "
         "interval (Welch's t). The lab's apparatus is a split ring, but about 160 of the soil's median grains "
         "across; the simulated ring is about 12 of its coarse grains across, so that its rings and gap shape "
         "the shear zone. The periodic cell has no boundary: it measures the soil, as the lab's wide ring does, "
         "in simple shear rather than on a plane forced by a gap.", "",
         "| point | response | ring mean ± sd (n) | periodic mean ± sd (n) | periodic - ring (95 % CI) | p |",
         "|---|---|---|---|---|---|"]
    for _, r in sb["comparison"].iterrows():
        L.append(f"| {r['point']} | {r['response']} | {r['ring_mean']:.2f} ± {r['ring_sd']:.2f} ({r['ring_n']}) | "
                 f"{r['periodic_mean']:.2f} ± {r['periodic_sd']:.2f} ({r['periodic_n']}) | {r['difference']:+.2f} "
                 f"({r['ci_low']:+.2f} to {r['ci_high']:+.2f}) | {r['p']:.3g} |")
    return L + ["", "Every run: `shear_bias.csv`; the comparison: `shear_bias_comparison.csv`.", ""]


def convergence_lines(conv) -> list[str]:
    """Each test at the optimum with a stiffer modulus and smaller grains, against its seed scatter."""
    if conv is None:
        return []
    c = conv.config
    rate = c.rate_factor is not None
    L = ["## 10. Converged in the modulus, the grain size and the rate?" if rate
         else "## 10. Converged in the modulus and the grain size?", "",
         f"Each test at the optimum on seeds {', '.join(str(s) for s in conv.seeds)}: as the study ran it "
         f"(baseline), with the particle shear modulus {c.modulus_factor:g} times higher, and (the shear tests) "
         f"with every grain {c.grain_scale:g} times its size"
         + (f" and sheared {c.rate_factor:g} times as fast (I: the periodic cell's inertial number, v: the ring's "
            "shear velocity)" if rate else "") + ". The change is the mean of the per-seed differences, "
         "with its 95 % interval; a response is converged in a choice when it moves by less than the "
         "baseline's seed sd.", "",
         "| test | variant | G (Pa) | d50 by mass (mm) | response | mean ± sd (n) | change (95 % CI) | seed sd | converged "
         "| steps | CPU (s) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    def num(v, fmt, text="{}"):
        return "" if pd.isna(v) else text.format(format(v, fmt))

    for _, r in conv.table.iterrows():
        ch = num(r["change"], "+.3g") + num(r["change_ci_low"], "+.3g", " ({} to ") + num(r["change_ci_high"], "+.3g", "{})")
        conv_txt = "" if pd.isna(r["converged"]) else ("yes" if r["converged"] else "**no**")
        L.append(f"| {r['test']} | {r['variant']} | {r['G_Pa']:.3g} | {1e3 * r['d50_m']:.3g} | {r['response']} | "
                 f"{num(r['mean'], '.4g')}{num(r['sd'], '.2g', ' ± {}')} ({r['n']}) | {ch} | {num(r['seed_sd'], '.3g')} | "
                 f"{conv_txt} | {num(r['steps'], '.0f')} | {num(r['cpu_s'], '.0f')} |")
    L += [""] + ([f"- Not converged, or no verdict: {n}." for n in conv.not_converged]
                 or ["- Every response is converged."])
    if (conv.table["response"] == "critical_friction_angle_deg").any():
        L += ["- `critical_friction_angle_deg` is the envelope of the stress ratio over the last 40 % of the "
              "shear. Where the runs warn \"no critical state\", it is the end of the shear, not a critical "
              "state: sheared to a strain of 1 instead of 0.25, the cell at the optimum fell a further 4.5 ± 1.7° "
              "on 3 seeds (docs/findings.md, \"The screening on the periodic cell\")."]
    return L + ["", "Every run: `convergence_runs.csv`; the table: `convergence.csv`.", ""]


def _accounting_block(res) -> list[str]:
    """The end of the report: which runs were simulated and which reused, and the time of each stage and start."""
    rs = res.runner_stats
    sr = rs.get("stage_runs", {})
    L = ["## Runs and time", "",
         f"Simulations: {rs['executed'] + rs['reused']} used, {rs['executed']} of them run by this start and "
         f"{rs['reused']} reused from earlier starts; YADE time {rs['used_yade_s'] / 60:.1f} min, of which this "
         f"start's runs {rs['yade_s'] / 60:.1f} min; study wall time "
         f"{rs['study_wall_s'] / 60:.1f} min." + _near_words(rs), "",
         "YADE time: the CPU time of the runs each stage used (one thread each), whichever start of the study "
         "ran them; a run that waited for the machine, or was stopped and resumed, counts the time it "
         "computed. Wall time: this start's. The runs at the optimum (the extension's, the ridge's, the "
         "confirmation's) are started together, so that no worker waits at the end of a stage: from the extension "
         "on, a stage's wall time is how long the pipeline waited for its last run, not what the stage cost.", "",
         "| stage | runs | YADE time (min) | wall time, this start (min) |", "|---|---|---|---|"] + \
        [f"| {k} | {sr.get(k, {}).get('runs', 0)} | {sr.get(k, {}).get('yade_s', 0.0) / 60:.1f} | {v / 60:.1f} |"
         for k, v in res.timings.items()]
    starts = rs.get("starts", [])
    if len(starts) > 1:
        walled = [s for s in starts if "yade_wall_s" not in s]  # starts before the CPU time was counted
        L += ["", f"The study was started {len(starts)} times in this folder (each start reuses the runs finished "
              f"before it): {sum(s['wall_s'] for s in starts) / 60:.1f} min of wall time, "
              f"{sum(s['executed'] for s in starts)} runs executed (interrupted runs are not counted).", "",
              "| start | wall time (min) | runs executed | YADE time of its runs (min) |", "|---|---|---|---|"] + \
             [f"| {s['started']} | {s['wall_s'] / 60:.1f} | {s['executed']} | {s['yade_s'] / 60:.1f}"
              f"{'' if 'yade_wall_s' in s else ' (wall)'} |" for s in starts]
        if walled:
            L += ["", f"(wall): {len(walled)} start(s) counted their runs' wall time, not their CPU time."]
    if rs.get("parallel_speedup"):
        L += ["", f"Simulations were in flight for {rs['simulating_wall_s'] / 60:.1f} min of wall time; their processes "
              f"ran for {rs['yade_wall_s'] / 60:.1f} min of wall time in all (speed-up {rs['parallel_speedup']:.2f} with "
              f"{res.cfg.workers} workers); the pipeline's own work (designs, cache, analysis, figures, report) took "
              f"{rs['pipeline_s']:.1f} s, {100 * rs['pipeline_s'] / max(rs['yade_wall_s'], 1e-9):.1f} % of that time."]
    return L + [""]


# ------------------------------------------------------------------------------ the answer

ANSWER_HEADING = "## The calibrated material and its confirmation against the lab"
RETRY_SEED_SHIFT = 100_000  # a failed run's retry (soilstudy.study.Runner.evaluate) is on its seed + this


def _contact_value(contact: dict, name: str):
    """A factor's value in a run document's contact section: under its name or its name with a unit."""
    if name in contact:
        return contact[name]
    return next((v for k, v in contact.items() if k.startswith(name + "_")), None)


def _close(a, b, rtol: float = 1e-5) -> bool:
    return a is not None and b is not None and abs(a - b) <= rtol * max(abs(a), abs(b), 1e-300)


def optimum_runs(res, out: Path) -> dict[str, dict[int, dict]]:
    """The stored results (``result.json``, parameters included) of the confirmation's runs, by test and
    seed: the runs of ``runs/`` at the optimum's settings without bonds, on the confirmation's seeds (or
    their retries' seeds), that finished."""
    ctab, o = res.tables.get("confirmation"), res.optimum
    if ctab is None or o is None or not len(ctab):
        return {}
    seeds = {int(v) for v in ctab["seed"]}
    found: dict[str, dict[int, dict]] = {}
    for f in sorted((out / "runs").glob("*/result.json")):
        try:
            rj = json.loads(f.read_text())
            p = rj["params"]
        except (OSError, ValueError, KeyError):
            continue
        seed = p.get("seed")
        first = seed - RETRY_SEED_SHIFT if isinstance(seed, int) and seed - RETRY_SEED_SHIFT in seeds else seed
        if rj.get("status") != "ok" or first not in seeds or p.get("test") not in ("repose", res.cfg.shear_test):
            continue
        if any(p.get("bonds", {}).get(k, 0.0) for k in ("bond_strength_Pa", "numerical_damping")):
            continue
        if not all(_close(_contact_value(p["contact"], n), v) for n, v in o.natural.items()):
            continue
        rj["run_dir"] = str(f.parent.relative_to(out))
        have = found.setdefault(p["test"], {})
        if first not in have or seed == first:  # the first attempt, when it finished, is the one used
            have[first] = rj
    return found


def _docs(res, out: Path) -> dict[str, dict]:
    """The parameter documents of the material's runs, by test: the confirmation's repose and shear runs,
    the bonded ridge (or, without it, the Hertz-Mindlin ridge); each with the run it is read from under
    ``"_from"``."""
    docs = {}
    for t, v in optimum_runs(res, out).items():
        if v:
            seed, rj = next(iter(sorted(v.items())))
            docs[t] = _run_doc(rj, f"the confirmation's {t} run on seed {seed}")
    for rec, what in ((res.extension.get("ridge") if res.extension else None, "the bonded ridge"),
                      (res.ridge, "the Hertz-Mindlin ridge")):
        if rec and rec.get("status") == "ok" and rec.get("run_dir"):
            try:
                docs["ridge"] = _run_doc(json.loads((out / rec["run_dir"] / "result.json").read_text()), what)
                break
            except (OSError, ValueError, KeyError):
                continue
    return docs


SIMULATED_DENSITY = "simulated_particle_density_kg_m3"


def _run_doc(rj: dict, source: str) -> dict:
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


def chosen_strength(res) -> dict | None:
    """The bond strength the study hands over: value, how it was chosen, its 95 % interval (ends may be
    None where open) and the rejected line's estimate; None when no strength was calibrated."""
    ex = res.extension or {}
    c = ex.get("calibration")
    if not c or "calibration_failed" in ex:
        return None
    broken = c["chosen_by"] == "broken line"
    ci = c.get("bracketed_ci95_Pa") if broken else c.get("strength_ci95_Pa")
    return {"bond_strength_Pa": c["chosen_strength_Pa"], "chosen_by": c["chosen_by"],
            "ci95_Pa": list(ci) if ci is not None else None, "line_strength_Pa": c["strength_Pa"],
            "line_rejected": broken, "lack_of_fit_p": (c.get("lack_of_fit") or {}).get("p"),
            "bracket_Pa": c.get("bracket_Pa"), "numerical_damping": ex.get("numerical_damping")}


def material(res, out: Path) -> dict | None:
    """The calibrated material for the summary: the optimum, the fixed factors, every contact parameter of
    the runs at the optimum, the bond strength used (with its interval) and the material section of each
    test's run document (they differ where a test's fidelity scales a property)."""
    if res.optimum is None:
        return None
    docs = _docs(res, out)
    fixed = {k: v for k, v in res.cfg.fixed.items() if k not in res.optimum.natural}
    contact = next((d["contact"] for t, d in docs.items() if t != "ridge"), None)
    bonds = chosen_strength(res)
    return {"calibrated": dict(res.optimum.natural), "fixed": fixed, "contact": contact,
            "bond_strength_Pa": bonds["bond_strength_Pa"] if bonds else None,
            "bond_strength_chosen_by": bonds["chosen_by"] if bonds else None,
            "bond_strength_ci95_Pa": bonds["ci95_Pa"] if bonds else None,
            "numerical_damping": bonds["numerical_damping"] if bonds else None,
            "by_test": {t: d.get("material") for t, d in docs.items()},
            "read_from": {t: d["_from"] for t, d in docs.items()}}


def _ci_text(ci) -> str:
    """A bond strength's 95 % interval, or that it has none (one seed: nothing to estimate it from)."""
    return "no 95 % interval" if ci is None else "95 % " + interval_text(tuple(ci)).replace(" Pa", "") + " Pa"


def _named(name: str, description: str) -> str:
    """A factor's name, with its description where the config gives one."""
    return f"{name} ({description})" if description else name


def _material_lines(res, out: Path) -> list[str]:
    cfg, o = res.cfg, res.optimum
    docs = _docs(res, out)
    gs = res.tables.get("goal_set")
    weak = ", ".join(res.weak) if res.weak else ""
    others = ", ".join(r for r in o.d if r not in res.weak) if o else ""
    edge = on_edge(o)
    open_ = edge_left_open(res)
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
    b = chosen_strength(res)
    ex = res.extension or {}
    if b:
        rejected = (f"; the least-squares line's {b['line_strength_Pa']:.4g} Pa is rejected by its lack of fit "
                    f"(p = {b['lack_of_fit_p']:.2g})" if b["line_rejected"] else "")
        how = (f"calibrated on the lab's cohesion: the {b['chosen_by']}"
               + (f" through the mean cohesions at {b['bracket_Pa'][0]:.4g} and {b['bracket_Pa'][1]:.4g} Pa"
                  if b["line_rejected"] and b.get("bracket_Pa") else " through the bonded runs")
               + f" (section 7){rejected}")
        L.append(f"| bond strength sigma_b (bonded soil) | **{b['bond_strength_Pa']:.4g} Pa** | Pa | {how} | "
                 f"{_ci_text(b['ci95_Pa'])} |")
        L.append(f"| numerical damping (bonded soil) | {b['numerical_damping']:g} | - | fixed (`[extension]`): a linear "
                 "bond has no viscous damping | - |")
    elif ex:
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


def _signed_pct(value, ref) -> str:
    return "-" if value is None or not ref else f"{100 * (value - ref) / abs(ref):+.1f} %"


def _confirmation_lines(res, out: Path, fig: Path) -> list[str]:
    cfg = res.cfg
    ctab = res.tables["confirmation"]
    L = ["### Confirmation against the lab", "",
         f"The optimum simulated again on {len(ctab)} new seed{'s' * (len(ctab) != 1)} ({', '.join(str(s) for s in ctab['seed'])}), "
         "with the Hertz-Mindlin soil: each response's mean over the seeds with its 95 % confidence interval "
         "(t on n - 1 df), against the lab's value with its 95 % CI and the model's 95 % prediction interval.", "",
         "| response | lab (95 % CI) | simulated mean ± sd (n) | its 95 % CI | error | model prediction (95 % PI) | "
         "lab value inside the simulated CI |", "|---|---|---|---|---|---|---|"]
    from scipy import stats

    for r, c in res.confirmation.items():
        t = cfg.targets[r]
        if c["mean"] is None:
            L.append(f"| {r} | {t.value:.2f} ({t.ci95[0]:.2f} to {t.ci95[1]:.2f}) | no run finished | - | - | "
                     f"{c['predicted']:.2f} ({c['pi_lower']:.2f} to {c['pi_upper']:.2f}) | - |")
            continue
        if c["sd"] is not None and c["n"] > 1:
            half = stats.t.ppf(0.975, c["n"] - 1) * c["sd"] / np.sqrt(c["n"])
            ci, inside = f"{c['mean'] - half:.2f} to {c['mean'] + half:.2f}", \
                "yes" if abs(c["mean"] - t.value) <= half else "**no**"
            sd = f"{c['sd']:.2f}"
        else:
            ci, inside, sd = "-", "-", "-"
        L.append(f"| {r} | {t.value:.2f} ({t.ci95[0]:.2f} to {t.ci95[1]:.2f}) | {c['mean']:.2f} ± {sd} ({c['n']}) | "
                 f"{ci} | {_signed_pct(c['mean'], t.value)} | {c['predicted']:.2f} ({c['pi_lower']:.2f} to "
                 f"{c['pi_upper']:.2f}) | {inside} |")
    p = plots.confirmation_vs_lab(res.confirmation, cfg.targets, ctab, fig / "confirmation_vs_lab.png",
                                  _bonded_beside(res))
    bonded = " Beside them, in green, the bonded soil's shear runs at the two strengths either side of sigma_b." \
        if _bonded_beside(res) else ""
    L += ["", f"The figure: the lab's value and 95 % CI (grey), the runs at the optimum and their mean, the model's "
          f"prediction.{bonded}", "", f"![confirmation against the lab]({p.relative_to(out)})", ""]
    return L


def _bonded_beside(res) -> dict:
    """The bonded soil's shear runs at the two strengths either side of sigma_b, for the confirmation's figure."""
    b, sh = chosen_strength(res), res.tables.get("extension_shear")
    if not b or sh is None or not b.get("bracket_Pa"):
        return {}
    out: dict[str, list] = {}
    for s_b in b["bracket_Pa"]:
        rows = sh[(sh["model"] == "bonded") & (sh["bond_strength_Pa"] == s_b)]
        for r in ("friction_angle_deg", "cohesion_kPa"):
            out.setdefault(r, []).append((f"bonded\n{s_b / 1e6:.3g} MPa", list(rows[r])))
    return out


NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def warning_range(texts: list[str]) -> str:
    """Warnings of one kind (``warning_kind``) as one, each number the range it takes over them."""
    kind = warning_kind(texts[0])
    nums = [NUMBER.findall(t) for t in texts]
    parts = kind.split("#")
    out = parts[0]
    for k, part in enumerate(parts[1:]):
        col = [n[k] for n in nums if len(n) > k]
        lo, hi = min(col, key=float), max(col, key=float)
        out += (lo if float(lo) == float(hi) else f"{lo} to {hi}") + part
    return out


def _warning_lines(res, stages: dict[str, str]) -> list[str]:
    """The warnings of the runs of ``stages`` (stage -> what its runs are), by kind, each number's range."""
    w = res.tables["run_warnings"]
    w = w[w["stage"].isin(list(stages))]
    if w.empty:
        return ["No warning was raised by " + ", ".join(stages.values()) + ".", ""]
    L = [f"{len(w)} warnings, from {w['run'].nunique()} of the runs of " + ", ".join(stages.values())
         + " (each number shown as its range over the runs; every warning verbatim in `run_warnings.csv`). "
         "A warning does not remove a run: it says what to check before trusting it.", "",
         "| runs | warning |", "|---|---|"]
    w = w.assign(kind=w["warning"].map(warning_kind))
    for (stage, test, _), g in w.groupby(["stage", "test", "kind"], sort=False):
        pts = list(dict.fromkeys(g["point"]))
        L.append(f"| {stages[stage]}, {test}: {', '.join(pts)} | {warning_range(list(g['warning'])).replace('|', '/')} |")
    return L + [""]


def _ridge_rows(res) -> list[tuple[str, dict]]:
    ex = res.extension or {}
    held = [w for w, k in (("base", "anchored_base"), ("ends", "anchored_ends")) if ex.get(k)]
    held = f", anchored {' and '.join(held)}" if held else ""
    rows = []
    if res.ridge and res.ridge.get("status") == "ok":
        rows.append(("Hertz-Mindlin (the paper's model)", res.ridge))
    ref = ex.get(REFERENCE_RIDGE, {})
    if ref.get("status") == "ok":
        rows.append((f"Hertz-Mindlin{held}", ref))
    rb, b = ex.get("ridge", {}), chosen_strength(res)
    if rb.get("status") == "ok" and b:
        rows.append((f"bonded, sigma_b = {b['bond_strength_Pa']:.4g} Pa{held}", rb))
    return rows


def _failure_and_gain_lines(res) -> list[str]:
    cfg = res.cfg
    L = []
    coh = res.confirmation.get("cohesion_kPa", {})
    t = cfg.targets["cohesion_kPa"]
    rows = _ridge_rows(res)
    if rows:
        field = rows[0][1]["measured_m"]
        L += ["### Verification on the ridge", "",
              f"The ridge cut by the scraper (a test the soil was not calibrated on; seed {rows[0][1]['seed']}), "
              f"against the field's {field:.4f} m after the scraper:", "",
              "| model | moulded (m) | before the scraper (m) | after (m) | error of the height after |",
              "|---|---|---|---|---|"]
        L += [f"| {n} | {r['height_moulded_m']:.3f} | {r['height_before_m']:.3f} | {r['height_after_m']:.3f} | "
              f"{_signed_pct(r['height_after_m'], field)} |" for n, r in rows]
        L += [""]
    fail = []
    if coh.get("mean") is not None:
        fail.append(f"its cohesion at the optimum is {coh['mean']:.1f} ± {coh['sd'] or 0:.1f} kPa against the lab's "
                    f"{t.value:.2f} kPa ({_signed_pct(coh['mean'], t.value)})")
    if "cohesion_kPa" in res.weak:
        f = res.fits["cohesion_kPa"]
        fail.append(f"nowhere in the region does the cohesion respond to the factors (model p = "
                    f"{f.anova.loc['Model', 'p']:.2g}, predicted R² {f.stats['pred_r2']:.3g})")
    if res.ridge and res.ridge.get("status") == "ok":
        r = res.ridge
        fail.append(f"its ridge slumps on its own from {r['height_moulded_m']:.3f} m to {r['height_before_m']:.3f} m "
                    f"before the scraper comes and keeps {r['height_after_m']:.3f} m after it, against the field's "
                    f"{r['measured_m']:.4f} m ({_signed_pct(r['height_after_m'], r['measured_m'])})")
    if fail:
        L += ["### What the model gets wrong", "",
              "The Hertz-Mindlin soil has no cohesion with a reach (its adhesion acts only while grains overlap): "
              + "; ".join(fail) + ".", ""]
    ex = res.extension or {}
    b = chosen_strength(res)
    if ex:
        L += ["### What the extension gains", ""]
        if not b:
            return L + [f"No bond strength was calibrated: {ex.get('calibration_failed', 'no calibration')}.", ""]
        sh = res.tables.get("extension_shear")
        near = ""
        if sh is not None and b.get("bracket_Pa"):
            bonded = sh[(sh["model"] == "bonded") & sh["bond_strength_Pa"].isin(b["bracket_Pa"])]
            g = bonded.groupby("bond_strength_Pa")[["cohesion_kPa", "friction_angle_deg"]].mean()
            near = (" The bonded shear runs either side of it give " + " and ".join(
                f"{row.cohesion_kPa:.1f} kPa and {row.friction_angle_deg:.1f} deg at {s:.4g} Pa" for s, row in g.iterrows())
                + f" (means of {ex['seeds'] and len(ex['seeds'])} seeds; the lab {t.value:.2f} kPa and "
                f"{cfg.targets['friction_angle_deg'].value:.2f} deg).")
        L += [f"Brittle bonds between the grains, of the strength calibrated on the lab's cohesion, sigma_b = "
              f"{b['bond_strength_Pa']:.4g} Pa ({_ci_text(b['ci95_Pa'])}; the {b['chosen_by']}, section 7)." + near]
        rb = ex.get("ridge", {})
        ref = ex.get(REFERENCE_RIDGE, {})
        if rb.get("status") == "ok" and res.ridge.get("status") == "ok":
            gain = res.ridge["relative_error_pct"] - rb["relative_error_pct"]
            split = ""
            if ref.get("status") == "ok":
                split = (f"; of the change, {res.ridge['relative_error_pct'] - ref['relative_error_pct']:+.1f} points "
                         f"are the anchoring's (the Hertz-Mindlin ridge held the same way: "
                         f"{ref['relative_error_pct']:.1f} %) and {ref['relative_error_pct'] - rb['relative_error_pct']:+.1f} "
                         "the bonds'")
            L += ["", f"On the ridge the bonded soil keeps {rb['height_after_m']:.3f} m after the scraper: an error of "
                  f"{rb['relative_error_pct']:.1f} % instead of {res.ridge['relative_error_pct']:.1f} % "
                  f"({gain:+.1f} points){split}. Each ridge is one run on one seed: its seed-to-seed scatter is not "
                  "measured."]
        elif rb:
            L += ["", f"The bonded ridge did not run to the end: {rb.get('reason', '')}."]
        L += ["", _bonded_angle_text(ex.get("repose")), ""] + ridge_report.answer_lines(ex)
    return L


def _bonded_angle_text(rep: dict | None) -> str:
    """The lead's sentence on the bonded soil's angle of repose: measured, none, or not simulated."""
    untried = "the shear test at sigma_b itself (it lies between the strengths simulated)"
    if not rep or not rep.get("runs"):
        return (f"Not simulated with the bonds: the angle of repose, and {untried}. The bonded soil's confirmation "
                "on the angles is the next run to make.")
    n = len(rep["runs"])
    if rep["measured"]:
        return (f"Poured through the funnel with the bonds ({n} run{'s' * (n > 1)}, section 7), the bonded soil's angle "
                f"of repose is {rep['repose_angle_deg_mean']:.2f}° against the lab's {rep['target_deg']:.2f}° "
                f"({rep['error_pct']:+.1f} %). Not simulated: {untried}.")
    return (f"Poured through the funnel with the bonds ({n} run{'s' * (n > 1)}, section 7), the bonded soil gives **no "
            f"angle of repose** against the lab's {rep['target_deg']:.2f}°: at this strength it does not pour, so "
            f"the calibration on the cohesion fails the repose test. Not simulated: {untried}.")


def answer_section(res, out: Path, fig: Path) -> list[str]:
    """The report's first section: the targets, the calibrated material (every parameter and sigma_b),
    its confirmation against the lab with intervals and the warnings of those runs, the model's known
    failure and the extension's measured gain."""
    cfg = res.cfg
    L = [ANSWER_HEADING, "", "### Targets (from the lab data)", "",
         "| response | value | se | 95 % CI | goal limits |", "|---|---|---|---|---|"]
    for r, t in cfg.targets.items():
        lo, hi = cfg.goals[r]
        L.append(f"| {r} | {t.value:.2f} | {t.se:.2f} | {t.ci95[0]:.2f} to {t.ci95[1]:.2f} | {lo:g} to {hi:g} |")
    L += [""]
    if res.optimum is None:
        return L + [f"The study stopped before the optimum (`stop_after = \"{cfg.stop_after}\"`): no material is "
                    "calibrated yet.", ""]
    L += _material_lines(res, out)
    if "confirmation" in res.tables:
        L += _confirmation_lines(res, out, fig)
    if getattr(res, "critical_state", None) is not None:
        L += [critical_state.answer_line(res.critical_state), ""]
    stages = {"confirmation": "the confirmation", "ridge": "the ridge",
              RIDGE_STAGE: "the extension's ridges", ridge_models.STAGE: "the ridge models"}
    if "confirmation" in res.tables or res.ridge:
        L += ["Warnings of these runs:", ""] + _warning_lines(res, {k: v for k, v in stages.items()
                                                                  if k != "ridge" or res.ridge})
    L += _failure_and_gain_lines(res)
    return L


WARNING_COLUMNS = ["stage", "point", "test", "seed", "run", "warning"]


def warning_kind(text: str) -> str:
    """A run's warning with its numbers replaced by #, so that warnings of one kind count together."""
    return re.sub(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", "#", text)


def _warnings_block(res) -> list[str]:
    """The report's count, by kind, of the warnings of every run used (each one is in run_warnings.csv)."""
    w = res.tables["run_warnings"].copy()
    L = ["## Run warnings", ""]
    if w.empty:
        return L + ["No run used by the analysis raised a warning.", ""]
    L += [f"{len(w)} warnings from {w['run'].nunique()} of the runs used, by kind (numbers shown as #; every one "
          "verbatim, with its run folder, in `run_warnings.csv`). A warning does not remove a run from the "
          "analysis: it says what to check before trusting that point.", "",
          "| warning | runs | where |", "|---|---|---|"]
    w["kind"] = w["warning"].map(warning_kind)

    def points(gs):  # the points of one stage and test, or their count when they are many
        pts = list(dict.fromkeys(gs["point"]))
        return ", ".join(f"{p} {gs['test'].iloc[0]}" for p in pts) if len(pts) <= 6 else \
            f"{len(pts)} {gs['test'].iloc[0]} runs"

    for kind, g in sorted(w.groupby("kind"), key=lambda kg: (-kg[1]["run"].nunique(), kg[0])):
        where = "; ".join(f"{st}: " + ", ".join(points(gt) for _, gt in gs.groupby("test", sort=False))
                          for st, gs in g.groupby("stage", sort=False))
        L.append(f"| {kind.replace('|', '/')} | {g['run'].nunique()} | {where} |")
    return L + [""]


def _path_and_surface(res, out, fig, tg) -> list[str]:
    from soilstudy import measured, mohr_coulomb

    cfg = res.cfg
    L = ["## 2. Path towards the targets", "",
          "Steepest descent of the squared distance to the targets (each response's error in units of its goal "
          "half-width), from the screening centre; the step with the smallest distance is the centre of the surface.",
          "", md_table(res.tables["path"].round(4)), "", f"Chosen: step {res.path_choice}.", ""]
    if "surface" not in res.tables:
        return L
    L += ["## 3. Response surfaces", "", "Factors and ranges (one path step, "
          f"{res.cfg.path_step:g} coded units of the screening, either side of the chosen step in every factor, "
          "cut at the physical limits): " + ", ".join(
              f"{f.name} [{f.low:.4g}, {f.high:.4g}]" for f in res.surface_space.factors) + ".", "",
          md_table(res.tables["surface"].round(4)), ""]
    o = res.optimum
    design = res.tables["surface"]
    for r, f in res.fits.items():
        L += [f"### {r}", "", "```", f.summary(), "```", ""]
        try:
            paper = r == "evaluation_index"
            which = "the Eq. 8 optimum" if paper else "the optimum"
            p = plots.contours(f, fig / f"contour_{r}.png", target=tg.get(r), design=design,
                               optimum=res.paper_optimum.coded if paper else o.coded, optimum_label=which[4:])
            L += [f"![contours of {r}: the runs, {which} (star), the factor not drawn held at {which}]"
                  f"({p.relative_to(out)})", ""]
        except Exception as exc:  # a figure must not lose the report
            L += [f"(contour figure failed: {exc})", ""]
    conf = res.tables.get("confirmation")
    p = plots.predicted_vs_actual({r: f for r, f in res.fits.items() if r in cfg.targets}, fig / "predicted_vs_actual.png",
                                  None if conf is None else {r: (o.predictions[r], list(conf[r])) for r in cfg.targets})
    L += ["Each model's prediction against the simulated value, for the design's runs and the confirmation's:", "",
          f"![predicted against actual]({p.relative_to(out)})", ""]
    L += ["## 4. Optimum by desirability", "", "Two-sided target goals at the measured values:", "", "```", o.summary(), "```", ""]
    goals = [desirability.Goal(r, "target", *cfg.goals[r], target=cfg.targets[r].value) for r in cfg.targets]
    try:
        p = plots.desirability_overlay(res.fits, goals, fig / "desirability_overlay.png", o.coded, design, res.weak)
        L += [f"![desirability overlay: D, each response at its lab value, the runs and the optimum]"
              f"({p.relative_to(out)})", ""]
    except Exception as exc:  # a figure must not lose the report
        L += [f"(desirability figure failed: {exc})", ""]
    L += _edge_lines(res)
    L += _weak_lines(res, res.tables["surface"])
    L += ["For comparison, the paper's larger-is-better index (its Eq. 8) maximised on the same runs:", "", "```",
          res.paper_optimum.summary(), "```", ""]
    if "confirmation" not in res.tables:
        return L
    L += ["## 5. Confirmation", "",
          "| response | simulated mean | sd | n | target | relative error | model prediction (95 % PI) |",
          "|---|---|---|---|---|---|---|"]
    for r, c in res.confirmation.items():
        mean = "-" if c["mean"] is None else f"{c['mean']:.2f}"
        sd = "-" if c["sd"] is None else f"{c['sd']:.2f}"
        L.append(f"| {r} | {mean} | {sd} | {c['n']} | {c['target']:.2f} | {_signed_pct(c['mean'], c['target'])} | "
                 f"{c['predicted']:.2f} ({c['pi_lower']:.2f} to {c['pi_upper']:.2f}) |")
    shear = measured.load_direct_shear(cfg.measured_dir / "direct_shear.csv")
    lab = mohr_coulomb.fit(shear["normal_stress_kPa"], shear["shear_stress_kPa"])
    runs = optimum_runs(res, out).get(cfg.shear_test, {})
    seeds = {f"seed {s}": mohr_coulomb.fit(rj["metrics"]["normal_stress_kPa"], rj["metrics"]["peak_shear_stress_kPa"])
             for s, rj in sorted(runs.items())}
    p = plots.envelopes(lab, seeds, fig / "envelopes.png")
    L += ["", f"Mohr-Coulomb envelopes: the lab's, each confirmation seed's peak stresses and the envelope of their "
          f"mean cohesion and friction angle ({len(seeds)} seeds; the table's means).", "",
          f"![envelopes]({p.relative_to(out)})", ""]
    if res.ridge:
        rd = res.ridge
        L += ["## 6. Verification: ridge and scraper", ""]
        if rd["status"] == "ok":
            L += [f"Moulded {rd['height_moulded_m']:.3f} m; before the scraper {rd['height_before_m']:.3f} m; after "
                  f"{rd['height_after_m']:.3f} m; measured after {rd['measured_m']:.3f} m: error "
                  f"{rd['relative_error_pct']:.1f} %."]
            nw = int((res.tables["run_warnings"]["stage"] == "ridge").sum())
            L += ["", f"The ridge run raised {nw} warning{'s' * (nw != 1)} (under Run warnings below)." if nw else
                  "The ridge run raised no warning."]
            sec = out / rd["run_dir"] / "result.section.csv"
            if sec.exists():
                p = plots.ridge_section(sec, fig / "ridge_section.png", field_m=rd["measured_m"],
                                        title="Hertz-Mindlin soil at the optimum")
                L += ["", f"![ridge]({p.relative_to(out)})", ""]
        else:
            L += [f"The ridge run failed: {rd['reason']}"]
    if res.extension:
        L += _extension_block(res, out, fig)
    return L


def _specimens_text(ex: dict) -> str:
    """On the same specimens only where the runs show it (each seed's runs share one specimen hash)."""
    seeds = ", ".join(str(s) for s in ex["seeds"])
    if ex.get("same_specimens"):
        return (f"on the same specimens (seeds {seeds}: every run of a seed starts from one prepared packing, "
                "its specimen hash in `extension_shear.csv`)")
    return (f"on the same seeds ({seeds}), not on the same specimens: the shear test prepares each run's "
            "specimen anew, so the grain counts of a seed's runs may differ (`extension_shear.csv`)")


def bonded_repose_lines(rep: dict | None) -> list[str]:
    """The bonded soil poured through the funnel at its calibrated strength, against the lab's angle."""
    if not rep:
        return []
    seeds = f"seed{'s' if len(rep['seeds']) > 1 else ''} {', '.join(str(s) for s in rep['seeds'])}"
    L = [f"The bonded soil in the funnel at sigma_b = {rep['bond_strength_Pa']:.4g} Pa (its charge bonded at rest "
         f"behind the closed outlet, then released), {seeds}: "]
    if rep["measured"]:
        sd = f" ± {rep['repose_angle_deg_sd']:.2f}" if rep["repose_angle_deg_sd"] is not None else ""
        L[0] += (f"angle of repose {rep['repose_angle_deg_mean']:.2f}{sd}° on {rep['measured']} of {len(rep['runs'])} "
                 f"runs, against the lab's {rep['target_deg']:.2f}° ({rep['error_pct']:+.1f} %).")
    else:
        where = f" on any of its {len(rep['runs'])} runs" if len(rep["runs"]) > 1 else ""
        L[0] += (f"**no angle of repose**{where}, against the lab's "
                 f"{rep['target_deg']:.2f}°: the calibration on the cohesion gives a soil that this test cannot pour.")
    table = pd.DataFrame([{"seed": r["seed"], "angle (deg)": r["repose_angle_deg"], "why none": r["reason"] or ""}
                          for r in rep["runs"]])
    return L + ["", md_table(table.astype({"angle (deg)": float}), floatfmt=".2f"), ""]


def _extension_block(res, out: Path, fig: Path) -> list[str]:
    """Section 7: the bonded soil's calibration on the cohesion and its ridge beside the Hertz-Mindlin one."""
    ex = res.extension
    L = ["", "## 7. Extension: a bonded soil", "",
         "The Hertz-Mindlin model has no cohesion with a reach (its adhesion acts only while grains overlap). "
         "The extension bonds the grains in contact with brittle bonds of strength sigma_b (`yade_scripts/bonds.py`, "
         f"numerical damping {ex['numerical_damping']:g}); its soil-soil contacts are YADE's cohesive-frictional "
         "ones, which are linear. To tell the contact law's share of the cohesion from the bonds', the shear test at "
         f"the optimum is run {_specimens_text(ex)} three ways: "
         "Hertz-Mindlin with the same damping, the linear law with bonds that hold nothing "
         f"(sigma_b = {ex['linear_baseline_Pa']:g} Pa, every bond broken by the first shear) and bonded at each "
         "strength. The least-squares line through the linear runs (at sigma_b = 0) and the bonded ones is solved "
         f"for the lab's {ex['target_cohesion_kPa']:.2f} kPa.", "",
         md_table(res.tables["extension_shear"].drop(columns=["specimen_hash"], errors="ignore").round(4)), ""]
    if ex.get("shares"):
        name = {"hertz_mindlin": "Hertz-Mindlin", "linear": "linear law, no bonds", "bonded": "bonded"}
        ref = {"hertz_mindlin": "", "linear": "the contact law (linear − Hertz-Mindlin)", "bonded": "the bonds (bonded − linear)"}

        def num(v, fmt="{:.1f}"):
            return fmt.format(v) if v is not None else "–"

        L += ["Cohesion by model, over the seeds; the share is the mean of the seed-by-seed differences:", "",
              "| model | sigma_b (Pa) | runs | c mean (kPa) | c sd (kPa) | share of | share mean (kPa) | share sd (kPa) |",
              "|---|---|---|---|---|---|---|---|"]
        L += [f"| {name[s['model']]} | {s['bond_strength_Pa']:g} | {s['n']} | {num(s['cohesion_mean_kPa'])} | "
              f"{num(s['cohesion_sd_kPa'])} | {ref[s['model']]} | {num(s['minus_reference_mean_kPa'])} | "
              f"{num(s['minus_reference_sd_kPa'])} |" for s in ex["shares"]]
        L += [""]
    if len(res.tables["extension_shear"]):
        p = plots.bond_calibration(res.tables["extension_shear"], ex.get("calibration"), ex["target_cohesion_kPa"],
                                   ex["target_cohesion_se_kPa"], fig / "bond_calibration.png")
        L += [f"![bond calibration]({p.relative_to(out)})", ""]
    if "calibration_failed" in ex:
        return L + [f"No bond strength calibrated: {ex['calibration_failed']}.", ""]
    c = ex["calibration"]
    check = "" if c.get("bracketed_strength_Pa") is None else (
        f" The check on the line's form: between the two strengths whose mean cohesions lie either side of the "
        f"lab's ({c['bracket_Pa'][0]:.4g} and {c['bracket_Pa'][1]:.4g} Pa, which bound sigma_b whatever the form "
        f"between them), the broken line through the means gives sigma_b = {c['bracketed_strength_Pa']:.4g} Pa "
        f"({100 * (c['bracketed_strength_Pa'] / c['strength_Pa'] - 1):+.0f} % from the line's)"
        + ("." if c.get("bracketed_ci95_Pa") is None else
           f", 95 % {interval_text(c['bracketed_ci95_Pa'])} (the strengths at which the broken line is not told "
           "from the lab's cohesion, by the means' pure-error se and the lab's se)."))
    lof = c.get("lack_of_fit")
    test = (" The line's lack of fit cannot be tested (it needs three strengths and replicated runs)."
            if lof is None else
            f" The line's lack of fit against the pure error of the replicated strengths: F = {lof['F']:.3g} on "
            f"({lof['df_lack_of_fit']}, {lof['df_pure_error']}) df, p = {lof['p']:.2g}"
            + (f" (below {LACK_OF_FIT_ALPHA:g}: the cohesion is not a line in sigma_b)." if
               lof["p"] < LACK_OF_FIT_ALPHA else "."))
    used = (f" The ridge is simulated with the line's sigma_b = {c['chosen_strength_Pa']:.4g} Pa, the strength used."
            if c["chosen_by"] == "line" else
            f" The ridge is simulated with the broken line's sigma_b = {c['chosen_strength_Pa']:.4g} Pa, the strength "
            "used; the line's value and its interval assume the form the test rejects.")
    ci = c.get("strength_ci95_Pa")
    interval = ("" if c["n"] <= 2 else
                " Fieller's 95 % interval is unbounded: at this scatter the line's slope is not told from zero, "
                "so the runs do not bound sigma_b (more seeds would)." if ci is None else
                f" Fieller's 95 % interval (the lab's se included): {ci[0]:.3g} to {ci[1]:.3g} Pa"
                + (" (below zero: no lower bound from the runs)." if ci[0] < 0 else "."))
    L += [f"c = {c['intercept_kPa']:.2f} kPa + {1e3 * c['slope_kPa_per_Pa']:.4f} sigma_b / kPa (R² {c['r2']:.3f}, "
          f"{c['n']} runs): the line's sigma_b = {c['strength_Pa']:.4g} Pa (delta-method se {c['strength_se_Pa']:.2g} Pa), "
          + ("inside the strengths simulated." if c["interpolated"] else
             "**outside the strengths simulated** (extrapolated: widen bond_strengths_Pa).") + interval + check
          + test + used, ""]
    L += bonded_repose_lines(ex.get("repose"))
    L += ridge_report.section_lines(ex)
    if ex.get("ridge_sections"):
        p = plots.ridge_model_sections(ex["ridge_sections"], fig / "ridge_model_sections.png", ex.get("ridge_measured_m"))
        L += [f"![the ridge models' cross-sections]({p.relative_to(out)})", ""]
    rb = ex.get("ridge")
    if not rb:
        return L
    if rb["status"] != "ok":
        return L + [f"The bonded ridge run failed: {rb['reason']}", ""]
    rows = []
    if res.ridge.get("status") == "ok":
        rows.append(("Hertz-Mindlin (the paper's model)", res.ridge))
    held = [w for w, k in (("base", "anchored_base"), ("ends", "anchored_ends")) if ex.get(k)]
    held = f", anchored {' and '.join(held)}" if held else ""
    ref = ex.get(REFERENCE_RIDGE, {})
    if ref.get("status") == "ok":
        rows.append((f"Hertz-Mindlin{held}", ref))
    rows.append((f"bonded, sigma_b = {c['chosen_strength_Pa']:.3g} Pa{held}", rb))
    L += [f"Ridge and scraper, seed {rb['seed']}" + (" for every model" if len(rows) > 1 else "") + ":", "",
          "| model | moulded (m) | before the scraper (m) | after (m) | field after (m) | error |",
          "|---|---|---|---|---|---|"]
    L += [f"| {name} | {r['height_moulded_m']:.3f} | {r['height_before_m']:.3f} | {r['height_after_m']:.3f} | "
          f"{rb['measured_m']:.3f} | {r['relative_error_pct']:.1f} % |" for name, r in rows]
    L += ["", f"Bonds: {rb['bonds_made']} made in the mould, {rb['bonds_before_scraper']} intact before the scraper, "
          f"{rb['bonds_at_end']} at the end; {rb['anchored_clumps']} aggregates anchored"
          + (f" ({rb['anchored_end_clumps']} of them at the ends)." if rb.get("anchored_end_clumps") else ".")]
    if ref and ref.get("status") != "ok":
        L += ["", f"The Hertz-Mindlin ridge held as the bonded one failed: {ref['reason']}."]
    if res.ridge.get("status") == "ok":
        gain = res.ridge["relative_error_pct"] - rb["relative_error_pct"]
        L += ["", f"Error of the remaining height: {res.ridge['relative_error_pct']:.1f} % with the Hertz-Mindlin soil, "
              f"{rb['relative_error_pct']:.1f} % bonded{held} ({gain:+.1f} points)"
              + (f"; of the change, {res.ridge['relative_error_pct'] - ref['relative_error_pct']:+.1f} points are the "
                 f"holding's (Hertz-Mindlin{held}: {ref['relative_error_pct']:.1f} %) and "
                 f"{ref['relative_error_pct'] - rb['relative_error_pct']:+.1f} the bonds'." if ref.get("status") == "ok"
                 else ".")]
    sec = out / rb["run_dir"] / "result.section.csv"
    if sec.exists():
        p = plots.ridge_section(sec, fig / "ridge_section_bonded.png", field_m=rb["measured_m"],
                                title=f"bonded soil, sigma_b = {c['chosen_strength_Pa']:.4g} Pa{held}")
        L += ["", f"![bonded ridge]({p.relative_to(out)})"]
    return L + [""]


HTML_STYLE = ("<style>body{font-family:sans-serif;max-width:80em;margin:auto;padding:0 1em;line-height:1.4}"
              "table{border-collapse:collapse;margin:0.5em 0;font-size:90%}th,td{border:1px solid #bbb;"
              "padding:0.15em 0.5em;text-align:left}th{background:#eee}img{max-width:100%}"
              "pre{background:#f6f6f6;padding:0.5em;overflow-x:auto}</style>")


def embed_images(html: str, folder: Path) -> str:
    """``html`` with every image of ``folder`` in it as a base64 data URI: one file, nothing to keep beside it."""
    import base64
    import mimetypes

    def inline(m):
        src = m.group(2)
        path = folder / src
        if src.startswith("data:") or not path.is_file():
            return m.group(0)
        mime = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        return f'{m.group(1)}data:{mime};base64,{base64.b64encode(path.read_bytes()).decode("ascii")}{m.group(3)}'

    return re.sub(r'(<img\b[^>]*?\bsrc=")([^"]+)(")', inline, html)


def _html(text: str, title: str, folder: Path) -> str:
    try:
        import markdown

        body = markdown.markdown(text, extensions=["tables", "fenced_code"])
    except ImportError:
        import html as _h

        body = f"<pre>{_h.escape(text)}</pre>"
    return (f"<!doctype html><meta charset='utf-8'><title>{title}</title>{HTML_STYLE}"
            + embed_images(body, folder))


# the line's own estimate and its uncertainty, named so in the summary that they cannot be taken for the
# strength used (``chosen_strength_Pa``)
LINE_KEYS = {"strength_Pa": "line_strength_Pa", "strength_se_Pa": "line_strength_se_Pa",
             "strength_ci95_Pa": "line_strength_ci95_Pa"}


def summary_extension(ex: dict) -> dict:
    """The extension's record as the summary writes it: the calibration's line estimate under ``LINE_KEYS``."""
    if not ex or "calibration" not in ex:
        return ex
    cal = {LINE_KEYS.get(k, k): v for k, v in ex["calibration"].items()}
    return {**ex, "calibration": cal}


def _write_study(res, out: Path, L: list[str]) -> Path:
    cfg = res.cfg
    o = res.optimum
    text = "\n".join(L) + "\n"
    (out / "report.md").write_text(text, encoding="utf-8")
    (out / "report.html").write_text(_html(text, cfg.name, out), encoding="utf-8")
    summary = {
        "study": cfg.name, "fidelity": cfg.fidelity, "at_fidelity": cfg.at_fidelity,
        "targets": {k: v.value for k, v in cfg.targets.items()},
        # the answer: the calibrated material, with the bond strength used
        "material": material(res, out),
        "significant": res.significant, "path_choice": res.path_choice,
        "optimum": o.natural if o else None, "desirability": o.D if o else None, "optimum_on_edge": on_edge(o),
        "predictions": o.predictions if o else None,
        "optimum_edge_left_open": edge_left_open(res) if o else [],
        "weak_models": res.weak,  # goals whose model predicts no better than the mean
        "paper_index_optimum": res.paper_optimum.natural if res.paper_optimum else None,
        "confirmation": res.confirmation, "ridge": res.ridge, "extension": summary_extension(res.extension),
        "shear_test": cfg.shear_test,
        "shear_bias": {"seeds": res.shear_bias["seeds"], "comparison": res.shear_bias["comparison"].to_dict("records")}
        if res.shear_bias else None,
        "convergence": res.convergence.to_dict() if getattr(res, "convergence", None) is not None else None,
        "critical_state": res.critical_state.to_dict() if getattr(res, "critical_state", None) is not None else None,
        "posterior": posterior_report.summary(getattr(res, "posterior", {})) or None,
        "missing": res.missing, "notes": res.notes, "timings_s": res.timings, "runs": res.runner_stats,
    }
    from soilstudy.jsonio import jsonable

    (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=2))
    return out / "report.md"
