"""The standard study committed under results/default: a fresh clone finds every run it needs in the
folder (nothing is simulated again), and the notebook reads the folder by default."""

import json
import shutil

import pytest
from conftest import ROOT, execute_notebook

from soilstudy import study

STANDARD = ROOT / "results" / "default"
finished = pytest.mark.skipif(not (STANDARD / "summary.json").exists(), reason="no finished standard study committed")


@finished
def test_the_committed_standard_study_reruns_without_simulating(tmp_path, monkeypatch):
    copy = tmp_path / "default"
    shutil.copytree(STANDARD, copy, ignore=shutil.ignore_patterns("figures"))
    asked = []

    def submit(self, doc):  # a run the folder lacks: the study would simulate it
        asked.append(f"{doc['test']} seed {doc['seed']}")
        raise RuntimeError(f"the committed study lacks a run: {asked[-1]}")

    monkeypatch.setattr(study.Runner, "_submit", submit)
    res = study.run_study(study.load_config(ROOT / "study.toml"), copy)
    assert asked == []
    committed = json.loads((STANDARD / "summary.json").read_text())
    assert res.runner_stats["executed"] == 0 and res.runner_stats["reused"] == committed["runs"]["reused"] \
        + committed["runs"]["executed"]
    assert res.optimum.natural == pytest.approx(committed["optimum"], rel=1e-5)
    assert res.runner_stats["reused_near_max_rel"] <= 1e-5


@finished
def test_the_notebook_reads_the_committed_standard_study_by_default():
    assert execute_notebook("study.ipynb") == 4
