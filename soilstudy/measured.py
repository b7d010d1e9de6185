"""The measured lab data: loading, checking, and the calibration targets they give.

Files (in ``data/measured/`` by default; see ``data/README.md`` for provenance):

- ``soil.csv``           quantity,value,unit,source: bulk density, moisture, Poisson, G
- ``particle_size.csv``  lower_mm,upper_mm,mass_percent,source (Table 1)
- ``direct_shear.csv``   normal_stress_kPa,replicate,ring_coefficient,dial_reading,source
                         (tau = k R, Eq. 1: k in kPa per 0.01 mm, R in 0.01 mm divisions)
- ``repose.csv``         replicate,angle_deg,source
- ``ridge.csv``          quantity,value,unit,source: ridge and scraper geometry, height after
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from soilstudy import mohr_coulomb
from soilstudy.errors import DataError
from soilstudy.tables import Column, header_of, read_quantities, read_table

DEFAULT_DIR = Path(__file__).resolve().parent.parent / "data" / "measured"

SOIL_UNITS = {"bulk_density": "kg/m3", "moisture_content": "percent", "poisson_ratio": "-",
              "shear_modulus": "Pa"}
RIDGE_UNITS = {"ridge_top_width": "m", "ridge_bottom_width": "m", "ridge_height": "m",
               "scraper_length": "m", "scraper_height": "m", "scraper_radius": "m",
               "scraper_depth": "m", "scraper_inclination": "deg", "forward_speed": "km/h",
               "remaining_height": "m"}


@dataclass(frozen=True)
class Soil:
    bulk_density_kg_m3: float
    moisture_percent: float
    poisson_ratio: float
    shear_modulus_Pa: float
    psd: pd.DataFrame  # lower_mm, upper_mm, mass_percent

    def psd_cumulative(self) -> tuple[np.ndarray, np.ndarray]:
        """Sizes (mm, ascending upper bounds, smallest lower bound first) and cumulative mass fraction."""
        p = self.psd.sort_values("lower_mm")
        sizes = np.concatenate([[p["lower_mm"].iloc[0]], p["upper_mm"].to_numpy()])
        cum = np.concatenate([[0.0], np.cumsum(p["mass_percent"].to_numpy()) / 100.0])
        return sizes, cum


@dataclass(frozen=True)
class Target:
    name: str
    value: float
    se: float
    ci95: tuple[float, float]
    unit: str
    n: int
    source: str


def _check_range(path, df, col, lo, hi, what):
    for line, v in zip(df.attrs["lines"], df[col], strict=True):
        if not lo <= v <= hi:
            raise DataError(f"{path}, line {line}, column '{col}': {v:g} is outside {lo:g}-{hi:g} ({what})")


def load_soil(directory: str | Path = DEFAULT_DIR) -> Soil:
    d = Path(directory)
    q = read_quantities(d / "soil.csv", SOIL_UNITS)
    path = d / "soil.csv"
    if not 200 <= q["bulk_density"] <= 3000:
        raise DataError(f"{path}: bulk_density {q['bulk_density']:g} kg/m3 is not a soil's (200-3000)")
    if not 0 <= q["moisture_content"] < 100:
        raise DataError(f"{path}: moisture_content {q['moisture_content']:g} % must be within 0-100")
    if not -1 < q["poisson_ratio"] < 0.5:
        raise DataError(f"{path}: poisson_ratio {q['poisson_ratio']:g} must lie between -1 and 0.5")
    if q["shear_modulus"] <= 0:
        raise DataError(f"{path}: shear_modulus must be greater than zero")
    ppath = d / "particle_size.csv"
    psd = read_table(ppath, [Column("lower_mm", positive=True), Column("upper_mm", positive=True),
                             Column("mass_percent", nonnegative=True), Column("source", "text")])
    for line, lo, hi in zip(psd.attrs["lines"], psd["lower_mm"], psd["upper_mm"], strict=True):
        if lo >= hi:
            raise DataError(f"{ppath}, line {line}: lower_mm {lo:g} must be below upper_mm {hi:g}")
    total = psd["mass_percent"].sum()
    if abs(total - 100) > 0.5:
        raise DataError(f"{ppath}: mass_percent adds up to {total:.2f}, not 100; check the classes")
    return Soil(q["bulk_density"], q["moisture_content"], q["poisson_ratio"], q["shear_modulus"], psd)


def load_direct_shear(path: str | Path) -> pd.DataFrame:
    """Direct-shear readings with ``shear_stress_kPa`` = k R computed (Eq. 1).

    Accepts either the raw columns (``ring_coefficient``, ``dial_reading``) or a
    ``shear_stress_kPa`` column; ``normal_stress_kPa`` is always needed, and at least
    two distinct normal stresses.
    """
    path = Path(path)
    cols = [Column("normal_stress_kPa", positive=True)]
    if {"ring_coefficient", "dial_reading"} <= set(header_of(path)):
        cols += [Column("ring_coefficient", positive=True), Column("dial_reading", nonnegative=True)]
    else:
        cols += [Column("shear_stress_kPa", nonnegative=True)]
    cols += [Column("replicate", "int", required=False), Column("source", "text", required=False)]
    df = read_table(path, cols, min_rows=3)
    if "ring_coefficient" in df:
        df["shear_stress_kPa"] = df["ring_coefficient"] * df["dial_reading"]
    top = mohr_coulomb.MAX_STRESS_KPA
    for col in ("normal_stress_kPa", "shear_stress_kPa"):
        for line, v in zip(df.attrs["lines"], df[col], strict=True):
            if v > top:
                what = (f"the shear stress k R = {v:g} kPa" if col == "shear_stress_kPa" and "ring_coefficient" in df
                        else f"column '{col}': {v:g} kPa")
                raise DataError(f"{path}, line {line}, {what} is beyond any soil's strength (at most {top:g} kPa, "
                                "1 GPa); check the value and its unit")
    if df["normal_stress_kPa"].nunique() < 2:
        raise DataError(f"{path}: every test is at {df['normal_stress_kPa'].iloc[0]:g} kPa; "
                        "an envelope needs tests at two or more normal stresses (usually 100-400 kPa)")
    return df


def load_repose(path: str | Path) -> pd.DataFrame:
    df = read_table(path, [Column("angle_deg", positive=True), Column("replicate", "int", required=False),
                           Column("source", "text", required=False)])
    _check_range(path, df, "angle_deg", 0, 90, "an angle of repose lies between 0 and 90 degrees")
    return df


def load_ridge(directory: str | Path = DEFAULT_DIR) -> dict[str, float]:
    path = Path(directory) / "ridge.csv"
    q = read_quantities(path, RIDGE_UNITS)
    if not q["ridge_bottom_width"] > q["ridge_top_width"] > 0:
        raise DataError(f"{path}: the ridge must be wider at the bottom than at the top, both above zero")
    if not 0 < q["remaining_height"] <= q["ridge_height"] * 1.05:
        raise DataError(f"{path}: remaining_height {q['remaining_height']:g} m must be above zero and "
                        f"not above the ridge height {q['ridge_height']:g} m")
    for k in ("ridge_height", "scraper_length", "scraper_height", "scraper_radius", "scraper_depth",
              "forward_speed"):
        if q[k] <= 0:
            raise DataError(f"{path}: {k} must be greater than zero")
    return q


def _mean_target(name, values, unit, source) -> Target:
    v = np.asarray(values, dtype=float)
    n = len(v)
    m = float(v.mean())
    se = float(v.std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
    h = float(stats.t.ppf(0.975, n - 1) * se) if n > 1 else float("nan")
    return Target(name, m, se, (m - h, m + h), unit, n, source)


def targets(directory: str | Path = DEFAULT_DIR) -> dict[str, Target]:
    """The calibration targets: repose angle (mean of replicates), friction angle and
    cohesion (Mohr-Coulomb fit of the direct-shear readings), each with its standard
    error and 95 % confidence interval."""
    d = Path(directory)
    rep = load_repose(d / "repose.csv")
    shear = load_direct_shear(d / "direct_shear.csv")
    mc = mohr_coulomb.fit(shear["normal_stress_kPa"], shear["shear_stress_kPa"])
    return {
        "repose_angle_deg": _mean_target("repose_angle_deg", rep["angle_deg"], "deg", "repose.csv"),
        "friction_angle_deg": Target("friction_angle_deg", mc.friction_angle_deg, mc.friction_angle_se,
                                     mc.friction_angle_ci95, "deg", mc.n, "direct_shear.csv"),
        "cohesion_kPa": Target("cohesion_kPa", mc.cohesion_kPa, mc.cohesion_se, mc.cohesion_ci95, "kPa",
                               mc.n, "direct_shear.csv"),
    }
