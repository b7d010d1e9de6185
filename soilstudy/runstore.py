"""The folder of a run under a study's ``runs/``: its key (``simulate.params_hash``) or, for a document
whose numbers differ from a stored run's in their last digits only, that stored run.

The settings of the later stages are computed from fitted models: the path from the screening model,
the surface from the path, the confirmation, the ridge and the extension from the optimum found by
SLSQP. Another machine or another version of NumPy computes them with other rounding: between two
machines of this kind the path's and the surface's settings differed by 2e-16 to 8e-16 (relative) and
the optimum by 7e-8, and every key changed with them. A stored run whose document equals the one asked
for except for numbers within ``REUSE_RTOL`` (relative) is the same simulation: the seed's scatter is
orders of magnitude larger than the effect of a change of 1e-5 in a contact parameter.
"""

from __future__ import annotations

import json
from pathlib import Path

from soilstudy import simulate

REUSE_RTOL = 1e-5  # the largest relative difference of two numbers of one run's documents


def _leaves(x, path=()):
    if isinstance(x, dict):
        for k in sorted(x):
            yield from _leaves(x[k], path + (k,))
    elif isinstance(x, list):
        yield path + (len(x),), None  # lists of other lengths differ
        for i, v in enumerate(x):
            yield from _leaves(v, path + (i,))
    else:
        yield path, x


def difference(a: dict, b: dict) -> float | None:
    """The largest relative difference of the real numbers of two documents, or None where they differ
    in anything else (a key, a string, a flag, a list's length, an integer such as a seed)."""
    la, lb = dict(_leaves(a)), dict(_leaves(b))
    if la.keys() != lb.keys():
        return None
    worst = 0.0
    for k, x in la.items():
        y = lb[k]
        if isinstance(x, float) and isinstance(y, float):
            if x != y:
                worst = max(worst, abs(x - y) / max(abs(x), abs(y)))
        elif x != y or type(x) is not type(y):
            return None
    return worst


class RunStore:
    """The runs of ``runs_dir``: ``folder(doc)`` is where the run of ``doc`` is or will be stored."""

    def __init__(self, runs_dir: Path, rtol: float = REUSE_RTOL):
        self.runs_dir, self.rtol = Path(runs_dir), rtol
        self._index: dict[str, list[tuple[Path, dict]]] | None = None  # test -> finished runs keyed as now
        self.near: dict[str, float] = {}  # folder name -> relative difference, for each run reused by nearness
        self._scanned: dict[Path, Path] = {}  # key -> the folder the index gave it (one scan per document)

    def _key(self, doc: dict) -> Path:
        return self.runs_dir / f"{doc['test']}-{simulate.params_hash(doc)}"

    def _build_index(self) -> dict[str, list[tuple[Path, dict]]]:
        index: dict[str, list[tuple[Path, dict]]] = {}
        for d in sorted(self.runs_dir.iterdir()):
            if not (d / "result.json").exists():
                continue
            try:
                doc = json.loads((d / "params.json").read_text())
                key = self._key(doc)
            except (OSError, ValueError, KeyError, TypeError):
                continue
            if key.name == d.name:  # keyed under the current scripts and package (else rekey or rerun)
                index.setdefault(doc["test"], []).append((d, doc))
        return index

    def folder(self, doc: dict) -> Path:
        key = self._key(doc)
        if (key / "result.json").exists():
            return key
        if key in self._scanned:
            return self._scanned[key]
        if self._index is None:  # the runs finished later by this study are found by their key
            self._index = self._build_index()
        best = None
        for d, stored in self._index.get(doc["test"], []):
            diff = difference(doc, stored)
            if diff is not None and diff <= self.rtol and (best is None or diff < best[0]):
                best = (diff, d)
        if best is None:
            self._scanned[key] = key
            return key
        self.near[best[1].name] = best[0]
        self._scanned[key] = best[1]
        return best[1]
