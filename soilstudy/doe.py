"""Designed experiments as DataFrames, in coded and natural units.

The design matrices come from pydoe (``pbdesign``, ``bbdesign``, ``ccdesign``); this
module adds what a practitioner expects around them: named factors with their ranges
read from a config file, natural-unit columns beside the coded ones, the standard
order, and a seeded randomized run order.

A design DataFrame has the columns ``std_order``, ``run_order``, one coded column
per factor named by its symbol (``X1``), one natural column per factor named by its
name (``friction_soil``) and, for screening designs, coded dummy columns.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pydoe

from soilstudy.errors import ConfigError, did_you_mean

_FACTOR_KEYS = {"symbol", "low", "high", "unit", "description"}


@dataclass(frozen=True)
class Factor:
    name: str
    symbol: str
    low: float
    high: float
    unit: str = "-"
    description: str = ""

    @property
    def center(self) -> float:
        return (self.low + self.high) / 2

    @property
    def half_range(self) -> float:
        return (self.high - self.low) / 2

    def to_coded(self, x):
        return (np.asarray(x, dtype=float) - self.center) / self.half_range

    def to_natural(self, c):
        c = np.asarray(c, dtype=float)  # the ends are exact: a design table shows 0.15, not 0.15000000000000002
        return np.where(c == -1, self.low, np.where(c == 1, self.high, self.center + c * self.half_range))


@dataclass(frozen=True)
class FactorSpace:
    factors: tuple[Factor, ...]

    def __post_init__(self):
        for attr in ("name", "symbol"):
            vals = [getattr(f, attr) for f in self.factors]
            dup = {v for v in vals if vals.count(v) > 1}
            if dup:
                raise ConfigError(f"factor {attr} {sorted(dup)[0]!r} is used twice; give each factor its own")

    @property
    def names(self) -> list[str]:
        return [f.name for f in self.factors]

    @property
    def symbols(self) -> list[str]:
        return [f.symbol for f in self.factors]

    def __getitem__(self, key: str) -> Factor:
        for f in self.factors:
            if key in (f.name, f.symbol):
                return f
        raise ConfigError(f"no factor named {key!r}; the factors are {', '.join(self.names)}")

    def subset(self, keys: Sequence[str]) -> FactorSpace:
        return FactorSpace(tuple(self[k] for k in keys))

    def with_range(self, key: str, low: float, high: float) -> FactorSpace:
        f = self[key]
        new = Factor(f.name, f.symbol, low, high, f.unit, f.description)
        _check_factor(new, "with_range")
        return FactorSpace(tuple(new if g is f else g for g in self.factors))

    def natural(self, coded: pd.DataFrame) -> pd.DataFrame:
        """Natural-unit columns (by name) from coded columns (by symbol)."""
        return pd.DataFrame({f.name: f.to_natural(coded[f.symbol]) for f in self.factors},
                            index=coded.index)

    def coded(self, natural: pd.DataFrame) -> pd.DataFrame:
        """Coded columns (by symbol) from natural-unit columns (by name)."""
        return pd.DataFrame({f.symbol: f.to_coded(natural[f.name]) for f in self.factors},
                            index=natural.index)


def _check_factor(f: Factor, where: str) -> None:
    for key in ("low", "high"):
        v = getattr(f, key)
        if not isinstance(v, int | float) or isinstance(v, bool) or not np.isfinite(v):
            raise ConfigError(f"{where}: factor {f.name!r}: {key} = {v!r} is not a number")
    if f.low >= f.high:
        raise ConfigError(f"{where}: factor {f.name!r}: low ({f.low}) must be below high ({f.high})")


def factor_space_from_mapping(table: Mapping, where: str = "config") -> FactorSpace:
    if not isinstance(table, Mapping) or not table:
        raise ConfigError(f"{where}: [factors] is missing or empty; add one [factors.NAME] table per factor")
    factors = []
    for name, spec in table.items():
        if not isinstance(spec, Mapping):
            raise ConfigError(f"{where}: factors.{name} must be a table with symbol, low and high")
        unknown = set(spec) - _FACTOR_KEYS
        if unknown:
            raise ConfigError(f"{where}: factors.{name}: unknown key(s) {', '.join(sorted(unknown))}"
                              f"{did_you_mean(unknown, _FACTOR_KEYS)}; allowed are {', '.join(sorted(_FACTOR_KEYS))}")
        for key in ("symbol", "low", "high"):
            if key not in spec:
                raise ConfigError(f"{where}: factors.{name}: '{key}' is missing")
        f = Factor(name, str(spec["symbol"]), spec["low"], spec["high"],
                   str(spec.get("unit", "-")), str(spec.get("description", "")))
        _check_factor(f, where)
        factors.append(Factor(f.name, f.symbol, float(f.low), float(f.high), f.unit, f.description))
    return FactorSpace(tuple(factors))


def load_toml(path: str | Path) -> dict:
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None


def load_factor_space(path: str | Path) -> FactorSpace:
    """The factor space of the ``[factors]`` table of a TOML file (``study.toml``)."""
    return factor_space_from_mapping(load_toml(path).get("factors"), str(path))


def _finish(coded: np.ndarray, space: FactorSpace, seed: int | None,
            dummy_names: Sequence[str] = ()) -> pd.DataFrame:
    cols = space.symbols + list(dummy_names)
    df = pd.DataFrame(coded, columns=cols)
    df = df.astype(float) + 0.0  # no negative zeros
    nat = space.natural(df)
    out = pd.concat([df, nat], axis=1)
    out.insert(0, "std_order", np.arange(1, len(out) + 1))
    order = np.arange(1, len(out) + 1)
    if seed is not None:
        order = np.random.default_rng(seed).permutation(len(out)) + 1
    out.insert(1, "run_order", order)
    return out


def plackett_burman(space: FactorSpace, n_columns: int | None = None, seed: int | None = 0,
                    dummy_prefix: str = "X") -> pd.DataFrame:
    """Plackett-Burman screening design for the factors of ``space`` plus dummy columns.

    ``n_columns`` is the number of design columns (factors + dummies); by default the
    smallest PB design that leaves at least one dummy column, e.g. 11 columns and 12
    runs for 7 factors (the paper's design). Dummy columns are named by continuing the
    factor symbols (``X8``...``X11``) and take no natural value.
    """
    k = len(space.factors)
    if n_columns is None:
        n_columns = k + 1
    if n_columns < k:
        raise ConfigError(f"a Plackett-Burman design with {n_columns} columns cannot hold {k} factors")
    m = pydoe.pbdesign(n_columns)
    runs = m.shape[0]
    # pbdesign returns the Hadamard matrix cut to n_columns; its row count is the run number
    total_cols = runs - 1
    if total_cols > n_columns:
        m = pydoe.pbdesign(total_cols)
    n_dummy = m.shape[1] - k
    dummies = [f"{dummy_prefix}{k + i + 1}" for i in range(n_dummy)]
    return _finish(m, space, seed, dummies)


def box_behnken(space: FactorSpace, center: int = 5, seed: int | None = 0) -> pd.DataFrame:
    """Box-Behnken design (3 to 7 factors) with ``center`` centre points (17 runs for 3 factors, 5 centres)."""
    if len(space.factors) < 3:
        raise ConfigError("a Box-Behnken design needs at least 3 factors")
    if center < 1:
        raise ConfigError("a Box-Behnken design needs at least one centre point for pure error")
    return _finish(pydoe.bbdesign(len(space.factors), center=center), space, seed)


def central_composite(space: FactorSpace, center: tuple[int, int] = (4, 4), alpha: str = "rotatable",
                      face: str = "circumscribed", seed: int | None = 0) -> pd.DataFrame:
    """Central composite design. ``alpha``: 'rotatable' or 'orthogonal'; ``face``:
    'circumscribed', 'inscribed' or 'faced'. Axial points of a circumscribed design lie
    outside the coded cube, so their natural values lie outside [low, high]."""
    if alpha not in ("rotatable", "orthogonal"):
        raise ConfigError("alpha must be 'rotatable' or 'orthogonal'")
    if face not in ("circumscribed", "inscribed", "faced"):
        raise ConfigError("face must be 'circumscribed', 'inscribed' or 'faced'")
    m = pydoe.ccdesign(len(space.factors), center=center, alpha=alpha, face=face)
    return _finish(m, space, seed)


def steepest_path(coefficients: Mapping[str, float], space: FactorSpace, *, step: float = 0.5,
                  n_steps: int = 5, direction: str = "ascent", origin: Mapping[str, float] | None = None,
                  include_origin: bool = True,
                  limits: Mapping[str, tuple[float, float]] | None = None) -> pd.DataFrame:
    """The path of steepest ascent (or descent) of a first-order model in coded units.

    ``coefficients`` maps factor symbol to its coded first-order coefficient. The step
    rule is Montgomery's (DAE, section 11.2): the factor with the largest |b| moves
    ``step`` coded units per step; every other factor moves ``step * b_j / |b_max|``, so
    the path is proportional to the gradient. Returns steps 0..n_steps (0 is the
    origin, the design centre unless ``origin`` gives coded coordinates) in coded and
    natural units. ``limits`` maps factor names to physical (natural) bounds; the path
    stops before the first step that would leave them (a friction coefficient below
    zero, a restitution above one).
    """
    if direction not in ("ascent", "descent"):
        raise ConfigError("direction must be 'ascent' or 'descent'")
    sub = space.subset(list(coefficients))
    b = np.array([coefficients[s] for s in sub.symbols], dtype=float)
    if not np.any(b):
        raise ConfigError("all coefficients are zero: there is no direction of steepest ascent")
    sign = 1.0 if direction == "ascent" else -1.0
    delta = sign * step * b / np.max(np.abs(b))
    x0 = np.array([(origin or {}).get(s, 0.0) for s in sub.symbols], dtype=float)
    first = 0 if include_origin else 1
    steps = np.arange(first, n_steps + 1)
    coded = x0 + steps[:, None] * delta
    df = pd.DataFrame(coded, columns=sub.symbols)
    out = pd.concat([df, sub.natural(df)], axis=1)
    out.insert(0, "step", steps)
    if limits:
        inside = np.ones(len(out), dtype=bool)
        for name, (lo, hi) in limits.items():
            if name in out:
                inside &= (out[name] >= lo).to_numpy() & (out[name] <= hi).to_numpy()
        stop = len(out) if inside.all() else int(np.argmin(inside))
        out = out.iloc[:stop].reset_index(drop=True)
    out.attrs["delta_coded"] = dict(zip(sub.symbols, delta, strict=True))
    return out
