"""Is each virtual test converged in the choices made for speed? The modulus, the grain size, the rate.

The particle shear modulus is scaled down from the soil's for a tractable time step, and the
grains are coarse-grained. A test measures the soil only where its response no longer depends
on either: this stage runs every test at the calibrated optimum again with the modulus
``modulus_factor`` times higher and, for the shear tests, with every grain ``grain_scale`` times
its size and (where ``rate_factor`` is set) sheared ``rate_factor`` times as fast: the periodic
cell at that fraction of its inertial number, the ring at that fraction of its shear velocity. All
on the same seeds as the baseline (so that each seed is compared with itself), and
calls a test converged in a choice when its response moves by less than the baseline's
seed-to-seed standard deviation: the move is the mean of the per-seed differences, reported with
its 95 % interval, since three seeds say little about an sd. A verdict needs two seeds on which
both ran; a variant without them is reported as having none.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats

from soilstudy import material, mohr_coulomb, shear_bias
from soilstudy.errors import ConfigError, did_you_mean
from soilstudy.points import Point

SHEAR_TESTS = ("shear", "simple-shear")
# what each test answers (``responses``): the calibration's responses, the ridge's verification
RESPONSES = {"repose": ("repose_angle_deg",),
             "shear": ("friction_angle_deg", "cohesion_kPa"),
             "simple-shear": ("friction_angle_deg", "cohesion_kPa", "critical_friction_angle_deg"),
             "ridge": ("height_after_m",)}
KEYS = {"modulus_factor", "grain_scale", "rate_factor", "seeds", "tests"}
# the rate of each shear test: the cell's inertial number, the ring's shear velocity
RATE = {"simple-shear": ("geometry.inertial_number", "I"), "shear": ("geometry.shear_velocity_m_s", "v")}


@dataclass(frozen=True)
class ConvergenceConfig:
    modulus_factor: float = 10.0
    grain_scale: float = 0.7
    rate_factor: float | None = None  # None: no rate variant
    seeds: int = 3
    tests: tuple[str, ...] = ("repose", "shear")


def parse(raw: dict, where: str, tests_allowed: tuple[str, ...]) -> ConvergenceConfig:
    unknown = set(raw) - KEYS
    if unknown:
        raise ConfigError(f"{where}: [convergence] has unknown key(s) {', '.join(sorted(unknown))}"
                          f"{did_you_mean(unknown, KEYS)}; allowed: {', '.join(sorted(KEYS))}")
    cfg = ConvergenceConfig(**{**raw, "tests": tuple(raw.get("tests", ConvergenceConfig.tests))})
    if not isinstance(cfg.seeds, int) or isinstance(cfg.seeds, bool) or cfg.seeds < 2:
        raise ConfigError(f"{where}: [convergence] seeds = {cfg.seeds!r} must be a whole number, at least 2 "
                          "(the seeds' scatter is the yardstick)")
    for k, lo in (("modulus_factor", 1.0), ("grain_scale", 0.0)):
        v = getattr(cfg, k)
        if isinstance(v, bool) or not isinstance(v, int | float) or not v > lo:
            raise ConfigError(f"{where}: [convergence] {k} = {v!r} must be a number above {lo:g}")
    r = cfg.rate_factor
    if r is not None and (isinstance(r, bool) or not isinstance(r, int | float) or not 0 < r < 1):
        raise ConfigError(f"{where}: [convergence] rate_factor = {r!r} must be a number between 0 and 1 "
                          "(a slower test: the quasi-static limit is approached from above)")
    bad = [t for t in cfg.tests if t not in tests_allowed]
    if bad or not cfg.tests:
        raise ConfigError(f"{where}: [convergence] tests = {list(cfg.tests)!r}: each one of "
                          f"{', '.join(tests_allowed)}")
    return cfg


def responses(test: str, metrics: dict) -> dict[str, float]:
    """The responses of one run that the calibration (or the verification) reads."""
    if test == "repose":
        return {"repose_angle_deg": metrics["repose_angle_deg"]}
    if test in SHEAR_TESTS:
        out = shear_bias.envelope(metrics)  # the peak envelope, as the ring-against-cell stage reads it
        if "critical_shear_stress_kPa" in metrics:
            cs = mohr_coulomb.fit(metrics["normal_stress_kPa"], metrics["critical_shear_stress_kPa"])
            out["critical_friction_angle_deg"] = cs.friction_angle_deg
        return out
    if test == "ridge":
        return {"height_after_m": metrics["height_after_m"]}
    raise ValueError(f"no responses for test {test!r}")


def variants(test: str, base_doc: dict, cfg: ConvergenceConfig) -> list[tuple[str, dict]]:
    """(label, document overrides) of ``test``: the baseline, the stiffer modulus, the smaller grains and
    the slower shearing."""
    g = base_doc["material"]["shear_modulus_Pa"]
    out = [("baseline", {}), (f"{cfg.modulus_factor:g} G", {"material.shear_modulus_Pa": g * cfg.modulus_factor})]
    if test in SHEAR_TESTS:
        d = base_doc["material"]["psd_diameters_m"]
        out.append((f"{cfg.grain_scale:g} d", {"material.psd_diameters_m": [x * cfg.grain_scale for x in d]}))
        if cfg.rate_factor is not None:
            key, symbol = RATE[test]
            sec, k = key.split(".")
            out.append((f"{cfg.rate_factor:g} {symbol}", {key: base_doc[sec][k] * cfg.rate_factor}))
    return out


NOT_RESPONSES = {"test", "variant", "seed", "G_Pa", "d50_m", "steps", "cpu_s", "status", "run"}


def compare(runs: pd.DataFrame, alpha: float = 0.05) -> pd.DataFrame:
    """Per test, variant and response: the mean and sd over seeds, the change from the baseline (the
    mean of the per-seed differences over the seeds where both ran) with its 1 - alpha interval, and
    whether that change is below the baseline's seed sd. A verdict needs two seeds where both ran and a
    baseline of two seeds; without them ``converged`` is left empty. ``runs`` has one row per run:
    ``test``, ``variant``, ``seed``, ``G_Pa``, ``d50_m``, ``steps``, ``cpu_s`` and the responses (NaN
    where the run failed)."""
    rows = []
    responses = [c for c in runs.columns if c not in NOT_RESPONSES]
    for test, g in runs.groupby("test", sort=False):
        base = g[g["variant"] == "baseline"].set_index("seed")
        for variant, v in g.groupby("variant", sort=False):
            v = v.set_index("seed")
            for r in responses:
                if not g[r].notna().any():  # a response of another test
                    continue
                x = v[r].dropna()
                b = base[r].dropna()
                row = {"test": test, "variant": variant, "G_Pa": float(v["G_Pa"].iloc[0]),
                       "d50_m": float(v["d50_m"].iloc[0]), "response": r, "n": len(x),
                       "mean": x.mean() if len(x) else np.nan, "sd": x.std(ddof=1) if len(x) > 1 else np.nan,
                       "steps": float(v["steps"].mean()), "cpu_s": float(v["cpu_s"].mean())}
                if variant != "baseline":
                    both = x.index.intersection(b.index)
                    d = (x[both] - b[both]).to_numpy(float)
                    row["paired"] = len(d)
                    row["seed_sd"] = b.std(ddof=1) if len(b) > 1 else np.nan
                    if len(d):
                        row["change"] = float(d.mean())
                    if len(d) > 1 and len(b) > 1:
                        t = stats.ttest_1samp(d, 0.0)
                        ci = t.confidence_interval(1 - alpha)
                        row.update(change_ci_low=float(ci.low), change_ci_high=float(ci.high), p=float(t.pvalue))
                        row["converged"] = bool(abs(row["change"]) < row["seed_sd"])
                rows.append(row)
    out = pd.DataFrame(rows)
    for col in ("paired", "seed_sd", "change", "change_ci_low", "change_ci_high", "p", "converged"):
        if col not in out:
            out[col] = np.nan  # no variant had what it takes: the columns are there, empty
    return out


def verdicts(table: pd.DataFrame) -> list[str]:
    """One line per variant and response that is not converged, or that has no verdict (and why)."""
    base_n = {(r["test"], r["response"]): r["n"] for r in table[table["variant"] == "baseline"].to_dict("records")}
    out = []
    for r in table[table["variant"] != "baseline"].to_dict("records"):
        conv = r.get("converged")
        what = f"{r['test']} {r['response']}, {r['variant']}"
        if isinstance(conv, bool | np.bool_):
            if not conv:
                out.append(f"{what}: moves it by {r['change']:+.3g} against a seed sd of {r['seed_sd']:.3g}")
            continue
        out.append(f"{what}: no verdict ({r.get('paired', 0):.0f} seed(s) where both ran, a baseline of "
                   f"{base_n.get((r['test'], r['response']), 0):.0f}; two of each are needed)")
    return out


@dataclass
class Convergence:
    runs: pd.DataFrame
    table: pd.DataFrame
    seeds: list[int]
    config: ConvergenceConfig
    not_converged: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"seeds": self.seeds, "modulus_factor": self.config.modulus_factor,
                "grain_scale": self.config.grain_scale, "rate_factor": self.config.rate_factor,
                "rows": self.table.replace({np.nan: None}).to_dict("records"),
                "not_converged": self.not_converged}


def run(runner, contact: dict, cfg: ConvergenceConfig, seeds: list[int]) -> Convergence:
    """Every test of ``cfg`` at ``contact`` on ``seeds``: the baseline and each variant, and the table."""
    rows = []
    for test in cfg.tests:
        base_doc = runner.doc(test, contact, seeds[0])
        labelled = variants(test, base_doc, cfg)
        points = [(label, Point(f"{test} {label}", contact, s, extra)) for label, extra in labelled for s in seeds]
        docs = runner.docs([p for _, p in points], (test,))
        for (label, p), doc, res in zip(points, docs, runner.results("convergence", docs), strict=True):
            runner.note_warnings("convergence", p.label, test, res)
            m = doc["material"]
            row = {"test": test, "variant": label, "seed": p.seed, "G_Pa": m["shear_modulus_Pa"],
                   "d50_m": material.d50(m["psd_diameters_m"], m["psd_cumulative"]),
                   "steps": res.steps if res.ok else np.nan, "cpu_s": res.cpu_s if res.cpu_s is not None else np.nan,
                   "status": res.status, "run": os.path.relpath(res.run_dir, runner.folder) if res.run_dir else ""}
            if res.ok:
                row.update(responses(test, res.metrics))
            rows.append(row)
    table = pd.DataFrame(rows)
    for test in cfg.tests:  # a response whose runs all failed still gets its column (and a "no verdict")
        for r in RESPONSES[test]:
            if r not in table:
                table[r] = np.nan
    comp = compare(table)
    return Convergence(table, comp, list(seeds), cfg, verdicts(comp))
