"""The study's report: it leads with the answer (the material, sigma_b, the confirmation against the lab
and the warnings of those runs), its tables hold no empty or unnamed column, its figures name their
quantities and units, its HTML is one file, and its summary names the strength used so that it cannot be
taken for the rejected line's."""

import json
import re
import shutil
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from conftest import RECORD, ROOT, bonded_extension

from soilstudy import (
    confirmation,
    doe,
    doe_report,
    extension,
    extension_report,
    plots,
    report,
    report_text,
    rsm,
    screening,
    study,
)
from soilstudy.desirability import Optimum

STANDARD = ROOT / "results" / "default"
finished = pytest.mark.skipif(not (STANDARD / "summary.json").exists(), reason="no finished standard study committed")


def test_on_edge_names_the_factors_on_the_cube_boundary():
    opt = Optimum(coded={"A": 1.0, "B": 0.26, "C": -0.995}, natural={"restitution": 0.54, "friction": 0.6, "rolling": 0.1},
                  predictions={}, d={}, D=0.9, region="cube", n_starts=1)
    assert doe_report.on_edge(opt) == ["restitution", "rolling"]
    assert doe_report.on_edge(opt, tol=1.0) == ["restitution"]
    assert doe_report.on_edge(None) == []
    in_sphere = Optimum(coded={"A": 1.0, "B": 0.0}, natural={"restitution": 0.54, "friction": 0.6},
                        predictions={}, d={}, D=0.9, region="sphere r=1.41", n_starts=1)
    assert doe_report.on_edge(in_sphere) == []  # coded 1.0 is inside a sphere of radius 1.41


# ------------------------------------------------------------------------------------ Markdown tables

def tables(text: str) -> list[list[list[str]]]:
    """Every Markdown table of ``text``: its rows (the header first, the rule left out), each a list of cells."""
    out, cur = [], []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(re.fullmatch(r"-+", c) for c in cells):
                cur.append(cells)
        elif cur:
            out.append(cur)
            cur = []
    return out


def bad_columns(text: str) -> list[str]:
    """The columns of the tables of ``text`` that have no name or hold nothing."""
    bad = []
    for t in tables(text):
        head, body = t[0], t[1:]
        for k, name in enumerate(head):
            if not name:
                bad.append(f"unnamed column {k} of the table headed {head}")
            elif body and all(not (row[k] if k < len(row) else "") for row in body):
                bad.append(f"empty column {name!r} of the table headed {head}")
    return bad


def test_a_table_leaves_out_the_index_and_the_columns_that_hold_nothing():
    df = pd.DataFrame({"std_order": [1, 2], "y": [1.5, np.nan], "missing": ["", ""], "seed": [3, 4]})
    text = report_text.md_table(df)
    assert text.splitlines()[0] == "| std_order | y | seed |" and bad_columns(text) == []
    assert "| 1 | 1.5 | 3 |" in text and "| 2 |  | 4 |" in text  # a value missing in one row keeps its column
    failed = report_text.md_table(df.assign(missing=["", "shear: timed out"]))
    assert "| missing |" in failed.splitlines()[0] and "shear: timed out" in failed
    effects = pd.DataFrame({"effect": [1.0, -2.0]}, index=["X1", "X2"])
    assert report_text.md_table(effects, index=True).splitlines()[0] == "| term | effect |"
    # the check itself finds what the old tables had: a pandas index column without a name, an empty column
    assert len(bad_columns("|  | a | missing |\n|---|---|---|\n| 0 | 1 |  |\n")) == 2


# ------------------------------------------------------------------------------------ pieces of the report

def test_warnings_of_one_kind_read_as_one_with_the_range_of_each_number():
    texts = ["1332 particles left in the funnel: the funnel jammed (heap 48 mm high, outlet at 100 mm)",
             "1280 particles left in the funnel: the funnel jammed (heap 47 mm high, outlet at 100 mm)"]
    assert report.warning_range(texts) == ("1280 to 1332 particles left in the funnel: the funnel jammed "
                                           "(heap 47 to 48 mm high, outlet at 100 mm)")
    assert report.warning_range(["particles lost: 12 fell off the plate"]) == "particles lost: 12 fell off the plate"


def test_the_html_carries_its_images_and_points_at_no_file(tmp_path):
    (tmp_path / "figures").mkdir()
    png = b"\x89PNG\r\n\x1a\nsmall"
    (tmp_path / "figures" / "a.png").write_bytes(png)
    html = report_text.embed_images('<p><img alt="a" src="figures/a.png" /></p>', tmp_path)
    assert 'src="figures/a.png"' not in html
    src = re.search(r'src="([^"]+)"', html).group(1)
    assert src.startswith("data:image/png;base64,")
    import base64

    assert base64.b64decode(src.split(",", 1)[1]) == png


def test_the_summary_names_the_line_estimate_so_that_it_is_not_taken_for_the_strength_used():
    ex = {"seeds": [1], "calibration": {"strength_Pa": 1.0e6, "strength_se_Pa": 1e5, "strength_ci95_Pa": (8e5, 1.2e6),
                                        "bracketed_strength_Pa": 1.3e6, "chosen_strength_Pa": 1.3e6,
                                        "chosen_by": "broken line"}}
    cal = extension_report.summary_extension(ex)["calibration"]
    assert "strength_Pa" not in cal and "strength_se_Pa" not in cal and "strength_ci95_Pa" not in cal
    assert cal["line_strength_Pa"] == 1.0e6 and cal["line_strength_ci95_Pa"] == (8e5, 1.2e6)
    assert cal["chosen_strength_Pa"] == 1.3e6 and cal["chosen_by"] == "broken line"
    assert ex["calibration"]["strength_Pa"] == 1.0e6  # the study's own record keeps its names
    assert extension_report.summary_extension({}) == {}


def _bonded_extension():
    """Planted bonded shear runs on two seeds whose line the lack of fit rejects, and the extension's record."""
    return bonded_extension({seed: [4.0, 6.0, 31.0 + seed, 42.0, 78.0 - seed] for seed in (1, 2)})


def test_section_7_bolds_no_strength(tmp_path):
    # the rejected line's estimate used to be the first bold sigma_b of the report
    table, cal, ex = _bonded_extension()
    assert cal.chosen_by == "broken line"  # the line is rejected: the two estimates differ
    (tmp_path / "figures").mkdir()
    text = "\n".join(extension_report.section_lines(SimpleNamespace(extension=ex, tables={"extension_shear": table}, ridge={}),
                                              tmp_path, tmp_path / "figures"))
    assert not [b for b in re.findall(r"\*\*(.+?)\*\*", text) if "Pa" in b]
    assert f"the line's sigma_b = {cal.strength_Pa:.4g} Pa" in text
    assert f"simulated with the broken line's sigma_b = {cal.chosen_strength_Pa:.4g} Pa, the strength used" in text


# ------------------------------------------------------------------------------------ figures

@pytest.fixture
def drawn(monkeypatch):
    """The figures the plots draw, kept open for the test to read (instead of saved)."""
    figs = []

    def keep(fig, path, rect=None):
        figs.append(fig)
        return path

    monkeypatch.setattr(plots, "_save", keep)
    return figs


def _surface():
    space = doe.FactorSpace((doe.Factor("friction_soil", "X2", 0.1, 0.3, "-"), doe.Factor("rolling_soil", "X3", 0.05, 0.15, "-"),
                             doe.Factor("surface_energy", "X4", 0.2, 0.8, "J/m2")))
    d = doe.box_behnken(space, center=3, seed=0)
    rng = np.random.default_rng(1)
    x = d[["X2", "X3", "X4"]].to_numpy()
    d["repose_angle_deg"] = 30 + 5 * x[:, 0] + 2 * x[:, 1] + 3 * x[:, 2] - 2 * x[:, 0] ** 2 + rng.normal(0, 0.3, len(d))
    return d, rsm.fit(d, "repose_angle_deg", space)


def test_contours_name_units_and_show_the_runs_the_optimum_and_the_held_value(drawn):
    d, f = _surface()
    opt = {"X2": -0.2, "X3": -1.0, "X4": 0.5}
    plots.contours(f, "c.png", target=31.0, design=d, optimum=opt)
    fig = drawn[-1]
    axes = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    bars = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    assert len(axes) == 3 and len(bars) == 3
    assert all(b.get_ylabel() == "angle of repose (deg), fitted" for b in bars)
    assert axes[0].get_xlabel() == "friction_soil (-)" and axes[1].get_ylabel() == "surface_energy (J/m2)"
    assert axes[0].get_title() == "surface_energy = 0.65 J/m2 (optimum)"  # coded 0.5 of 0.2 to 0.8
    for ax in axes:
        labels = [ln.get_label() for ln in ax.get_lines()]
        assert "optimum" in labels and any(lb.startswith("runs, ") for lb in labels)
    star = next(ln for ln in axes[0].get_lines() if ln.get_label() == "optimum")
    assert star.get_xdata()[0] == pytest.approx(0.18) and star.get_ydata()[0] == pytest.approx(0.05)
    n_runs = sum(len(ln.get_xdata()) for ln in axes[0].get_lines() if ln.get_label().startswith("runs, "))
    assert n_runs == len(d)


def test_the_pareto_chart_names_the_factors(drawn):
    d = doe.plackett_burman(doe.FactorSpace(tuple(doe.Factor(n, f"X{i + 1}", 0.0, 1.0) for i, n in enumerate(
        ["restitution_soil", "friction_soil", "rolling_soil"]))), seed=0)
    d["y"] = 10 + 4 * d["X2"] + np.random.default_rng(0).normal(0, 0.5, len(d))
    s = screening.screen(d, "y", ["X1", "X2", "X3"], [c for c in d.columns if c.startswith("X") and c > "X3"])
    plots.pareto(s, "p.png", labels={"X1": "X1 restitution_soil", "X2": "X2 friction_soil", "X3": "X3 rolling_soil"})
    names = [t.get_text() for t in drawn[-1].axes[0].get_yticklabels()]
    assert names[-1] == "X2 friction_soil" and sorted(names) == ["X1 restitution_soil", "X2 friction_soil",
                                                                 "X3 rolling_soil"]


def test_the_ridge_section_draws_the_field_height(drawn, tmp_path):
    csv = tmp_path / "section.csv"
    csv.write_text("y_m,z_before_m,z_after_m\n-0.5,0.0,0.0\n0.0,0.5,0.3\n0.5,0.0,0.0\n")
    plots.ridge_section(csv, "r.png", field_m=0.5695)
    field = [ln for ln in drawn[-1].axes[0].get_lines() if ln.get_label().startswith("field")]
    assert len(field) == 1 and set(field[0].get_ydata()) == {0.5695}


# ------------------------------------------------------------------------------------ the standard study

@pytest.fixture(scope="module")
def rerun(tmp_path_factory):
    """The committed standard study's report written afresh from its stored runs (nothing simulated)."""
    copy = tmp_path_factory.mktemp("study") / "default"
    shutil.copytree(STANDARD, copy, ignore=shutil.ignore_patterns("figures", "report.*", "summary.json"))

    def submit(self, doc):
        raise RuntimeError(f"the committed study lacks a run: {doc['test']} seed {doc['seed']}")

    mp = pytest.MonkeyPatch()
    mp.setattr(study.Runner, "_submit", submit)
    try:
        res = study.run_study(study.load_config(ROOT / "study.toml"), copy)
    finally:
        mp.undo()
    return res, copy


def _first_section(text: str) -> str:
    start = text.index(report.ANSWER_HEADING)
    return text[start:text.index("\n## ", start + 1)]


def _check_report(folder):
    text = (folder / "report.md").read_text(encoding="utf-8")
    s = json.loads((folder / "summary.json").read_text())
    m, cal = s["material"], s["extension"]["calibration"]
    first = _first_section(text)
    # the answer comes first: before the screening, the warnings of every run and the accounting of the runs
    assert text.index(report.ANSWER_HEADING) < text.index("## 1. Plackett-Burman") < text.index("## 7. Extension") \
        < text.index("## Run warnings") < text.index("## Runs and time")
    assert "reused from earlier starts" not in text[:text.index("## Runs and time")]
    # the material: every parameter, the fixed ones too, and sigma_b, the one used, the only strength in bold
    assert m["bond_strength_Pa"] == cal["chosen_strength_Pa"] and "strength_Pa" not in cal
    assert cal["line_strength_Pa"] != cal["chosen_strength_Pa"]
    bold = [b for b in re.findall(r"\*\*(.+?)\*\*", text) if "Pa" in b]
    assert bold == [f"{cal['chosen_strength_Pa']:.4g} Pa"] and bold[0] in first
    assert f"{cal['line_strength_Pa']:.4g} Pa" in first  # the rejected estimate named as such, not bold
    for name, v in {**m["calibrated"], **m["fixed"]}.items():
        assert re.search(rf"\| {name} \([^|]*\) \| {v:.4g} \|", first), name
    for key in m["contact"]:
        assert key in first or any(key.startswith(n) for n in {**m["calibrated"], **m["fixed"]}), key
    for key in {k for v in m["by_test"].values() for k in v}:
        assert f"(`{key}`)" in first, key
    # the confirmation against the lab, with intervals, and the warnings of those runs
    for r, c in s["confirmation"].items():
        assert re.search(rf"\| {r} \| [^|]+ \| {c['mean']:.2f} ± {c['sd']:.2f} \({c['n']}\) \| -?[\d.]+ to -?[\d.]+ \|",
                         first), r
    w = pd.read_csv(folder / "run_warnings.csv")
    for kind in w.loc[w["stage"] == "confirmation", "warning"].map(report.warning_kind).unique():
        texts = list(w.loc[(w["stage"] == "confirmation") & (w["warning"].map(report.warning_kind) == kind), "warning"])
        assert report.warning_range(texts) in first, kind
    assert "### What the model gets wrong" in first and "### What the extension gains" in first
    assert f"{s['extension']['ridge']['relative_error_pct']:.1f} %" in first
    # no table with an unnamed or an empty column
    assert bad_columns(text) == []
    # one file: every image of the Markdown embedded in the HTML, none pointing at a file
    html = (folder / "report.html").read_text(encoding="utf-8")
    srcs = re.findall(r'<img\b[^>]*\bsrc="([^"]*)"', html)
    assert len(srcs) == len(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)) >= 14
    assert all(src.startswith("data:image/png;base64,") for src in srcs)
    for name in ("confirmation_vs_lab", "desirability_overlay", "predicted_vs_actual", "envelopes"):
        assert (folder / "figures" / f"{name}.png").exists() and f"figures/{name}.png" in text


@finished
def test_the_standard_study_report_leads_with_the_material_and_its_confirmation(rerun):
    res, folder = rerun
    _check_report(folder)
    # the envelopes are those of every confirmation seed (the figure used to show one)
    shear = confirmation.optimum_runs(res, folder)[res.cfg.shear_test]
    assert sorted(shear) == sorted(res.tables["confirmation"]["seed"])
    c = [rj["params"]["seed"] for rj in shear.values()]
    assert len(c) == res.confirmation["cohesion_kPa"]["n"] == 3


def test_the_last_finished_report_leads_with_the_answer():
    _check_report(RECORD)


def test_the_lead_says_what_the_bonded_funnel_gave():
    # the smoke study's lead said the bonded soil's angle was "not simulated" beside a section 7 whose bonded
    # funnel had run and kept its charge
    jammed = {"bond_strength_Pa": 6.27e5, "seeds": [44], "measured": 0, "target_deg": 32.28, "error_pct": None,
              "repose_angle_deg_mean": None, "repose_angle_deg_sd": None,
              "runs": [{"seed": 44, "status": "failed", "repose_angle_deg": None, "reason": "no flank"}]}
    poured = {**jammed, "measured": 2, "repose_angle_deg_mean": 35.0, "repose_angle_deg_sd": 1.0, "error_pct": 8.43,
              "runs": [{"seed": s, "status": "ok", "repose_angle_deg": a, "reason": ""} for s, a in ((1, 34.0), (2, 36.0))]}
    for rep in (jammed, poured):
        text = extension_report.bonded_angle_text(rep)
        assert "Not simulated with the bonds: the angle of repose" not in text
        assert "32.28°" in text and "shear test at sigma_b" in text
    assert "**no angle of repose**" in extension_report.bonded_angle_text(jammed)
    assert "35.00 ± 1.00°" in extension_report.bonded_angle_text(poured) and "+8.4 %" in extension_report.bonded_angle_text(poured)
    for none in (None, {**jammed, "runs": []}):  # the stage did not run
        assert extension_report.bonded_angle_text(none).startswith("Not simulated with the bonds: the angle of repose")


def test_the_bonded_funnel_says_what_each_run_gave_without_an_empty_column():
    failed = {"seed": 38, "repose_angle_deg": None, "reason": "RuntimeError: the heap has no measurable flank"}
    one = {"bond_strength_Pa": 5.7e5, "seeds": [38], "runs": [failed], "measured": 0, "target_deg": 32.28,
           "repose_angle_deg_mean": None, "repose_angle_deg_sd": None, "error_pct": None}
    text = "\n".join(extension_report.bonded_repose_lines(one))
    assert "seed 38: **no angle of repose** on its one pour, against the lab's 32.28°: seed 38, RuntimeError" in text
    assert "| seed | why none |" in text and "angle (deg)" not in text  # no column of empty cells
    two = {**one, "seeds": [38, 39], "measured": 1, "repose_angle_deg_mean": 30.5, "error_pct": -5.5,
           "runs": [failed, {"seed": 39, "repose_angle_deg": 30.5, "reason": None}]}
    text = "\n".join(extension_report.bonded_repose_lines(two))
    assert "seeds 38, 39: 30.50° on 1 of 2 seeds" in text
    assert "**no angle** on seed 38 (RuntimeError: the heap has no measurable flank): the soil does not pour" in text
    assert "| 39 | 30.50 |  |" in text and "None" not in text


def test_section_7_gives_the_ridge_models_sections_and_grain_size_check(tmp_path):
    """The ridge stage's record (planted runs, sections and a grain-size check) in section 7, with its figure,
    and in a summary that JSON can hold."""
    import json

    import numpy as np

    from soilstudy import ridge_models

    rows, profiles = [], {}
    y = -1.2 + 0.03 * (np.arange(80) + 0.5)
    g = {"top_width_m": 0.8, "bottom_width_m": 1.2, "height_m": 0.6}
    moulded = ridge_models.moulded_profile(y, g)
    for p in ridge_models.runs(ridge_models.RidgeConfig(), 1e6, 1e-6, [1, 2, 3]):
        h = 0.2 if p["model"] == "hertz_mindlin" else 0.3 + 0.25 * min(p["multiple"], 1.2)
        run = f"runs/r{len(rows)}"
        rows.append({**p, "status": "ok", "height_after_m": h + 0.01 * p["seed"], "specimen_hash": f"s{p['seed']}",
                     "run": run})
        profiles[run] = pd.DataFrame({"y_m": y, "z_before_m": moulded, "z_after_m": np.minimum(moulded, h)})
    table = pd.DataFrame(rows)
    res = ridge_models.analyse(table, 0.5695, 1e6, profiles, g)
    check = table[table["model"].isin(["hertz_mindlin", "bonded"]) & (table["seed"] < 3)].assign(
        height_after_m=lambda t: t["height_after_m"] - 0.002)
    res.convergence = ridge_models.convergence(table, check, "smoke", "standard")
    shear, _, ex = _bonded_extension()
    ex |= res.record()
    json.dumps(extension_report.summary_extension(ex))  # the summary keeps it
    (tmp_path / "figures").mkdir()
    text = "\n".join(extension_report.section_lines(SimpleNamespace(extension=ex, tables={"extension_shear": shear},
                                                             ridge={}), tmp_path, tmp_path / "figures"))
    assert "### The ridge that could fail" in text and "against the moulded trapezoid's 0.6003 m²" in text
    assert "| Hertz-Mindlin | 3 | 0.60" in text and "Converged in grain size?" in text
    assert "| Hertz-Mindlin | grain size | smoke | 3 | 0.220 | 0.010 | standard | 2 | 0.213 |" in text
    assert "![the ridge models' cross-sections](figures/ridge_model_sections.png)" in text
    assert (tmp_path / "figures" / "ridge_model_sections.png").stat().st_size > 10_000


def test_a_bonded_soils_pours_meet_the_lab_only_within_the_interval_of_their_difference(tmp_path):
    from soilstudy.measured import Target
    from soilstudy.simulate import SimResult

    lab = Target("repose_angle_deg", 32.28, 0.61, (31.0, 33.6), "deg", 4, "repose.csv")

    def pours(*angles, warn=()):
        return [SimResult("ok", "", {"repose_angle_deg": a}, list(warn) if i == 0 else [], {}, 1.0)
                if a is not None else SimResult("failed", "5929 of 6000 grains left in the funnel", {}, [], {}, 1.0)
                for i, a in enumerate(angles)]

    # 32.17 ± 0.76 on 3 seeds: t(0.975, 2) = 4.303 times hypot(0.76 / sqrt 3, 0.61) = 3.24 > 0.11: within
    near = extension.repose_record(1e5, [39, 40, 41], pours(32.0, 33.0, 31.5), lab, tmp_path)
    assert near["meets"] is True and near["all_poured"] and 3.1 < near["half_width_deg"] < 3.4
    # 36.5 ± 0.5: 4.303 times hypot(0.29, 0.61) = 2.90 < 4.22: outside
    far = extension.repose_record(1e5, [39, 40, 41], pours(36.0, 37.0, 36.5), lab, tmp_path)
    assert far["meets"] is False and "**outside** the 95 % interval" in report_text.pour_verdict(far)
    one = extension.repose_record(1e5, [40], pours(32.65, warn=["not settled: stopped at max_sim_time_s"]), lab,
                                  tmp_path)
    text = report_text.pour_verdict(one)
    assert one["meets"] is None and "no interval" in text and "seed 40, not settled" in text
    jam = extension.repose_record(1e5, [39, 40, 41], pours(32.0, None, 31.5), lab, tmp_path)
    assert jam["measured"] == 2 and not jam["all_poured"]
    assert "**no angle** on seed 40 (5929 of 6000" in report_text.pour_verdict(jam)
