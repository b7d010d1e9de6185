"""Job script for ``yade-batch``: one row of a table written by ``soilstudy batch-table``.

    yade-batch -j 2 --job-threads 1 --log DIR/runs/@.log DIR/repose.table yade_scripts/batch.py

The row (found through YADE_BATCH=table:line, set by yade-batch) modifies DIR/base.json;
its columns are parameter keys of that document's sections. The complete document goes to
DIR/runs/<description>/params.json and the result beside it, as ``soilstudy simulate``
writes them. Runs with plain /usr/bin/python3 too (no socket), with YADE_BATCH set by hand.
"""

import ast
import importlib
import inspect
import json
import os
import sys

# yade-batch runs this file with execfile inside YADE's own globals, where __file__ is YADE's
HERE = os.path.dirname(os.path.abspath(inspect.getframeinfo(inspect.currentframe()).filename))
sys.path.insert(0, HERE)
import contact  # noqa: E402
import params  # noqa: E402


def table_row(spec: str) -> dict:
    """The cells of line ``N`` of ``TABLE`` (``spec`` = 'TABLE:N'), parsed as Python literals."""
    path, line = spec.rsplit(":", 1)
    rows = [ln.split("#", 1)[0].split() for ln in open(path, encoding="utf-8")]
    header = next(r for r in rows if r)
    cells = rows[int(line) - 1]
    if len(cells) != len(header):
        raise params.ParameterError(f"{path} line {line}: {len(cells)} cells for {len(header)} columns")
    return {h: (v if h == "description" else ast.literal_eval(v)) for h, v in zip(header, cells, strict=True)}


def apply_row(doc: dict, row: dict) -> dict:
    sections = {s: doc[s] for s in ("material", "contact", "geometry", "control")}
    for key, value in row.items():
        if key in ("description",) or key.startswith("!"):
            continue
        if key == "seed":
            doc["seed"] = value
            continue
        where = [s for s, sec in sections.items() if key in sec]
        if len(where) != 1:
            raise params.ParameterError(f"table column {key!r} is not a key of the {doc['test']} document")
        sections[where[0]][key] = value
        if key == "surface_energy_J_m2" and "adhesion" not in row:
            doc["contact"]["adhesion"] = float(value) > 0
    return params.validate(doc)


def main() -> None:
    spec = os.environ.get("YADE_BATCH", "")
    if not spec:
        sys.exit("YADE_BATCH is not set: run this script through yade-batch and a table from "
                 "'soilstudy batch-table'")
    row = table_row(spec)
    folder = os.path.dirname(os.path.abspath(spec.rsplit(":", 1)[0]))
    with open(os.path.join(folder, "base.json"), encoding="utf-8") as fh:
        doc = apply_row(json.load(fh), row)
    run_dir = os.path.join(folder, "runs", row["description"])
    os.makedirs(run_dir, exist_ok=True)
    pfile, rfile = os.path.join(run_dir, "params.json"), os.path.join(run_dir, "result.json")
    with open(pfile, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=2)
    test = importlib.import_module("contact_check" if doc["test"] == "contact" else doc["test"])
    sys.argv = [test.__file__, pfile, rfile]  # contact.main reads its two files from the command line
    contact.main(test.run, test.__file__)


if __name__ == "__main__":
    main()
