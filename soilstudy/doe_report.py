"""Sections 1 to 6 of the study report: the screening, the path, the response surfaces, the optimum
by desirability and, at it, the confirmation and the ridge."""

from __future__ import annotations

import numpy as np
import pandas as pd

from soilstudy import confirmation, desirability, plots, report_text
from soilstudy.desirability import GOAL_SET_D, GOAL_SET_N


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


def edge_lines(res) -> list[str]:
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


def weak_lines(res, table: pd.DataFrame) -> list[str]:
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


def screening_lines(res, out, fig) -> list[str]:
    """Section 1: the Plackett-Burman design, each response's ANOVA and Pareto chart, the factors carried."""
    L: list[str] = []
    cfg = res.cfg
    names = {f.symbol: f.name for f in cfg.space.factors}
    L += ["## 1. Plackett-Burman screening", "", report_text.md_table(res.tables["plackett_burman"].round(4)), ""]
    for r, s in res.screening.items():
        p = plots.pareto(s, fig / f"pareto_{r}.png", labels={k: f"{k} {v}" for k, v in names.items()})
        L += [f"### {r}", ""] + report_text.anova_block(s.anova, names) + ["", f"![Pareto chart of {r}]({p.relative_to(out)})", ""]
    L += [f"Carried forward (p < {cfg.alpha} for any response, at most {cfg.max_factors}, the smallest p first): "
          f"**{', '.join(res.significant)}**; the others fixed at "
          + ", ".join(f"{k} = {v:g}" for k, v in cfg.fixed.items() if k not in res.significant) + ".", ""]
    return L


def lines(res, out, fig, tg) -> list[str]:
    from soilstudy import measured, mohr_coulomb

    cfg = res.cfg
    L = ["## 2. Path towards the targets", "",
          "Steepest descent of the squared distance to the targets (each response's error in units of its goal "
          "half-width), from the screening centre; the step with the smallest distance is the centre of the surface.",
          "", report_text.md_table(res.tables["path"].round(4)), "", f"Chosen: step {res.path_choice}.", ""]
    if "surface" not in res.tables:
        return L
    L += ["## 3. Response surfaces", "", "Factors and ranges (one path step, "
          f"{res.cfg.path_step:g} coded units of the screening, either side of the chosen step in every factor, "
          "cut at the physical limits): " + ", ".join(
              f"{f.name} [{f.low:.4g}, {f.high:.4g}]" for f in res.surface_space.factors) + ".", "",
          report_text.md_table(res.tables["surface"].round(4)), ""]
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
    L += edge_lines(res)
    L += weak_lines(res, res.tables["surface"])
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
        L.append(f"| {r} | {mean} | {sd} | {c['n']} | {c['target']:.2f} | {report_text.signed_pct(c['mean'], c['target'])} | "
                 f"{c['predicted']:.2f} ({c['pi_lower']:.2f} to {c['pi_upper']:.2f}) |")
    shear = measured.load_direct_shear(cfg.measured_dir / "direct_shear.csv")
    lab = mohr_coulomb.fit(shear["normal_stress_kPa"], shear["shear_stress_kPa"])
    runs = confirmation.optimum_runs(res, out).get(cfg.shear_test, {})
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
    return L
