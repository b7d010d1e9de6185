"""The ridge verification of the extension, made so that it could fail.

Three models on the same moulded ridge of each seed (``yade_scripts/ridge.py`` fills every model's
ridge alike and records its ``specimen_hash``), each differing from the next in one thing:
Hertz-Mindlin at the extension's damping, the linear contact law without bonds at that damping
(``extension.LINEAR_BASELINE_Pa``), and the bonded soil at its calibrated strength. Beside them a
sweep of the bond strength (multiples of the calibrated one) shows whether the field's remaining
height can tell strengths apart at all. Each run's remaining height is set against the field's; the
change from one model to the next is split into the contact law's share and the bonds' share, seed
by seed (paired differences with their 95 % t interval).

The stage takes the runner, the contact parameters and the calibrated strength, and returns a
:class:`RidgeModels`; ``summary.json`` keeps it under ``extension`` as ``ridge_models`` and
``ridge_sensitivity``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from soilstudy import simulate
from soilstudy.errors import ConfigError

STAGE = "extension (ridge models)"
KEYS = {"seeds", "multiples", "overrides", "fidelity", "check"}
CHECK_KEYS = {"fidelity", "seeds"}  # and, optional, "modulus_factor"
GRAIN_SIZE = "grain size"
CHECK_MODELS = ("hertz_mindlin", "bonded")  # run again at the check's level: the stage's two ends
MODELS = ("hertz_mindlin", "linear", "bonded")


@dataclass
class RidgeConfig:
    seeds: int = 3
    multiples: list[float] = field(default_factory=lambda: [0.0, 0.25, 0.5, 1.0, 2.0])
    overrides: dict = field(default_factory=dict)  # the ridge's parameters in these runs (periodic, length_m ...)
    fidelity: str | None = None  # the ridge's level in these runs (its aggregates), when not the study's
    # {"fidelity": "standard", "seeds": 2}: Hertz-Mindlin and the bonded soil again, on the first seeds,
    # with the aggregates of that level: whether the stage's remaining heights are converged in grain size;
    # with "modulus_factor" = 10 also at the stage's level with that many times its shear modulus
    check: dict | None = None


def parse(table, where: str) -> RidgeConfig:
    """``[extension] ridge = { seeds = 3, multiples = [...], overrides = {...} }``; a ConfigError names the key."""
    if not isinstance(table, dict) or set(table) - KEYS:
        raise ConfigError(f"{where} [extension] ridge must be a table of {', '.join(sorted(KEYS))} "
                          f"(got {table!r})")
    cfg = RidgeConfig(**{k: table[k] for k in table})
    if not isinstance(cfg.seeds, int) or isinstance(cfg.seeds, bool) or cfg.seeds < 2:
        raise ConfigError(f"{where} [extension] ridge.seeds must be a whole number of at least 2 (a seed sd needs two)")
    m = cfg.multiples
    if not isinstance(m, list) or not all(isinstance(v, int | float) and not isinstance(v, bool) and v >= 0 for v in m) \
            or sorted(set(m)) != list(m) or 0 not in m or 1 not in m:
        raise ConfigError(f"{where} [extension] ridge.multiples must list multiples of the calibrated strength, "
                          f"ascending, none twice, with 0 (the linear law) and 1 (the calibrated soil); got {m!r}")
    if not isinstance(cfg.overrides, dict):
        raise ConfigError(f"{where} [extension] ridge.overrides must be a table of ridge parameters")
    if cfg.fidelity is not None and cfg.fidelity not in simulate.FIDELITY["ridge"]:
        raise ConfigError(f"{where} [extension] ridge.fidelity must be one of {', '.join(simulate.FIDELITY['ridge'])} "
                          f"(got {cfg.fidelity!r})")
    if cfg.check is not None:
        c = cfg.check
        if not isinstance(c, dict) or not CHECK_KEYS <= set(c) <= CHECK_KEYS | {"modulus_factor"} \
                or c["fidelity"] not in simulate.FIDELITY["ridge"] \
                or not isinstance(c["seeds"], int) or isinstance(c["seeds"], bool) or not 2 <= c["seeds"] <= cfg.seeds:
            raise ConfigError(f"{where} [extension] ridge.check must be {{ fidelity = one of "
                              f"{', '.join(simulate.FIDELITY['ridge'])}, seeds = 2 to ridge.seeds }}, and may have "
                              f"modulus_factor (got {c!r})")
        f = c.get("modulus_factor")  # absent: no modulus runs
        if f is not None and (isinstance(f, bool) or not isinstance(f, int | float) or not 1 < f <= 1000):
            raise ConfigError(f"{where} [extension] ridge.check.modulus_factor must be a number above 1 and at most "
                              f"1000, the stage's shear modulus times it (got {f!r})")
    cfg.multiples = [float(v) for v in m]
    return cfg


def check_runs(cfg: RidgeConfig, strength_Pa: float, seeds: list[int]) -> list[dict]:
    """The check's runs: Hertz-Mindlin and the bonded soil on its seeds, at the check's level (``variant``
    "grain size") and, with a ``modulus_factor``, at the stage's level with that many times its modulus."""
    if not cfg.check:
        return []
    first = seeds[:cfg.check["seeds"]]
    factors = [(GRAIN_SIZE, 1.0)] + ([(f"{cfg.check['modulus_factor']:g} G", float(cfg.check["modulus_factor"]))]
                                     if "modulus_factor" in cfg.check else [])
    return [{"model": m, "multiple": k, "bond_strength_Pa": sigma, "seed": s, "variant": v, "modulus_factor": f}
            for v, f in factors
            for m, k, sigma in (("hertz_mindlin", None, 0.0), ("bonded", 1.0, strength_Pa)) for s in first]


def convergence(main: pd.DataFrame, check: pd.DataFrame, fidelity: str, check_fidelity: str) -> list[dict]:
    """Each model's remaining height at the stage's level and in each of the check's variants (finer
    aggregates; a stiffer modulus): the change, the mean over the check's seeds of each seed's check
    height less its stage height, against the stage's seed sd; converged when it is smaller."""
    out = []
    for k, default in (("variant", GRAIN_SIZE), ("modulus_factor", 1.0)):  # runs listed before the modulus check
        if k not in check:
            check = check.assign(**{k: default})
    variants = list(dict.fromkeys(check["variant"])) if len(check) else []
    for v, m in ((v, m) for v in variants for m in CHECK_MODELS):
        stage = main[(main["status"] == "ok") & (main["model"] == m)]
        runs = check[(check["status"] == "ok") & (check["model"] == m) & (check["variant"] == v)]
        a, b = stage["height_after_m"], runs["height_after_m"]
        if not len(b):
            continue
        ma, sa, _ = _interval(a)
        mb, sb, _ = _interval(b)
        # paired on the seeds both ran: the stage's other seeds' scatter is not part of the change
        pairs = runs.merge(stage[["seed", "height_after_m"]], on="seed", suffixes=("", "_stage"))
        change = float((pairs["height_after_m"] - pairs["height_after_m_stage"]).mean()) if len(pairs) else math.nan
        out.append({"model": m, "variant": v, "fidelity": fidelity,
                    "check_fidelity": check_fidelity if v == GRAIN_SIZE else fidelity,
                    "modulus_factor": float(runs["modulus_factor"].iloc[0]),
                    "seeds": int(len(a)),
                    "check_seeds": int(len(b)), "height_after_m_mean": ma, "height_after_m_sd": sa,
                    "check_height_after_m_mean": mb, "check_height_after_m_sd": sb, "change_m": change,
                    "paired_seeds": int(len(pairs)),
                    "converged": None if not (math.isfinite(sa) and math.isfinite(change)) else bool(abs(change) < sa)})
    return out


def runs(cfg: RidgeConfig, strength_Pa: float, linear_Pa: float, seeds: list[int]) -> list[dict]:
    """The runs, as (model, multiple, strength, seed): Hertz-Mindlin, then each multiple of the strength
    (0 is the linear law without bonds, 1 the bonded soil), on every seed."""
    out = [{"model": "hertz_mindlin", "multiple": None, "bond_strength_Pa": 0.0, "seed": s} for s in seeds]
    for k in cfg.multiples:
        model = "linear" if k == 0 else "bonded" if k == 1 else "sweep"
        out += [{"model": model, "multiple": k, "bond_strength_Pa": linear_Pa if k == 0 else k * strength_Pa,
                 "seed": s} for s in seeds]
    return out


@dataclass
class RidgeModels:
    runs: pd.DataFrame  # one row per run: model, multiple, strength, seed, heights, specimen hash, status
    models: list[dict]  # model, seeds, height_after_m_mean, height_after_m_sd, error_pct (and its interval)
    sensitivity: list[dict]  # strength_Pa, multiple, seeds, height_after_m_mean, height_after_m_sd, consistent
    shares: list[dict]  # the contact law's and the bonds' shares of the change, seed by seed
    same_specimens: bool  # every run of a seed moulded the same ridge (one specimen hash per seed)
    verdict: str  # over which strengths the field height is met, in one sentence
    measured_m: float  # the field's remaining height
    # the cross-section at the middle station: the moulded trapezoid and each model's mean profile before
    # and after the scraper, with the areas under them (``sections``); None without section series
    sections: dict | None = None
    convergence: list[dict] | None = None  # the grain-size check (``convergence``), None when not run
    # the bonded soil verified: what it was calibrated on, its soil friction and bond strength
    soil: dict | None = None

    def record(self) -> dict:
        return {"ridge_soil": self.soil, "ridge_models": self.models, "ridge_sensitivity": self.sensitivity, "ridge_shares": self.shares,
                "ridge_same_specimens": self.same_specimens, "ridge_verdict": self.verdict,
                "ridge_measured_m": self.measured_m, "ridge_sections": self.sections,
                "ridge_convergence": self.convergence}


def moulded_profile(y, geometry: dict) -> np.ndarray:
    """The height of the moulded trapezoid (``top_width_m``, ``bottom_width_m``, ``height_m``) at each ``y``."""
    top, bottom, h = geometry["top_width_m"], geometry["bottom_width_m"], geometry["height_m"]
    a = np.abs(np.asarray(y, float))
    return np.clip(h * (bottom / 2 - a) / max((bottom - top) / 2, 1e-12), 0.0, h)


def area(y, z) -> float:
    """The area under a profile of bins of equal width centred at ``y`` (m²)."""
    y = np.asarray(y, float)
    return float(np.sum(z) * (y[1] - y[0])) if len(y) > 1 else math.nan


def sections(table: pd.DataFrame, profiles: dict, geometry: dict) -> dict | None:
    """Each model's mean cross-section before and after the scraper (``profiles``: run label to a frame of
    ``y_m``, ``z_before_m``, ``z_after_m``, the runs of ``table`` that ran) against the moulded trapezoid,
    with the area under each profile within the moulded footprint (its mean, seed sd and share of the moulded
    area) and the spoil's beside it."""
    ok = table[(table["status"] == "ok") & table["run"].isin(list(profiles))]
    if not len(ok):
        return None
    y = np.asarray(profiles[ok["run"].iloc[0]]["y_m"], float)
    foot = np.abs(y) <= geometry["bottom_width_m"] / 2  # the moulded ridge's footprint; beyond it, the spoil
    moulded = moulded_profile(y, geometry)
    a0 = area(y, moulded)
    out = {"y_m": y.tolist(), "moulded_m": moulded.tolist(), "moulded_area_m2": a0, "models": []}
    # Hertz-Mindlin (no multiple) first, then the multiples of the strength in order
    groups = sorted(ok.groupby(["model", "multiple"], dropna=False, sort=False),
                    key=lambda kv: -1.0 if pd.isna(kv[0][1]) else kv[0][1])
    for (model, k), rows in groups:
        prof = [profiles[r] for r in rows["run"]]
        entry = {"model": model, "multiple": None if pd.isna(k) else float(k), "seeds": len(prof)}
        for when in ("before", "after"):
            z = np.array([np.asarray(f[f"z_{when}_m"], float) for f in prof])
            # the area under the profile within the footprint (the ridge that is left), and beside it (the
            # spoil the blades put there); a profile of grain tops counts the voids below them
            mean, sd, _ = _interval([area(y, zz * foot) for zz in z])
            spoil, _, _ = _interval([area(y, zz * ~foot) for zz in z])
            entry |= {f"{when}_m": z.mean(axis=0).tolist(), f"area_{when}_m2_mean": mean, f"area_{when}_m2_sd": sd,
                      f"area_{when}_pct_of_moulded": 100 * mean / a0, f"spoil_{when}_m2_mean": spoil}
        out["models"].append(entry)
    return out


def _interval(values) -> tuple[float, float, float | None]:
    """Mean, sd and the half-width of the mean's 95 % t interval (None below two values)."""
    v = np.asarray(values, float)
    if len(v) < 2:
        return float(v.mean()) if len(v) else math.nan, math.nan, None
    sd = float(v.std(ddof=1))
    return float(v.mean()), sd, float(stats.t.ppf(0.975, len(v) - 1) * sd / math.sqrt(len(v)))


def _paired(table: pd.DataFrame, a: str, b: str, share: str) -> dict:
    ha = table[table["key"] == a].set_index("seed")["height_after_m"]
    hb = table[table["key"] == b].set_index("seed")["height_after_m"]
    diff = (hb - ha).dropna()
    mean, sd, hw = _interval(diff)
    return {"share": share, "from": a, "to": b, "seeds": len(diff), "change_m": mean, "sd_m": sd,
            "ci95_m": None if hw is None else [mean - hw, mean + hw]}


def analyse(table: pd.DataFrame, measured_m: float, strength_Pa: float, profiles: dict | None = None,
            geometry: dict | None = None) -> RidgeModels:
    """The models, the sweep and the shares from ``table`` (one row per run, ``runs`` plus
    ``height_after_m``, ``specimen_hash``, ``status``); ``measured_m`` the field's remaining height.
    With ``profiles`` (run label to its cross-section) and the ridge's ``geometry``, the cross-sections too."""
    t = table.copy()
    t["key"] = [m if m != "sweep" else f"x{k:g}" for m, k in zip(t["model"], t["multiple"], strict=True)]
    ok = t[t["status"] == "ok"]
    models = []
    for m in MODELS:
        h = ok[ok["key"] == m]["height_after_m"]
        mean, sd, hw = _interval(h)
        err = 100 * (mean - measured_m) / measured_m
        rows = ok[ok["key"] == m]
        before = {f"{c}_mean": float(rows[c].mean()) if c in rows and rows[c].notna().any() else None
                  for c in ("height_moulded_m", "height_before_m")}  # what the scraper met, and what was moulded
        models.append({"model": m, "seeds": int(len(h)), **before, "height_after_m_mean": mean, "height_after_m_sd": sd,
                       "error_pct": err, "error_pct_ci95": None if hw is None else
                       [100 * (mean - hw - measured_m) / measured_m, 100 * (mean + hw - measured_m) / measured_m]})
    sens = []
    calibrated = ok[ok["multiple"] == 1].set_index("seed")["height_after_m"]
    for k in sorted(ok["multiple"].dropna().unique()):
        rows = ok[ok["multiple"] == k]
        mean, sd, hw = _interval(rows["height_after_m"])
        diff = (rows.set_index("seed")["height_after_m"] - calibrated).dropna()
        dm, _, dhw = _interval(diff)
        sens.append({"strength_Pa": float(rows["bond_strength_Pa"].iloc[0]), "multiple": float(k),
                     "seeds": int(len(rows)), "height_after_m_mean": mean, "height_after_m_sd": sd,
                     "consistent": None if hw is None else bool(abs(mean - measured_m) <= hw),
                     # against the calibrated strength, seed by seed: told apart when the 95 % interval of
                     # the paired change excludes zero
                     "minus_calibrated_m": dm if k != 1 else 0.0,
                     "told_apart": None if k == 1 or dhw is None else bool(abs(dm) > dhw)})
    shares = [_paired(ok, "hertz_mindlin", "linear", "contact law"), _paired(ok, "linear", "bonded", "bonds")]
    hashes = ok.groupby("seed")["specimen_hash"].nunique()
    same = bool(len(ok) and ok["specimen_hash"].notna().all() and (hashes == 1).all())
    secs = sections(t, profiles, geometry) if profiles and geometry else None
    return RidgeModels(t.drop(columns="key"), models, sens, shares, same, verdict(sens, strength_Pa, measured_m),
                       measured_m, secs)


def verdict(sens: list[dict], strength_Pa: float, measured_m: float) -> str:
    """Which strengths of the sweep meet the field height, and whether the ridge tells the calibrated
    strength from its neighbours in the sweep at all (paired by seed), in one sentence."""
    judged = [s for s in sens if s["consistent"] is not None]
    if not judged:
        return "no strength of the sweep ran on two seeds: the field height was not put to the test"
    met = [s for s in judged if s["consistent"]]
    span = f"{judged[0]['multiple']:g} to {judged[-1]['multiple']:g} times {strength_Pa:.3g} Pa"
    if not met:
        first = (f"no strength of the sweep ({span}) leaves the field's {measured_m:.4g} m within its seed "
                 "interval: the bonded soil fails this verification")
    elif len(met) == len(judged):
        first = f"every strength of the sweep ({span}) leaves the field's {measured_m:.4g} m within its seed interval"
    else:
        first = (f"the field's {measured_m:.4g} m lies within the seed interval at "
                 f"{', '.join(format(s['multiple'], 'g') for s in met)} times the calibrated {strength_Pa:.3g} Pa, "
                 "and outside it at the other strengths of the sweep")
    below = [s for s in sens if s["multiple"] < 1 and s["told_apart"] is not None]
    above = [s for s in sens if s["multiple"] > 1 and s["told_apart"] is not None]
    near = ([below[-1]] if below else []) + ([above[0]] if above else [])
    if not near:
        return first
    same = [f"{s['multiple']:g}" for s in near if not s["told_apart"]]
    if len(same) == len(near):
        return (first + f"; the ridge cannot tell the calibrated strength from {' or '.join(same)} times it "
                "(paired by seed): the field height cannot discriminate the calibrated strength")
    apart = [f"{s['multiple']:g}" for s in near if s["told_apart"]]
    return first + (f"; the ridge tells the calibrated strength from {' and '.join(apart)} times it (paired by seed)"
                    + (f", not from {' or '.join(same)} times it" if same else ""))


def overrides(cfg: RidgeConfig, strength_Pa: float, damping: float, anchored_base: bool) -> dict:
    """The ridge document's overrides of one run of the stage (the study's own ``[overrides]`` come first)."""
    return {**cfg.overrides, "anchored_base": anchored_base, "numerical_damping": damping,
            "bond_strength_Pa": strength_Pa}


def documents(cfg: RidgeConfig, runner, contact: dict, strength_Pa: float, linear_Pa: float, damping: float,
              anchored_base: bool, seeds: list[int], activation_Pa: float | None = None
              ) -> tuple[list[dict], list[dict], list[dict]]:
    """The stage's runs, the check's runs and the documents of both, in that order: the check's grain-size
    runs at its level, its modulus runs at the stage's level with its shear modulus times their factor.
    With ``activation_Pa`` the bonded soil's bonds (the calibrated strength's and the sweep's) are made
    under that load; the references' are not (Hertz-Mindlin has none, the linear law's hold nothing)."""
    plan, checks = runs(cfg, strength_Pa, linear_Pa, seeds), check_runs(cfg, strength_Pa, seeds)

    def extra(p):
        under = activation_Pa is not None and p["model"] in ("bonded", "sweep")
        return {**overrides(cfg, p["bond_strength_Pa"], damping, anchored_base),
                **({"activation_Pa": activation_Pa} if under else {})}

    docs = [runner.doc("ridge", contact, p["seed"], extra=extra(p), fidelity=cfg.fidelity) for p in plan]
    g = docs[0]["material"]["shear_modulus_Pa"] if docs else None
    for p in checks:
        stiffer = {"material.shear_modulus_Pa": g * p["modulus_factor"]} if p["variant"] != GRAIN_SIZE else {}
        docs.append(runner.doc("ridge", contact, p["seed"], extra={**extra(p), **stiffer},
                               fidelity=cfg.check["fidelity"] if p["variant"] == GRAIN_SIZE else cfg.fidelity))
    return plan, checks, docs


def run(cfg: RidgeConfig, runner, contact: dict, strength_Pa: float, linear_Pa: float, damping: float,
        anchored_base: bool, seeds: list[int], measured_m: float, calibrated_on: str = "the cohesion",
        activation_Pa: float | None = None) -> RidgeModels:
    """Run the models and the sweep on ``seeds`` (all at ``damping``, held as ``anchored_base`` says): the
    bonded soil of ``contact`` and ``strength_Pa`` (``calibrated_on`` says on what; its bonds made under
    ``activation_Pa`` where given), its references at the same soil friction."""
    plan, checks, docs = documents(cfg, runner, contact, strength_Pa, linear_Pa, damping, anchored_base, seeds,
                                   activation_Pa)
    rows, profiles = [], {}
    for p, r in zip(plan + checks, runner.results(STAGE, docs), strict=True):
        runner.note_warnings(STAGE, f"{p['model']} ridge", "ridge", r)
        m = r.metrics if r.ok else {}
        label = os.path.relpath(r.run_dir, runner.folder) if r.run_dir else ""
        rows.append({**p, "status": r.status, "height_moulded_m": m.get("height_moulded_m"),
                     "height_before_m": m.get("height_before_m"), "height_after_m": m.get("height_after_m"),
                     "specimen_hash": m.get("specimen_hash"), "bonds_made": m.get("bonds_made"),
                     "reason": "" if r.ok else r.reason, "run": label})
        section = Path(r.run_dir) / "result.section.csv" if r.ok and r.run_dir else None
        if section is not None and section.exists() and len(rows) <= len(plan):
            profiles[label] = pd.read_csv(section)
    table = pd.DataFrame(rows)
    res = analyse(table.iloc[:len(plan)], measured_m, strength_Pa, profiles, docs[0]["geometry"] if docs else None)
    if checks:
        res.convergence = convergence(table.iloc[:len(plan)], table.iloc[len(plan):], docs[0]["fidelity"],
                                      cfg.check["fidelity"])
    res.soil = {"calibrated_on": calibrated_on, "friction_soil": contact["friction_soil"], "bond_strength_Pa": strength_Pa,
                "activation_Pa": activation_Pa}
    return res
