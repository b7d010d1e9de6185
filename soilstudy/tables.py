"""Reading CSV tables with checks that name the file, the row and the fix.

Every loader in the package goes through :func:`read_table`, so a user who brings a
malformed file gets the same kind of one-line message whatever the analysis.
Row numbers in messages are the line numbers of the file (the header is line 1,
comment lines starting with ``#`` are counted).
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from soilstudy.errors import DataError

# Unit suffixes that a column name may carry; a column whose base name matches an
# expected one but whose unit differs is reported as a unit error, not a missing column.
UNITS = (
    "kPa", "MPa", "Pa", "GPa", "psi", "deg", "rad", "mm", "cm", "m", "kg_m3", "g_cm3",
    "percent", "s", "J_m2", "div",
)
_UNIT_RE = re.compile(r"^(?P<base>.+?)_(?P<unit>" + "|".join(UNITS) + r")$")


@dataclass(frozen=True)
class Column:
    """One expected column: its name, its kind and the bounds its values must keep."""

    name: str
    kind: str = "number"  # "number", "int" or "text"
    positive: bool = False  # strictly > 0
    nonnegative: bool = False
    required: bool = True


def _split_unit(name: str) -> tuple[str, str | None]:
    m = _UNIT_RE.match(name)
    return (m["base"], m["unit"]) if m else (name, None)


def _data_lines(path: Path) -> list[tuple[int, list[str]]]:
    """Rows of the file with their 1-based line numbers, comments and blank lines skipped."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise DataError(f"{path}: file not found; check the path") from None
    except UnicodeDecodeError:
        raise DataError(f"{path}: not a UTF-8 text file; save it as CSV (UTF-8)") from None
    except IsADirectoryError:
        raise DataError(f"{path}: is a folder, not a CSV file") from None
    rows = []
    for lineno, fields in enumerate(csv.reader(text.splitlines()), start=1):
        if not fields or all(not f.strip() for f in fields):
            continue
        if fields[0].lstrip().startswith("#"):
            continue
        rows.append((lineno, [f.strip() for f in fields]))
    return rows


def header_of(path: str | Path) -> list[str]:
    """The column names of a CSV file (comment lines skipped)."""
    rows = _data_lines(Path(path))
    if not rows:
        raise DataError(f"{path}: the file is empty; it needs a header line and data rows")
    return rows[0][1]


def read_table(path: str | Path, columns: Iterable[Column], *, min_rows: int = 1,
               allow_extra: bool = True) -> pd.DataFrame:
    """Read a CSV file and check it against ``columns``.

    Raises :class:`DataError` with a one-line message for: a missing file, an empty
    file, duplicated headers, a column whose unit differs from the expected one, a
    missing column, a row with the wrong number of cells, an empty or non-numeric
    cell, NaN or infinity, a value out of bounds, or too few rows.
    """
    path = Path(path)
    columns = list({c.name: c for c in reversed(list(columns))}.values())[::-1]  # a column asked twice is read once
    rows = _data_lines(path)
    if not rows:
        raise DataError(f"{path}: the file is empty; it needs a header line and data rows")
    header_line, header = rows[0]
    seen: dict[str, int] = {}
    for i, name in enumerate(header):
        if not name:
            raise DataError(f"{path}, line {header_line}: header cell {i + 1} is empty; name every column")
        if name in seen:
            raise DataError(f"{path}, line {header_line}: column '{name}' appears twice in the header; "
                            "keep one and rename or delete the other")
        seen[name] = i
    by_base = {_split_unit(h)[0]: h for h in header}
    missing = []
    for col in columns:
        if col.name in seen:
            continue
        base, unit = _split_unit(col.name)
        if unit is not None and base in by_base and _split_unit(by_base[base])[1] is not None:
            found = by_base[base]
            raise DataError(f"{path}, line {header_line}: column '{found}' is in "
                            f"{_split_unit(found)[1]}, but this file needs '{col.name}' "
                            f"(convert the values to {unit} and rename the column)")
        if col.required:
            missing.append(col.name)
    if missing:
        raise DataError(f"{path}: missing column(s) {', '.join(repr(m) for m in missing)}; "
                        f"the header has {', '.join(header)}")
    if not allow_extra:
        known = {c.name for c in columns}
        extra = [h for h in header if h not in known]
        if extra:
            raise DataError(f"{path}: unknown column(s) {', '.join(extra)}; "
                            f"allowed are {', '.join(sorted(known))}")
    data_rows = rows[1:]
    if len(data_rows) < min_rows:
        raise DataError(f"{path}: {len(data_rows)} data row(s); at least {min_rows} needed")
    out: dict[str, list] = {c.name: [] for c in columns if c.name in seen}
    lines = []
    for lineno, fields in data_rows:
        if len(fields) != len(header):
            raise DataError(f"{path}, line {lineno}: {len(fields)} cells but the header has "
                            f"{len(header)}; check for a missing or extra comma")
        lines.append(lineno)
        for col in columns:
            if col.name not in seen:
                continue
            raw = fields[seen[col.name]]
            out[col.name].append(_convert(path, lineno, col, raw))
    df = pd.DataFrame(out)
    df.attrs["source_file"] = str(path)
    df.attrs["lines"] = lines
    return df


def _convert(path: Path, lineno: int, col: Column, raw: str):
    where = f"{path}, line {lineno}, column '{col.name}'"
    if raw == "":
        raise DataError(f"{where}: the cell is empty; fill it in or delete the row")
    if col.kind == "text":
        return raw
    try:
        value = float(raw)
    except ValueError:
        raise DataError(f"{where}: '{raw}' is not a number") from None
    if not np.isfinite(value):
        raise DataError(f"{where}: '{raw}' is not a finite number; replace it with a measured value "
                        "or delete the row")
    if col.kind == "int":
        if value != int(value):
            raise DataError(f"{where}: '{raw}' must be a whole number")
        value = int(value)
    if col.positive and value <= 0:
        raise DataError(f"{where}: {raw} must be greater than zero")
    if col.nonnegative and value < 0:
        raise DataError(f"{where}: {raw} must not be negative")
    return value


def read_quantities(path: str | Path, expected: Mapping[str, str]) -> dict[str, float]:
    """Read a ``quantity,value,unit,source`` file and check each expected quantity's unit.

    ``expected`` maps quantity name to its unit. Returns ``{quantity: value}``.
    """
    df = read_table(path, [Column("quantity", "text"), Column("value"), Column("unit", "text"),
                           Column("source", "text")])
    lines = df.attrs["lines"]
    names = list(df["quantity"])
    for i, q in enumerate(names):
        if names.index(q) != i:
            raise DataError(f"{path}, line {lines[i]}: quantity '{q}' is given twice; keep one")
    values = {}
    for q, unit in expected.items():
        if q not in names:
            raise DataError(f"{path}: quantity '{q}' (in {unit}) is missing; add a row for it")
        i = names.index(q)
        if df["unit"][i] != unit:
            raise DataError(f"{path}, line {lines[i]}: '{q}' is in '{df['unit'][i]}', "
                            f"expected '{unit}'; convert it")
        values[q] = float(df["value"][i])
    return values


def steady(value, digits: int = 10):
    """``value`` rounded to ``digits`` significant digits, for printing.

    The last bits of a least-squares result differ from machine to machine (the BLAS
    kernels sum in different orders). A value that sits exactly on a rounding edge of
    its printed form (2.89225 printed with four decimals) would then print differently
    on different machines; rounding it first to ten significant digits removes that
    noise, so the printed digits are the same everywhere. Non-numbers and non-finite
    values are returned unchanged.
    """
    if not isinstance(value, float | np.floating):
        return value
    v = float(value)
    return float(f"{v:.{digits}g}") if math.isfinite(v) and v != 0 else v
