"""The command line never gives a wrong number with exit 0, never a traceback: bad input exits 2 with
one line on stderr that names the file or the option; legal but suspicious numbers come with a warning
on stderr. Each case runs the real command line (soilstudy.cli.main)."""

import importlib.metadata
import itertools
import json
import os
import platform
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from conftest import config_text

from soilstudy import cli

ROOT = cli.ROOT
T3 = ROOT / "data/paper/table3_plackett_burman.csv"
T8 = ROOT / "data/paper/table8_box_behnken.csv"


def run(capsys, *argv):
    """Exit status, stdout and the lines of stderr of ``soilstudy ARGV``."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's own errors and --version
        code = exc.code
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err.strip().splitlines()


def one_error(capsys, *argv) -> str:
    code, out, err = run(capsys, *argv)
    assert code == 2, (out, err)
    assert len(err) == 1, err
    assert out == ""  # no result printed beside the error
    return err[0]


def csv(tmp_path, name, header, rows):
    p = tmp_path / name
    p.write_text(header + "\n" + "\n".join(",".join(f"{v:g}" for v in r) for r in rows) + "\n")
    return p


def phi_printed(out: str) -> float:
    return float(re.search(r"phi =\s+(-?[\d.]+) deg", out).group(1))


# ------------------------------------------------------------------------------ mc-fit

def test_mc_fit_refuses_a_stress_beyond_any_soil(capsys, tmp_path):
    f = csv(tmp_path, "huge.csv", "normal_stress_kPa,shear_stress_kPa",
            [(100, 85), (200, 138), (300, 1e300), (400, 245)])
    msg = one_error(capsys, "mc-fit", f)
    assert str(f) in msg and "line 4" in msg and "unit" in msg


def test_mc_fit_warns_of_a_falling_envelope(capsys, tmp_path):
    # tau falls by 30 kPa per 100 kPa: slope -0.3, phi = atan(-0.3) = -16.70 deg
    f = csv(tmp_path, "falling.csv", "normal_stress_kPa,shear_stress_kPa",
            [(100, 170), (200, 140), (300, 110), (400, 80)])
    code, out, err = run(capsys, "mc-fit", f)
    assert code == 0
    assert phi_printed(out) == pytest.approx(np.degrees(np.arctan(-0.3)), abs=0.01)
    assert len(err) == 1 and err[0].startswith(f"soilstudy: warning: {f}:") and "below 0" in err[0]


def test_mc_fit_warns_of_pascals_under_a_kpa_header(capsys, tmp_path):
    # normal stresses written in Pa, shear stresses in kPa: the slope is 1000 times too small
    f = csv(tmp_path, "pa.csv", "normal_stress_kPa,shear_stress_kPa",
            [(100e3, 85), (200e3, 138), (300e3, 192), (400e3, 245)])
    code, out, err = run(capsys, "mc-fit", f)
    assert code == 0
    assert phi_printed(out) < 0.1
    assert len(err) == 1 and str(f) in err[0] and " Pa " in err[0]


def test_mc_fit_names_the_outlier(capsys, tmp_path):
    rng = np.random.default_rng(1)
    sigma = np.repeat([100.0, 200, 300, 400], 3)
    tau = np.round(30 + sigma * np.tan(np.radians(28)) + rng.normal(0, 2, sigma.size), 1)
    tau[10] += 60  # the 11th test (line 12 of the file: the header is line 1) reads 60 kPa high
    f = csv(tmp_path, "outlier.csv", "normal_stress_kPa,shear_stress_kPa", zip(sigma, tau, strict=True))
    code, out, err = run(capsys, "mc-fit", f)
    assert code == 0
    # the externally studentised residual by hand: the residual over the sd of the fit without the test
    X = np.column_stack([np.ones_like(sigma), sigma])
    h = np.einsum("ij,jk,ik->i", X, np.linalg.inv(X.T @ X), X)
    e = tau - X @ np.linalg.lstsq(X, tau, rcond=None)[0]
    keep = np.arange(sigma.size) != 10
    e_without = tau[keep] - X[keep] @ np.linalg.lstsq(X[keep], tau[keep], rcond=None)[0]
    s_without = np.sqrt((e_without ** 2).sum() / (keep.sum() - 2))
    t = e[10] / (s_without * np.sqrt(1 - h[10]))
    assert t > 3
    outliers = [w for w in err if "outlier" in w]
    assert len(outliers) == 1 and "line 12" in outliers[0] and f"{t:+.1f}" in outliers[0]


def test_mc_fit_of_the_lab_data_warns_of_nothing(capsys):
    code, out, err = run(capsys, "mc-fit", ROOT / "data/measured/direct_shear.csv")
    assert code == 0 and err == []
    assert phi_printed(out) == pytest.approx(28.13, abs=0.005)


@pytest.mark.parametrize("command", [["mc-fit", ROOT / "data/measured/direct_shear.csv"],
                                     ["screen", T3, "--response", "repose_angle_deg"]])
@pytest.mark.parametrize("alpha", ["5", "0", "1", "-0.05", "x"])
def test_alpha_must_be_a_significance_level(capsys, command, alpha):
    msg = one_error(capsys, *command, "--alpha", alpha)
    assert "--alpha" in msg and "between 0 and 1" in msg


def test_alpha_changes_the_verdict(capsys):
    # X4 has p = 0.0814 for the repose angle (Table 4): significant at 0.1, not at 0.05
    sig = {}
    for alpha in ("0.05", "0.1"):
        code, out, _ = run(capsys, "screen", T3, "--response", "repose_angle_deg", "--dummies", "X8,X9,X10,X11",
                           "--alpha", alpha)
        assert code == 0
        sig[alpha] = re.search(r"significant at [\d.]+: (.*)", out).group(1)
    assert "X4" not in sig["0.05"] and "X4" in sig["0.1"]


# ------------------------------------------------------------------------------ screen

@pytest.mark.parametrize("extra,option", [
    (["--factors", "X1,X1,X2"], "--factors"),
    (["--factors", "X1,X2,repose_angle_deg"], "--response"),
    (["--factors", "X1,X2,X8", "--dummies", "X8,X9"], "--dummies"),
    (["--dummies", "X8,repose_angle_deg"], "--response"),
])
def test_screen_refuses_a_column_named_twice(capsys, extra, option):
    msg = one_error(capsys, "screen", T3, "--response", "repose_angle_deg", *extra)
    assert option in msg


# ------------------------------------------------------------------------------ rsm

def _coded(df: pd.DataFrame, cols) -> pd.DataFrame:
    out = df.copy()
    for c in cols:
        lo, hi = df[c].min(), df[c].max()
        out[c] = (df[c] - (lo + hi) / 2) / ((hi - lo) / 2)
    return out


def test_rsm_coded_refuses_natural_units(capsys):
    msg = one_error(capsys, "rsm", T8, "--response", "evaluation_index", "--factors", "A,B,C", "--coded")
    assert "--coded" in msg and str(T8) in msg and "0.45" in msg


def test_rsm_coded_data_give_the_coded_equation_only(capsys, tmp_path):
    f = tmp_path / "coded.csv"
    _coded(pd.read_csv(T8), "ABC").to_csv(f, index=False)
    code, out, err = run(capsys, "rsm", f, "--response", "evaluation_index", "--factors", "A,B,C", "--coded")
    assert code == 0 and err == []
    assert "natural:" not in out
    coded_eq = re.search(r"coded: +(.*)", out).group(1)
    # the same data in natural units, coded by the command over their range, give the same coded equation
    code, out, _ = run(capsys, "rsm", T8, "--response", "evaluation_index", "--factors", "A,B,C")
    assert re.search(r"coded: +(.*)", out).group(1) == coded_eq
    natural_eq = re.search(r"natural: +(.*)", out).group(1)
    assert natural_eq != coded_eq


@pytest.mark.parametrize("extra", [["--high", "1,2,3"], ["--low", "0,0,0", "--high", "1,1,1"]])
def test_rsm_coded_with_a_natural_range_is_refused(capsys, tmp_path, extra):
    f = tmp_path / "coded.csv"
    _coded(pd.read_csv(T8), "ABC").to_csv(f, index=False)
    msg = one_error(capsys, "rsm", f, "--response", "evaluation_index", "--factors", "A,B,C", "--coded", *extra)
    assert "--coded" in msg and "--low/--high" in msg


def test_rsm_refuses_a_constant_response(capsys, tmp_path):
    f = tmp_path / "constant.csv"
    pd.read_csv(T8).assign(evaluation_index=0.5).to_csv(f, index=False)
    msg = one_error(capsys, "rsm", f, "--response", "evaluation_index", "--factors", "A,B,C")
    assert str(f) in msg and "every run" in msg


def test_rsm_refuses_the_response_among_the_factors(capsys):
    msg = one_error(capsys, "rsm", T8, "--response", "A", "--factors", "A,B,C")
    assert "--response" in msg and "--factors" in msg


# ------------------------------------------------------------------------------ optimize

def _predicted_r2(df: pd.DataFrame, response: str) -> float:
    """1 - PRESS / SS total of the full quadratic model in A, B, C, by leaving out each run in turn."""
    x = _coded(df, "ABC")[list("ABC")].to_numpy()
    cols = [np.ones(len(x))] + [x[:, i] for i in range(3)]
    cols += [x[:, i] * x[:, j] for i, j in itertools.combinations(range(3), 2)] + [x[:, i] ** 2 for i in range(3)]
    X = np.column_stack(cols)
    y = df[response].to_numpy()
    press = 0.0
    for i in range(len(y)):
        keep = np.arange(len(y)) != i
        b = np.linalg.lstsq(X[keep], y[keep], rcond=None)[0]
        press += (y[i] - X[i] @ b) ** 2
    return 1 - press / ((y - y.mean()) ** 2).sum()


def test_optimize_on_the_paper_table_warns_of_the_models_that_do_not_predict(capsys):
    t8 = pd.read_csv(T8)
    goals = {"repose_angle_deg": 32.28, "friction_angle_deg": 28.13, "cohesion_kPa": 32.31}
    args = [f"--goal={r}=target:{t8[r].min():g}:{v:g}:{t8[r].max():g}" for r, v in goals.items()]
    code, out, err = run(capsys, "optimize", T8, "--factors", "A,B,C", *args)
    assert code == 0
    D = float(re.search(r"D = ([\d.]+)", out).group(1))
    assert 0.9 < D <= 1
    q2 = {r: _predicted_r2(t8, r) for r in goals}
    weak = [r for r, v in q2.items() if v < 0]
    assert sorted(weak) == ["cohesion_kPa", "repose_angle_deg"]  # the third, friction, predicts
    for r in weak:
        assert any(r in w and f"{q2[r]:.2f}" in w for w in err), (r, q2[r], err)
    assert not any("friction_angle_deg" in w and "predicted R²" in w for w in err)
    assert any(f"D = {D:.3f}" in w and "2 of 3" in w for w in err)


def test_optimize_refuses_a_goal_out_of_reach(capsys):
    # the fitted index peaks at 0.96 in the cube (Table 8 runs: 0 to 0.99): a goal above 2 gives d = 0 everywhere
    msg = one_error(capsys, "optimize", T8, "--factors", "A,B,C", "--goal", "evaluation_index=max:2:3")
    assert "--goal 'evaluation_index=max:2:3'" in msg and "out of reach" in msg


def test_optimize_warns_of_a_target_out_of_reach(capsys):
    code, out, err = run(capsys, "optimize", T8, "--factors", "A,B,C", "--goal", "evaluation_index=target:0:2:3")
    assert code == 0 and "D = " in out
    assert len(err) == 1 and "target 2" in err[0] and "out of reach" in err[0]


def test_optimize_of_a_model_that_predicts_warns_of_nothing(capsys):
    code, out, err = run(capsys, "optimize", T8, "--factors", "A,B,C", "--goal", "evaluation_index=max:0:1")
    assert code == 0 and err == []


# ------------------------------------------------------------------------------ the parser

def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0
    assert out.strip() == f"soilstudy {importlib.metadata.version('soilstudy')}"


def _subparsers(parser):
    return next(a for a in parser._actions if a.dest == "command").choices


def test_every_option_has_help():
    parser = cli.build_parser()
    missing = [f"{name} {'/'.join(a.option_strings) or a.dest}"
               for name, sp in _subparsers(parser).items() for a in sp._actions if not a.help]
    missing += [a.dest for a in parser._actions if not a.help]
    assert missing == []


def test_the_choices_are_the_modules_own():
    from soilstudy import rsm, simulate, study

    assert cli.ORDERS == rsm.ORDERS
    assert cli.STAGES == study.STAGES
    assert set(simulate.TESTS) <= set(cli.TESTS)


@pytest.mark.parametrize("command", [["simulate", "simple-shear"],
                                     ["batch-table", "simple-shear", "design.csv", "--out", "o"]])
def test_simple_shear_is_a_test_choice(command):
    assert cli.build_parser().parse_args(command).test == "simple-shear"


def test_the_parser_loads_no_statistics_library():
    code = ("import sys, soilstudy.cli as c\n"
            "try:\n    c.main(['--help'])\nexcept SystemExit:\n    pass\n"
            "c.build_parser().parse_args(['optimize', 'f.csv', '--factors', 'A'])\n"
            "print(sorted(m for m in ('statsmodels', 'scipy', 'pandas', 'matplotlib') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]"


# ------------------------------------------------------------------------------ make paper

def test_the_paper_command_audits_and_has_the_same_digits_with_another_blas_kernel(tmp_path):
    """The machines differ in their BLAS kernels, which differ in the last bits of a least-squares fit:
    the report must not. OPENBLAS_CORETYPE=Prescott forces the oldest x86-64 kernels; the committed
    results/paper was written by `make paper` with the machine's own."""
    # the kernel is the only difference from `make paper`: a small environment otherwise (no variable
    # another test left behind, one BLAS thread, one hash seed, one matplotlib cache)
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(tmp_path), "PYTHONHASHSEED": "0",
           "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    if platform.machine() in ("x86_64", "AMD64"):  # OpenBLAS's kernel names of x86-64
        env["OPENBLAS_CORETYPE"] = "Prescott"
    out = tmp_path / "Prescott"
    r = subprocess.run([sys.executable, "-m", "soilstudy", "paper", "--out", str(out), "--json"],
                       capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0, r.stderr
    # the audit's verdicts, as the command prints them (one run of the paper serves both checks)
    verdicts = {i["id"]: i["verdict"] for i in json.loads(r.stdout)["audit"]}
    assert verdicts["regression"] == "reproduced"
    assert verdicts["error-repose_angle_deg"] == "differs"
    assert verdicts["pb-structure"] == "inconsistent"
    assert (out / "figures" / "pareto_repose_angle_deg.png").exists()
    for name in ("report.md", "audit.json"):
        a, b = (ROOT / "results" / "paper" / name).read_text(), (out / name).read_text()
        diff = [f"{x!r} | {y!r}" for x, y in zip(a.splitlines(), b.splitlines(), strict=False) if x != y]
        assert a == b, f"{name} differs from the committed one with the Prescott kernel; first lines: {diff[:3]}"


def test_a_reader_that_goes_away_ends_the_output_without_a_traceback():
    p = subprocess.Popen([sys.executable, "-m", "soilstudy", "mc-fit", str(ROOT / "data/measured/direct_shear.csv")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    p.stdout.close()  # before the command prints (it takes a moment to start): its print meets a closed pipe
    err = p.stderr.read()
    assert p.wait(timeout=120) == 141
    assert err == ""


def test_a_misspelt_name_gets_the_nearest_one_suggested(capsys, tmp_path):
    err = one_error(capsys, "simulate", "repose", "--set", "frcition=0.3")
    assert err.startswith("soilstudy: ") and "unknown parameter 'frcition' (did you mean 'friction'?)" in err
    assert "did you mean" not in one_error(capsys, "simulate", "repose", "--set", "zzz=1")  # nothing is close
    text = config_text("study.toml")
    for old, new, hint in (("centre_points", "center_points", "(did you mean 'centre_points'?)"),
                           ("[convergence]", "[convergnce]", "(did you mean 'convergence'?)"),
                           ("[extension]\n", "[extension]\nseed = 3\n", "(did you mean 'seeds'?)")):
        assert old in text, old  # the case must change the config
        p = tmp_path / "study.toml"
        p.write_text(text.replace(old, new, 1))
        assert hint in one_error(capsys, "study", "--config", p, "--check"), new


def test_check_names_the_config_and_the_folder_from_the_working_directory(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    code, out, err = run(capsys, "study", "--check")
    assert code == 0 and out.startswith("study.toml: ok (") and out.rstrip().endswith("results in results/default)")
    monkeypatch.chdir(tmp_path)  # outside the repository: the config absolute, the folder as given
    code, out, err = run(capsys, "study", "--check", "--out", tmp_path / "mine")
    assert out.startswith(f"{ROOT / 'study.toml'}: ok (") and out.rstrip().endswith("results in mine)")


def test_negative_low_values_need_no_equals_sign(capsys, tmp_path):
    a, b = np.meshgrid([-3.0, -2.0, -1.0], [-1.0, 0.0, 1.0])
    y = 10 + 2 * a.ravel() - b.ravel() + 0.5 * a.ravel() * b.ravel() + np.tile([0.1, -0.2, 0.1], 3)
    f = csv(tmp_path, "neg.csv", "A,B,y", zip(a.ravel(), b.ravel(), y, strict=True))
    base = ["rsm", f, "--factors", "A,B", "--response", "y", "--order", "interaction"]
    code, spaced, err = run(capsys, *base, "--low", "-3,-1", "--high", "-1,1")
    assert code == 0, err  # argparse took "-3,-1" for an option: "expected one argument"
    assert run(capsys, *base, "--low=-3,-1", "--high=-1,1")[1] == spaced
    assert run(capsys, *base)[1] == spaced  # the data's own range: the same coding
