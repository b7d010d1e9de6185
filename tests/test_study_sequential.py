"""The study on the sequential route, with real YADE runs (tests/data/tiny_sequential.toml): its
start, its confirmation at the posterior median, its report, and a second start that simulates
nothing and gives the same answer."""

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import config_text, needs_yade

from soilstudy import study
from soilstudy.errors import ConfigError

TINY = Path(__file__).parent / "data" / "tiny_sequential.toml"


@needs_yade
@pytest.mark.xdist_group("tiny-sequential")
def test_the_sequential_route_runs_resumes_and_reports(tmp_path, monkeypatch):
    cfg = study.load_config(TINY)
    assert cfg.method == "sequential"
    res = study.run_study(cfg, tmp_path / "seq")
    runs = res.route.calibration.runs
    assert len(runs) == 6 and list(runs["iteration"]) == [0, 0, 0, 0, 1, 1]
    centre = runs[np.isclose(runs["friction_soil"].astype(float), 0.55)]
    assert len(centre) >= 2 and centre["seed"].nunique() == len(centre)  # the replicates: one point, two specimens
    assert runs["seed"].is_unique
    assert runs["repose_angle_deg"].notna().all() and runs["friction_angle_deg"].notna().all()
    batch = runs[runs["iteration"] == 1]["friction_soil"].astype(float)
    assert batch.nunique() == 2  # the kriging believer sent the batch's second point elsewhere
    samples = res.route.calibration.posterior.samples["friction_soil"]
    assert res.route.optimum["friction_soil"] == pytest.approx(float(samples.median()))
    assert res.route.contact["friction_soil"] == res.route.optimum["friction_soil"]
    assert res.route.contact["rolling_soil"] == cfg.fixed["rolling_soil"]
    summary = json.loads((tmp_path / "seq" / "summary.json").read_text())
    assert summary["route"] == "sequential" and summary["runs"]["calibration_runs"] == 6
    assert summary["confirmation"]["repose_angle_deg"]["n"] == 1
    # the tiny runs' heaps are far below the lab's 32 deg: no tolerance is met, the budget ends the route
    assert summary["stopped"] == "budget" and summary["runs"]["executed"] == 2 * 7
    text = (tmp_path / "seq" / "report.md").read_text()
    assert text.index("## The calibrated material") < text.index("## 1. What the targets identify")

    asked = []

    def submit(self, doc):
        asked.append(doc["test"])
        raise RuntimeError("a second start simulated a run")

    monkeypatch.setattr(study.Runner, "_submit", submit)
    again = study.run_study(study.load_config(TINY), tmp_path / "seq")
    assert asked == [] and again.runner_stats["executed"] == 0
    assert again.route.optimum == pytest.approx(res.route.optimum, rel=1e-9)


def test_a_bad_calibration_section_names_the_key(tmp_path):
    base = config_text("tests/data/tiny_sequential.toml")
    for bad, words in (('method = "sequential"', 'method = "bayes"'), ('factors = ["friction_soil"]', 'factors = ["mu"]'),
                       ("replicates = 2", "replicates = 1"), ("budget = 6", "budget = -3")):
        assert bad in base, bad  # the case must change the config
        p = tmp_path / "bad.toml"
        p.write_text(base.replace(bad, words))
        with pytest.raises(ConfigError, match=r"\[calibration\]"):
            study.load_config(p)
