import json
import subprocess
import sys

import pytest


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "soilstudy", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_mc_fit_json(root):
    r = run("mc-fit", root / "data/measured/direct_shear.csv", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert round(d["friction_angle_deg"], 2) == 28.13
    assert round(d["cohesion_kPa"], 2) == 32.31
    assert set(d["ci95"]) == {"cohesion_kPa", "friction_angle_deg"}
    assert "p" in d["curvature"] and "significant" in d["curvature"]


def test_screen_json(root):
    r = run("screen", root / "data/paper/table3_plackett_burman.csv", "--response", "repose_angle_deg",
            "--factors", "X1,X2,X3,X4,X5,X6,X7", "--dummies", "X8,X9,X10,X11", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    rows = {row["source"]: row for row in d["anova"]}
    assert round(rows["X1"]["sum_sq"], 3) == 91.135
    assert set(rows["X1"]) == {"source", "sum_sq", "df", "mean_sq", "F", "p"}
    assert d["significant"] == ["X1", "X2", "X3"]


def test_rsm_and_optimize_json(root):
    f = root / "data/paper/table8_box_behnken.csv"
    r = run("rsm", f, "--response", "evaluation_index", "--factors", "A,B,C", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert round(d["fit"]["r2"], 4) == 0.9882
    assert d["stationary_point"]["kind"] == "maximum"
    assert len(d["eigenvalues"]) == 3
    assert round(d["coefficients"]["natural"]["C^2"], 4) == -247.6444
    r = run("optimize", f, "--factors", "A,B,C", "--goal", "evaluation_index=max:0:1", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["optimum"]["A"] == pytest.approx(0.5966, abs=2e-3)
    assert 0.95 < d["desirability"] < 0.97


@pytest.mark.parametrize("args,msg", [
    (["mc-fit", "{tmp}/missing.csv"], "not found"),
    (["mc-fit", "{bad}"], "not a number"),
    (["screen", "{bbd}", "--response", "nope", "--factors", "A,B"], "missing column"),
    (["rsm", "{bbd}", "--response", "evaluation_index", "--factors", "A,B,C", "--low", "1,2,3",
      "--high", "0,0,0"], "must be below"),
    (["rsm", "{bbd}", "--response", "evaluation_index", "--factors", "A,B,C", "--low", "x", "--high", "1,2,3"], "numbers"),
    (["optimize", "{bbd}", "--factors", "A,B,C", "--goal", "evaluation_index=max:1:0"], "below"),
    (["optimize", "{bbd}", "--factors", "A,B,C"], "--goal"),
    (["paper", "--config", "{tmp}/none.toml", "--out", "{tmp}/o"], "not found"),
    (["frobnicate"], "invalid choice"),
])
def test_bad_input_exits_2_with_one_line(root, tmp_path, args, msg):
    bad = tmp_path / "bad.csv"
    bad.write_text("normal_stress_kPa,shear_stress_kPa\n100,50\n200,x\n300,120\n")
    subs = {"tmp": tmp_path, "bad": bad, "bbd": root / "data/paper/table8_box_behnken.csv"}
    r = run(*[a.format(**subs) for a in args])
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert msg in r.stderr
    assert len(r.stderr.strip().splitlines()) <= 2  # argparse adds a usage line
