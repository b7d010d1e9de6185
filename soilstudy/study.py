"""The calibration study: targets -> screening -> path -> surface -> optimum -> confirmation
-> verification -> extension, in that order. This module orders the stages and owns the runner;
each stage is a function of another module that takes what it needs and returns its result
(soilstudy.doe_route, confirmation, extension, shear_bias, convergence, ridge_models, or
sequential_route for the sequential route). The config is read in soilstudy.config, the runs are
run and stored in soilstudy.runner.

Each design point is two simulations (the funnel and the shear cell); its responses are
the repose angle and the friction angle and cohesion of the Mohr-Coulomb fit across
the vertical loads. A run is stored in ``runs/<test>-<hash>/``, the hash taken over its
complete parameter document (script version, fidelity and seed included), so that a
second start, or a start after an interruption, reruns only what is missing. A failed run
is retried once with another seed; a point that fails twice is reported missing, and the
analysis goes on without it. The seeds are drawn in the order of the stages: a stage added at
the end changes no run before it.
"""

from __future__ import annotations

import fcntl
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from soilstudy import (
    confirmation,
    convergence,
    critical_state,
    desirability,
    doe,
    doe_route,
    extension,
    measured,
    ridge_models,
    sequential_route,
    shear_bias,
)
from soilstudy.config import (  # noqa: F401 (the study's names)
    CONTACT_KEY,
    ROOT,
    STAGES,
    StudyConfig,
    load_config,
)
from soilstudy.doe_route import LIMITS, RESPONSES, carry_forward, surface_space  # noqa: F401 (the study's names)
from soilstudy.errors import SoilstudyError
from soilstudy.points import Point, Seeds  # noqa: F401 (the study's names)
from soilstudy.runner import Progress, Runner  # noqa: F401 (the study's names)

# ------------------------------------------------------------------------------------ stages

def _contact(cfg: StudyConfig, natural: dict) -> dict:
    c = {CONTACT_KEY[k]: float(v) for k, v in cfg.fixed.items()}
    c.update({CONTACT_KEY[k]: float(v) for k, v in natural.items()})
    return c


@dataclass
class StudyResult:
    cfg: StudyConfig
    folder: Path
    tables: dict = field(default_factory=dict)
    screening: dict = field(default_factory=dict)
    significant: list = field(default_factory=list)
    path_choice: int | None = None
    surface_space: doe.FactorSpace | None = None
    fits: dict = field(default_factory=dict)
    weak: list = field(default_factory=list)  # responses whose model predicts no better than the mean (rsm.weak_models)
    optimum: desirability.Optimum | None = None
    paper_optimum: desirability.Optimum | None = None
    confirmation: dict = field(default_factory=dict)
    ridge: dict = field(default_factory=dict)
    extension: dict = field(default_factory=dict)
    shear_bias: dict = field(default_factory=dict)
    convergence: object = None  # soilstudy.convergence.Convergence
    critical_state: object = None  # soilstudy.critical_state.CriticalState
    # the posterior over the surface's factors from its fitted surfaces (soilstudy.posterior), by goal set
    posterior: dict = field(default_factory=dict)
    missing: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    runner_stats: dict = field(default_factory=dict)


def run_study(cfg: StudyConfig, folder: str | Path | None = None, scheduler: str | None = None, client=None,
              log: Callable[[str], None] | None = None) -> StudyResult:
    folder = Path(folder or ROOT / "results" / cfg.name)
    folder.mkdir(parents=True, exist_ok=True)
    lock = open(folder / ".lock", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise SoilstudyError(f"another study is writing to {folder}; wait for it or choose another name") from None
    lock.write(str(os.getpid()))
    lock.flush()
    try:
        runner = Runner(cfg, folder, scheduler, client)
        try:
            return _run_sequential(cfg, folder, runner) if cfg.method == "sequential" else _run(cfg, folder, runner)
        finally:
            runner.close()
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        lock.close()


def _run(cfg: StudyConfig, folder: Path, runner: Runner) -> StudyResult:
    res = StudyResult(cfg, folder)
    next_seed = Seeds(cfg.seed)

    def stage(name):
        res.timings[name] = time.time()

    def contact_of(natural):
        return _contact(cfg, natural)

    # 2-5. the paper's route (soilstudy.doe_route): each stage returns its result, kept in ``res``
    stage("screening")
    sc = doe_route.screen(cfg, runner, next_seed, contact_of)
    res.tables["plackett_burman"], res.screening, res.significant = sc.table, sc.screens, sc.significant
    res.notes += sc.notes
    res.missing += sc.missing
    if cfg.stop_after == "screening":
        return _finish(res, runner)
    stage("path")
    pa = doe_route.path(cfg, runner, next_seed, contact_of, sc)
    res.tables["path"], res.path_choice = pa.table, pa.choice
    res.notes += pa.notes
    if cfg.stop_after == "path":
        return _finish(res, runner)
    sspace2 = doe_route.surface_space(sc.space, sc.significant, pa.centre, cfg.path_step)
    res.surface_space = sspace2
    stage("surface")
    su = doe_route.surface(cfg, runner, next_seed, contact_of, sspace2)
    res.tables["surface"], res.fits, res.optimum, res.paper_optimum = su.table, su.fits, su.optimum, su.paper_optimum
    res.weak, res.posterior = su.weak, su.posterior
    if su.goal_set is not None:
        res.tables["goal_set"] = su.goal_set
    res.notes += su.notes
    res.missing += su.missing
    to_nat = su.to_natural
    if cfg.stop_after == "surface":
        return _finish(res, runner)
    # 4-6. The optimum's runs: the confirmation, the ridge and the extension. They are started together,
    # so that no worker waits at the end of a stage: the extension's shear runs first (its bonded ridge
    # waits for their calibration), then the ridge; the confirmation's runs after the bonded ridge, beside
    # it. The seeds are drawn in the order of the stages: confirmation, ridge, extension.
    opt_contact = _contact(cfg, res.optimum.natural)
    cpoints = [Point(f"confirm{j + 1}", opt_contact, next_seed()) for j in range(cfg.confirm_seeds)]
    do_ridge = cfg.ridge and cfg.stop_after in ("ridge", "extension")
    do_ext = cfg.extension is not None and cfg.stop_after == "extension"
    ridge_seed = next_seed() if do_ridge else None
    rdoc = runner.doc("ridge", opt_contact, ridge_seed) if do_ridge else None
    ext_points = extension.shear_points(cfg.extension, opt_contact, [next_seed() for _ in range(cfg.extension.seeds)]) \
        if do_ext else []
    runner.ahead(runner.docs(ext_points, (cfg.shear_test,)) + ([rdoc] if do_ridge else []))
    bdoc = hdoc = None
    if do_ext:
        stage("extension")
        res.extension, res.tables["extension_shear"], bdoc = extension.calibrate_on_shear(
            cfg.extension, runner, ext_points, opt_contact,
            lambda: ridge_seed if ridge_seed is not None else next_seed(), cfg.targets["cohesion_kPa"])
        hdoc = None if bdoc is None else extension.start_ridges(cfg.extension, runner, opt_contact, bdoc)
    runner.ahead(runner.docs(cpoints))
    stage("confirmation")
    x_opt = np.array([[res.optimum.coded[s] for s in sspace2.symbols]])

    def predicted(r):
        pi = res.fits[r].prediction_interval(x_opt).iloc[0]
        return pi["mean"], pi["pi_lower"], pi["pi_upper"]

    res.tables["confirmation"], res.confirmation = confirmation.run(runner, cpoints, cfg.targets, predicted, RESPONSES)
    # 5. verification on the ridge
    ridge_data = measured.load_ridge(cfg.measured_dir)
    if do_ridge:
        stage("ridge")
        res.ridge = {"seed": ridge_seed, **extension.ridge_record(runner.collect(rdoc, "ridge", "optimum"),
                                                                   ridge_data["remaining_height"], extension.RIDGE_HEIGHTS)}
    # 6. the model's extension: the ridge with the bonds calibrated on the lab's cohesion
    if bdoc is not None:
        stage(extension.RIDGE_STAGE)
        extension.run_ridge(res.extension, bdoc, runner, ridge_data["remaining_height"], hdoc)
    # 7. the split ring against the periodic cell on the same contact parameters (its seeds drawn last, so
    # that adding the stage to a study changes none of its other runs)
    if cfg.shear_bias is not None:
        stage("shear bias")
        lean = shear_bias.leaning_factor(res.fits["friction_angle_deg"])
        name = {f.symbol: f.name for f in sspace2.factors}
        settings = [(label.replace(lean, name[lean]), _contact(cfg, to_nat([coded[sym] for sym in sspace2.symbols])))
                    for label, coded in shear_bias.design(res.optimum.coded, lean, cfg.shear_bias.points)]
        res.shear_bias = shear_bias.run(runner, settings,
                                        [next_seed() for _ in range(cfg.shear_bias.seeds)])
        res.tables["shear_bias"] = res.shear_bias["runs"]
        res.tables["shear_bias_comparison"] = res.shear_bias["comparison"]
    # 8. convergence: each test at the optimum with a stiffer modulus and smaller grains, on seeds of its own
    # (drawn last: adding the stage changes no other run)
    if cfg.convergence is not None:
        stage("convergence")
        res.convergence = convergence.run(runner, opt_contact, cfg.convergence,
                                          [next_seed() for _ in range(cfg.convergence.seeds)])
        res.tables["convergence_runs"] = res.convergence.runs
        res.tables["convergence"] = res.convergence.table
        res.notes += [f"convergence: {n}" for n in res.convergence.not_converged]  # not converged, or no verdict
    # 9. the bonded soil poured through the funnel at its calibrated strength: does it meet the lab's angle
    # of repose, which its calibration on the cohesion did not see? (seeds drawn last, as above)
    if bdoc is not None and cfg.extension.repose_seeds:  # a strength was calibrated
        stage(extension.REPOSE_STAGE)
        extension.run_repose(res.extension, runner, opt_contact,
                             [next_seed() for _ in range(cfg.extension.repose_seeds)], cfg.targets["repose_angle_deg"])
    # 10. the ridge that could fail: Hertz-Mindlin, the linear law and the bonded soil on the same ridge of each
    # seed, and a sweep over the bond strength (soilstudy.ridge_models; seeds drawn last, as above)
    if bdoc is not None and cfg.extension.ridge is not None:
        stage(ridge_models.STAGE)
        rm = ridge_models.run(cfg.extension.ridge, runner, opt_contact, res.extension["calibration"]["chosen_strength_Pa"],
                              extension.LINEAR_BASELINE_Pa, cfg.extension.numerical_damping, cfg.extension.anchored_base,
                              [next_seed() for _ in range(cfg.extension.ridge.seeds)], ridge_data["remaining_height"])
        res.extension.update(rm.record())
        res.tables["extension_ridges"] = rm.runs
    # 11. the cell at the optimum sheared on to its critical state, which the calibration's shear does not
    # reach (soilstudy.critical_state; seeds drawn last, as above)
    if cfg.critical_state is not None:
        stage(critical_state.STAGE)
        res.critical_state = critical_state.run(runner, opt_contact, cfg.critical_state,
                                                [next_seed() for _ in range(cfg.critical_state.seeds)])
        res.tables["critical_state"] = res.critical_state.envelopes
        res.tables["critical_state_loads"] = res.critical_state.loads
        if res.critical_state.shortfall:
            res.notes.append(f"critical state not claimed: {res.critical_state.shortfall}")
    for rec in (res.ridge, res.extension.get("ridge", {}), res.extension.get(extension.REFERENCE_RIDGE, {})):
        if rec.get("run_dir"):  # the folder can move
            rec["run_dir"] = os.path.relpath(rec["run_dir"], folder)
    return _finish(res, runner)


@dataclass
class SequentialStudy:
    cfg: StudyConfig
    folder: Path
    route: sequential_route.RouteResult
    runner_stats: dict
    tables: dict

    def summary(self) -> str:
        c = self.route.calibration
        return (f"sequential route: {c.stopped} after {c.n_runs} points; calibrated "
                + ", ".join(f"{k} = {v:.4g}" for k, v in self.route.optimum.items()))


def _run_sequential(cfg: StudyConfig, folder: Path, runner: Runner) -> SequentialStudy:
    """The sequential route (soilstudy.sequential_route) and its confirmation; no ridge or extension yet."""
    t0 = time.time()
    route = sequential_route.run(runner, cfg.space, cfg.sequential, cfg.targets, cfg.tolerance, RESPONSES,
                                 lambda natural: _contact(cfg, natural), Seeds(cfg.seed), cfg.confirm_seeds, cfg.seed)
    wall = time.time() - t0
    stats = {**runner.accounts(), "study_wall_s": wall}
    runner.save_starts()
    from soilstudy import sequential_report

    study = SequentialStudy(cfg, folder, route, stats, sequential_report.tables(route, runner.warnings))
    sequential_report.write(study)
    return study


def _finish(res: StudyResult, runner: Runner) -> StudyResult:
    t_end = time.time()
    names = list(res.timings)
    res.timings = {n: (res.timings[names[i + 1]] if i + 1 < len(names) else t_end) - res.timings[n]
                   for i, n in enumerate(names)}
    wall = sum(res.timings.values())
    res.runner_stats = {**runner.accounts(), "study_wall_s": wall, "pipeline_s": wall - runner.execute_seconds,
                        # stored runs reused for documents that differ in their last digits (runstore)
                        "reused_near": len(runner.store.near),
                        "reused_near_max_rel": max(runner.store.near.values(), default=0.0)}
    runner.save_starts()
    res.runner_stats["starts"] = runner.starts
    from soilstudy import report

    res.tables["run_warnings"] = pd.DataFrame(runner.warnings, columns=report.WARNING_COLUMNS)

    report.study_report(res)
    write_material_card(Path(res.folder), res.cfg.measured_dir)
    return res


def write_material_card(folder: Path, measured_dir: Path) -> None:
    """``material.json`` beside a study's summary: the calibrated soil as a user's YADE scene needs it
    (soilstudy.material); without YADE the card lacks the engine constants and says so."""
    from soilstudy import material

    summary = json.loads((folder / "summary.json").read_text())
    if not summary.get("material"):
        return
    try:
        card = material.card(summary, measured_dir)
    except SoilstudyError as exc:
        print(f"soilstudy: material card without engine constants: {exc}", file=sys.stderr)
        card = material.card(summary, measured_dir, constants=None)
    (folder / "material.json").write_text(json.dumps(card, indent=2))
