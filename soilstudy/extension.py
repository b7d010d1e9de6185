"""The model's extension: a bonded soil, calibrated on the lab's cohesion, verified on the ridge.

The Hertz-Mindlin model the paper calibrates has no cohesion with a reach (its adhesion acts
only while grains overlap), so its ridge slumps before the scraper comes. The extension
(``yade_scripts/bonds.py``) bonds the grains in contact with a brittle bond of strength
sigma_b (a stress). It changes two things at once: the soil-soil contact law (YADE's
cohesive-frictional contacts are linear, Hertz-Mindlin's are not) and the bonds. The stage
therefore runs, on the same specimens (the same seeds), three models of the shear test at the
calibrated optimum: Hertz-Mindlin with the extension's damping, the linear law with bonds that
hold nothing (``LINEAR_BASELINE_Pa``: every bond breaks at the first shear), and the bonded soil
at each sigma_b. The difference between the first two is the contact law's share of the cohesion,
the rest the bonds'. The line c = a + b sigma_b (least squares) runs through the linear baseline
(at sigma_b = 0) and the bonded runs, and is solved for the lab's cohesion. Its form is tested: when
its lack of fit against the replicates' pure error is significant (the cohesion bends), sigma_b is
read instead off the broken line through the mean cohesions, between the two strengths that bracket
the lab's, with the interval of strengths at which the broken line is not told from the lab's
cohesion (by the seeds' own broken lines, paired, and the lab's se). The ridge is then simulated with that sigma_b, on
the same seed as the Hertz-Mindlin ridge, and the two remaining heights are set against the field's.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import statsmodels.api as sm
from scipy import stats

from soilstudy import ridge_models
from soilstudy.errors import ConfigError, did_you_mean
from soilstudy.lack_of_fit import lack_of_fit
from soilstudy.points import Point

KEYS = {"bond_strengths_Pa", "seeds", "numerical_damping", "anchored_base", "anchored_ends"}
# the bonded soil poured through the funnel, on this many seeds (default 3); the ridge verification's models
# and strength sweep (soilstudy.ridge_models; none when left out)
OPTIONAL_KEYS = {"repose_seeds", "ridge"}
REPOSE_STAGE = "extension (bonded repose)"
# A bond strength that holds nothing (1e-12 N on a 1 mm radius): the bonded model's linear contact
# law with every bond broken by the first shear. A strength of 0 would mean Hertz-Mindlin.
LINEAR_BASELINE_Pa = 1e-6
RIDGE_STAGE = "extension (bonded ridge)"  # the stage the bonded ridge is counted under, in the study too


@dataclass
class ExtensionConfig:
    bond_strengths_Pa: list[float]
    seeds: int
    numerical_damping: float
    anchored_base: bool
    anchored_ends: bool
    repose_seeds: int = 3
    ridge: ridge_models.RidgeConfig | None = None


def parse(table: dict, where: str) -> ExtensionConfig:
    """The [extension] section of a study config; a ConfigError names the key to fix."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: [extension] must be a table of {', '.join(sorted(KEYS))} "
                          f"(got {type(table).__name__} {table!r})")
    unknown, missing = set(table) - KEYS - OPTIONAL_KEYS, KEYS - set(table)
    if unknown or missing:
        raise ConfigError(f"{where} [extension]: " + "; ".join(
            ([f"unknown key(s) {', '.join(sorted(unknown))}{did_you_mean(unknown, KEYS | OPTIONAL_KEYS)}"]
             if unknown else [])
            + ([f"missing key(s) {', '.join(sorted(missing))}"] if missing else [])))
    s = table["bond_strengths_Pa"]
    if not isinstance(s, list) or len(s) < 1 or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                                                 and v > 1e3 * LINEAR_BASELINE_Pa for v in s) \
            or sorted(set(s)) != list(s):
        raise ConfigError(f"{where} [extension] bond_strengths_Pa must list at least one strength above "
                          f"{1e3 * LINEAR_BASELINE_Pa:g} Pa, ascending, none twice (got {s!r})")
    if not isinstance(table["seeds"], int) or isinstance(table["seeds"], bool) or table["seeds"] < 1:
        raise ConfigError(f"{where} [extension] seeds must be a whole number of at least 1")
    d = table["numerical_damping"]
    if not isinstance(d, int | float) or isinstance(d, bool) or not 0 <= d <= 0.9:
        raise ConfigError(f"{where} [extension] numerical_damping must lie in [0, 0.9] (got {d!r})")
    for k in ("anchored_base", "anchored_ends"):
        if not isinstance(table[k], bool):
            raise ConfigError(f"{where} [extension] {k} must be true or false (got {table[k]!r})")
    r = table.get("repose_seeds", 3)
    if not isinstance(r, int) or isinstance(r, bool) or r < 0:
        raise ConfigError(f"{where} [extension] repose_seeds must be a whole number of at least 0 (0: no bonded "
                          f"funnel; got {r!r})")
    ridge = ridge_models.parse(table["ridge"], where) if table.get("ridge", False) is not False else None
    return ExtensionConfig([float(v) for v in s], int(table["seeds"]), float(d), table["anchored_base"],
                           table["anchored_ends"], r, ridge)


@dataclass
class Calibration:
    intercept_kPa: float
    slope_kPa_per_Pa: float
    r2: float
    n: int
    strength_Pa: float  # the bond strength at which the line meets the lab's cohesion
    strength_se_Pa: float  # delta method: the line's covariance and the lab cohesion's se
    interpolated: bool  # inside the strengths simulated
    # The check on the line's form: sigma_b read off the broken line through the mean cohesion at each
    # strength, between the two strengths whose means lie either side of the lab's cohesion. None when
    # no pair of neighbours, or more than one, does.
    bracketed_strength_Pa: float | None = None
    # Fieller's 95 % interval for sigma_b (the strengths whose line value is within t * its se of the lab's
    # cohesion), None when it is unbounded (the slope is not told from zero at 95 %) or the line has no residual
    strength_ci95_Pa: tuple[float, float] | None = None
    # the two neighbouring strengths whose mean cohesions lie either side of the lab's: they bound sigma_b
    # whatever the form between them (None with bracketed_strength_Pa)
    bracket_Pa: tuple[float, float] | None = None
    # The line's lack of fit against the pure error of the replicated strengths: F, its two df and p.
    # None when it cannot be tested (two strengths, no replicate, or replicates that agree exactly).
    lack_of_fit: dict | None = None
    # The strength the ridge is simulated with: the line's, or the broken line's when the line's lack of
    # fit is significant (p < LACK_OF_FIT_ALPHA) and one pair of neighbours brackets the lab's cohesion
    chosen_strength_Pa: float = math.nan
    chosen_by: str = "line"
    # the mean cohesion at each strength simulated, [(sigma_b in Pa, kPa), ...]: the broken line's vertices
    strength_means_kPa: list[tuple[float, float]] | None = None
    # 95 % interval for the broken line's sigma_b (``_broken_line_interval``, its scatter the seeds' where
    # ``calibrate`` was given them): (low, high), an end None where the set reaches the strengths simulated;
    # None without a bracket or a pure error to measure the scatter by
    bracketed_ci95_Pa: tuple[float | None, float | None] | None = None

    def summary(self) -> str:
        where = "inside" if self.interpolated else "OUTSIDE"
        check = (f"; between its neighbours {self.bracketed_strength_Pa:.4g} Pa"
                 + ("" if self.bracketed_ci95_Pa is None else f" (95 % {interval_text(self.bracketed_ci95_Pa)})")
                 if self.bracketed_strength_Pa is not None else "")
        ci = ("" if self.n <= 2 else "; 95 % unbounded" if self.strength_ci95_Pa is None
              else "; 95 % {:.3g} to {:.3g} Pa".format(*self.strength_ci95_Pa))
        lof = ("" if self.lack_of_fit is None else "; lack of fit F = {F:.3g} on ({df_lack_of_fit}, {df_pure_error}) "
               "df, p = {p:.2g}".format(**self.lack_of_fit))
        return (f"c = {self.intercept_kPa:.2f} + {1e3 * self.slope_kPa_per_Pa:.4f} sigma_b/kPa (R2 {self.r2:.3f}, "
                f"n = {self.n}): sigma_b = {self.strength_Pa:.4g} Pa (se {self.strength_se_Pa:.2g}{ci}), {where} "
                f"the strengths simulated{check}{lof}; used: {self.chosen_strength_Pa:.4g} Pa ({self.chosen_by})")


def interval_text(ci: tuple[float | None, float | None]) -> str:
    """An interval whose ends may be open: "a to b Pa", with "below/above the strengths simulated"."""
    lo = "below the strengths simulated" if ci[0] is None else f"{ci[0]:.3g}"
    hi = "above the strengths simulated" if ci[1] is None else f"{ci[1]:.3g} Pa"
    return f"{lo} to {hi}"


def calibrate(strengths, cohesions, target_kPa: float, target_se_kPa: float = 0.0, seeds=None) -> Calibration:
    """The bond strength whose cohesion, on the least-squares line c = a + b sigma_b, is ``target_kPa``.
    With ``seeds`` (each run's), the broken line's interval takes its scatter from the seeds, paired
    (``_broken_line_interval``): a specimen shared by a seed's strengths and a scatter that differs
    between strengths are then in it."""
    x, y = np.asarray(strengths, float), np.asarray(cohesions, float)
    ok = np.isfinite(x) & np.isfinite(y)
    sd = None if seeds is None else np.asarray(seeds)[ok]
    x, y = x[ok], y[ok]
    if len(np.unique(x)) < 2:
        raise ValueError(f"the cohesion is known at {len(np.unique(x))} bond strength(s); a line needs two")
    fit = sm.OLS(y, sm.add_constant(x)).fit()
    a, b = (float(v) for v in fit.params)
    if not b > 0:
        raise ValueError(f"the cohesion does not rise with the bond strength (slope {b:.3g} kPa/Pa)")
    s = (target_kPa - a) / b
    cov = fit.cov_params() if len(x) > 2 else np.zeros((2, 2))  # two points: a line with no residual
    var = (cov[0, 0] + s * s * cov[1, 1] + 2 * s * cov[0, 1] + target_se_kPa ** 2) / (b * b)
    ci = _fieller(a, b, cov, len(x) - 2, target_kPa, target_se_kPa) if len(x) > 2 else None
    levels = np.unique(x)
    means = np.array([y[x == v].mean() for v in levels])
    broken, bracket = _bracketed(levels, means, target_kPa)
    lof = _lack_of_fit(x, y, fit)
    bent = lof is not None and lof["p"] < LACK_OF_FIT_ALPHA and broken is not None
    by_seed = None if sd is None else pd.DataFrame({"seed": sd, "x": x, "y": y}).pivot_table(
        index="seed", columns="x", values="y", aggfunc="mean").reindex(columns=levels).to_numpy(float)
    bci = None if broken is None or lof is None else _broken_line_interval(
        levels, means, np.array([(x == v).sum() for v in levels]), lof["ss_pure_error"] / lof["df_pure_error"],
        lof["df_pure_error"], broken, target_kPa, target_se_kPa, by_seed=by_seed)
    return Calibration(a, b, float(fit.rsquared), int(len(x)), float(s), float(math.sqrt(max(var, 0.0))),
                       bool(x.min() <= s <= x.max()), broken, ci, bracket, lof,
                       broken if bent else float(s), "broken line" if bent else "line",
                       [(float(v), float(m)) for v, m in zip(levels, means, strict=True)], bci)


LACK_OF_FIT_ALPHA = 0.05  # the line is rejected for the broken line below this p of its lack of fit


def _lack_of_fit(x: np.ndarray, y: np.ndarray, line) -> dict | None:
    """The line's lack of fit against one mean per strength (``lack_of_fit``); None where it cannot be
    tested: fewer than three strengths, no replicate, or replicates that agree to rounding (an F against
    no pure error is not a test of the form)."""
    lof = lack_of_fit(x, y, line, LACK_OF_FIT_ALPHA) if len(np.unique(x)) >= 3 else None
    return None if lof is None or lof.ss_pure_error == 0 else asdict(lof)


def _fieller(a: float, b: float, cov: np.ndarray, df: int, target: float, target_se: float,
             level: float = 0.95) -> tuple[float, float] | None:
    """Fieller's interval for the x at which a + b x = target: the x with (a + b x - target)^2 <= t^2 var,
    var = var(a + b x) + target_se^2 (the lab's se taken as known, t on the line's residual df).

    The delta method's se assumes the slope is known well; with the specimen's scatter of the bonded
    cell it is not, and the ratio's distribution is then skewed or has no finite bounds, which only
    this interval shows. None when the set is unbounded (b^2 <= t^2 var(b))."""
    t2 = stats.t.ppf(0.5 + level / 2, df) ** 2
    A = b * b - t2 * cov[1, 1]
    if not A > 0:
        return None
    B = 2 * ((a - target) * b - t2 * cov[0, 1])
    C = (a - target) ** 2 - t2 * (cov[0, 0] + target_se ** 2)
    r = math.sqrt(max(B * B - 4 * A * C, 0.0))  # >= 0: the point estimate lies inside
    return (float((-B - r) / (2 * A)), float((-B + r) / (2 * A)))


def _bracketed(xs: np.ndarray, means: np.ndarray, target_kPa: float):
    """(the strength at which the broken line through the mean cohesion ``means`` at the strengths ``xs``
    (ascending) meets the target, the two strengths around it) if it meets it once (between one pair of
    neighbours), else (None, None)."""
    d = means - target_kPa
    hits = [(v, (v, v)) for v in xs[d == 0]]  # a mean on the target is one meeting, not one for each of its pairs
    hits += [(xs[i] - d[i] * (xs[i + 1] - xs[i]) / (d[i + 1] - d[i]), (xs[i], xs[i + 1]))
             for i in np.flatnonzero(d[:-1] * d[1:] < 0)]
    if len(hits) != 1:
        return None, None
    v, (lo, hi) = hits[0]
    return float(v), (float(lo), float(hi))


def _broken_line_interval(xs: np.ndarray, means: np.ndarray, counts: np.ndarray, s2: float, df: int,
                          estimate: float, target: float, target_se: float, level: float = 0.95,
                          per_segment: int = 4001, by_seed: np.ndarray | None = None):
    """The strengths around ``estimate`` at which the broken line through ``means`` is not told from the
    target at ``level``: (m(x) - target)^2 <= t^2 var(m(x)), with m(x) = (1 - w) m_i + w m_{i+1} between
    neighbours. Without ``by_seed``, var = (1 - w)^2 s2 / n_i + w^2 s2 / n_{i+1} + target_se^2 (``s2``
    the pooled pure error on ``df``): right for independent runs of one scatter. With ``by_seed`` (seeds
    x strengths, NaN where a seed did not run), each seed's own broken line m_s(x) between the
    neighbours it ran at, var = var_s(m_s(x)) / k + target_se^2 on k - 1 df (k such seeds): a seed's
    specimen, shared by its strengths, and a scatter that differs between strengths then count as
    they are (on planted data the pooled form covered 0.8 with a seed effect: tests/test_extension.py).
    Fieller's test inverted, segment by segment, on a grid of ``per_segment`` points each; the
    connected set holding the estimate, an end None where it reaches the first or last strength."""
    w = np.linspace(0.0, 1.0, per_segment)
    grid, inside = [], []
    for i in range(len(xs) - 1):
        m = (1 - w) * means[i] + w * means[i + 1]
        if by_seed is None:
            t2 = stats.t.ppf(0.5 + level / 2, df) ** 2
            var = s2 * ((1 - w) ** 2 / counts[i] + w ** 2 / counts[i + 1]) + target_se ** 2
        else:
            pair = by_seed[:, [i, i + 1]]
            pair = pair[np.isfinite(pair).all(axis=1)]
            k = len(pair)
            if k < 2:  # no seed scatter to measure this segment by: nothing in it is told from the target
                t2, var = 1.0, np.full_like(w, np.inf)
            else:
                t2 = stats.t.ppf(0.5 + level / 2, k - 1) ** 2
                ms = (1 - w)[None, :] * pair[:, :1] + w[None, :] * pair[:, 1:]
                var = ms.var(axis=0, ddof=1) / k + target_se ** 2
        grid.append(xs[i] + w * (xs[i + 1] - xs[i]))
        inside.append((m - target) ** 2 <= t2 * var)
    grid, inside = np.concatenate(grid), np.concatenate(inside)
    k = int(np.argmin(np.abs(grid - estimate)))
    lo = hi = k
    while lo > 0 and inside[lo - 1]:
        lo -= 1
    while hi < len(grid) - 1 and inside[hi + 1]:
        hi += 1
    return (None if lo == 0 and inside[0] else float(grid[lo]),
            None if hi == len(grid) - 1 and inside[-1] else float(grid[hi]))


def line_points(table: pd.DataFrame) -> pd.DataFrame:
    """The runs the line is fitted to, with their place on it: ``strength_Pa`` is a bonded run's sigma_b
    and 0 for the linear law without bonds; the Hertz-Mindlin runs are not on the line."""
    on_line = table[table["model"] != "hertz_mindlin"]
    return on_line.assign(strength_Pa=on_line["bond_strength_Pa"].where(on_line["model"] == "bonded", 0.0))


def _paired(table: pd.DataFrame, model: str, strength: float, base: pd.Series | None) -> dict:
    """Mean and sd over the seeds of one model's cohesion, and of its difference from ``base`` (by seed)."""
    rows = table[(table["model"] == model) & (table["bond_strength_Pa"] == strength)].set_index("seed")
    c = rows["cohesion_kPa"].dropna()
    d = (c - base.reindex(c.index)).dropna() if base is not None else c.iloc[:0]
    return {"model": model, "bond_strength_Pa": strength, "n": int(len(c)),
            "cohesion_mean_kPa": float(c.mean()) if len(c) else None,
            "cohesion_sd_kPa": float(c.std(ddof=1)) if len(c) > 1 else None,
            "minus_reference_mean_kPa": float(d.mean()) if len(d) else None,
            "minus_reference_sd_kPa": float(d.std(ddof=1)) if len(d) > 1 else None}


def shares(table: pd.DataFrame) -> list[dict]:
    """The cohesion of each model, with the contact law's share (linear minus Hertz-Mindlin, seed by seed)
    and each strength's bonds' share (bonded minus linear, seed by seed)."""
    by_seed = {m: table[table["model"] == m].set_index("seed")["cohesion_kPa"] for m in ("hertz_mindlin", "linear")}
    out = [_paired(table, "hertz_mindlin", 0.0, None),
           _paired(table, "linear", LINEAR_BASELINE_Pa, by_seed["hertz_mindlin"])]
    strengths = sorted(table.loc[table["model"] == "bonded", "bond_strength_Pa"].unique())
    return out + [_paired(table, "bonded", float(s), by_seed["linear"]) for s in strengths]


def same_specimens(table: pd.DataFrame) -> bool:
    """Whether every seed's runs, all models and strengths, started from one prepared packing: each has a
    specimen hash (the periodic cell records one; the ring prepares each run's specimen anew and does
    not) and a seed's runs share it."""
    hashes = table["specimen_hash"] if "specimen_hash" in table else pd.Series(dtype=object)
    if hashes.isna().any() or hashes.empty:
        return False
    return bool((table.groupby("seed")["specimen_hash"].nunique() == 1).all())


def shear_points(ext: ExtensionConfig, contact: dict, seeds: list[int]) -> list:
    """The extension's shear runs at ``contact``: each model and strength on every seed."""
    damping = {"numerical_damping": ext.numerical_damping}
    return [Point(label, contact, seed, {**damping, "bond_strength_Pa": s}) for _, label, s in _models(ext)
            for seed in seeds]


def _models(ext: ExtensionConfig) -> list[tuple[str, str, float]]:
    return [("hertz_mindlin", "Hertz-Mindlin", 0.0), ("linear", "linear law, no bonds", LINEAR_BASELINE_Pa)] + \
        [("bonded", f"bonds {s:g} Pa", s) for s in ext.bond_strengths_Pa]


def run(ext: ExtensionConfig, runner, contact: dict, next_seed, ridge_seed: int | None, target, ridge_measured_m):
    """The extension's runs and analysis: (record for the summary, table of the shear runs)."""
    points = shear_points(ext, contact, [next_seed() for _ in range(ext.seeds)])
    rec, table, rdoc = calibrate_on_shear(ext, runner, points, contact,
                                          lambda: ridge_seed if ridge_seed is not None else next_seed(), target)
    if rdoc is not None:
        run_ridge(rec, rdoc, runner, ridge_measured_m, start_ridges(ext, runner, contact, rdoc))
    return rec, table


def calibrate_on_shear(ext: ExtensionConfig, runner, points: list, contact: dict, ridge_seed, target):
    """Run the shear ``points`` and calibrate sigma_b on the lab's cohesion: (record, table of the
    shear runs, document of the bonded ridge, or None when there is no strength to simulate).
    ``ridge_seed()`` gives the ridge's seed, asked for only when there is a ridge to run."""
    test = runner.cfg.shear_test  # the study's shear test: the split ring or the periodic cell
    done = runner.evaluate("extension", points, tests=(test,))  # a failed run is retried once, as elsewhere
    kind = {label: m for m, label, _ in _models(ext)}
    rows = [{"model": kind[pr.point.label], "bond_strength_Pa": pr.point.extra["bond_strength_Pa"],
             "seed": pr.point.seed, "cohesion_kPa": pr.responses["cohesion_kPa"],
             "friction_angle_deg": pr.responses["friction_angle_deg"],
             "bonds_made": pr.runs[test].metrics.get("bonds_made"),
             "particles": pr.runs[test].metrics.get("particles"),
             "specimen_hash": pr.runs[test].metrics.get("specimen_hash"), "missing": "; ".join(pr.missing)}
            for pr in done]
    table = pd.DataFrame(rows)
    seeds = list(dict.fromkeys(p.seed for p in points))
    rec = {"bond_strengths_Pa": ext.bond_strengths_Pa, "seeds": seeds, "numerical_damping": ext.numerical_damping,
           "anchored_base": ext.anchored_base, "anchored_ends": ext.anchored_ends, "target_cohesion_kPa": target.value,
           "target_cohesion_se_kPa": target.se, "linear_baseline_Pa": LINEAR_BASELINE_Pa, "shares": shares(table),
           "same_specimens": same_specimens(table)}
    on_line = line_points(table)
    try:
        cal = calibrate(on_line["strength_Pa"], on_line["cohesion_kPa"], target.value, target.se, on_line["seed"])
    except ValueError as exc:
        rec["calibration_failed"] = str(exc)
        return rec, table, None
    rec["calibration"] = cal.__dict__
    if cal.chosen_strength_Pa <= 0:
        rec["calibration_failed"] = (f"the {cal.chosen_by} meets the lab's cohesion at sigma_b = "
                                     f"{cal.chosen_strength_Pa:.3g} Pa: the soil without bonds is already as cohesive")
        return rec, table, None
    seed = ridge_seed()
    rec["ridge"] = {"seed": seed}
    rdoc = runner.doc("ridge", contact, seed, extra={"numerical_damping": ext.numerical_damping,
                                                     "bond_strength_Pa": cal.chosen_strength_Pa,
                                                     "anchored_base": ext.anchored_base,
                                                     "anchored_ends": ext.anchored_ends})
    return rec, table, rdoc


REFERENCE_RIDGE = "anchored_hertz_mindlin_ridge"  # the extension record's key of the reference ridge


def reference_doc(ext: ExtensionConfig, runner, contact: dict, seed: int) -> dict | None:
    """The Hertz-Mindlin ridge held as the bonded one is (``anchored_base``, ``anchored_ends``) on its
    seed, so that the bonds' share of the change is told from the holding's; None when nothing is held
    (the paper's ridge is that reference)."""
    if not (ext.anchored_base or ext.anchored_ends):
        return None
    return runner.doc("ridge", contact, seed, extra={"anchored_base": ext.anchored_base,
                                                     "anchored_ends": ext.anchored_ends})


def start_ridges(ext: ExtensionConfig, runner, contact: dict, rdoc: dict) -> dict | None:
    """Start the bonded ridge ``rdoc`` and its reference (``reference_doc``, on its seed) ahead;
    returns the reference's document, or None when there is none."""
    hdoc = reference_doc(ext, runner, contact, rdoc["seed"])
    runner.ahead([rdoc] + ([hdoc] if hdoc else []))
    return hdoc


def run_ridge(rec: dict, rdoc: dict, runner, ridge_measured_m: float, hdoc: dict | None = None):
    """The bonded ridge's run ``rdoc`` and the reference ridge's ``hdoc`` (``reference_doc``; started
    ahead or not), as the stage ``RIDGE_STAGE``, into the extension's record."""
    rec["ridge"].update(ridge_record(runner.collect(rdoc, RIDGE_STAGE, "bonded ridge"), ridge_measured_m))
    if hdoc is not None:
        rec[REFERENCE_RIDGE] = {"seed": hdoc["seed"], **ridge_record(
            runner.collect(hdoc, RIDGE_STAGE, "anchored Hertz-Mindlin ridge"), ridge_measured_m)}


RIDGE_HEIGHTS = ("height_moulded_m", "height_before_m", "height_after_m")
RIDGE_HOLDS = ("bonds_made", "bonds_before_scraper", "bonds_at_end", "anchored_clumps", "anchored_end_clumps")
RIDGE_DEFAULTS = {"anchored_end_clumps": 0}  # metrics that runs of older ridge scripts lack, and their value there


def ridge_record(rr, ridge_measured_m: float, keys=RIDGE_HEIGHTS + RIDGE_HOLDS) -> dict:
    """One ridge run for the summary: status, the measured height, the run's ``keys`` and its relative
    error, when it ran."""
    out = {"status": rr.status, "reason": rr.reason, "measured_m": ridge_measured_m, "run_dir": rr.run_dir}
    if rr.ok:
        m = rr.metrics
        out.update({k: m.get(k, RIDGE_DEFAULTS[k]) if k in RIDGE_DEFAULTS else m[k] for k in keys})
        out["relative_error_pct"] = 100 * abs(m["height_after_m"] - ridge_measured_m) / ridge_measured_m
    return out


def run_repose(rec: dict, runner, contact: dict, seeds: list[int], target) -> dict | None:
    """The bonded soil at its calibrated strength poured through the funnel on ``seeds``: is its angle of
    repose the lab's? ``pour``'s record, stored under ``rec["repose"]``; None when no strength was
    calibrated."""
    strength = (rec.get("calibration") or {}).get("chosen_strength_Pa")
    if "calibration_failed" in rec or not strength or not seeds:
        return None
    rec["repose"] = pour(runner, contact, strength, rec["numerical_damping"], seeds, target, REPOSE_STAGE)
    return rec["repose"]


def pour(runner, contact: dict, strength: float, damping: float, seeds: list[int], target, stage: str,
         activation_Pa: float | None = None, max_sim_time_s: float | None = None) -> dict:
    """A bonded soil (``contact``, bonds of ``strength``, made under ``activation_Pa`` where given, else at
    rest) poured through the funnel on ``seeds`` (at most ``max_sim_time_s`` of flow where given, else the
    study's), counted under ``stage``: ``repose_record`` of its runs."""
    extra = {"bond_strength_Pa": strength, "numerical_damping": damping,
             **({} if activation_Pa is None else {"activation_Pa": activation_Pa}),
             **({} if max_sim_time_s is None else {"max_sim_time_s": max_sim_time_s})}
    docs = [runner.doc("repose", contact, s, extra) for s in seeds]
    results = runner.results(stage, docs)
    for r in results:
        runner.note_warnings(stage, "bonded repose", "repose", r)
    return repose_record(strength, seeds, results, target, runner.folder)


def repose_record(strength: float, seeds: list[int], results, target, folder: Path) -> dict:
    """The record of a bonded soil's funnel runs (``results``, one per seed): each run's angle, or why
    it has none (a bonded charge may hold in the funnel), and its warnings; their mean against the lab's
    angle (``target``: its value and se), and whether the lab's angle lies within the 95 % interval of
    the difference (the pours' seed scatter of the mean and the lab's se together, t on n - 1 df; None
    below two angles). ``all_poured`` says whether every run gave an angle: a soil that holds in the
    funnel on one seed does not pour reliably, whatever the others give."""
    runs = [{"seed": seed, "status": r.status, "repose_angle_deg": r.metrics.get("repose_angle_deg") if r.ok else None,
             "reason": "" if r.ok else r.reason, "warnings": list(r.warnings) if r.ok else [],
             "run": os.path.relpath(r.run_dir, folder) if r.run_dir else ""}
            for seed, r in zip(seeds, results, strict=True)]
    angles = [x["repose_angle_deg"] for x in runs if x["repose_angle_deg"] is not None]
    mean = float(np.mean(angles)) if angles else None
    sd = float(np.std(angles, ddof=1)) if len(angles) > 1 else None
    half = None if sd is None else float(stats.t.ppf(0.975, len(angles) - 1) * math.hypot(sd / math.sqrt(len(angles)),
                                                                                        target.se))
    return {"bond_strength_Pa": strength, "seeds": list(seeds), "runs": runs, "measured": len(angles),
            "all_poured": len(angles) == len(runs), "repose_angle_deg_mean": mean, "repose_angle_deg_sd": sd,
            "target_deg": target.value, "target_se_deg": target.se,
            "error_pct": 100 * (mean - target.value) / target.value if mean is not None else None,
            "half_width_deg": half, "meets": None if half is None else bool(abs(mean - target.value) <= half)}
