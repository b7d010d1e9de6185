"""Parameter tables for ``yade-batch``, YADE's own way of running many jobs.

``write_table`` turns a design (one row per job, columns named like ``--set`` keys) into
``<test>.table`` in YADE's batch format (first line the column names, ``description``
names the job, ``!THREADS`` the threads per job) and ``base.json``, the complete
parameter document that every row modifies. Each row is validated here, so a bad value
fails before any YADE process starts. ``yade_scripts/batch.py`` is the job script::

    yade-batch -j 2 --job-threads 1 --log DIR/runs/@.log DIR/repose.table yade_scripts/batch.py

Each job writes ``DIR/runs/<description>/params.json`` and ``result.json`` (the same
result document as ``soilstudy simulate``). ``yade-batch`` and the ``yade`` processes it
starts open YADE's usual servers (HTTP 9080, console 9000, XML-RPC 21000); the study's
own runner does not (see ``soilstudy.simulate``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from soilstudy import simulate
from soilstudy.errors import ParameterError


def _literal(value) -> str:
    """A table cell as a Python literal (yade-batch evaluates the cells)."""
    if isinstance(value, bool):
        return repr(value)
    if isinstance(value, int | float):
        v = float(value)
        if not math.isfinite(v):
            raise ParameterError(f"a table value must be finite, not {value!r}")
        return repr(int(v)) if v.is_integer() and isinstance(value, int) else repr(v)
    return repr(str(value))


def write_table(test: str, design: pd.DataFrame, out_dir: str | Path, fidelity: str = "smoke",
                seed: int = 1, threads: int = 1) -> Path:
    """Write ``out_dir/<test>.table`` and ``out_dir/base.json``; returns the table's path.

    ``design`` has one row per job; its columns are parameter keys as ``--set`` takes them
    (``friction_soil``, ``n_particles``, ...), plus optional ``seed`` and ``description``.
    """
    if design.empty:
        raise ParameterError("the design has no rows: give one row per job")
    short = simulate.short_keys()
    cols = []
    for col in design.columns:
        if col in ("seed", "description"):
            continue
        key = simulate.ALIASES.get(col, col)
        if key not in short:
            raise ParameterError(f"column {col!r} is not a parameter key; use one of: "
                                 + ", ".join(sorted(short)))
        cols.append((col, key))
    base = simulate.build_params(test, fidelity, seed)
    lines = ["description seed " + " ".join(k for _, k in cols) + " !THREADS"]
    names = set()
    for i, row in enumerate(design.to_dict("records"), start=1):
        name = str(row.get("description", f"{test}-{i:03d}"))
        if not name.replace("-", "").replace("_", "").replace(".", "").isalnum() or name in names:
            raise ParameterError(f"row {i}: description {name!r} must be unique and made of letters, digits, - _ .")
        names.add(name)
        row_seed = int(row.get("seed", seed + i - 1))
        overrides = {k: row[c] for c, k in cols}
        try:
            doc = simulate.apply_overrides({**base, "seed": row_seed}, overrides)
            simulate.validate(doc)
        except ParameterError as exc:
            raise ParameterError(f"row {i} ({name}): {exc}") from None
        lines.append(" ".join([name, str(row_seed)] + [_literal(row[c]) for c, _ in cols] + [str(threads)]))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "base.json").write_text(json.dumps(base, indent=2), encoding="utf-8")
    (out / "runs").mkdir(exist_ok=True)
    table = out / f"{test}.table"
    table.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return table


def command(table: Path) -> str:
    """The yade-batch command line for a table: two jobs at a time, one thread each, logs in runs/."""
    table = Path(table).resolve()
    script = Path(__file__).resolve().parent.parent / "yade_scripts" / "batch.py"
    return f"yade-batch -j 2 --job-threads 1 --log {table.parent / 'runs' / '@.log'} {table} {script}"
