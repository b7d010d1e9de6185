"""The sequential route's report: the answer first (the calibrated material, its confirmation against
the lab, what the route cost), then the posterior, the runs in the order the route chose them, the
warnings, and the time."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from soilstudy import posterior_report, report, report_text
from soilstudy.jsonio import jsonable


def summary(study) -> dict:
    """summary.json of a sequential study (``study.SequentialStudy``)."""
    cfg, route, rs = study.cfg, study.route, study.runner_stats
    cal = route.calibration
    errors = {r: c["relative_error_pct"] for r, c in route.confirmation.items()}
    return {"study": cfg.name, "fidelity": cfg.fidelity, "route": "sequential", "shear_test": cfg.shear_test,
            "targets": {k: v.value for k, v in cfg.targets.items()}, "tolerance": cfg.tolerance,
            "optimum": route.optimum, "contact": route.contact, "confirmation": route.confirmation,
            "errors_pct": errors, "stopped": cal.stopped, "history": cal.history, "noise_sd": cal.noise_sd,
            "posterior": posterior_report.summary({"Every target": cal.posterior}),
            "posterior_sd": cal.posterior.posterior_sd,
            "runs": {**rs, "calibration_runs": cal.n_runs, "yade_h": rs["used_yade_s"] / 3600}}


def write(study) -> Path:
    cfg, route, out = study.cfg, study.route, Path(study.folder)
    cal, post = route.calibration, route.calibration.posterior
    fig = out / "figures"
    fig.mkdir(parents=True, exist_ok=True)
    for name, table in study.tables.items():
        table.to_csv(out / f"{name}.csv", index=False)
    rs = study.runner_stats
    L = [f"# Calibration study `{cfg.name}` ({cfg.fidelity} fidelity), sequential route", "",
         f"Config `{cfg.path.name}`. The answer first; then what the targets identify, every run in the order the "
         "route chose it, the warnings, and the time.", "",
         "## The calibrated material and its confirmation against the lab", "",
         f"The route {'met every tolerance' if cal.stopped == 'tolerance' else 'reached its budget'} after "
         f"{cal.n_runs} design points ({len(cal.history)} fits of the surrogate); with the confirmation's "
         f"{len(route.confirmation_table)}, the study used {rs['executed'] + rs['reused']} simulations and "
         f"{rs['used_yade_s'] / 3600:.2f} h of YADE time.", "",
         "| factor | calibrated (posterior median) | 95 % credible | identified by the targets |", "|---|---|---|---|"]
    for n in post.names:
        lo, hi = post.credible[n]
        L.append(f"| {n} | {route.optimum[n]:.4g} | {lo:.4g} to {hi:.4g} | "
                 f"{'yes' if post.identified[n] else 'no'} (sd ratio {post.sd_ratio[n]:.2f}) |")
    fixed = {k: v for k, v in cfg.fixed.items() if k not in route.optimum}
    L += ["", "Fixed: " + ", ".join(f"{k} = {v:g}" for k, v in fixed.items()) + ".", "",
          "| target | lab | confirmation mean ± sd (n) | error | predicted for a new run (95 %) |", "|---|---|---|---|---|"]
    for r, c in route.confirmation.items():
        sim = "missing" if c["mean"] is None else f"{c['mean']:.4g}" + (f" ± {c['sd']:.2g}" if c["sd"] else "")
        err = "-" if c["relative_error_pct"] is None else f"{c['relative_error_pct']:.1f} %"
        L.append(f"| {r} | {c['target']:.4g} | {sim} ({c['n']}) | {err} | {c['predicted']:.4g} "
                 f"({c['pi_lower']:.4g} to {c['pi_upper']:.4g}) |")
    L += [""] + posterior_report.lines({"Every target": post}, out, fig, section="1",
                                            how=posterior_report.PROCESSES)
    L += ["## 2. The runs, in the order the route chose them", "",
          "Iteration 0 is the start (a Sobol' sample and replicates at the box's centre); each later iteration is "
          "one batch, chosen among the posterior's particles where the surrogate was least sure. The seed "
          "scatter the surrogate took (sd, from the replicates): " + "; ".join(
              f"{r} {v:.3g}" for r, v in cal.noise_sd.items()) + ".", "",
          report_text.md_table(cal.runs.round(4)), "",
          "| iteration | runs so far | worst end of the predicted 95 %, in tolerances |", "|---|---|---|"]
    L += [f"| {h['iteration']} | {h['runs']} | {h['worst_miss']:.2f} |" for h in cal.history]
    L += [""] + report.warnings_block(study)
    L += ["## Runs and time", "", f"Simulations: {rs['executed']} run, {rs['reused']} reused from earlier starts; "
          f"YADE time {rs['used_yade_s'] / 60:.1f} min (the CPU time of every run used), study wall time "
          f"{rs['study_wall_s'] / 60:.1f} min.", ""]
    text = "\n".join(L) + "\n"
    (out / "report.md").write_text(text, encoding="utf-8")
    (out / "report.html").write_text(report_text.html_page(text, cfg.name, out), encoding="utf-8")
    (out / "summary.json").write_text(json.dumps(jsonable(summary(study)), indent=2))
    return out / "report.md"


def tables(route, warnings: list[dict]) -> dict[str, pd.DataFrame]:
    return {"sequential_runs": route.calibration.runs, "confirmation": route.confirmation_table,
            "posterior_samples": route.calibration.posterior.samples,
            "run_warnings": pd.DataFrame(warnings, columns=report.WARNING_COLUMNS)}
