"""The study report: ``results/<study>/report.md``, ``report.html``, ``summary.json`` and the CSVs
behind its tables. The answer first (the targets, the material, its confirmation against the lab,
what the model gets wrong and what the extension gains), then each stage's section (``doe_report``,
``extension_report`` and the modules of the later stages), the warnings of every run and the
accounting of the runs and their time."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd

from soilstudy import (
    critical_state,
    doe_report,
    extension_report,
    joint_calibration,
    material_report,
    paths,
    plots,
    posterior_report,
    report_text,
    ridge_models,
)
from soilstudy.extension import RIDGE_STAGE


def _near_words(rs: dict) -> str:
    n = rs.get("reused_near", 0)
    if not n:
        return ""
    return (f" {n} of the reused runs were stored for settings that differ from the ones computed here in their "
            f"last digits (at most {rs['reused_near_max_rel']:.1g} relative; `soilstudy.runstore`).")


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
    L += doe_report.screening_lines(res, out, fig)
    if "path" in res.tables:
        L += doe_report.lines(res, out, fig, tg)
    if res.extension and {"path", "surface", "confirmation"} <= set(res.tables):
        L += extension_report.section_lines(res, out, fig)
    L += shear_bias_lines(res)
    L += posterior_report.lines(getattr(res, "posterior", {}), out, fig)
    L += convergence_lines(getattr(res, "convergence", None))
    L += critical_state.lines(getattr(res, "critical_state", None))
    L += joint_calibration.lines(getattr(res, "joint", None))
    L += joint_calibration.lines(getattr(res, "joint_activated", None))
    L += warnings_block(res)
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
                 f"{ci} | {report_text.signed_pct(c['mean'], t.value)} | {c['predicted']:.2f} ({c['pi_lower']:.2f} to "
                 f"{c['pi_upper']:.2f}) | {inside} |")
    p = plots.confirmation_vs_lab(res.confirmation, cfg.targets, ctab, fig / "confirmation_vs_lab.png",
                                  extension_report.bonded_beside(res))
    bonded = " Beside them, in green, the bonded soil's shear runs at the two strengths either side of sigma_b." \
        if extension_report.bonded_beside(res) else ""
    L += ["", f"The figure: the lab's value and 95 % CI (grey), the runs at the optimum and their mean, the model's "
          f"prediction.{bonded}", "", f"![confirmation against the lab]({p.relative_to(out)})", ""]
    return L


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
    L += material_report.lines(res, out)
    if "confirmation" in res.tables:
        L += _confirmation_lines(res, out, fig)
    if getattr(res, "critical_state", None) is not None:
        L += [critical_state.answer_line(res.critical_state), ""]
    if getattr(res, "joint", None) is not None:
        L += [joint_calibration.answer_line(res.joint), ""]
    if getattr(res, "joint_activated", None) is not None:
        L += [joint_calibration.answer_line(res.joint_activated), ""]
    stages = {"confirmation": "the confirmation", "ridge": "the ridge",
              RIDGE_STAGE: "the extension's ridges", ridge_models.STAGE: "the ridge models"}
    if "confirmation" in res.tables or res.ridge:
        L += ["Warnings of these runs:", ""] + _warning_lines(res, {k: v for k, v in stages.items()
                                                                  if k != "ridge" or res.ridge})
    L += extension_report.answer_lines(res)
    return L


WARNING_COLUMNS = ["stage", "point", "test", "seed", "run", "warning"]


def warning_kind(text: str) -> str:
    """A run's warning with its numbers replaced by #, so that warnings of one kind count together."""
    return re.sub(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", "#", text)


def warnings_block(res) -> list[str]:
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


def _write_study(res, out: Path, L: list[str]) -> Path:
    cfg = res.cfg
    o = res.optimum
    text = "\n".join(L) + "\n"
    (out / "report.md").write_text(text, encoding="utf-8")
    (out / "report.html").write_text(report_text.html_page(text, cfg.name, out), encoding="utf-8")
    summary = {
        "study": cfg.name, "fidelity": cfg.fidelity, "at_fidelity": cfg.at_fidelity,
        "targets": {k: v.value for k, v in cfg.targets.items()},
        # the answer: the calibrated material, with the bond strength used
        "material": material_report.material(res, out),
        "significant": res.significant, "path_choice": res.path_choice,
        "optimum": o.natural if o else None, "desirability": o.D if o else None, "optimum_on_edge": doe_report.on_edge(o),
        "predictions": o.predictions if o else None,
        "optimum_edge_left_open": doe_report.edge_left_open(res) if o else [],
        "weak_models": res.weak,  # goals whose model predicts no better than the mean
        "paper_index_optimum": res.paper_optimum.natural if res.paper_optimum else None,
        "confirmation": res.confirmation, "ridge": res.ridge, "extension": extension_report.summary_extension(res.extension),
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
