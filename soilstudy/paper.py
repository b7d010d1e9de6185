"""The paper reproduced from its own tables, and audited.

Every number the paper derives from its Tables 3, 7 and 8 is recomputed here with the
package's own methods; each comparison becomes an :class:`AuditItem` with the
published value, the recomputed value and their difference. Items that judge a
method rather than a number have ``kind = "method"``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from soilstudy import desirability, rsm, screening
from soilstudy.doe import FactorSpace, load_factor_space
from soilstudy.measured import DEFAULT_DIR as MEASURED_DIR
from soilstudy.measured import targets
from soilstudy.tables import Column, read_table, steady

PAPER_DIR = Path(__file__).resolve().parent.parent / "data" / "paper"
RESPONSES = ("repose_angle_deg", "friction_angle_deg", "cohesion_kPa")
RESPONSE_LABEL = {"repose_angle_deg": "repose angle (deg)", "friction_angle_deg": "friction angle (deg)",
                  "cohesion_kPa": "cohesion (kPa)", "evaluation_index": "evaluation index Y"}
PB_TABLES = {"repose_angle_deg": "table4_anova_repose.csv", "friction_angle_deg": "table5_anova_friction.csv",
             "cohesion_kPa": "table6_anova_cohesion.csv"}
BBD_LETTERS = {"A": "restitution_soil", "B": "friction_soil", "C": "rolling_soil"}


@dataclass(frozen=True)
class AuditItem:
    id: str
    topic: str
    published: object
    recomputed: object
    difference: object
    verdict: str  # reproduced | differs | inconsistent | method
    note: str
    kind: str = "number"


@dataclass
class PaperAnalysis:
    screening: dict[str, screening.ScreeningResult]
    bbd_space: FactorSpace
    bbd_fits: dict[str, rsm.RSMFit]
    published: dict[str, float]
    tables: dict[str, pd.DataFrame]
    targets: dict
    items: list[AuditItem] = field(default_factory=list)
    extra: dict = field(default_factory=dict)
    space: FactorSpace | None = None  # the screening's seven factors, Table 2's ranges

    def to_dict(self) -> dict:
        return {
            "screening": {r: s.to_dict() for r, s in self.screening.items()},
            "box_behnken": {r: f.to_dict() for r, f in self.bbd_fits.items()},
            "audit": [asdict(i) for i in self.items],
            "targets": {k: asdict(v) for k, v in self.targets.items()},
            **self.extra,
        }


def _num(v):
    if isinstance(v, str) and v.strip().startswith("<"):
        return float(v.strip()[1:])
    return float(v) if v not in ("", None) else np.nan


def load_tables(directory: str | Path = PAPER_DIR) -> dict[str, pd.DataFrame]:
    d = Path(directory)
    num = [Column(c) for c in RESPONSES]
    t = {
        "table3": read_table(d / "table3_plackett_burman.csv",
                             [Column("run", "int")] + [Column(f"X{i}") for i in range(1, 12)] + num),
        "table7": read_table(d / "table7_steepest.csv", [Column("run", "int"), Column("A"), Column("B"),
                                                          Column("C")] + num),
        "table8": read_table(d / "table8_box_behnken.csv",
                             [Column("run", "int"), Column("A"), Column("B"), Column("C")] + num
                             + [Column("evaluation_index")]),
    }
    for key, fname in {**PB_TABLES, "index": "table9_anova_index.csv"}.items():
        raw = pd.read_csv(d / fname, dtype=str, keep_default_na=False).set_index("source")
        t[f"anova_{key}"] = raw.map(_num)
        t[f"anova_{key}_raw"] = raw
    pub = read_table(d / "published.csv", [Column("item", "text"), Column("value"), Column("unit", "text"),
                                           Column("where", "text")])
    t["published"] = pub
    return t


def _rel(a, b):
    return float(abs(a - b) / abs(b)) if b else float("inf")


def paper_space(config: str | Path | None = None, paper_dir: str | Path = PAPER_DIR) -> FactorSpace:
    """The factor names of ``study.toml`` with the ranges printed in Table 2 (the study's own
    ranges may differ from the paper's, as its surface energy does)."""
    space = load_factor_space(config or Path(paper_dir).resolve().parent.parent / "study.toml")
    t2 = read_table(Path(paper_dir) / "table2_ranges.csv", [Column("symbol", "text"), Column("low"), Column("high")])
    for sym, lo, hi in zip(t2["symbol"], t2["low"], t2["high"], strict=True):
        space = space.with_range(sym, float(lo), float(hi))
    return space


def analyse(paper_dir: str | Path = PAPER_DIR, measured_dir: str | Path = MEASURED_DIR,
            config: str | Path | None = None) -> PaperAnalysis:
    t = load_tables(paper_dir)
    pub = dict(zip(t["published"]["item"], t["published"]["value"], strict=True))
    space = paper_space(config, paper_dir)
    factors = [f"X{i}" for i in range(1, 8)]
    dummies = [f"X{i}" for i in range(8, 12)]
    scr = {r: screening.screen(t["table3"], r, factors, dummies) for r in RESPONSES}
    bbd_space = space.subset(list(BBD_LETTERS.values()))
    for f, col in zip(bbd_space.factors, "ABC", strict=True):
        lo, hi = t["table8"][col].min(), t["table8"][col].max()
        bbd_space = bbd_space.with_range(f.name, float(lo), float(hi))
    t8 = t["table8"].rename(columns=BBD_LETTERS)
    fits = {r: rsm.fit(t8, r, bbd_space) for r in (*RESPONSES, "evaluation_index")}
    tg = targets(measured_dir)
    a = PaperAnalysis(scr, bbd_space, fits, pub, t, tg, space=space)
    for check in (_check_pb_tables, _check_pb_structure, _check_steepest, _check_replicates,
                  _check_eq8, _check_regression, _check_table9, _check_optimum, _check_errors,
                  _check_desirability_method, _check_model_choice, _check_ridge):
        a.items.extend(check(a))
    return a


def _check_pb_tables(a: PaperAnalysis) -> list[AuditItem]:
    items = []
    for r, fname in PB_TABLES.items():
        pub = a.tables[f"anova_{r}"]
        raw = a.tables[f"anova_{r}_raw"]
        ours = a.screening[r].anova
        worst, worst_row = 0.0, ""
        p_diffs = []
        for src in pub.index:
            for col in ("sum_sq", "F"):
                pv = pub.loc[src, col]
                if np.isfinite(pv):
                    d = abs(ours.loc[src, col] - pv)
                    decimals = len(raw.loc[src, col].split(".")[-1]) if "." in raw.loc[src, col] else 0
                    tol = max(0.5 * 10 ** -decimals, 1e-4 * abs(pv))
                    if d > tol and d > worst:
                        worst, worst_row = d, f"{src} {col}"
            pv = pub.loc[src, "p"]
            if np.isfinite(pv):
                txt = raw.loc[src, "p"]
                decimals = len(txt.split(".")[-1])
                if round(ours.loc[src, "p"], decimals) != round(pv, decimals):
                    p_diffs.append(f"{src}: printed {txt}, exact {ours.loc[src, 'p']:.4g}")
        table = fname.split("_")[0].replace("table", "Table ")
        if worst == 0:
            items.append(AuditItem(f"pb-{r}", f"{table} from Table 3 ({RESPONSE_LABEL[r]})", "as printed",
                                   "every SS, df, MS and F within rounding (or 0.01 %)", 0, "reproduced",
                                   "Main effects with X8-X11 pooled as the 4-df residual reproduce the table."
                                   + (" Some p-values are truncated, not rounded: " + "; ".join(p_diffs)
                                      if p_diffs else "")))
        else:
            items.append(AuditItem(f"pb-{r}", f"{table} from Table 3", "as printed", worst_row, worst,
                                   "differs", "largest difference beyond rounding"))
    lenth_sig = {r: [f for f in s.factors if abs(s.effects.loc[f, "effect"]) > s.lenth.margin_of_error]
                 for r, s in a.screening.items()}
    ps = [a.screening[r].anova.loc[f, "p"] for r in RESPONSES for f in ("X1", "X3")]
    items.append(AuditItem(
        "pb-lenth", "Significance of X1 and X3 in the screening",
        "X1, X2, X3 significant for all three responses",
        "; ".join(f"{RESPONSE_LABEL[r]}: {', '.join(v) or 'none'}" for r, v in lenth_sig.items()),
        "X1 and X3 not confirmed", "method",
        f"The F tests rest on 4 df of pooled dummy columns and give p = {min(ps):.3f}-{max(ps):.3f} for X1 "
        "and X3. Lenth's "
        "method over all 11 columns (margin of error at 95 %) confirms only X2: X1 and X3 are borderline "
        "and were carried forward on weak evidence.", kind="method"))
    return items


def _check_pb_structure(a: PaperAnalysis) -> list[AuditItem]:
    t3 = a.tables["table3"]
    d_coh = (t3["cohesion_kPa"] - t3["friction_angle_deg"]).round(2)
    d_rep = (t3["repose_angle_deg"] - t3["friction_angle_deg"]).round(2)
    mode_c = d_coh.mode()[0]
    mode_r = d_rep.mode()[0]
    n_c = int((d_coh == mode_c).sum())
    n_r = int((d_rep == mode_r).sum())
    corr = float(np.corrcoef(t3["cohesion_kPa"], t3["friction_angle_deg"])[0, 1])
    s5 = a.screening["friction_angle_deg"].anova["sum_sq"]
    s6 = a.screening["cohesion_kPa"].anova["sum_sq"]
    return [AuditItem(
        "pb-structure", "Table 3: are the three responses independent simulations?",
        "three responses of 12 simulations",
        f"cohesion (kPa) = friction angle (deg) + {mode_c:.2f} in {n_c} of 12 runs; "
        f"repose angle = friction angle + {mode_r:.0f} in {n_r} of 12 runs",
        f"r(cohesion, friction angle) = {corr:.4f}", "inconsistent",
        "A Mohr-Coulomb fit gives the friction angle and the intercept from the same four shear tests, "
        "but no physics makes the cohesion in kPa equal the friction angle in degrees plus a constant, "
        "to two decimals, in 11 of 12 independent runs. Tables 5 and 6 inherit it: their effect sums of "
        f"squares differ only through run 6 (X2: {s5['X2']:.3f} vs {s6['X2']:.3f}). The table cannot be "
        "the output of independent simulations; its screening conclusions rest on it.")]


def _check_steepest(a: PaperAnalysis) -> list[AuditItem]:
    t7 = a.tables["table7"]
    full = paper_space()
    sub = full.subset(list(BBD_LETTERS.values()))
    nat = t7.rename(columns=BBD_LETTERS)[sub.names]
    coded = sub.coded(nat)
    steps = coded.diff().dropna()
    step_txt = ", ".join(f"{s}: {v:+.3f}" for s, v in steps.iloc[0].items())
    b = np.array([a.screening["repose_angle_deg"].effects.loc[s, "coefficient"] for s in ("X1", "X2", "X3")])
    u_path = steps.iloc[0].to_numpy() / np.linalg.norm(steps.iloc[0].to_numpy())
    u_grad = b / np.linalg.norm(b)
    angle = float(np.degrees(np.arccos(np.clip(u_path @ u_grad, -1, 1))))
    centre_pred = {r: a.screening[r].intercept for r in RESPONSES}
    tg = {k: v.value for k, v in a.targets.items()}
    return [
        AuditItem("sa-direction", "Table 7: is it a path of steepest ascent?",
                  f"equal coded steps ({step_txt}) from the low corner (-1,-1,-1) to the high corner",
                  "gradient of the Table 4 model in coded units: "
                  + ", ".join(f"X{i + 1} {v:.3f}" for i, v in enumerate(b)),
                  f"{angle:.1f} deg between the paper's path and the gradient", "method",
                  "A steepest-ascent path starts at the design centre and moves each factor in proportion "
                  "to its coefficient (Montgomery, DAE ch. 11); the paper's path is the cube's diagonal, "
                  "the same for any model. At the screening centre the Table 4 model predicts "
                  f"{centre_pred['repose_angle_deg']:.2f} deg against a measured {tg['repose_angle_deg']:.2f} "
                  "deg: the repose angle had to come down, a steepest descent, not ascent.", kind="method"),
        AuditItem("sa-labels", "Table 7 note", "A, B, C are X5, X6, X7 (soil-steel)",
                  "A, B, C take the ranges of X1, X2, X3 (soil-soil)", "mislabelled", "inconsistent",
                  "Run 1 of Table 7 is the low limit of X1-X3 in Table 2 (0.15, 0.20, 0.05) and run 5 their "
                  "high limit; the text of section 4.2 agrees. The note is wrong."),
    ]


def _check_replicates(a: PaperAnalysis) -> list[AuditItem]:
    t7 = a.tables["table7"]
    t8 = a.tables["table8"]
    run4 = t7[t7["run"] == 4].iloc[0]
    centre = t8[(t8["A"] == run4["A"]) & (t8["B"] == run4["B"]) & (t8["C"] == run4["C"])]
    parts = []
    zs = {}
    for r in RESPONSES:
        m, s = centre[r].mean(), centre[r].std(ddof=1)
        zs[r] = (run4[r] - m) / s
        parts.append(f"{RESPONSE_LABEL[r]}: Table 7 {run4[r]:.2f}, Table 8 centre {m:.2f} +/- {s:.2f} "
                     f"(sd of {len(centre)}): {zs[r]:+.1f} sd")
    return [AuditItem(
        "centre-replicates", "The same parameters in Table 7 (run 4) and Table 8 (5 centre runs)",
        "Table 7 run 4 chosen as the Box-Behnken centre", "; ".join(parts),
        {r: round(float(z), 1) for r, z in zs.items()}, "inconsistent",
        "Table 8's five centre runs scatter so little that the Table 7 run at the same settings lies "
        f"{abs(zs['friction_angle_deg']):.0f} of their standard deviations away in friction angle. "
        "Either the simulations changed between the two stages (particle set, time step, loads) and "
        "the tables are not comparable, or the centre replicates are not independent simulations. "
        "Either way the pure error of Table 9 does not measure the simulation's scatter.")]


def _check_eq8(a: PaperAnalysis) -> list[AuditItem]:
    t8 = a.tables["table8"]
    ours = desirability.paper_index(t8, RESPONSES)
    d = (ours - t8["evaluation_index"]).abs()
    worst = int(d.idxmax())
    return [AuditItem(
        "eq8", "Table 8 evaluation index from Eq. (8) and the printed Y1-Y3",
        "as printed", f"max |difference| {d.max():.3f} (run {int(t8['run'][worst])}: printed "
        f"{t8['evaluation_index'][worst]:.2f}, Eq. 8 gives {ours[worst]:.3f}); mean |difference| {d.mean():.3f}",
        float(d.max()), "differs" if d.max() > 0.005 else "reproduced",
        "Eq. (8) min-max normalises each response over the 17 runs and takes the geometric mean. The "
        "zeros are reproduced (a run at the minimum of any response), the other values are not: the "
        "printed index was computed from other limits or other numbers than those printed.")]


def _check_regression(a: PaperAnalysis) -> list[AuditItem]:
    f = a.bbd_fits["evaluation_index"]
    pub = a.published
    names = {"Intercept": "eq_intercept", "A": "eq_A", "B": "eq_B", "C": "eq_C", "AB": "eq_AB",
             "AC": "eq_AC", "BC": "eq_BC", "A^2": "eq_A2", "B^2": "eq_B2", "C^2": "eq_C2"}
    worst = max(abs(f.coefficients_natural[k] - pub[v]) for k, v in names.items())
    items = [AuditItem("regression", "Regression equation (natural units) from Table 8",
                       "Y = -18.8137 + 12.4924A + ... - 247.6444C^2", f.equation(natural=True),
                       f"max |difference| {worst:.1e}", "reproduced" if worst < 1e-3 else "differs",
                       "Ordinary least squares on the printed (not the Eq. 8) index.")]
    for key, stat in (("r_squared", "r2"), ("adj_r_squared", "adj_r2")):
        v = f.stats[stat]
        items.append(AuditItem(key, key.replace("_", " "), pub[key], round(v, 4), round(v - pub[key], 4),
                               "reproduced" if abs(v - pub[key]) < 5e-5 else "differs", ""))
    items.append(AuditItem("pred_r2", "Predicted R² and adequate precision (not published)", "-",
                           f"pred R² {f.stats['pred_r2']:.4f}, adeq precision {f.stats['adeq_precision']:.2f}",
                           "-", "method",
                           f"Predicted R² is {f.stats['r2'] - f.stats['pred_r2']:.2f} below R²; Design-Expert "
                           "flags a gap above 0.2.", kind="method"))
    return items


def _check_table9(a: PaperAnalysis) -> list[AuditItem]:
    pub = a.tables["anova_index"]
    raw = a.tables["anova_index_raw"]
    f = a.bbd_fits["evaluation_index"]
    ours = f.anova.map(steady)  # printed below: the digits of every machine
    items = []
    # natural-unit partial SS, for comparison with the printed main effects
    res_n = f.natural_result
    nat_ss = {lab: steady(float(res_n.tvalues[lab] ** 2 * res_n.scale)) for lab in f.labels}
    bad = []
    for src in ("A", "B", "C"):
        bad.append(f"{src}: printed {pub.loc[src, 'sum_sq']:.3f} (F {pub.loc[src, 'F']:.3f}), coded Type III "
                   f"{ours.loc[src, 'sum_sq']:.4f} (p {ours.loc[src, 'p']:.4f}), natural-unit partial "
                   f"{nat_ss[src]:.3f}")
    items.append(AuditItem(
        "table9-main", "Table 9 main-effect rows A, B, C", "A 0.135, B 0.898, C 0.304; all p < 0.001",
        "; ".join(bad), "not reproducible", "differs",
        "The interaction and quadratic rows, the model, residual, lack-of-fit and pure-error rows are "
        "reproduced. The main-effect rows match no standard sum of squares: not the coded Type III SS "
        "that Design-Expert prints (A has p = 0.66 there: the restitution coefficient has no significant "
        "linear effect), nor the partial SS in natural units (which depend on the origin and are not "
        "meaningful). The ranking 'B > C > A' built on them does not hold."))
    lof_p = ours.loc["Lack of fit", "p"]
    items.append(AuditItem("table9-lof", "Table 9 lack-of-fit p-value", raw.loc["Lack of fit", "p"],
                           round(lof_p, 4), round(lof_p - pub.loc["Lack of fit", "p"], 4),
                           "differs" if abs(lof_p - pub.loc["Lack of fit", "p"]) > 5e-4 else "reproduced",
                           f"F({int(ours.loc['Lack of fit', 'df'])},{int(ours.loc['Pure error', 'df'])}) = "
                           f"{ours.loc['Lack of fit', 'F']:.3f} as printed, but its p-value is {lof_p:.4f}. "
                           "The conclusion (not significant at 0.05) stands."))
    items.append(AuditItem("table9-a2", "Table 9 row A^2", "SS 0.182, MS 0.183 (df 1)",
                           f"{ours.loc['A^2', 'sum_sq']:.4f}", "SS and MS must be equal with 1 df",
                           "inconsistent", "Rounding slip; harmless."))
    return items


def _check_optimum(a: PaperAnalysis) -> list[AuditItem]:
    f = a.bbd_fits["evaluation_index"]
    pub = a.published
    can = f.canonical()
    opt_pub = {"restitution_soil": pub["optimum_A"], "friction_soil": pub["optimum_B"],
               "rolling_soil": pub["optimum_C"]}
    y_pub = steady(float(f.predict(opt_pub)[0]))
    items = [AuditItem(
        "optimum", "Optimum of the paper's own model",
        f"A {pub['optimum_A']}, B {pub['optimum_B']}, C {pub['optimum_C']}, Y = {pub['optimum_index']:g}",
        "A {restitution_soil:.4f}, B {friction_soil:.4f}, C {rolling_soil:.4f}".format(**can.stationary_natural)
        + f", Y = {can.predicted:.4f} ({can.kind}, eigenvalues "
        + ", ".join(f"{v:.3f}" for v in can.eigenvalues) + ")",
        f"Y at the published optimum {y_pub:.4f}", "differs",
        f"The model's maximum is {can.predicted:.3f}, never 1; the published B and C lie "
        f"{abs(pub['optimum_B'] - can.stationary_natural['friction_soil']):.3f} and "
        f"{abs(pub['optimum_C'] - can.stationary_natural['rolling_soil']):.3f} from the model's own "
        "optimum: a small loss in Y, but not the highest point.")]
    preds = {}
    rows = []
    t8 = a.tables["table8"]
    centre = t8[(t8["A"] == t8["A"].median()) & (t8["B"] == t8["B"].median()) & (t8["C"] == t8["C"].median())]
    x = f.space.coded(pd.DataFrame({k: [v] for k, v in opt_pub.items()}))[f.space.symbols].to_numpy()
    for r, key in zip(RESPONSES, ("optimum_repose_angle", "optimum_friction_angle", "optimum_cohesion"),
                      strict=True):
        fr = a.bbd_fits[r]
        pi = fr.prediction_interval(x).iloc[0]
        preds[r] = float(pi["mean"])
        inside = pi["pi_lower"] <= pub[key] <= pi["pi_upper"]
        rows.append(f"{RESPONSE_LABEL[r]}: reported {pub[key]:.2f}, the Table 8 model predicts {pi['mean']:.2f} "
                    f"(95 % PI {pi['pi_lower']:.2f} to {pi['pi_upper']:.2f}){'' if inside else ' - outside'}")
    a.extra["predictions_at_published_optimum"] = preds
    items.append(AuditItem(
        "optimum-responses", "Responses at the optimum against the paper's own response surfaces",
        "repose 31.97 deg, friction 27.61 deg, cohesion 33.06 kPa", "; ".join(rows), "-", "inconsistent",
        "The optimum is a Box-Behnken centre point in all but A (0.596 vs 0.600), where the five centre "
        "runs of Table 8 gave " + ", ".join(
            f"{centre[r].min():.2f}-{centre[r].max():.2f}" for r in RESPONSES)
        + " (deg, deg, kPa). The verification values are far from every run the paper made near "
        "those settings."))
    return items


def _check_errors(a: PaperAnalysis) -> list[AuditItem]:
    pub = a.published
    tg = {"repose_angle_deg": pub["repose_angle_mean"], "friction_angle_deg": pub["direct_shear_friction_angle"],
          "cohesion_kPa": pub["direct_shear_cohesion"]}
    items = []
    for r, opt, err in zip(RESPONSES, ("optimum_repose_angle", "optimum_friction_angle", "optimum_cohesion"),
                           ("error_repose_angle", "error_friction_angle", "error_cohesion"), strict=True):
        e = 100 * _rel(pub[opt], tg[r])
        ok = abs(e - pub[err]) < 0.05
        note = f"|{pub[opt]} - {tg[r]}| / {tg[r]}"
        if r == "repose_angle_deg" and not ok:
            note += ("; the printed 9.54 % is ten times the error of the printed values. Against the "
                     "Table 8 model's prediction at the optimum the error would be "
                     f"{100 * _rel(a.extra['predictions_at_published_optimum'][r], tg[r]):.1f} %")
        items.append(AuditItem(f"error-{r}", f"Relative error of the {RESPONSE_LABEL[r]} at the optimum",
                               f"{pub[err]} %", f"{e:.2f} %", f"{e - pub[err]:+.2f} points",
                               "reproduced" if ok else "differs", note))
    return items


def _check_desirability_method(a: PaperAnalysis) -> list[AuditItem]:
    fits = a.bbd_fits
    tg = {k: v.value for k, v in a.targets.items()}
    t8 = a.tables["table8"]
    goals = [desirability.Goal(r, "target", float(t8[r].min()), float(t8[r].max()), tg[r]) for r in RESPONSES]
    sp = a.bbd_space

    def to_nat(x):
        return {f.name: float(f.to_natural(v)) for f, v in zip(sp.factors, x, strict=True)}

    opt = desirability.optimize_desirability({r: fits[r].predict_coded for r in RESPONSES}, goals,
                                             sp.symbols, to_nat, tol=1e-12)
    a.extra["target_optimum"] = {k: ({kk: steady(vv) for kk, vv in v.items()} if isinstance(v, dict) else steady(v))
                                 for k, v in opt.to_dict().items()}
    pred_pub = a.extra["predictions_at_published_optimum"]
    edge = ", ".join(f"{k} at its {'high' if v > 0 else 'low'} level"
                     for k, v in zip(sp.names, opt.coded.values(), strict=True) if abs(v) > 0.99)
    excess = fits["friction_angle_deg"].coefficients_coded["Intercept"] - tg["friction_angle_deg"]
    errs_pub = ", ".join(f"{100 * _rel(pred_pub[r], tg[r]):.1f} %" for r in RESPONSES)
    errs_new = ", ".join(f"{100 * _rel(opt.predictions[r], tg[r]):.1f} %" for r in RESPONSES)
    return [AuditItem(
        "desirability-goal", "Does the evaluation index aim at the measured values?",
        "Y of Eq. (8) maximised: larger is better for all three responses",
        "target desirability (measured value, limits = range over Table 8) gives "
        + ", ".join(f"{k} {v:.3f}" for k, v in opt.natural.items()) + f", D = {opt.D:.3f}",
        f"errors by the paper's own surfaces: at its optimum {errs_pub}; at the target optimum {errs_new}",
        "method",
        "Eq. (8) rewards the largest repose angle, friction angle and cohesion found in the design, not "
        "the measured ones, so its optimum is wherever the three responses peak together. The Table 8 "
        f"centre already exceeds the measured friction angle by {excess:.1f} degrees; maximising it moves away from "
        "the soil. Two-sided target goals at the measured values put the optimum "
        + (f"on the boundary of the design ({edge}), a sign that the Box-Behnken region was centred in the "
           "wrong place." if edge else "inside the design."),
        kind="method")]


def _check_model_choice(a: PaperAnalysis) -> list[AuditItem]:
    s = a.screening["cohesion_kPa"]
    p4 = s.anova.loc["X4", "p"]
    coh = a.tables["table3"]["cohesion_kPa"]
    return [AuditItem(
        "cohesion-source", "Where does the simulated cohesion come from?",
        "Hertz-Mindlin (no slip) chosen (section 3.1); JKR surface energy X4 screened (Table 2)",
        f"X4 effect on cohesion {s.effects.loc['X4', 'effect']:+.2f} kPa, p = {p4:.2f}; cohesion "
        f"{coh.min():.1f}-{coh.max():.1f} kPa in every run", "-", "method",
        "Hertz-Mindlin (no slip) has no attraction between particles: an envelope fitted to its shear "
        "tests should meet the axis near zero, and only surface energy (JKR) can raise it. Yet Table 3's "
        "cohesion does not respond to the surface energy and tracks the friction angle instead. Either "
        "the JKR model was on (contradicting section 3.1) and had no effect, or the intercept is an "
        "artefact (peak stress read too early, curvature of the envelope over 100-400 kPa, or apparatus "
        "friction). The study's own simulations measure which.", kind="method")]


def _check_ridge(a: PaperAnalysis) -> list[AuditItem]:
    pub = a.published
    e = 100 * _rel(pub["ridge_simulated"], pub["ridge_measured"])
    return [
        AuditItem("ridge-error", "Table 10 ridge-height error", f"{pub['ridge_error']} %", f"{e:.2f} %",
                  round(e - pub["ridge_error"], 3), "reproduced" if abs(e - pub["ridge_error"]) < 0.01 else "differs",
                  "relative to the measured height"),
        AuditItem("ridge-units", "Table 10 units", "56.95 mm measured, 54.64 mm simulated",
                  "a 600 mm ridge, a scraper 600 mm high reaching 300 mm into it", "mm cannot be right",
                  "inconsistent",
                  "A remaining height of 57 mm would mean the ridge lost 90 % of its height; the text speaks of "
                  "partial collapse. The values are read as centimetres (569.5 mm) in data/measured/ridge.csv. "
                  "Only a mean is published: no scatter between the five stations, so the 4 % error cannot be "
                  "judged against the field's own variability."),
    ]
