"""Markdown reports. ``paper_report`` writes the reproduction and audit of the paper."""

from __future__ import annotations

import json
import re
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd

from soilstudy import plots
from soilstudy.desirability import GOAL_SET_D, GOAL_SET_N
from soilstudy.extension import LACK_OF_FIT_ALPHA, REFERENCE_RIDGE, interval_text
from soilstudy.paper import RESPONSE_LABEL, RESPONSES, PaperAnalysis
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


def _shown(path: Path) -> str:
    """A path as a reader of the report can use it: relative to the working folder when inside it."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def md_table(df: pd.DataFrame, floatfmt: str = ".4g") -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join([df.index.name or ""] + cols) + " |",
             "|" + "---|" * (len(cols) + 1)]
    for idx, row in df.iterrows():
        cells = []
        for v in row:
            if isinstance(v, float | np.floating):
                cells.append("" if not np.isfinite(v) else format(v, floatfmt))
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join([str(idx)] + cells) + " |")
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
    for r, s in a.screening.items():
        paths[f"pareto_{r}"] = plots.pareto(s, fig / f"pareto_{r}.png")
    tg = {k: v.value for k, v in a.targets.items()}
    for r, f in a.bbd_fits.items():
        paths[f"contour_{r}"] = plots.contours(f, fig / f"contour_{r}.png", target=tg.get(r))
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
              md_table(s.effects.round(4)), "",
              f"Lenth over all 11 columns: PSE {s.lenth.pse:.3f}, ME {s.lenth.margin_of_error:.3f}, "
              f"SME {s.lenth.simultaneous_margin_of_error:.3f}.", "",
              f"![Pareto chart]({paths[f'pareto_{r}'].relative_to(out)})", ""]
    L += ["## Box-Behnken response surfaces (Table 9 and the equation from Table 8)", ""]
    for r, f in a.bbd_fits.items():
        L += [f"### {RESPONSE_LABEL[r]}", "", "```", f.summary(), "```", "",
              f"![contours]({paths[f'contour_{r}'].relative_to(out)})", ""]
    opt = a.extra.get("target_optimum")
    if opt:
        L += ["## Target desirability on the paper's own surfaces", "",
              "Goals: each response at its measured value, limits the range observed over Table 8.", "",
              "| | " + " | ".join(opt["optimum"]) + " | D |", "|---|" + "---|" * (len(opt["optimum"]) + 1),
              "| optimum | " + " | ".join(f"{v:.4f}" for v in opt["optimum"].values()) + f" | {opt['desirability']:.4f} |",
              "", "| response | predicted | target | d |", "|---|---|---|---|"]
        for r in RESPONSES:
            L.append(f"| {RESPONSE_LABEL[r]} | {opt['predictions'][r]:.3f} | {tg[r]:.2f} | {opt['d'][r]:.4f} |")
    text = "\n".join(L) + "\n"
    (out / "report.md").write_text(text, encoding="utf-8")
    (out / "audit.json").write_text(json.dumps([asdict(i) for i in a.items], indent=2, default=str),
                                    encoding="utf-8")
    return out / "report.md"


def _anova_block(anova) -> list[str]:
    return ["```", format_anova(anova), "```"]


def study_report(res) -> Path:
    """Write results/<study>/report.md, report.html, summary.json and the CSVs behind every table."""

    cfg, out = res.cfg, Path(res.folder)
    fig = out / "figures"
    fig.mkdir(parents=True, exist_ok=True)
    for name, table in res.tables.items():
        table.to_csv(out / f"{name}.csv", index=False)
    tg = {k: v.value for k, v in cfg.targets.items()}
    L = [f"# Calibration study `{cfg.name}` ({cfg.fidelity} fidelity)", "",
         f"Config `{cfg.path.name}`, measured data `{_shown(cfg.measured_dir)}`. Simulations: {res.runner_stats['executed']} run, "
         f"{res.runner_stats['reused']} reused from earlier starts; YADE time {res.runner_stats['yade_wall_s'] / 60:.1f} min, "
         f"study wall time {res.runner_stats['study_wall_s'] / 60:.1f} min." + _near_words(res.runner_stats), "",
         "## Targets (from the lab data)", "", "| response | value | se | 95 % CI | goal limits |", "|---|---|---|---|---|"]
    for r, t in cfg.targets.items():
        lo, hi = cfg.goals[r]
        L.append(f"| {r} | {t.value:.2f} | {t.se:.2f} | {t.ci95[0]:.2f} to {t.ci95[1]:.2f} | {lo:g} to {hi:g} |")
    if res.missing or res.notes:
        L += ["", "## Missing points and notes", ""] + [f"- missing: {m}" for m in res.missing] + \
             [f"- {n}" for n in res.notes]
    L += ["", "## 1. Plackett-Burman screening", "", md_table(res.tables["plackett_burman"].round(4)), ""]
    for r, s in res.screening.items():
        p = plots.pareto(s, fig / f"pareto_{r}.png")
        L += [f"### {r}", ""] + _anova_block(s.anova) + ["", f"![Pareto]({p.relative_to(out)})", ""]
    L += [f"Carried forward (p < {cfg.alpha} for any response, at most {cfg.max_factors}, the smallest p first): "
          f"**{', '.join(res.significant)}**; the others fixed at "
          + ", ".join(f"{k} = {v:g}" for k, v in cfg.fixed.items() if k not in res.significant) + ".", ""]
    if "path" in res.tables:
        L += _path_and_surface(res, out, fig, tg)
    L += _warnings_block(res)
    rs = res.runner_stats
    sr = rs.get("stage_runs", {})
    L += ["", "## Time", "", "YADE time: the process time of the runs each stage used, whichever start of the study "
          "ran them; wall time: this start's. The runs at the optimum (the extension's, the ridge's, the "
          "confirmation's) are started together, so that no worker waits at the end of a stage: from the extension "
          "on, a stage's wall time is how long the pipeline waited for its last run, not what the stage cost.", "",
          "| stage | runs | YADE time (min) | wall time, this start (min) |", "|---|---|---|---|"] + \
         [f"| {k} | {sr.get(k, {}).get('runs', 0)} | {sr.get(k, {}).get('yade_s', 0.0) / 60:.1f} | {v / 60:.1f} |"
          for k, v in res.timings.items()]
    starts = rs.get("starts", [])
    if len(starts) > 1:
        L += ["", f"The study was started {len(starts)} times in this folder (each start reuses the runs finished "
              f"before it): {sum(s['wall_s'] for s in starts) / 60:.1f} min of wall time and "
              f"{sum(s['yade_s'] for s in starts) / 60:.1f} min of YADE time over all starts, "
              f"{sum(s['executed'] for s in starts)} runs executed (interrupted runs are not counted).", "",
              "| start | wall time (min) | runs executed | YADE time (min) |", "|---|---|---|---|"] + \
             [f"| {s['started']} | {s['wall_s'] / 60:.1f} | {s['executed']} | {s['yade_s'] / 60:.1f} |" for s in starts]
    if rs.get("parallel_speedup"):
        L += ["", f"Simulations were in flight for {rs['simulating_wall_s'] / 60:.1f} min of wall time and used "
              f"{rs['yade_wall_s'] / 60:.1f} min of YADE process time (speed-up {rs['parallel_speedup']:.2f} with "
              f"{res.cfg.workers} workers); the pipeline's own work (designs, cache, analysis, figures, report) took "
              f"{rs['pipeline_s']:.1f} s, {100 * rs['pipeline_s'] / max(rs['yade_wall_s'], 1e-9):.1f} % of the YADE time."]
    return _write_study(res, out, L)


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
    for r, f in res.fits.items():
        L += [f"### {r}", "", "```", f.summary(), "```", ""]
        try:
            p = plots.contours(f, fig / f"contour_{r}.png", target=tg.get(r))
            L += [f"![contours]({p.relative_to(out)})", ""]
        except Exception as exc:  # a figure must not lose the report
            L += [f"(contour figure failed: {exc})", ""]
    o = res.optimum
    L += ["## 4. Optimum by desirability", "", "Two-sided target goals at the measured values:", "", "```", o.summary(), "```", ""]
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
        err = "-" if c["relative_error_pct"] is None else f"{c['relative_error_pct']:.1f} %"
        L.append(f"| {r} | {mean} | {sd} | {c['n']} | {c['target']:.2f} | {err} | {c['predicted']:.2f} "
                 f"({c['pi_lower']:.2f} to {c['pi_upper']:.2f}) |")
    shear = measured.load_direct_shear(cfg.measured_dir / "direct_shear.csv")
    fits = {"measured": mohr_coulomb.fit(shear["normal_stress_kPa"], shear["shear_stress_kPa"])}
    ctab = res.tables["confirmation"]
    conf_runs = sorted((out / "runs").glob("shear-*"))
    for d in conf_runs[-cfg.confirm_seeds:]:
        try:
            rj = json.loads((d / "result.json").read_text())
            if rj["status"] == "ok" and rj["params"]["seed"] in set(ctab["seed"]):
                fits[f"simulated (seed {rj['params']['seed']})"] = mohr_coulomb.fit(
                    rj["metrics"]["normal_stress_kPa"], rj["metrics"]["peak_shear_stress_kPa"])
        except (OSError, KeyError, ValueError):
            continue
    p = plots.envelopes(fits, fig / "envelopes.png")
    L += ["", f"![envelopes]({p.relative_to(out)})", ""]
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
                p = plots.ridge_section(sec, fig / "ridge_section.png")
                L += ["", f"![ridge]({p.relative_to(out)})"]
        else:
            L += [f"The ridge run failed: {rd['reason']}"]
    if res.extension:
        L += _extension_block(res, out, fig)
    return L


def _extension_block(res, out: Path, fig: Path) -> list[str]:
    """Section 7: the bonded soil's calibration on the cohesion and its ridge beside the Hertz-Mindlin one."""
    ex = res.extension
    L = ["", "## 7. Extension: a bonded soil", "",
         "The Hertz-Mindlin model has no cohesion with a reach (its adhesion acts only while grains overlap). "
         "The extension bonds the grains in contact with brittle bonds of strength sigma_b (`yade_scripts/bonds.py`, "
         f"numerical damping {ex['numerical_damping']:g}); its soil-soil contacts are YADE's cohesive-frictional "
         "ones, which are linear. To tell the contact law's share of the cohesion from the bonds', the shear test at "
         f"the optimum is run on the same specimens (seeds {', '.join(str(s) for s in ex['seeds'])}) three ways: "
         "Hertz-Mindlin with the same damping, the linear law with bonds that hold nothing "
         f"(sigma_b = {ex['linear_baseline_Pa']:g} Pa, every bond broken by the first shear) and bonded at each "
         "strength. The least-squares line through the linear runs (at sigma_b = 0) and the bonded ones is solved "
         f"for the lab's {ex['target_cohesion_kPa']:.2f} kPa.", "",
         md_table(res.tables["extension_shear"].round(4)), ""]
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
    used = (f" **The ridge is simulated with the line's sigma_b = {c['chosen_strength_Pa']:.4g} Pa.**"
            if c["chosen_by"] == "line" else
            f" **The ridge is simulated with the broken line's sigma_b = {c['chosen_strength_Pa']:.4g} Pa**; the "
            "line's value and its interval assume the form the test rejects.")
    ci = c.get("strength_ci95_Pa")
    interval = ("" if c["n"] <= 2 else
                " Fieller's 95 % interval is unbounded: at this scatter the line's slope is not told from zero, "
                "so the runs do not bound sigma_b (more seeds would)." if ci is None else
                f" Fieller's 95 % interval (the lab's se included): {ci[0]:.3g} to {ci[1]:.3g} Pa"
                + (" (below zero: no lower bound from the runs)." if ci[0] < 0 else "."))
    L += [f"c = {c['intercept_kPa']:.2f} kPa + {1e3 * c['slope_kPa_per_Pa']:.4f} sigma_b / kPa (R² {c['r2']:.3f}, "
          f"{c['n']} runs): **sigma_b = {c['strength_Pa']:.4g} Pa** (delta-method se {c['strength_se_Pa']:.2g} Pa), "
          + ("inside the strengths simulated." if c["interpolated"] else
             "**outside the strengths simulated** (extrapolated: widen bond_strengths_Pa).") + interval + check
          + test + used, ""]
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
        p = plots.ridge_section(sec, fig / "ridge_section_bonded.png")
        L += ["", f"![bonded ridge]({p.relative_to(out)})"]
    return L + [""]


def _write_study(res, out: Path, L: list[str]) -> Path:
    cfg = res.cfg
    o = res.optimum
    text = "\n".join(L) + "\n"
    (out / "report.md").write_text(text, encoding="utf-8")
    try:
        import markdown

        html = markdown.markdown(text, extensions=["tables", "fenced_code"])
    except ImportError:
        import html as _h

        html = f"<pre>{_h.escape(text)}</pre>"
    (out / "report.html").write_text(f"<!doctype html><meta charset='utf-8'><title>{cfg.name}</title>{html}",
                                     encoding="utf-8")
    summary = {
        "study": cfg.name, "fidelity": cfg.fidelity,
        "targets": {k: v.value for k, v in cfg.targets.items()},
        "significant": res.significant, "path_choice": res.path_choice,
        "optimum": o.natural if o else None, "desirability": o.D if o else None, "optimum_on_edge": on_edge(o),
        "predictions": o.predictions if o else None,
        "optimum_edge_left_open": edge_left_open(res) if o else [],
        "weak_models": res.weak,  # goals whose model predicts no better than the mean
        "paper_index_optimum": res.paper_optimum.natural if res.paper_optimum else None,
        "confirmation": res.confirmation, "ridge": res.ridge, "extension": res.extension,
        "missing": res.missing, "notes": res.notes, "timings_s": res.timings, "runs": res.runner_stats,
    }
    from soilstudy.jsonio import jsonable

    (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=2))
    return out / "report.md"
