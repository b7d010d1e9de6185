"""The study report's lines on the extension (the bonded soil): the bond strength handed over, what
the Hertz-Mindlin model gets wrong and what the bonds gain (in the answer), and section 7."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from soilstudy import plots, report_text, ridge_report
from soilstudy.extension import LACK_OF_FIT_ALPHA, REFERENCE_RIDGE, interval_text


def chosen_strength(res) -> dict | None:
    """The bond strength the study hands over: value, how it was chosen, its 95 % interval (ends may be
    None where open) and the rejected line's estimate; None when no strength was calibrated."""
    ex = res.extension or {}
    c = ex.get("calibration")
    if not c or "calibration_failed" in ex:
        return None
    broken = c["chosen_by"] == "broken line"
    ci = c.get("bracketed_ci95_Pa") if broken else c.get("strength_ci95_Pa")
    return {"bond_strength_Pa": c["chosen_strength_Pa"], "chosen_by": c["chosen_by"],
            "ci95_Pa": list(ci) if ci is not None else None, "line_strength_Pa": c["strength_Pa"],
            "line_rejected": broken, "lack_of_fit_p": (c.get("lack_of_fit") or {}).get("p"),
            "bracket_Pa": c.get("bracket_Pa"), "numerical_damping": ex.get("numerical_damping")}


def ci_text(ci) -> str:
    """A bond strength's 95 % interval, or that it has none (one seed: nothing to estimate it from)."""
    return "no 95 % interval" if ci is None else "95 % " + interval_text(tuple(ci)).replace(" Pa", "") + " Pa"


def bonded_beside(res) -> dict:
    """The bonded soil's shear runs at the two strengths either side of sigma_b, for the confirmation's figure."""
    b, sh = chosen_strength(res), res.tables.get("extension_shear")
    if not b or sh is None or not b.get("bracket_Pa"):
        return {}
    out: dict[str, list] = {}
    for s_b in b["bracket_Pa"]:
        rows = sh[(sh["model"] == "bonded") & (sh["bond_strength_Pa"] == s_b)]
        for r in ("friction_angle_deg", "cohesion_kPa"):
            out.setdefault(r, []).append((f"bonded\n{s_b / 1e6:.3g} MPa", list(rows[r])))
    return out


def _held(ex: dict) -> str:
    """What the ridge holds in place, as a model's label ends: ", anchored base and ends"."""
    held = [w for w, k in (("base", "anchored_base"), ("ends", "anchored_ends")) if ex.get(k)]
    return f", anchored {' and '.join(held)}" if held else ""


def _gain(hm: dict, bonded: dict, ref: dict, held: str) -> str:
    """The change of the ridge's error from the Hertz-Mindlin ridge ``hm`` to the ``bonded`` one, in
    parentheses, split into the holding's share and the bonds' where the held Hertz-Mindlin ridge
    ``ref`` ran: "(+50.0 points; of the change, +20.0 points are the holding's (...) and +30.0 the bonds')"."""
    e_hm, e_b = hm["relative_error_pct"], bonded["relative_error_pct"]
    if ref.get("status") != "ok":
        return f"({e_hm - e_b:+.1f} points)"
    e_ref = ref["relative_error_pct"]
    return (f"({e_hm - e_b:+.1f} points; of the change, {e_hm - e_ref:+.1f} points are the holding's "
            f"(Hertz-Mindlin{held}: {e_ref:.1f} %) and {e_ref - e_b:+.1f} the bonds')")


def ridge_rows(res) -> list[tuple[str, dict]]:
    """The ridge models that ran, as (label, record): the paper's Hertz-Mindlin ridge, the held
    Hertz-Mindlin reference and the bonded soil at the strength handed over."""
    ex = res.extension or {}
    held = _held(ex)
    rows = []
    if res.ridge and res.ridge.get("status") == "ok":
        rows.append(("Hertz-Mindlin (the paper's model)", res.ridge))
    ref = ex.get(REFERENCE_RIDGE, {})
    if ref.get("status") == "ok":
        rows.append((f"Hertz-Mindlin{held}", ref))
    rb, b = ex.get("ridge", {}), chosen_strength(res)
    if rb.get("status") == "ok" and b:
        rows.append((f"bonded, sigma_b = {b['bond_strength_Pa']:.4g} Pa{held}", rb))
    return rows


def answer_lines(res) -> list[str]:
    cfg = res.cfg
    L = []
    coh = res.confirmation.get("cohesion_kPa", {})
    t = cfg.targets["cohesion_kPa"]
    rows = ridge_rows(res)
    if rows:
        field = rows[0][1]["measured_m"]
        L += ["### Verification on the ridge", "",
              f"The ridge cut by the scraper (a test the soil was not calibrated on; seed {rows[0][1]['seed']}), "
              f"against the field's {field:.4f} m after the scraper:", "",
              "| model | moulded (m) | before the scraper (m) | after (m) | error of the height after |",
              "|---|---|---|---|---|"]
        L += [f"| {n} | {r['height_moulded_m']:.3f} | {r['height_before_m']:.3f} | {r['height_after_m']:.3f} | "
              f"{report_text.signed_pct(r['height_after_m'], field)} |" for n, r in rows]
        L += [""]
    fail = []
    if coh.get("mean") is not None:
        fail.append(f"its cohesion at the optimum is {coh['mean']:.1f} ± {coh['sd'] or 0:.1f} kPa against the lab's "
                    f"{t.value:.2f} kPa ({report_text.signed_pct(coh['mean'], t.value)})")
    if "cohesion_kPa" in res.weak:
        f = res.fits["cohesion_kPa"]
        fail.append(f"nowhere in the region does the cohesion respond to the factors (model p = "
                    f"{f.anova.loc['Model', 'p']:.2g}, predicted R² {f.stats['pred_r2']:.3g})")
    if res.ridge and res.ridge.get("status") == "ok":
        r = res.ridge
        fail.append(f"its ridge slumps on its own from {r['height_moulded_m']:.3f} m to {r['height_before_m']:.3f} m "
                    f"before the scraper comes and keeps {r['height_after_m']:.3f} m after it, against the field's "
                    f"{r['measured_m']:.4f} m ({report_text.signed_pct(r['height_after_m'], r['measured_m'])})")
    if fail:
        L += ["### What the model gets wrong", "",
              "The Hertz-Mindlin soil has no cohesion with a reach (its adhesion acts only while grains overlap): "
              + "; ".join(fail) + ".", ""]
    ex = res.extension or {}
    b = chosen_strength(res)
    if ex:
        L += ["### What the extension gains", ""]
        if not b:
            return L + [f"No bond strength was calibrated: {ex.get('calibration_failed', 'no calibration')}.", ""]
        sh = res.tables.get("extension_shear")
        near = ""
        if sh is not None and b.get("bracket_Pa"):
            bonded = sh[(sh["model"] == "bonded") & sh["bond_strength_Pa"].isin(b["bracket_Pa"])]
            g = bonded.groupby("bond_strength_Pa")[["cohesion_kPa", "friction_angle_deg"]].mean()
            near = (" The bonded shear runs either side of it give " + " and ".join(
                f"{row.cohesion_kPa:.1f} kPa and {row.friction_angle_deg:.1f} deg at {s:.4g} Pa" for s, row in g.iterrows())
                + f" (means of {ex['seeds'] and len(ex['seeds'])} seeds; the lab {t.value:.2f} kPa and "
                f"{cfg.targets['friction_angle_deg'].value:.2f} deg).")
        L += [f"Brittle bonds between the grains, of the strength calibrated on the lab's cohesion, sigma_b = "
              f"{b['bond_strength_Pa']:.4g} Pa ({ci_text(b['ci95_Pa'])}; the {b['chosen_by']}, section 7)." + near]
        L += [""] + ridge_report.answer_lines(ex)
        rb = ex.get("ridge", {})
        ref = ex.get(REFERENCE_RIDGE, {})
        held = _held(ex)
        caveat = (" (its ends held, which keep the middle between the blades' paths standing: any strength that "
                  "holds the ridge passes, so this ridge cannot fail a bonded soil; docs/findings.md)"
                  if ex.get("anchored_ends") else "")
        if rb.get("status") == "ok" and res.ridge.get("status") == "ok":
            L += [f"On the paper's ridge{caveat}, the soil calibrated on the cohesion alone keeps "
                  f"{rb['height_after_m']:.3f} m after the scraper: an error of "
                  f"{rb['relative_error_pct']:.1f} % instead of {res.ridge['relative_error_pct']:.1f} % "
                  f"{_gain(res.ridge, rb, ref, held)}. Each of these ridges is one run on one seed: its seed-to-seed "
                  "scatter is not measured.", ""]
        elif rb:
            L += [f"The bonded ridge did not run to the end: {rb.get('reason', '')}.", ""]
        L += [bonded_angle_text(ex.get("repose")), ""]
    return L


def bonded_angle_text(rep: dict | None) -> str:
    """The lead's sentence on the bonded soil's angle of repose: measured, none, or not simulated."""
    untried = "the shear test at sigma_b itself (it lies between the strengths simulated)"
    if not rep or not rep.get("runs"):
        return (f"Not simulated with the bonds: the angle of repose, and {untried}. The bonded soil's confirmation "
                "on the angles is the next run to make.")
    n = len(rep["runs"])
    return (f"Poured through the funnel with the bonds ({n} run{'s' * (n > 1)}, section 7), the bonded soil calibrated "
            f"on the cohesion alone: {report_text.pour_verdict(rep)}. Not simulated: {untried}.")


def specimens_text(ex: dict) -> str:
    """On the same specimens only where the runs show it (each seed's runs share one specimen hash)."""
    seeds = ", ".join(str(s) for s in ex["seeds"])
    if ex.get("same_specimens"):
        return (f"on the same specimens (seeds {seeds}: every run of a seed starts from one prepared packing, "
                "its specimen hash in `extension_shear.csv`)")
    return (f"on the same seeds ({seeds}), not on the same specimens: the shear test prepares each run's "
            "specimen anew, so the grain counts of a seed's runs may differ (`extension_shear.csv`)")


def bonded_repose_lines(rep: dict | None) -> list[str]:
    """The bonded soil poured through the funnel at its calibrated strength, against the lab's angle."""
    if not rep:
        return []
    seeds = f"seed{'s' if len(rep['seeds']) > 1 else ''} {', '.join(str(s) for s in rep['seeds'])}"
    L = [f"The bonded soil in the funnel at sigma_b = {rep['bond_strength_Pa']:.4g} Pa (its charge bonded at rest "
         f"behind the closed outlet, then released), {seeds}: "]
    L[0] += report_text.pour_verdict(rep) + "."
    table = pd.DataFrame([{"seed": r["seed"], "angle (deg)": r["repose_angle_deg"], "why none": r["reason"] or ""}
                          for r in rep["runs"]])
    return L + ["", report_text.md_table(table.astype({"angle (deg)": float}), floatfmt=".2f"), ""]


def section_lines(res, out: Path, fig: Path) -> list[str]:
    """Section 7: the bonded soil's calibration on the cohesion and its ridge beside the Hertz-Mindlin one."""
    ex = res.extension
    L = ["", "## 7. Extension: a bonded soil", "",
         "The Hertz-Mindlin model has no cohesion with a reach (its adhesion acts only while grains overlap). "
         "The extension bonds the grains in contact with brittle bonds of strength sigma_b (`yade_scripts/bonds.py`, "
         f"numerical damping {ex['numerical_damping']:g}); its soil-soil contacts are YADE's cohesive-frictional "
         "ones, which are linear. To tell the contact law's share of the cohesion from the bonds', the shear test at "
         f"the optimum is run {specimens_text(ex)} three ways: "
         "Hertz-Mindlin with the same damping, the linear law with bonds that hold nothing "
         f"(sigma_b = {ex['linear_baseline_Pa']:g} Pa, every bond broken by the first shear) and bonded at each "
         "strength. The least-squares line through the linear runs (at sigma_b = 0) and the bonded ones is solved "
         f"for the lab's {ex['target_cohesion_kPa']:.2f} kPa.", "",
         report_text.md_table(res.tables["extension_shear"].drop(columns=["specimen_hash"], errors="ignore").round(4)), ""]
    if ex.get("shares"):
        name = {"hertz_mindlin": "Hertz-Mindlin", "linear": "linear law, no bonds", "bonded": "bonded"}
        ref = {"hertz_mindlin": "", "linear": "the contact law (linear − Hertz-Mindlin)", "bonded": "the bonds (bonded − linear)"}

        def num(v, fmt="{:.1f}"):
            return fmt.format(v) if v is not None else "–"

        L += ["Cohesion by model, over the seeds; the share is the mean of the seed-by-seed differences:", "",
              "| model | sigma_b (Pa) | runs | c mean (kPa) | c sd (kPa) | share of | share mean (kPa) | share sd (kPa) |",
              "|---|---|---|---|---|---|---|---|"]
        L += [f"| {name[s['model']]} | {s['bond_strength_Pa']:g} | {s['n']} | {num(s['cohesion_mean_kPa'])} | "
              f"{num(s['cohesion_sd_kPa'])} | {ref[s['model']]} | {num(s['minus_reference_mean_kPa'])} | "
              f"{num(s['minus_reference_sd_kPa'])} |" for s in ex["shares"]]
        L += [""]
    if len(res.tables["extension_shear"]):
        p = plots.bond_calibration(res.tables["extension_shear"], ex.get("calibration"), ex["target_cohesion_kPa"],
                                   ex["target_cohesion_se_kPa"], fig / "bond_calibration.png")
        L += [f"![bond calibration]({p.relative_to(out)})", ""]
    if "calibration_failed" in ex:
        return L + [f"No bond strength calibrated: {ex['calibration_failed']}.", ""]
    c = ex["calibration"]
    check = "" if c.get("bracketed_strength_Pa") is None else (
        f" The check on the line's form: between the two strengths whose mean cohesions lie either side of the "
        f"lab's ({c['bracket_Pa'][0]:.4g} and {c['bracket_Pa'][1]:.4g} Pa, which bound sigma_b whatever the form "
        f"between them), the broken line through the means gives sigma_b = {c['bracketed_strength_Pa']:.4g} Pa "
        f"({100 * (c['bracketed_strength_Pa'] / c['strength_Pa'] - 1):+.0f} % from the line's)"
        + ("." if c.get("bracketed_ci95_Pa") is None else
           f", 95 % {interval_text(c['bracketed_ci95_Pa'])} (the strengths at which the broken line is not told "
           "from the lab's cohesion, by the means' pure-error se and the lab's se)."))
    lof = c.get("lack_of_fit")
    test = (" The line's lack of fit cannot be tested (it needs three strengths and replicated runs)."
            if lof is None else
            f" The line's lack of fit against the pure error of the replicated strengths: F = {lof['F']:.3g} on "
            f"({lof['df_lack_of_fit']}, {lof['df_pure_error']}) df, p = {lof['p']:.2g}"
            + (f" (below {LACK_OF_FIT_ALPHA:g}: the cohesion is not a line in sigma_b)." if
               lof["p"] < LACK_OF_FIT_ALPHA else "."))
    used = (f" The ridge is simulated with the line's sigma_b = {c['chosen_strength_Pa']:.4g} Pa, the strength used."
            if c["chosen_by"] == "line" else
            f" The ridge is simulated with the broken line's sigma_b = {c['chosen_strength_Pa']:.4g} Pa, the strength "
            "used; the line's value and its interval assume the form the test rejects.")
    ci = c.get("strength_ci95_Pa")
    interval = ("" if c["n"] <= 2 else
                " Fieller's 95 % interval is unbounded: at this scatter the line's slope is not told from zero, "
                "so the runs do not bound sigma_b (more seeds would)." if ci is None else
                f" Fieller's 95 % interval (the lab's se included): {ci[0]:.3g} to {ci[1]:.3g} Pa"
                + (" (below zero: no lower bound from the runs)." if ci[0] < 0 else "."))
    L += [f"c = {c['intercept_kPa']:.2f} kPa + {1e3 * c['slope_kPa_per_Pa']:.4f} sigma_b / kPa (R² {c['r2']:.3f}, "
          f"{c['n']} runs): the line's sigma_b = {c['strength_Pa']:.4g} Pa (delta-method se {c['strength_se_Pa']:.2g} Pa), "
          + ("inside the strengths simulated." if c["interpolated"] else
             "**outside the strengths simulated** (extrapolated: widen bond_strengths_Pa).") + interval + check
          + test + used, ""]
    L += bonded_repose_lines(ex.get("repose"))
    L += ridge_report.section_lines(ex)
    if ex.get("ridge_sections"):
        p = plots.ridge_model_sections(ex["ridge_sections"], fig / "ridge_model_sections.png", ex.get("ridge_measured_m"))
        L += [f"![the ridge models' cross-sections]({p.relative_to(out)})", ""]
    rb = ex.get("ridge")
    if not rb:
        return L
    if rb["status"] != "ok":
        return L + [f"The bonded ridge run failed: {rb['reason']}", ""]
    rows, held, ref = ridge_rows(res), _held(ex), ex.get(REFERENCE_RIDGE, {})
    L += [f"Ridge and scraper, seed {rb['seed']}" + (" for every model" if len(rows) > 1 else "") + ":", "",
          "| model | moulded (m) | before the scraper (m) | after (m) | field after (m) | error |",
          "|---|---|---|---|---|---|"]
    L += [f"| {name} | {r['height_moulded_m']:.3f} | {r['height_before_m']:.3f} | {r['height_after_m']:.3f} | "
          f"{rb['measured_m']:.3f} | {r['relative_error_pct']:.1f} % |" for name, r in rows]
    L += ["", f"Bonds: {rb['bonds_made']} made in the mould, {rb['bonds_before_scraper']} intact before the scraper, "
          f"{rb['bonds_at_end']} at the end; {rb['anchored_clumps']} aggregates anchored"
          + (f" ({rb['anchored_end_clumps']} of them at the ends)." if rb.get("anchored_end_clumps") else ".")]
    if ref and ref.get("status") != "ok":
        L += ["", f"The Hertz-Mindlin ridge held as the bonded one failed: {ref['reason']}."]
    if res.ridge.get("status") == "ok":
        L += ["", f"Error of the remaining height: {res.ridge['relative_error_pct']:.1f} % with the Hertz-Mindlin soil, "
              f"{rb['relative_error_pct']:.1f} % bonded{held} {_gain(res.ridge, rb, ref, held)}."]
    sec = out / rb["run_dir"] / "result.section.csv"
    if sec.exists():
        p = plots.ridge_section(sec, fig / "ridge_section_bonded.png", field_m=rb["measured_m"],
                                title=f"bonded soil, sigma_b = {c['chosen_strength_Pa']:.4g} Pa{held}")
        L += ["", f"![bonded ridge]({p.relative_to(out)})"]
    return L + [""]


# the line's own estimate and its uncertainty, named so in the summary that they cannot be taken for the
# strength used (``chosen_strength_Pa``)
LINE_KEYS = {"strength_Pa": "line_strength_Pa", "strength_se_Pa": "line_strength_se_Pa",
             "strength_ci95_Pa": "line_strength_ci95_Pa"}


def summary_extension(ex: dict) -> dict:
    """The extension's record as the summary writes it: the calibration's line estimate under ``LINE_KEYS``."""
    if not ex or "calibration" not in ex:
        return ex
    cal = {LINE_KEYS.get(k, k): v for k, v in ex["calibration"].items()}
    return {**ex, "calibration": cal}
