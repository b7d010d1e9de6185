"""Stored runs keep their results across a change to the validation alone (soilstudy.rekey)."""

import fcntl
import json
import os
import shutil

import pytest

from soilstudy import cli, rekey, simulate


def _old_scripts(tmp_path, edit: dict[str, str]):
    """A copy of yade_scripts/ with a line appended to each file named in ``edit``: a comment, unless
    the line is code (it starts with ``code:``)."""
    old = tmp_path / "old_scripts"
    shutil.copytree(simulate.SCRIPTS, old, ignore=shutil.ignore_patterns("__pycache__"))
    for name, line in edit.items():
        text = line[len("code:"):] if line.startswith("code:") else f"# {line}"
        (old / name).write_text((old / name).read_text() + f"\n{text}\n")
    return old


def _stored(runs, doc, scripts, result=True):
    d = runs / f"{doc['test']}-{simulate.params_hash(doc, scripts)}"
    d.mkdir(parents=True)
    (d / "params.json").write_text(json.dumps(doc))
    if result:
        (d / "result.json").write_text(json.dumps({"status": "ok", "metrics": {"x": 1.0}}))
    return d


def test_a_test_schema_changes_the_version_of_that_test_alone(tmp_path):
    old = _old_scripts(tmp_path, {"schema_ridge.py": "a new ridge key"})
    assert simulate.script_version("ridge", old) != simulate.script_version("ridge")
    for t in ("repose", "shear", "contact"):
        assert simulate.script_version(t, old) == simulate.script_version(t)
    old2 = _old_scripts(tmp_path / "2", {"params.py": "a common key"})
    assert all(simulate.script_version(t, old2) != simulate.script_version(t) for t in simulate.TESTS)


def test_the_version_follows_the_scripts_text_even_at_the_same_size_and_instant(tmp_path):
    old = _old_scripts(tmp_path, {})
    before = simulate.script_version("shear", old)
    assert before == simulate.script_version("shear")
    st = (old / "bonds.py").stat()
    text = (old / "bonds.py").read_text()
    assert "SETTLE_CHUNK = 500" in text
    (old / "bonds.py").write_text(text.replace("SETTLE_CHUNK = 500", "SETTLE_CHUNK = 600"))
    os.utime(old / "bonds.py", ns=(st.st_atime_ns, st.st_mtime_ns))  # same size, same mtime: only the text differs
    assert (old / "bonds.py").stat().st_size == st.st_size
    assert simulate.script_version("shear", old) != before
    # a new local import is followed into the module it names
    (old / "extra_helper.py").write_text("X = 1\n")
    (old / "bonds.py").write_text("import extra_helper\n" + text)
    with_import = simulate.script_version("shear", old)
    assert "extra_helper.py" in simulate.script_files("shear", old)
    (old / "extra_helper.py").write_text("X = 2\n")
    assert simulate.script_version("shear", old) != with_import


def test_a_validation_change_keeps_the_runs_and_a_script_change_does_not(tmp_path):
    old = _old_scripts(tmp_path, {"params.py": "validation only", "repose.py": "code:RETIRED = 1"})
    runs = tmp_path / "study" / "runs"
    shear = simulate.build_params("shear", "smoke", 3)
    repose = simulate.build_params("repose", "smoke", 3)
    d_shear, d_repose = _stored(runs, shear, old), _stored(runs, repose, old)
    unfinished = _stored(runs, simulate.build_params("shear", "smoke", 4), old, result=False)
    assert d_shear.name != f"shear-{simulate.params_hash(shear)}"  # the keys did change
    out = {o.run: o for o in rekey.rekey(runs, old)}
    moved = runs / f"shear-{simulate.params_hash(shear)}"
    assert out[d_shear.name].new == moved.name and not d_shear.exists()
    assert json.loads((moved / "result.json").read_text())["metrics"] == {"x": 1.0}
    assert out[d_repose.name].new is None and out[d_repose.name].reason == "executed code changed: repose.py"
    assert d_repose.exists()
    assert out[unfinished.name].new is None and unfinished.exists()
    again = {o.run: o for o in rekey.rekey(runs, old)}  # a second pass renames nothing
    assert again[moved.name].reason == "already keyed under the current scripts"


def test_a_schema_the_script_takes_code_from_is_executed_code(tmp_path):
    # ridge.py takes the blades' geometry from schema_ridge.py: a change to its code may change a ridge
    old = _old_scripts(tmp_path, {"schema_ridge.py": "code:RETIRED = 1", "schema_repose.py": "code:RETIRED = 1"})
    runs = tmp_path / "study" / "runs"
    ridge, repose = simulate.build_params("ridge", "smoke", 3), simulate.build_params("repose", "smoke", 3)
    d_ridge, d_repose = _stored(runs, ridge, old), _stored(runs, repose, old)
    out = {o.run: o for o in rekey.rekey(runs, old)}
    assert out[d_ridge.name].new is None and out[d_ridge.name].reason == "executed code changed: schema_ridge.py"
    assert d_ridge.exists()
    # repose.py takes nothing from its schema: the change is validation alone
    assert out[d_repose.name].new == f"repose-{simulate.params_hash(repose)}"
    # a comment in schema_ridge.py leaves the program as it was
    old2 = _old_scripts(tmp_path / "2", {"schema_ridge.py": "a comment"})
    runs2 = tmp_path / "study2" / "runs"
    d2 = _stored(runs2, ridge, old2)
    (o,) = rekey.rekey(runs2, old2)
    assert o.new == f"ridge-{simulate.params_hash(ridge)}" and not d2.exists()


def test_a_document_that_no_longer_validates_is_left(tmp_path):
    old = _old_scripts(tmp_path, {"params.py": "validation only"})
    runs = tmp_path / "study" / "runs"
    doc = simulate.build_params("ridge", "smoke", 1)
    doc["geometry"]["retired_key"] = 1.0  # a key the current schema no longer has
    d = _stored(runs, doc, old)
    (o,) = rekey.rekey(runs, old)
    assert o.new is None and "no longer validates" in o.reason and "retired_key" in o.reason and d.exists()


def test_cli_rekey_errors_are_one_line_and_exit_2(tmp_path, capsys):
    assert cli.main(["rekey", str(tmp_path), "--since", "HEAD"]) == 2
    assert "not a study folder" in capsys.readouterr().err
    (tmp_path / "runs").mkdir()
    assert cli.main(["rekey", str(tmp_path), "--since", "no-such-revision"]) == 2
    err = capsys.readouterr().err
    assert "cannot read yade_scripts at 'no-such-revision'" in err and len(err.strip().splitlines()) == 1
    with open(tmp_path / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert cli.main(["rekey", str(tmp_path), "--since", "HEAD"]) == 2
        assert "a study is running in this folder" in capsys.readouterr().err


@pytest.mark.parametrize("test", simulate.TESTS)
def test_every_test_document_validates_with_its_own_schema(test):
    doc = simulate.build_params(test, "smoke", 1)
    own = set(simulate.PARAMS.test_schema(test).SECTIONS)
    assert "geometry" in own and own <= set(doc)
    other = next(t for t in simulate.TESTS if t != test)
    doc["geometry"] = simulate.build_params(other, "smoke", 1)["geometry"]
    with pytest.raises(simulate.ParameterError, match="geometry: unknown key"):
        simulate.validate(doc)


def _program_is_the_same(old: str, new: str) -> bool:
    return rekey.program(old.encode()) == rekey.program(new.encode())


BASE = """import sys
def run(O, n):
    for k in range(n):
        O.step()
    return O.time
"""


@pytest.mark.parametrize("new, same", [
    # a comment, a progress line, and a progress line behind a pure condition: the same program
    (BASE.replace("O.step()", "O.step()  # one step"), True),
    (BASE.replace("    return", "    print(f'done at {O.time:.3f} s', file=sys.stderr, flush=True)\n    return"), True),
    (BASE.replace("O.step()", "O.step()\n        if k % 100 == 0 and len(str(k)) < 9:\n"
                  "            print(f'{k} of {n}', file=sys.stderr)"), True),
    # a print on stdout, a condition that calls a method, a print that calls one, a changed number:
    # each could change what the run does or writes, so the runs are left for the study to rerun
    (BASE.replace("    return", "    print('done')\n    return"), False),
    (BASE.replace("O.step()", "O.step()\n        if O.check():\n            print('x', file=sys.stderr)"), False),
    (BASE.replace("    return", "    print(f'{O.pop()}', file=sys.stderr)\n    return"), False),
    (BASE.replace("O.step()", "O.step()\n        if (m := k) % 100 == 0:\n            print(m, file=sys.stderr)"),
     False),
    (BASE.replace("range(n)", "range(n + 1)"), False),
    # lines that would change what runs: a yield (a generator), an unpacking or a generator that uses up
    # an iterator
    (BASE.replace("    return", "    print((yield), file=sys.stderr)\n    return"), False),
    (BASE.replace("    return", "    print(*O.items, file=sys.stderr)\n    return"), False),
    (BASE.replace("    return", "    print(sum(x for x in O.items), file=sys.stderr)\n    return"), False),
])
def test_comments_and_progress_lines_keep_the_program_and_anything_else_does_not(new, same):
    assert _program_is_the_same(BASE, new) is same


PRINT = "print('line', file=sys.stderr)"


@pytest.mark.parametrize("old, new", [
    # before a docstring, the line would make it none
    ('def f():\n    "doc"\n    return 1\nimport sys\n', f'def f():\n    {PRINT}\n    "doc"\n    return 1\nimport sys\n'),
    # inside a try, a line that raised would take the except branch
    ("import sys\ntry:\n    x = 1\nexcept ValueError:\n    x = 2\n",
     f"import sys\ntry:\n    {PRINT}\n    x = 1\nexcept ValueError:\n    x = 2\n"),
    # a module whose print or sys is not the builtin's
    ("import sys\ndef print(*a, **k):\n    open('out.txt', 'w')\nx = 1\n",
     f"import sys\ndef print(*a, **k):\n    open('out.txt', 'w')\n{PRINT}\nx = 1\n"),
    ("import io as sys\nx = 1\n", f"import io as sys\n{PRINT}\nx = 1\n"),
    # a line before `global` does not compile
    ("import sys\ndef f():\n    x = 0\n    global G\n    G = 1\n",
     "import sys\ndef f():\n    x = 0\n    print(G, file=sys.stderr)\n    global G\n    G = 1\n"),
])
def test_a_print_where_it_could_change_the_run_is_not_a_progress_line(old, new):
    assert not _program_is_the_same(old, new)


def test_a_progress_line_added_to_a_script_keeps_its_runs(tmp_path):
    # the old scripts lack a progress line the current repose script prints: its runs are carried over
    old = tmp_path / "old_scripts"
    shutil.copytree(simulate.SCRIPTS, old, ignore=shutil.ignore_patterns("__pycache__"))
    text = (old / "repose.py").read_text()
    line = next(s for s in text.splitlines() if s.strip().startswith('print(f"funnel: stopped at'))
    cut = text.index(line)
    end = text.index("\n", text.index("file=sys.stderr", cut)) + 1
    (old / "repose.py").write_text(text[:cut] + text[end:])
    runs = tmp_path / "study" / "runs"
    doc = simulate.build_params("repose", "smoke", 3)
    d = _stored(runs, doc, old)
    assert d.name != f"repose-{simulate.params_hash(doc)}"
    (o,) = rekey.rekey(runs, old)
    assert o.new == f"repose-{simulate.params_hash(doc)}", o.reason
