"""Stored runs keep their results across a change to the validation alone (soilstudy.rekey)."""

import fcntl
import json
import os
import shutil

import pytest

from soilstudy import cli, rekey, simulate


def _old_scripts(tmp_path, edit: dict[str, str]):
    """A copy of yade_scripts/ with a comment line appended to each file named in ``edit``."""
    old = tmp_path / "old_scripts"
    shutil.copytree(simulate.SCRIPTS, old, ignore=shutil.ignore_patterns("__pycache__"))
    for name, line in edit.items():
        (old / name).write_text((old / name).read_text() + f"\n# {line}\n")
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
    old = _old_scripts(tmp_path, {"params.py": "validation only", "repose.py": "the repose script changed"})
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
