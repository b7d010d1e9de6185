"""The extended soil calibrated on the friction angle and the cohesion together.

The extension calibrates sigma_b on the lab's cohesion alone, at the soil friction of the
Hertz-Mindlin optimum: under the linear law with bonds that friction gives another friction angle.
This stage varies the soil friction and sigma_b together over a factorial design, on the
extension's seeds (a seed is one prepared specimen, bonded at each strength), calibrates both on
the lab's friction angle and cohesion with the specimen as a random effect (``soilstudy.joint``),
and runs the calibrated soil on the same seeds: a confirmation that fails where the linear
surfaces mislead. The design's column at the optimum's friction is the extension's own runs where
the strengths are the same (the same documents, so the runs are reused).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats

from soilstudy import extension, joint, report_text
from soilstudy.errors import AnalysisError, ConfigError
from soilstudy.points import Point

STAGE = "joint calibration"
RESPONSES = ("friction_angle_deg", "cohesion_kPa")
CODED = {"friction_soil": "x_friction", "bond_strength_Pa": "x_strength"}  # each factor's coded column
KEYS = {"friction_scales", "bond_strengths_Pa"}
ACTIVATED_KEYS = KEYS | {"stress_Pa"}


@dataclass(frozen=True)
class JointConfig:
    friction_scales: tuple[float, ...]  # multiples of the optimum's soil friction
    bond_strengths_Pa: tuple[float, ...]
    # bonds made under load (yade_scripts/activated_bonds.py): every contact bonds once pressed by this
    # stress times r_min^2; None: bonds made at rest
    activation_Pa: float | None = None
    activated: JointConfig | None = None  # the same calibration with bonds made under load, after this one
    # the pours' limit of simulated time (control.max_sim_time_s), None: the study's. Bonds made under load
    # slow the hopper's discharge: seed 40's standard charge took 4.8 s to run out and was still creeping at 5 s
    pour_max_sim_time_s: float | None = None


def _levels(table: dict, where: str, keys) -> None:
    for k in sorted(keys):
        v = table[k]
        if not isinstance(v, list) or len(v) < 2 or not all(isinstance(x, int | float) and not isinstance(x, bool)
                                                            and x > 0 for x in v) or sorted(set(v)) != list(v):
            raise ConfigError(f"{where}: [joint] {k} must list at least two positive values, ascending, "
                              f"none twice (got {v!r})")


def parse(table, where: str) -> JointConfig:
    """``[joint]``: ``friction_scales`` and ``bond_strengths_Pa``, and optionally ``activated = { stress_Pa,
    friction_scales, bond_strengths_Pa }`` (the calibration again with bonds made under load); a
    ConfigError names the key to fix."""
    if not isinstance(table, dict) or not KEYS <= set(table) <= KEYS | {"activated"}:
        raise ConfigError(f"{where}: [joint] must be a table of {', '.join(sorted(KEYS))} and, optional, "
                          f"activated, and nothing else (got {table!r})")
    _levels(table, where, KEYS)
    act = table.get("activated")
    activated = None
    if act is not None:
        if not isinstance(act, dict) or not ACTIVATED_KEYS <= set(act) <= ACTIVATED_KEYS | {"pour_max_sim_time_s"}:
            raise ConfigError(f"{where}: [joint] activated must be a table of {', '.join(sorted(ACTIVATED_KEYS))} "
                              f"and, optional, pour_max_sim_time_s (got {act!r})")
        limit = act.get("pour_max_sim_time_s")
        if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int | float) or not 0 < limit <= 100):
            raise ConfigError(f"{where}: [joint] activated.pour_max_sim_time_s must be a time in s, above 0 and at "
                              f"most 100 (got {limit!r})")
        sa = act["stress_Pa"]
        if isinstance(sa, bool) or not isinstance(sa, int | float) or not sa >= 0:
            raise ConfigError(f"{where}: [joint] activated.stress_Pa must be a stress >= 0 in Pa (got {sa!r})")
        _levels(act, f"{where}: activated", KEYS)
        activated = JointConfig(tuple(map(float, act["friction_scales"])), tuple(map(float, act["bond_strengths_Pa"])),
                                float(sa), pour_max_sim_time_s=None if limit is None else float(limit))
    return JointConfig(tuple(map(float, table["friction_scales"])), tuple(map(float, table["bond_strengths_Pa"])),
                       activated=activated)


def _coder(levels) -> tuple[float, float]:
    """(centre, half-range) of a factor's levels: coded = (natural - centre) / half-range."""
    lo, hi = min(levels), max(levels)
    return (lo + hi) / 2, (hi - lo) / 2


def coders(jc: JointConfig, mu0: float) -> dict:
    """Each factor's (centre, half-range) over the design, the optimum's soil friction ``mu0``."""
    return {"friction_soil": _coder([mu0 * s for s in jc.friction_scales]),
            "bond_strength_Pa": _coder(jc.bond_strengths_Pa)}


def bonds_extra(jc: JointConfig, damping: float, strength: float) -> dict:
    """A point's bonds: the strength, the extension's damping and, under load, the activation stress."""
    return {"numerical_damping": damping, "bond_strength_Pa": strength,
            **({} if jc.activation_Pa is None else {"activation_Pa": jc.activation_Pa})}


def design(jc: JointConfig, contact: dict, seeds: list[int], damping: float) -> list[Point]:
    """Every friction and strength of the design on every seed, the extension's damping."""
    mu0 = contact["friction_soil"]
    under = "" if jc.activation_Pa is None else f", made under {jc.activation_Pa:.3g} Pa"
    return [Point(f"friction x{s:g}, sigma_b {b:g} Pa{under}", {**contact, "friction_soil": mu0 * s}, seed,
                  bonds_extra(jc, damping, b))
            for s in jc.friction_scales for b in jc.bond_strengths_Pa for seed in seeds]


def table(results) -> pd.DataFrame:
    """One row per point: its seed, factors, responses (NaN where it failed), its run's prepared
    packing, and its attempts (a retried point ran on another seed: another specimen)."""
    return pd.DataFrame([{"seed": pr.point.seed, "friction_soil": pr.point.contact["friction_soil"],
                          "bond_strength_Pa": pr.point.extra["bond_strength_Pa"],
                          **{r: pr.responses.get(r, np.nan) for r in RESPONSES}, "missing": "; ".join(pr.missing),
                          "attempts": pr.attempts,
                          "specimen_hash": next(iter(pr.runs.values())).metrics.get("specimen_hash")}
                         for pr in results])


def _own_specimen(t: pd.DataFrame) -> pd.DataFrame:
    """The rows whose responses came from their own seed's specimen: finished, and not retried."""
    return t[t[list(RESPONSES)].notna().all(axis=1) & (t["attempts"] == 1)]


def one_specimen_per_seed(*tables: pd.DataFrame) -> bool | None:
    """Whether the runs of a seed used by the analysis, over ``tables``, started from one prepared
    packing; None where no run reports its packing (the split ring's does not)."""
    t = _own_specimen(pd.concat([x for x in tables if x is not None]))
    if t["specimen_hash"].isna().all():
        return None
    return bool(t["specimen_hash"].notna().all() and (t.groupby("seed")["specimen_hash"].nunique() == 1).all())


def curvature_p(runs: pd.DataFrame, response: str) -> float | None:
    """p of the F-test of the quadratic terms against the linear surface the calibration uses, a
    fixed effect per seed: the interaction and the squares of the factors, each term kept only
    where the design can tell it from those before it (a factorial with its centre sees one square:
    its two are the same column); None where no term is left to test or no residual degree of
    freedom."""
    import statsmodels.formula.api as smf

    d = runs.dropna(subset=[response])
    base = f"{response} ~ C(seed) + x_friction + x_strength"
    try:
        lin = smf.ols(base, d).fit()
    except ValueError:
        return None
    rank, quad = np.linalg.matrix_rank(lin.model.exog), []
    for term in ["x_friction:x_strength", *(f"I({c}**2)" for c in CODED.values())]:
        exog = smf.ols(base + " + " + " + ".join([*quad, term]), d).exog
        if np.linalg.matrix_rank(exog) > rank + len(quad):
            quad.append(term)
    if not quad:
        return None
    full = smf.ols(base + " + " + " + ".join(quad), d).fit()
    if full.df_resid < 1:
        return None
    return float(full.compare_f_test(lin)[1])


@dataclass
class JointResult:
    config: JointConfig
    seeds: list[int]
    targets: dict  # response -> (value, se)
    runs: pd.DataFrame  # the design's runs, with their coded factors
    coders: dict  # factor -> (centre, half-range)
    calibration: joint.JointCalibration | None = None
    failed: str | None = None
    point: dict = field(default_factory=dict)  # the calibrated factors, natural units
    interval: dict = field(default_factory=dict)  # factor -> 95 % (natural units)
    curvature: dict = field(default_factory=dict)  # response -> p of the quadratic terms
    confirmation: pd.DataFrame | None = None  # the runs at the calibrated point, on the same seeds
    repose: dict | None = None  # the calibrated soil poured through the funnel (extension.repose_record)

    @property
    def inside(self) -> bool:
        """Whether the calibrated point lies in the design (no extrapolation)."""
        return self.calibration is not None and all(abs(x) <= 1 + 1e-9 for x in self.calibration.coded.values())

    def confirmed(self) -> dict:
        """Each response at the calibrated point over the seeds: mean, sd, n, the error against the lab,
        and whether the lab's value lies within the 95 % interval of the difference (the seeds' scatter
        of the mean and the lab's standard error together, t on n - 1 df)."""
        if self.confirmation is None:
            return {}
        out = {}
        for r in RESPONSES:
            v = self.confirmation[r].dropna().to_numpy(float)
            t, se = self.targets[r]
            if len(v) < 2:
                out[r] = {"mean": float(v.mean()) if len(v) else None, "sd": None, "n": len(v), "error_pct": None,
                          "meets": None}
                continue
            m, sd = float(v.mean()), float(v.std(ddof=1))
            half = stats.t.ppf(0.975, len(v) - 1) * np.hypot(sd / np.sqrt(len(v)), se)
            out[r] = {"mean": m, "sd": sd, "n": len(v), "error_pct": 100 * (m - t) / t,
                      "meets": bool(abs(m - t) <= half),
                      "half_width": float(half)}
        return out

    def to_dict(self) -> dict:
        cal = self.calibration
        return {"friction_scales": list(self.config.friction_scales),
                "bond_strengths_Pa": list(self.config.bond_strengths_Pa), "seeds": self.seeds,
                "runs": int(len(self.runs)), "failed_runs": int(self.runs[list(RESPONSES)].isna().any(axis=1).sum()),
                "failed": self.failed, "point": self.point, "ci95": self.interval, "inside_design": self.inside,
                "predicted": cal.predicted if cal else None, "misfit_se": cal.misfit if cal else None,
                "curvature_p": self.curvature, "confirmation": self.confirmed(), "repose": self.repose,
                "same_specimens": one_specimen_per_seed(self.runs, self.confirmation)}


def analyse(runs: pd.DataFrame, coders: dict, targets: dict, seeds: list[int], jc: JointConfig,
            rng=None) -> JointResult:
    """The joint calibration of the design's ``runs`` (natural factors, one row per run) on ``targets``."""
    runs = runs.copy()
    for f, c in CODED.items():
        centre, half = coders[f]
        runs[c] = (runs[f] - centre) / half
    res = JointResult(jc, seeds, targets, runs, coders)
    ok = _own_specimen(runs)
    res.curvature = {r: curvature_p(ok, r) for r in RESPONSES}
    try:
        cal = res.calibration = joint.calibrate(ok, tuple(CODED.values()), targets, rng=rng)
    except AnalysisError as exc:
        res.failed = str(exc)
        return res
    for f, c in CODED.items():
        centre, half = coders[f]
        res.point[f] = centre + half * cal.coded[c]
        res.interval[f] = tuple(centre + half * x for x in cal.interval[c])
    bad = [f for f in CODED if res.point[f] <= 0]
    if bad:
        res.failed = ("the calibrated " + " and ".join(bad) + " would be negative "
                      f"({', '.join(f'{res.point[f]:.3g}' for f in bad)}): the design does not reach the lab's targets")
    return res


def run(jc: JointConfig, runner, contact: dict, seeds: list[int], damping: float, targets: dict,
        shear_test: str, repose_seeds: list[int] = ()) -> JointResult:
    """The design's runs on ``seeds``, the calibration, and the calibrated soil on the same seeds, and
    poured through the funnel on ``repose_seeds``. ``targets``: response -> measured.Target, the
    angle of repose's among them where the funnel runs."""
    pts = design(jc, contact, seeds, damping)
    done = runner.evaluate(STAGE, pts, tests=(shear_test,))
    res = analyse(table(done), coders(jc, contact["friction_soil"]), {r: (targets[r].value, targets[r].se) for r in RESPONSES}, seeds, jc,
                  rng=seeds[0])
    if res.failed is None:
        at = {**contact, "friction_soil": res.point["friction_soil"]}
        extra = bonds_extra(jc, damping, res.point["bond_strength_Pa"])
        label = "joint optimum" + ("" if jc.activation_Pa is None else ", bonds made under load")
        cpts = [Point(label, at, seed, extra) for seed in seeds]
        res.confirmation = table(runner.evaluate(STAGE, cpts, tests=(shear_test,)))
        if repose_seeds:
            res.repose = extension.pour(runner, at, res.point["bond_strength_Pa"], damping, list(repose_seeds),
                                        targets["repose_angle_deg"], STAGE, jc.activation_Pa, jc.pour_max_sim_time_s)
    return res


def final(*results: JointResult | None) -> JointResult | None:
    """The first of ``results`` (most preferred first) that calibrated a soil; None if none did. It does not
    look at the confirmation or the pours: they are reported, and a choice made on them would hide a miss."""
    return next((jr for jr in results if jr is not None and jr.failed is None and jr.point), None)


def soil(jr: JointResult) -> dict:
    """A calibrated soil as the material card and the ridge models name it."""
    return {"calibrated_on": "φ and c together (section 12)", "friction_soil": jr.point["friction_soil"],
            "bond_strength_Pa": jr.point["bond_strength_Pa"], "activation_Pa": jr.config.activation_Pa,
            "friction_soil_ci95": list(jr.interval["friction_soil"]),
            "bond_strength_ci95_Pa": list(jr.interval["bond_strength_Pa"])}


def _pm(m, s, fmt=".1f") -> str:
    if m is None or not np.isfinite(m):
        return "–"
    return f"{m:{fmt}}" + ("" if s is None or not np.isfinite(s) else f" ± {s:{fmt}}")


def lines(jr: JointResult | None) -> list[str]:
    """The report's section: the design, the calibrated soil, and its confirmation on the same seeds."""
    if jr is None:
        return []
    c = jr.config
    same = one_specimen_per_seed(jr.runs, jr.confirmation)
    specimens = {True: "every run of a seed on the same prepared packing, confirmation included",
                 False: "**not** one packing per seed", None: "the shear test reports no packing to compare"}[same]
    if c.activation_Pa is None:
        L = ["## 12. The extended soil calibrated on φ and c together", "",
             "The extension's sigma_b was calibrated on the cohesion alone, at the optimum's soil friction. Here the "]
    else:
        L = [f"### Bonds made under load (σ_a = {c.activation_Pa:.3g} Pa)", "",
             "Bonds made at rest on every contact hold a loose funnel charge that the lab's soil lets flow. Here "
             f"a contact bonds only once pressed by {c.activation_Pa:.3g} Pa r_min² (`yade_scripts/activated_bonds.py`, "
             "the test's own script but for the moment it bonds; a pair that parts bonds again when pressed), and "
             "the same calibration is run again: the "]
    L[-1] += (f"soil friction (x {', '.join(f'{s:g}' for s in c.friction_scales)} the optimum's) and sigma_b "
              f"({', '.join(f'{b:.4g}' for b in c.bond_strengths_Pa)} Pa) vary together, on the extension's seeds "
              f"{', '.join(map(str, jr.seeds))} ({specimens}), and both are calibrated on the lab's friction "
              "angle and cohesion with the specimen as a random effect: each seed's own linear surface, the seeds' "
              "coefficients a sample (`soilstudy.joint`).")
    L += ["", "| soil friction | sigma_b (Pa) | φ (°), mean ± sd | c (kPa), mean ± sd | runs |", "|---|---|---|---|---|"]
    for (mu, sb), g in jr.runs.groupby(["friction_soil", "bond_strength_Pa"]):
        L.append(f"| {mu:.4g} | {sb:.4g} | {_pm(g[RESPONSES[0]].mean(), g[RESPONSES[0]].std())} | "
                 f"{_pm(g[RESPONSES[1]].mean(), g[RESPONSES[1]].std())} | "
                 f"{g[RESPONSES[0]].notna().sum()} of {len(g)} |")
    curv = "; ".join(f"{r}: p = {p:.3g}" for r, p in jr.curvature.items() if p is not None)
    L += ["", f"Curvature against the linear surfaces (F-test of the quadratic terms, a fixed effect per seed): {curv}."
          if curv else "The design leaves no quadratic term to test the linear surfaces against.", ""]
    if jr.failed:
        return L + [f"**No joint calibration**: {jr.failed}.", ""]
    cal = jr.calibration
    where = "inside the design" if jr.inside else "**outside the design** (an extrapolation of the linear surfaces)"
    L += [f"Calibrated: soil friction **{jr.point['friction_soil']:.4g}** (95 % {jr.interval['friction_soil'][0]:.3g} "
          f"to {jr.interval['friction_soil'][1]:.3g}), sigma_b **{jr.point['bond_strength_Pa']:.4g} Pa** (95 % "
          f"{jr.interval['bond_strength_Pa'][0]:.3g} to {jr.interval['bond_strength_Pa'][1]:.3g} Pa), {where}; the "
          "surfaces predict " + ", ".join(f"{r} {cal.predicted[r]:.2f}" for r in RESPONSES) + ".", ""]
    conf = jr.confirmed()
    if conf:
        L += ["The calibrated soil run on the same seeds (its confirmation, which the surfaces did not see):", "",
              "| response | lab | simulated, mean ± sd | error | lab within the 95 % interval |",
              "|---|---|---|---|---|"]
        for r, v in conf.items():
            t = jr.targets[r][0]
            err = "–" if v["error_pct"] is None else f"{v['error_pct']:+.1f} %"
            meets = "–" if v["meets"] is None else ("yes" if v["meets"] else "**no**")
            L.append(f"| {r} | {t:.2f} | {_pm(v['mean'], v['sd'], '.2f')} ({v['n']} seeds) | {err} | {meets} |")
        L.append("")
    if jr.repose:
        L += ["Poured through the funnel, the calibrated soil's angle of repose (a target it was not calibrated on): "
              + report_text.pour_verdict(jr.repose) + ".", ""]
    tables = "joint_runs.csv`, `joint_confirmation.csv" if c.activation_Pa is None else \
        "joint_activated_runs.csv`, `joint_activated_confirmation.csv"
    return L + [f"Every run: `{tables}`.", ""]


def answer_line(jr: JointResult) -> str:
    """The joint calibration in a sentence, for the report's answer: the soil and what its runs gave."""
    head = ("**The bonded soil calibrated on φ and c together** (section 12): " if jr.config.activation_Pa is None else
            f"**The same with bonds made under load** (σ_a = {jr.config.activation_Pa:.3g} Pa, section 12): ")
    if jr.failed:
        return head + f"none ({jr.failed})."
    conf = jr.confirmed()
    got = "; ".join(f"{r} {_pm(v['mean'], v['sd'], '.2f')} ({v['error_pct']:+.1f} %)" for r, v in conf.items()
                    if v["error_pct"] is not None)
    missed = [r for r, v in conf.items() if v["meets"] is False]
    rep = jr.repose
    pour = ""
    if rep:
        pour = "; through the funnel, " + report_text.pour_verdict(rep)
        if rep.get("meets") is False or not rep.get("all_poured", bool(rep["measured"])):
            missed.append("repose_angle_deg")
    return (head + f"soil friction {jr.point['friction_soil']:.4g}, sigma_b {jr.point['bond_strength_Pa']:.4g} Pa"
            + ("" if jr.inside else " (outside the design)") + (f"; on the extension's seeds {got}" if got else "")
            + pour + (f". It misses the lab on {', '.join(missed)}." if missed else "."))
