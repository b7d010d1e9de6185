"""The paper's route, stages 2 to 5 of the study: the Plackett-Burman screening, the steepest path
towards the targets, the response surface around the path's best step, and the desirability
optimum on it, with the posterior over the surface (soilstudy.posterior).

Each stage takes the config, the runner, the seeds and what the stage before it returned, and
returns its own result; ``soilstudy.study`` orders them. ``contact_of(natural)`` gives a design
point's contact parameters, the fixed factors filled in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from soilstudy import desirability, doe, posterior, rsm, screening
from soilstudy.errors import SoilstudyError
from soilstudy.points import Point, PointResult

RESPONSES = ("repose_angle_deg", "friction_angle_deg", "cohesion_kPa")
# physical limits a path may not cross
LIMITS = {"restitution_soil": (0.05, 0.95), "restitution_steel": (0.05, 0.95), "friction_soil": (0.0, 5.0),
          "friction_steel": (0.0, 5.0), "rolling_soil": (0.0, 1.0), "rolling_steel": (0.0, 1.0),
          "surface_energy": (0.0, 1e4)}


def frame(design: pd.DataFrame, results: list[PointResult]) -> pd.DataFrame:
    """A design table with each point's responses, what is missing, and its seed."""
    df = design.copy()
    for r in RESPONSES:
        df[r] = [pr.responses[r] for pr in results]
    df["missing"] = ["; ".join(pr.missing) for pr in results]
    df["seed"] = [pr.point.seed for pr in results]
    return df


def distance(cfg, y: dict) -> float:
    """Distance to the targets: each response's error in units of its goal half-width."""
    tot = 0.0
    for r in RESPONSES:
        lo, hi = cfg.goals[r]
        tot += ((y[r] - cfg.targets[r].value) / ((hi - lo) / 2)) ** 2
    return math.sqrt(tot)


def carry_forward(screens: dict, symbols: Sequence[str], max_factors: int) -> tuple[list[str], list[str]]:
    """The factors carried forward: those significant for any response, at most ``max_factors`` of them.

    Ranked by their smallest p-value over the responses (ties, such as p-values that underflow to
    0, by their largest share of a response's effect sum of squares); returned in design order,
    with the significant ones left out.
    """
    sig = {f for s in screens.values() for f in s.significant}

    def p_of(s, f):  # no p without residual df (Lenth's method decided): rank by share alone
        p = s.anova.loc[f, "p"] if f in s.anova.index else np.nan
        return float(p) if np.isfinite(p) else 1.0

    def rank(f):
        p = min(p_of(s, f) for s in screens.values())
        share = max(s.effects.loc[f, "contribution_pct"] for s in screens.values())
        return (p, -share)

    kept = sorted(sig, key=rank)[:max_factors]
    return ([f for f in symbols if f in kept], [f for f in symbols if f in sig and f not in kept])


def surface_space(screen: doe.FactorSpace, names: Sequence[str], centre: dict, step: float) -> doe.FactorSpace:
    """The response surface's region: one path step (``step`` coded units of the screening design)
    either side of ``centre`` in every factor carried forward, cut at the physical limits.

    The same coded width for every factor, as the screening had: the path moves a factor in
    proportion to its gradient, so the paper's rule (the neighbouring steps as the levels) would
    give a factor the path barely moves a range too narrow for any effect to show (the standard
    study's first surface spanned 0.022 J/m2 of surface energy, whose whole screening effect of
    15 deg on the repose angle would be 0.3 deg there, against a pure-error sd of 1.6 deg).
    """
    fs = []
    for n in names:
        f = screen[n]
        half = step * f.half_range
        lo, hi = LIMITS[n]
        fs.append(doe.Factor(n, f.symbol, max(centre[n] - half, lo), min(centre[n] + half, hi), f.unit, f.description))
    return doe.FactorSpace(tuple(fs))


# ------------------------------------------------------------------------------------ screening

@dataclass
class Screening:
    space: doe.FactorSpace  # the factors screened
    table: pd.DataFrame  # the Plackett-Burman design with its responses
    screens: dict  # response -> screening.ScreeningResult
    symbols: list  # the symbols carried forward, in design order
    significant: list  # their names
    notes: list = field(default_factory=list)
    missing: list = field(default_factory=list)


def screen(cfg, runner, next_seed: Callable[[], int], contact_of: Callable[[dict], dict]) -> Screening:
    sspace = cfg.space.subset(cfg.screen_factors)
    design = doe.plackett_burman(sspace, seed=cfg.seed)
    points = [Point(f"PB{int(r.std_order)}", contact_of({f.name: r[f.name] for f in sspace.factors}), next_seed())
              for _, r in design.iterrows()]
    pb = frame(design, runner.evaluate("screening", points))
    notes, missing, screens = [], [], {}
    dummies = [c for c in design.columns if c.startswith("X") and c not in sspace.symbols]
    complete = pb.dropna(subset=list(RESPONSES))
    if len(complete) < len(pb):
        missing += [f"Plackett-Burman run {int(r.std_order)}: {r.missing}" for _, r in pb.iterrows() if r.missing]
        notes.append(f"{len(pb) - len(complete)} screening run(s) missing: the design is no longer orthogonal, "
                     "so the effects come from least squares on the remaining runs")
    estimable = [s for s in sspace.symbols if complete[s].nunique() > 1]
    lost = [sspace[s].name for s in sspace.symbols if s not in estimable]
    if lost:
        notes.append(f"{', '.join(lost)}: every remaining screening run has one level, so the effect "
                     "cannot be estimated; not carried forward (fixed value used)")
    for r in RESPONSES:
        screens[r] = screening.screen(complete, r, estimable, dummies, alpha=cfg.alpha,
                                      require_orthogonal=len(complete) == len(pb))
    sig, dropped = carry_forward(screens, sspace.symbols, cfg.max_factors)
    if dropped:
        notes.append(f"significant but not carried forward (at most {cfg.max_factors} factors, the smallest "
                     f"p-values kept): {', '.join(sspace[s].name for s in dropped)}, fixed at its stated value")
    if not sig:
        best = max(estimable, key=lambda f: max(s.effects.loc[f, "contribution_pct"] for s in screens.values()))
        notes.append(f"no factor significant at alpha = {cfg.alpha}; the largest contributor {best} is carried forward")
        sig = [best]
    return Screening(sspace, pb, screens, list(sig), [sspace[s].name for s in sig], notes, missing)


# ------------------------------------------------------------------------------------ path

@dataclass
class PathResult:
    table: pd.DataFrame  # the path's steps with their responses and distance to the targets
    choice: int  # the step closest to the targets
    centre: dict  # its settings: the surface's centre
    notes: list = field(default_factory=list)


def path(cfg, runner, next_seed: Callable[[], int], contact_of: Callable[[dict], dict], sc: Screening) -> PathResult:
    """Steepest descent of the squared distance to the targets from the screening's centre."""
    sig, notes = sc.symbols, []
    grad = np.zeros(len(sig))
    for r in RESPONSES:
        s = sc.screens[r]
        lo, hi = cfg.goals[r]
        scale = ((hi - lo) / 2) ** 2
        b = np.array([s.effects.loc[f, "coefficient"] for f in sig])
        grad += (s.intercept - cfg.targets[r].value) / scale * b
    if not grad.any():
        grad[0] = 1e-9
    steps = doe.steepest_path({f: -g for f, g in zip(sig, grad, strict=True)}, sc.space, step=cfg.path_step,
                              n_steps=cfg.path_steps, limits={n: LIMITS[n] for n in sc.significant})
    if len(steps) < 2:
        notes.append("the path left the physical limits at its first step: the screening centre is used")
    ppoints = [Point(f"path{int(r.step)}", contact_of({n: r[n] for n in sc.significant}), next_seed())
               for _, r in steps.iterrows()]
    pres = frame(steps, runner.evaluate("path", ppoints))
    pres["distance"] = [(distance(cfg, row) if row[list(RESPONSES)].notna().all() else np.nan)
                        for _, row in pres.iterrows()]
    if pres["distance"].notna().any():
        choice = int(pres["distance"].idxmin())
    else:
        choice = 0
        notes.append("every path point failed; the surface is centred on the screening centre")
    return PathResult(pres, choice, {n: float(pres.loc[choice, n]) for n in sc.significant}, notes)


# ------------------------------------------------------------------------------------ surface

@dataclass
class Surface:
    space: doe.FactorSpace  # the surface's region
    table: pd.DataFrame
    fits: dict  # response -> rsm.RSMFit (the paper's evaluation index among them)
    optimum: desirability.Optimum
    paper_optimum: desirability.Optimum
    weak: list  # responses whose model predicts no better than the mean
    goal_set: pd.DataFrame | None  # the settings the goals of the other models cannot tell apart
    posterior: dict  # label -> posterior.Posterior
    notes: list = field(default_factory=list)
    missing: list = field(default_factory=list)

    def to_natural(self, coded: Sequence[float]) -> dict:
        return {f.name: float(f.to_natural(v)) for f, v in zip(self.space.factors, coded, strict=True)}


def design_for(space: doe.FactorSpace, centre_points: int, seed: int) -> pd.DataFrame:
    """A Box-Behnken for three factors or more, a faced central composite for two, three levels for one."""
    fs = space.factors
    if len(fs) >= 3:
        return doe.box_behnken(space, center=centre_points, seed=seed)
    if len(fs) == 2:
        return doe.central_composite(space, center=(centre_points, 0), face="faced", seed=seed)
    levels = [-1.0, 0.0, 1.0] + [0.0] * (centre_points - 1)
    coded = pd.DataFrame({fs[0].symbol: levels})
    design = pd.concat([coded, space.natural(coded)], axis=1)
    design.insert(0, "std_order", range(1, len(design) + 1))
    return design


def surface(cfg, runner, next_seed: Callable[[], int], contact_of: Callable[[dict], dict], space: doe.FactorSpace) \
        -> Surface:
    """The surface's runs over ``space``, their second-order fits, the desirability optimum, the goal set,
    the posterior over the box, and the paper's evaluation index for comparison."""
    notes, missing, fits = [], [], {}
    sdesign = design_for(space, cfg.centre_points, cfg.seed)
    spoints = [Point(f"RS{i + 1}", contact_of({n: r[n] for n in space.names}), next_seed())
               for i, (_, r) in enumerate(sdesign.iterrows())]
    sres = frame(sdesign, runner.evaluate("surface", spoints))
    scomplete = sres.dropna(subset=list(RESPONSES))
    if len(scomplete) < len(sres):
        missing += [f"surface run {i + 1}: {r.missing}" for i, (_, r) in enumerate(sres.iterrows()) if r.missing]
    for r in RESPONSES:
        try:
            fits[r] = rsm.fit(scomplete, r, space, order="quadratic")
        except SoilstudyError as exc:
            notes.append(f"{r}: no quadratic model ({exc}); a linear one is used")
            fits[r] = rsm.fit(scomplete, r, space, order="linear")
    goals = [desirability.Goal(r, "target", *cfg.goals[r], target=cfg.targets[r].value) for r in RESPONSES]

    def to_nat(x):
        return {f.name: float(f.to_natural(v)) for f, v in zip(space.factors, x, strict=True)}

    models = {r: f.predict_coded for r, f in fits.items()}
    optimum = desirability.optimize_desirability(models, goals, space.symbols, to_nat, region=cfg.region, seed=cfg.seed)
    # the settings that the goals of the models that predict (the others' d rests on scatter) cannot tell apart
    weak = rsm.weak_models(fits, RESPONSES)
    gs = None
    if weak and len(weak) < len(RESPONSES):
        gs = desirability.goal_set(models, [g for g in goals if g.response not in weak], space.symbols, to_nat,
                                   region=cfg.region, seed=cfg.seed)
    post = surface_posterior(cfg, fits, weak, space)
    # the paper's larger-is-better index, for comparison
    idx = desirability.paper_index(scomplete, RESPONSES)
    idx_fit = rsm.fit(scomplete.assign(evaluation_index=idx.to_numpy()), "evaluation_index", space, order="quadratic")
    fits["evaluation_index"] = idx_fit
    paper_optimum = desirability.optimize_desirability(
        {"evaluation_index": idx_fit.predict_coded}, [desirability.Goal("evaluation_index", "maximize", 0, 1)],
        space.symbols, to_nat, region=cfg.region, seed=cfg.seed)
    return Surface(space, sres, fits, optimum, paper_optimum, weak, gs, post, notes, missing)


def surface_posterior(cfg, fits: dict, weak: Sequence[str], space: doe.FactorSpace) -> dict:
    """The posterior over the surface's box from its fits and the lab's targets (no new runs): with every
    target, and without the weak models' targets (their surfaces do not predict)."""
    bounds = {f.name: (f.low, f.high) for f in space.factors}
    pgoals = posterior.goals(cfg.targets, cfg.tolerance, RESPONSES)
    out = {}
    for key, use in (("Every target", list(RESPONSES)),
                     ("Without the weak models' targets", [r for r in RESPONSES if r not in weak])):
        if use and (key == "Every target" or len(use) < len(RESPONSES)):
            sur = posterior.SurfaceSurrogate({r: fits[r] for r in use})
            out[key] = posterior.of(sur, [g for g in pgoals if g.response in use], bounds, seed=cfg.seed)
    return out
