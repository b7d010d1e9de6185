"""The report's lines on the ridge verification (``soilstudy.ridge_models``), from the extension's record."""

from __future__ import annotations

import math

NAMES = {"hertz_mindlin": "Hertz-Mindlin", "linear": "linear law, no bonds", "bonded": "bonded"}


def _num(v, fmt=".3f") -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def _yes(v) -> str:
    return "n/a" if v is None else "yes" if v else "no"


def _ci(ci, fmt="+.1f", unit=" %") -> str:
    return "n/a" if not ci else f"{format(ci[0], fmt)} to {format(ci[1], fmt)}{unit}"


def answer_lines(ex: dict) -> list[str]:
    """The first section's paragraph: each model's error with its seed interval, and the verdict."""
    if "ridge_models" not in ex:
        return []
    errs = "; ".join(f"{NAMES[m['model']]} {_num(m['error_pct'], '+.1f')} % (95 % {_ci(m['error_pct_ci95'])}, "
                     f"{m['seeds']} seeds)" for m in ex["ridge_models"])
    same = ("the same moulded ridge for every model of a seed" if ex["ridge_same_specimens"] else
            "**not the same moulded ridge for every model of a seed**")
    return [f"On the ridge that could fail ({same}; section 7), {soil_text(ex.get('ridge_soil'))}, the error of "
            f"the remaining height is: {errs}. The strength sweep: {ex['ridge_verdict']}.", ""]


def soil_text(soil: dict | None) -> str:
    """Which bonded soil the ridge models verify: "the bonded soil calibrated on ... (soil friction ..., sigma_b ...)"."""
    if not soil:
        return "the bonded soil at its calibrated strength"
    under = "" if soil.get("activation_Pa") is None else f", bonds made under {soil['activation_Pa']:.3g} Pa"
    return (f"the bonded soil calibrated on {soil['calibrated_on']} (soil friction {soil['friction_soil']:.4g}, "
            f"sigma_b {soil['bond_strength_Pa']:.4g} Pa{under}; its references at the same soil friction)")


def section_lines(ex: dict) -> list[str]:
    """Section 7's table of the models, the sweep and the shares."""
    if "ridge_models" not in ex:
        return []
    field_m = ex["ridge_measured_m"]
    same = ("every run of a seed started from the same moulded ridge (one specimen hash per seed)"
            if ex["ridge_same_specimens"] else
            "**not every run of a seed started from the same moulded ridge** (the specimen hashes differ)")
    L = ["### The ridge that could fail: three models and a strength sweep", "",
         f"Each model differs from the next in one thing: Hertz-Mindlin and the linear law without bonds at the "
         f"extension's damping, then the bonds at the calibrated strength; {same}. The bonded soil is "
         f"{soil_text(ex.get('ridge_soil')).removeprefix('the bonded soil ')}. Against the field's "
         f"{field_m:.4f} m after the scraper:", "",
         "| model | seeds | moulded (m) | before the scraper (m) | after the scraper (m) | seed sd (m) | error | "
         "95 % interval of the error |", "|---|---|---|---|---|---|---|---|"]
    L += [f"| {NAMES[m['model']]} | {m['seeds']} | {_num(m.get('height_moulded_m_mean'))} | "
          f"{_num(m.get('height_before_m_mean'))} | {_num(m['height_after_m_mean'])} | {_num(m['height_after_m_sd'])} | "
          f"{_num(m['error_pct'], '+.1f')} % | {_ci(m['error_pct_ci95'])} |" for m in ex["ridge_models"]]
    L += ["", "The change from one model to the next, seed by seed:", "",
          "| share | from | to | seeds | change of the height (m) | 95 % interval (m) |", "|---|---|---|---|---|---|"]
    L += [f"| {s['share']} | {NAMES[s['from']]} | {NAMES[s['to']]} | {s['seeds']} | {_num(s['change_m'], '+.3f')} | "
          f"{_ci(s['ci95_m'], '+.3f', '')} |" for s in ex["ridge_shares"]]
    L += ["", "The bond strength swept (0 is the linear law without bonds, 1 the calibrated strength):", "",
          "| multiple | sigma_b (Pa) | seeds | after the scraper (m) | seed sd (m) | field within the seed interval "
          "| minus the calibrated, by seed (m) | told apart from it |", "|---|---|---|---|---|---|---|---|"]
    L += [f"| {s['multiple']:g} | {s['strength_Pa']:.3g} | {s['seeds']} | {_num(s['height_after_m_mean'])} | "
          f"{_num(s['height_after_m_sd'])} | {_yes(s['consistent'])} | {_num(s['minus_calibrated_m'], '+.3f')} | "
          f"{_yes(s['told_apart'])} |" for s in ex["ridge_sensitivity"]]
    L += ["", f"Verdict: {ex['ridge_verdict']}.", ""]
    return L + cross_section_lines(ex.get("ridge_sections")) + convergence_lines(ex.get("ridge_convergence"))


def convergence_lines(rows: list[dict] | None) -> list[str]:
    """The check: the remaining height at the stage's level, with finer aggregates and with a stiffer modulus."""
    if not rows:
        return []
    stiffer = any(r.get("variant", "grain size") != "grain size" for r in rows)
    L = [f"Converged in grain size{' and modulus' if stiffer else ''}? Hertz-Mindlin and the bonded soil again on "
         f"the first seeds: with the aggregates of the {rows[0]['check_fidelity']} level"
         + (", and where a row says so with the stage's modulus times its factor" if stiffer else "")
         + " (converged: the change of the mean is smaller than the stage's seed sd):", "",
         "| model | variant | level | seeds | after the scraper (m) | seed sd (m) | checked at | seeds | after (m) "
         "| seed sd (m) | change (m) | converged |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    L += [f"| {NAMES[r['model']]} | {r.get('variant', 'grain size')} | {r['fidelity']} | {r['seeds']} | "
          f"{_num(r['height_after_m_mean'])} | {_num(r['height_after_m_sd'])} | {r['check_fidelity']} | "
          f"{r['check_seeds']} | {_num(r['check_height_after_m_mean'])} | {_num(r['check_height_after_m_sd'])} | "
          f"{_num(r['change_m'], '+.3f')} | {_yes(r['converged'])} |" for r in rows]
    return L + [""]


def _label(m: dict) -> str:
    return NAMES[m["model"]] if m["model"] != "sweep" else f"bonded, {m['multiple']:g} times"


def cross_section_lines(sec: dict | None) -> list[str]:
    """The table of the cross-sections at the middle station: the area under each model's profile before
    and after the scraper against the moulded trapezoid's."""
    if not sec:
        return []
    L = [f"The cross-section at the middle station (the highest grain top in {len(sec['y_m'])} bins across the "
         f"ridge; the area under it within the moulded foot, and beside the foot the spoil) against the moulded "
         f"trapezoid's {sec['moulded_area_m2']:.4f} m²:", "",
         "| model | seeds | area before the scraper (m²) | of the moulded | area after (m²) | seed sd (m²) | "
         "of the moulded | spoil after (m²) |", "|---|---|---|---|---|---|---|---|"]
    L += [f"| {_label(m)} | {m['seeds']} | {_num(m['area_before_m2_mean'], '.4f')} | "
          f"{_num(m['area_before_pct_of_moulded'], '.0f')} % | {_num(m['area_after_m2_mean'], '.4f')} | "
          f"{_num(m['area_after_m2_sd'], '.4f')} | {_num(m['area_after_pct_of_moulded'], '.0f')} % | "
          f"{_num(m['spoil_after_m2_mean'], '.4f')} |" for m in sec["models"]]
    return L + [""]
