"""Stored runs carried over to the keys of the current scripts, where the change cannot alter them.

A run's folder is keyed by its document and the version of every file it executes
(``simulate.params_hash``). A change to the validation alone (``params.py``, a
``schema_<test>.py``), to comments, or to the progress lines a script prints on stderr changes
the keys of runs whose simulation it leaves as it was: ``validate`` returns the document
unchanged, so a run whose document still validates and whose executed code (the test's script
and the modules it imports, other than the validation files) is the same program at ``since``
and now would give the same result. The same program: equal syntax trees once comments and
progress lines are left out (``program``); a progress line is a ``print(..., file=sys.stderr)``
statement, or an ``if`` that only prints them and whose condition calls nothing but PURE's
functions, of expressions that neither assign, unpack nor yield; not the first statement of a
body, nor inside a try; in a module that rebinds none of the names it relies on. What the rule
cannot see is whether a line can fail (an index into an empty list, a format of None): the
scripts' progress lines read only values their own code computes and reads too. Such runs are renamed to their new key; any other run is left where it is, with the reason,
and the study reruns it.
"""

from __future__ import annotations

import ast
import json
import subprocess
import tarfile
import tempfile
from dataclasses import dataclass
from pathlib import Path

from soilstudy import simulate
from soilstudy.errors import SoilstudyError

VALIDATION = ("params.py",)  # with every schema_<test>.py that the executed code does not import from
# calls a progress line's condition may make: none of them changes the state of a simulation
PURE = {"len", "abs", "int", "float", "round", "min", "max", "sum", "str", "isinstance"}


def _prints_on_stderr(node: ast.stmt) -> bool:
    """``print(..., file=sys.stderr, ...)`` as a statement, of pure arguments."""
    call = node.value if isinstance(node, ast.Expr) else None
    return (isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id == "print"
            and any(k.arg == "file" and ast.unparse(k.value) == "sys.stderr" for k in call.keywords)
            and all(_pure(a) for a in call.args) and all(_pure(k.value) for k in call.keywords))


def _joins_text(func: ast.expr) -> bool:
    """``"...".join`` or ``"...".format``."""
    return (isinstance(func, ast.Attribute) and func.attr in ("join", "format")
            and isinstance(func.value, ast.Constant) and isinstance(func.value.value, str))


# what a progress line's expressions may not hold: an assignment, an unpacking or a generator that
# uses up an iterator, a yield that would turn a function into a generator, a lambda
IMPURE = (ast.NamedExpr, ast.Starred, ast.Yield, ast.YieldFrom, ast.Await, ast.Lambda, ast.GeneratorExp,
          ast.ListComp, ast.SetComp, ast.DictComp)


def _pure(expr: ast.expr) -> bool:
    """No call in ``expr`` but to a function of PURE or a text's join, nothing of IMPURE."""
    for n in ast.walk(expr):
        if isinstance(n, IMPURE):
            return False
        if isinstance(n, ast.Call) and not (isinstance(n.func, ast.Name) and n.func.id in PURE
                                            or _joins_text(n.func)):
            return False
    return True


class _Progress(ast.NodeTransformer):
    """Drops the progress lines: prints on stderr, and ifs with a pure condition that only print. Not the
    first statement of a module, class or function (it would hide a docstring or a __future__ import),
    nor any statement of a try's body (a line that raised would take the except branch)."""

    def generic_visit(self, node):
        super().generic_visit(node)
        keep_first = isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
        for field in ("body", "orelse", "finalbody"):
            stmts = getattr(node, field, None)
            if isinstance(node, ast.Try | ast.TryStar) and field == "body":
                continue
            if isinstance(stmts, list) and stmts and isinstance(stmts[0], ast.stmt):
                kept = [s for k, s in enumerate(stmts)
                        if (keep_first and field == "body" and k == 0) or not self._progress(s)]
                setattr(node, field, kept or ([] if field != "body" else [ast.Pass()]))
        return node

    @staticmethod
    def _progress(s: ast.stmt) -> bool:
        if _prints_on_stderr(s):
            return True
        return (isinstance(s, ast.If) and _pure(s.test) and not s.orelse
                and all(isinstance(b, ast.Pass) for b in s.body))


def _rebinds(tree: ast.Module) -> bool:
    """Whether the module binds a name a progress line relies on: print, sys or one of PURE."""
    names = {"print", "sys", *PURE}
    for n in ast.walk(tree):
        if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store | ast.Del) and n.id in names:
            return True
        if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) and n.name in names:
            return True
        if isinstance(n, ast.arg) and n.arg in names:
            return True
        if isinstance(n, ast.alias) and (n.asname or n.name.split(".")[0]) in names and n.name != "sys":
            return True
        if isinstance(n, ast.Global | ast.Nonlocal) and names & set(n.names):
            return True
    return False


def program(source: bytes) -> str:
    """The program a script's ``source`` runs: its syntax tree without comments and progress lines. A
    source that does not compile, or that rebinds a name progress lines rely on, is its own text."""
    try:
        compile(source, "<script>", "exec", dont_inherit=True)
        tree = ast.parse(source)
    except (SyntaxError, ValueError):
        return source.decode(errors="replace")  # not a program: compared as text
    if _rebinds(tree):
        return source.decode(errors="replace")
    return ast.dump(_Progress().visit(tree), include_attributes=False)


@dataclass
class Outcome:
    run: str
    new: str | None  # the folder's new name, None when it is left
    reason: str = ""


def _schemas_imported(sources: dict[str, bytes]) -> set[str]:
    """The ``schema_<test>.py`` files that the executed code imports names from (``ridge.py`` takes the
    blade's geometry from ``schema_ridge.py``): those are executed code too, not validation alone."""
    out = set()
    for src in sources.values():
        for n in ast.walk(ast.parse(src)):
            mods = [n.module] if isinstance(n, ast.ImportFrom) and n.module else \
                [a.name for a in n.names] if isinstance(n, ast.Import) else []
            out |= {f"{m}.py" for m in mods if m.startswith("schema_")}
    return out


def _executed(test: str, scripts: Path) -> dict[str, bytes]:
    files = simulate.script_files(test, scripts)
    names = [n for n in files if n not in VALIDATION and not n.startswith("schema_")]
    code = {n: (scripts / n).read_bytes() for n in names}
    return code | {n: (scripts / n).read_bytes() for n in sorted(_schemas_imported(code)) if n in files}


def rekey(runs_dir: Path, old_scripts: Path, dry_run: bool = False) -> list[Outcome]:
    """Rename the folders of ``runs_dir`` keyed under ``old_scripts`` to the current keys, where sound."""
    out = []
    for d in sorted(p for p in Path(runs_dir).iterdir() if p.is_dir()):
        try:
            doc = json.loads((d / "params.json").read_text())
            test = doc["test"]
        except (OSError, ValueError, KeyError, TypeError):
            out.append(Outcome(d.name, None, "no readable params.json"))
            continue
        if not (d / "result.json").exists():
            out.append(Outcome(d.name, None, "unfinished (no result.json)"))
            continue
        new_key = f"{test}-{simulate.params_hash(doc)}"
        if d.name == new_key:
            out.append(Outcome(d.name, None, "already keyed under the current scripts"))
            continue
        try:
            old_key = f"{test}-{simulate.params_hash(doc, old_scripts)}"
        except OSError as exc:
            out.append(Outcome(d.name, None, f"the old scripts lack a file of the {test} test ({exc.filename})"))
            continue
        if d.name != old_key:
            out.append(Outcome(d.name, None, "not keyed under the old scripts"))
            continue
        old, new = _executed(test, old_scripts), _executed(test, simulate.SCRIPTS)
        changed = sorted(n for n in set(old) | set(new)
                         if n not in old or n not in new or program(old[n]) != program(new[n]))
        if changed:
            out.append(Outcome(d.name, None, f"executed code changed: {', '.join(changed)}"))
            continue
        try:
            simulate.validate(doc)
        except simulate.ParameterError as exc:
            out.append(Outcome(d.name, None, f"its document no longer validates: {exc}"))
            continue
        target = d.with_name(new_key)
        if target.exists():
            out.append(Outcome(d.name, None, f"{target.name} exists already"))
            continue
        if not dry_run:
            d.rename(target)
        out.append(Outcome(d.name, target.name))
    return out


def scripts_at(rev: str, into: Path) -> Path:
    """``yade_scripts/`` as it was at git revision ``rev``, extracted under ``into``."""
    root = simulate.ROOT
    with tempfile.TemporaryFile() as fh:
        p = subprocess.run(["git", "-C", str(root), "archive", rev, "yade_scripts"], stdout=fh,
                           stderr=subprocess.PIPE, text=False)
        if p.returncode != 0:
            msg = p.stderr.decode(errors="replace").strip().splitlines()
            raise SoilstudyError(f"cannot read yade_scripts at {rev!r}: {msg[-1] if msg else 'git failed'}")
        fh.seek(0)
        with tarfile.open(fileobj=fh) as tar:
            tar.extractall(into, filter="data")
    return into / "yade_scripts"
