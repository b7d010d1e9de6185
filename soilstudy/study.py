"""The calibration study: targets -> screening -> path -> surface -> optimum -> confirmation
-> verification -> extension, in that order. This module orders the stages (``ROUTE``) and owns
the runner; each stage calls a function of another module that takes what it needs and returns its
result (soilstudy.doe_route, confirmation, extension, shear_bias, convergence, ridge_models,
critical_state, or sequential_route for the sequential route). The config is read in
soilstudy.config, the runs are run and stored in soilstudy.runner.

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
    joint_calibration,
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
    joint: object = None  # soilstudy.joint_calibration.JointResult
    joint_activated: object = None  # the same, bonds made under load ([joint] activated)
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


@dataclass
class _Route:
    """What the stages of a study share: its config, its runner, its seeds (drawn in the order of the
    stages) and the result they fill in; and what a stage leaves for the ones after it."""
    cfg: StudyConfig
    runner: Runner
    next_seed: Seeds
    res: StudyResult
    screened: doe_route.Screening | None = None
    path: doe_route.PathResult | None = None
    surface: doe_route.Surface | None = None
    opt_contact: dict | None = None  # the contact parameters at the optimum
    bonded: dict | None = None  # the extension's bonded shear document at its calibrated strength, if any
    ridge_data: dict | None = None  # the field's ridge (measured.load_ridge)

    def stage(self, name: str) -> None:
        self.res.timings[name] = time.time()

    def contact(self, natural: dict) -> dict:
        return _contact(self.cfg, natural)

    def seeds(self, n: int) -> list[int]:
        return [self.next_seed() for _ in range(n)]


def _screening(r: _Route) -> bool:
    r.stage("screening")
    sc = r.screened = doe_route.screen(r.cfg, r.runner, r.next_seed, r.contact)
    r.res.tables["plackett_burman"], r.res.screening, r.res.significant = sc.table, sc.screens, sc.significant
    r.res.notes += sc.notes
    r.res.missing += sc.missing
    return r.cfg.stop_after != "screening"


def _path(r: _Route) -> bool:
    r.stage("path")
    pa = r.path = doe_route.path(r.cfg, r.runner, r.next_seed, r.contact, r.screened)
    r.res.tables["path"], r.res.path_choice = pa.table, pa.choice
    r.res.notes += pa.notes
    return r.cfg.stop_after != "path"


def _surface(r: _Route) -> bool:
    res = r.res
    res.surface_space = doe_route.surface_space(r.screened.space, r.screened.significant, r.path.centre,
                                                r.cfg.path_step)
    r.stage("surface")
    su = r.surface = doe_route.surface(r.cfg, r.runner, r.next_seed, r.contact, res.surface_space)
    res.tables["surface"], res.fits, res.optimum, res.paper_optimum = su.table, su.fits, su.optimum, su.paper_optimum
    res.weak, res.posterior = su.weak, su.posterior
    if su.goal_set is not None:
        res.tables["goal_set"] = su.goal_set
    res.notes += su.notes
    res.missing += su.missing
    return r.cfg.stop_after != "surface"


def _at_the_optimum(r: _Route) -> bool:
    """4-6. The optimum's runs: the confirmation, the ridge and the extension. They are started together,
    so that no worker waits at the end of a stage: the extension's shear runs first (its bonded ridge
    waits for their calibration), then the ridge; the confirmation's runs after the bonded ridge, beside
    it. The seeds are drawn in the order of the stages: confirmation, ridge, extension."""
    cfg, runner, res = r.cfg, r.runner, r.res
    r.opt_contact = r.contact(res.optimum.natural)
    cpoints = [Point(f"confirm{j + 1}", r.opt_contact, seed) for j, seed in enumerate(r.seeds(cfg.confirm_seeds))]
    do_ridge = cfg.ridge and cfg.stop_after in ("ridge", "extension")
    do_ext = cfg.extension is not None and cfg.stop_after == "extension"
    ridge_seed = r.next_seed() if do_ridge else None
    rdoc = runner.doc("ridge", r.opt_contact, ridge_seed) if do_ridge else None
    ext_points = extension.shear_points(cfg.extension, r.opt_contact, r.seeds(cfg.extension.seeds)) if do_ext else []
    runner.ahead(runner.docs(ext_points, (cfg.shear_test,)) + ([rdoc] if do_ridge else []))
    hdoc = None
    if do_ext:
        r.stage("extension")
        res.extension, res.tables["extension_shear"], r.bonded = extension.calibrate_on_shear(
            cfg.extension, runner, ext_points, r.opt_contact,
            lambda: ridge_seed if ridge_seed is not None else r.next_seed(), cfg.targets["cohesion_kPa"])
        hdoc = None if r.bonded is None else extension.start_ridges(cfg.extension, runner, r.opt_contact, r.bonded)
    runner.ahead(runner.docs(cpoints))
    r.stage("confirmation")
    x_opt = np.array([[res.optimum.coded[s] for s in res.surface_space.symbols]])

    def predicted(resp):
        pi = res.fits[resp].prediction_interval(x_opt).iloc[0]
        return pi["mean"], pi["pi_lower"], pi["pi_upper"]

    res.tables["confirmation"], res.confirmation = confirmation.run(runner, cpoints, cfg.targets, predicted, RESPONSES)
    # 5. verification on the ridge
    r.ridge_data = measured.load_ridge(cfg.measured_dir)
    if do_ridge:
        r.stage("ridge")
        res.ridge = {"seed": ridge_seed, **extension.ridge_record(runner.collect(rdoc, "ridge", "optimum"),
                                                                   r.ridge_data["remaining_height"],
                                                                   extension.RIDGE_HEIGHTS)}
    # 6. the model's extension: the ridge with the bonds calibrated on the lab's cohesion
    if r.bonded is not None:
        r.stage(extension.RIDGE_STAGE)
        extension.run_ridge(res.extension, r.bonded, runner, r.ridge_data["remaining_height"], hdoc)
    return True


def _joint(r: _Route) -> bool:
    """6b. The extended soil's friction and bond strength calibrated together on the lab's phi and c,
    on the extension's seeds, and the calibrated soil confirmed on them and poured through the funnel
    on the first ``repose_seeds`` of them (soilstudy.joint_calibration): it draws no seeds of its own."""
    ext, seeds = r.cfg.extension, r.res.extension.get("seeds")
    if r.cfg.joint is None or not seeds or r.opt_contact is None:
        return True
    r.stage(joint_calibration.STAGE)
    jr = r.res.joint = joint_calibration.run(
        r.cfg.joint, r.runner, r.opt_contact, seeds, ext.numerical_damping, r.cfg.targets, r.cfg.shear_test,
        seeds[:ext.repose_seeds])
    r.res.extension["joint"] = jr.to_dict()
    r.res.tables["joint_runs"] = jr.runs
    if jr.confirmation is not None:
        r.res.tables["joint_confirmation"] = jr.confirmation
    if r.cfg.joint.activated is not None:  # the same calibration with bonds made under load
        ja = r.res.joint_activated = joint_calibration.run(
            r.cfg.joint.activated, r.runner, r.opt_contact, seeds, ext.numerical_damping, r.cfg.targets,
            r.cfg.shear_test, seeds[:ext.repose_seeds])
        r.res.extension["joint_activated"] = ja.to_dict()
        r.res.tables["joint_activated_runs"] = ja.runs
        if ja.confirmation is not None:
            r.res.tables["joint_activated_confirmation"] = ja.confirmation
    return True


def _shear_bias(r: _Route) -> bool:
    """7. The split ring against the periodic cell on the same contact parameters."""
    if r.cfg.shear_bias is None:
        return True
    r.stage("shear bias")
    space, fits = r.res.surface_space, r.res.fits
    lean = shear_bias.leaning_factor(fits["friction_angle_deg"])
    name = {f.symbol: f.name for f in space.factors}
    settings = [(label.replace(lean, name[lean]),
                 r.contact(r.surface.to_natural([coded[sym] for sym in space.symbols])))
                for label, coded in shear_bias.design(r.res.optimum.coded, lean, r.cfg.shear_bias.points)]
    r.res.shear_bias = shear_bias.run(r.runner, settings, r.seeds(r.cfg.shear_bias.seeds))
    r.res.tables["shear_bias"] = r.res.shear_bias["runs"]
    r.res.tables["shear_bias_comparison"] = r.res.shear_bias["comparison"]
    return True


def _convergence(r: _Route) -> bool:
    """8. Each test at the optimum with a stiffer modulus and smaller grains."""
    if r.cfg.convergence is None:
        return True
    r.stage("convergence")
    cv = r.res.convergence = convergence.run(r.runner, r.opt_contact, r.cfg.convergence,
                                             r.seeds(r.cfg.convergence.seeds))
    r.res.tables["convergence_runs"], r.res.tables["convergence"] = cv.runs, cv.table
    r.res.notes += [f"convergence: {n}" for n in cv.not_converged]  # not converged, or no verdict
    return True


def _bonded_repose(r: _Route) -> bool:
    """9. The bonded soil poured through the funnel at its calibrated strength: does it meet the lab's
    angle of repose, which its calibration on the cohesion did not see?"""
    ext = r.cfg.extension
    if r.bonded is None or not ext.repose_seeds:  # no strength was calibrated
        return True
    r.stage(extension.REPOSE_STAGE)
    extension.run_repose(r.res.extension, r.runner, r.opt_contact, r.seeds(ext.repose_seeds),
                         r.cfg.targets["repose_angle_deg"])
    return True


def _bonded_soil(r: _Route) -> tuple[dict, float, str, float | None]:
    """The bonded soil the ridge verifies, as (contact, sigma_b, what it was calibrated on, the activation
    stress of bonds made under load or None), chosen by model, not by its results: the joint calibration's
    with bonds made under load where it gave a soil (the model whose funnel can pour at all); else the joint
    calibration's with bonds made at rest (friction and sigma_b from phi and c together); else the
    extension's, sigma_b from the cohesion alone at the optimum's friction. Whether the chosen soil meets
    the lab on phi, c and the angle of repose is reported beside it (section 12), not used to choose it."""
    jr = joint_calibration.final(r.res.joint_activated, r.res.joint)
    if jr is not None:
        s = joint_calibration.soil(jr)
        return ({**r.opt_contact, "friction_soil": s["friction_soil"]}, s["bond_strength_Pa"], s["calibrated_on"],
                s["activation_Pa"])
    return r.opt_contact, r.res.extension["calibration"]["chosen_strength_Pa"], "the cohesion alone", None


def _ridge_models(r: _Route) -> bool:
    """10. The ridge that could fail: Hertz-Mindlin, the linear law and the bonded soil on the same ridge
    of each seed, and a sweep over the bond strength (soilstudy.ridge_models), for the jointly calibrated
    soil where there is one (``_bonded_soil``)."""
    ext = r.cfg.extension
    if r.bonded is None or ext.ridge is None:
        return True
    r.stage(ridge_models.STAGE)
    contact, strength, on, activation = _bonded_soil(r)
    rm = ridge_models.run(ext.ridge, r.runner, contact, strength, extension.LINEAR_BASELINE_Pa, ext.numerical_damping,
                          ext.anchored_base, r.seeds(ext.ridge.seeds), r.ridge_data["remaining_height"], on,
                          activation)
    r.res.extension.update(rm.record())
    r.res.tables["extension_ridges"] = rm.runs
    return True


def _critical_state(r: _Route) -> bool:
    """11. The cell at the optimum sheared on to its critical state, which the calibration's shear does
    not reach (soilstudy.critical_state)."""
    if r.cfg.critical_state is None:
        return True
    r.stage(critical_state.STAGE)
    cs = r.res.critical_state = critical_state.run(r.runner, r.opt_contact, r.cfg.critical_state,
                                                   r.seeds(r.cfg.critical_state.seeds))
    r.res.tables["critical_state"], r.res.tables["critical_state_loads"] = cs.envelopes, cs.loads
    if cs.shortfall:
        r.res.notes.append(f"critical state not claimed: {cs.shortfall}")
    return True


# The paper's route and what the study adds after it, in order. Each stage draws its seeds when it runs,
# so that this is also the order of the seeds: a stage added at the end changes no run before it, nor
# does one that draws none (_joint runs on the extension's seeds). A stage returns False where the study
# stops after it ([study] stop_after).
ROUTE = (_screening, _path, _surface, _at_the_optimum, _joint, _shear_bias, _convergence, _bonded_repose,
         _ridge_models, _critical_state)


def _run(cfg: StudyConfig, folder: Path, runner: Runner) -> StudyResult:
    r = _Route(cfg, runner, Seeds(cfg.seed), StudyResult(cfg, folder))
    for stage in ROUTE:
        if not stage(r):
            break
    res = r.res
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
