"""Parameter tables for yade-batch: written and checked here, one job run as yade-batch runs it."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from conftest import needs_yade

from soilstudy import batch, simulate
from soilstudy.errors import ParameterError

ROOT = Path(__file__).resolve().parent.parent


def test_table_in_yade_batch_format(tmp_path):
    design = pd.DataFrame({"friction": [0.3, 0.8], "rolling_soil": [0.05, 0.2], "n_particles": [600, 800]})
    table = batch.write_table("repose", design, tmp_path, seed=7)
    lines = table.read_text().splitlines()
    assert lines[0].split() == ["description", "seed", "friction_soil", "rolling_soil", "n_particles", "!THREADS"]
    assert lines[1].split() == ["repose-001", "7", "0.3", "0.05", "600", "1"]
    assert lines[2].split() == ["repose-002", "8", "0.8", "0.2", "800", "1"]
    base = json.loads((tmp_path / "base.json").read_text())
    assert simulate.validate(base)["test"] == "repose"
    assert "--log" in batch.command(table) and str(table.resolve()) in batch.command(table)


@pytest.mark.parametrize("design,msg", [
    (pd.DataFrame({"friction_soil": [0.3, -1.0]}), "row 2"),
    (pd.DataFrame({"glue": [1.0]}), "not a parameter key"),
    (pd.DataFrame({"friction_soil": [0.3, 0.4], "description": ["a", "a"]}), "unique"),
    (pd.DataFrame({"friction_soil": []}), "no rows"),
])
def test_bad_design_is_refused_before_any_table(tmp_path, design, msg):
    with pytest.raises(ParameterError, match=msg):
        batch.write_table("repose", design, tmp_path / "t")
    assert not (tmp_path / "t" / "repose.table").exists()


def test_cli_batch_table_missing_design_exits_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "soilstudy", "batch-table", "repose", str(tmp_path / "none.csv"),
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "no such design file" in r.stderr and "Traceback" not in r.stderr


@needs_yade
def test_job_script_runs_one_row_as_yade_batch_would(tmp_path):
    design = pd.DataFrame({"restitution_steel": [0.4, 0.8], "description": ["soft", "lively"]})
    table = batch.write_table("contact", design, tmp_path)
    env = {**os.environ, "YADE_BATCH": f"{table}:3"}  # line 3: the second job
    r = subprocess.run([simulate.YADE_PYTHON, str(ROOT / "yade_scripts" / "batch.py")], env=env,
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads((tmp_path / "runs" / "lively" / "result.json").read_text())
    assert res["status"] == "ok" and res["params"]["contact"]["restitution_steel"] == 0.8
    m = res["metrics"]  # the row's restitution reached the physics: rebound ~ e^2 = 0.64 on the wall
    assert m["rebound_ratio_wall"] == pytest.approx(0.64, rel=0.03)
    assert not (tmp_path / "runs" / "soft").exists()
