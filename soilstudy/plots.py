"""Figures: Pareto and half-normal charts, Mohr-Coulomb envelopes, response-surface contours,
the desirability overlay, predicted against actual, the confirmation against the lab, the ridge's
cross-section and the bond calibration. Each function draws on a new figure, saves it and returns
the path. Every axis and colour bar names its quantity and unit."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

from soilstudy.extension import line_points  # noqa: E402
from soilstudy.mohr_coulomb import MohrCoulombFit  # noqa: E402
from soilstudy.rsm import RSMFit  # noqa: E402
from soilstudy.screening import ScreeningResult  # noqa: E402

# the responses as an axis names them, with their unit
RESPONSE_LABEL = {"repose_angle_deg": "angle of repose (deg)", "friction_angle_deg": "friction angle (deg)",
                  "cohesion_kPa": "cohesion (kPa)", "evaluation_index": "evaluation index, Eq. 8 (-)"}
RESPONSE_UNIT = {"repose_angle_deg": "deg", "friction_angle_deg": "deg", "cohesion_kPa": "kPa",
                 "evaluation_index": "-"}


def response_label(response: str) -> str:
    return RESPONSE_LABEL.get(response, response)


def factor_label(factor) -> str:
    """A factor as an axis names it: its name and unit ("-" for a coefficient)."""
    return f"{factor.name} ({factor.unit or '-'})"


def _value(v: float, factor) -> str:
    unit = "" if factor.unit in ("", "-", None) else f" {factor.unit}"
    return f"{v:.4g}{unit}"


def _save(fig, path: str | Path, rect: tuple[float, float, float, float] | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout(rect=rect)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def pareto(result: ScreeningResult, path: str | Path, labels: dict[str, str] | None = None) -> Path:
    """Pareto chart of |t| of the effects with the t limit (pooled error) or Lenth's ME and SME."""
    eff = result.effects.sort_values("sum_sq", ascending=False)
    fig, ax = plt.subplots(figsize=(6, 3.6))
    df_res = result.anova.loc["Residual", "df"]
    if df_res > 0:
        n_runs = result.anova.loc["Total", "df"] + 1
        se = 2 * np.sqrt(result.anova.loc["Residual", "mean_sq"] / n_runs)  # se of an effect
        vals = eff["effect"].abs() / se
        lim = stats.t.ppf(1 - result.alpha / 2, df_res)
        ax.axvline(lim, color="k", ls="--", lw=1, label=f"t limit {lim:.2f} ({int(df_res)} df)")
        xlabel = "|t| of effect"
    else:
        vals = eff["effect"].abs()
        ax.axvline(result.lenth.margin_of_error, color="k", ls="--", lw=1, label="Lenth ME")
        ax.axvline(result.lenth.simultaneous_margin_of_error, color="r", ls=":", lw=1, label="Lenth SME")
        xlabel = "|effect|"
    names = [(labels or {}).get(f, f) for f in eff.index]
    colors = ["tab:orange" if e > 0 else "tab:blue" for e in eff["effect"]]
    ax.barh(names[::-1], vals.to_numpy()[::-1], color=colors[::-1])
    ax.set_xlabel(xlabel + "  (orange: positive, blue: negative)")
    ax.set_title(f"Pareto chart: {response_label(result.response)}")
    ax.legend(loc="lower right", fontsize=8)
    return _save(fig, path)


def half_normal(effects: dict[str, float], path: str | Path, title: str = "") -> Path:
    names = sorted(effects, key=lambda k: abs(effects[k]))
    a = np.array([abs(effects[k]) for k in names])
    m = len(a)
    q = stats.norm.ppf(0.5 + 0.5 * (np.arange(1, m + 1) - 0.5) / m)
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot(a, q, "o")
    for x, y, n in zip(a, q, names, strict=True):
        ax.annotate(n, (x, y), textcoords="offset points", xytext=(4, -3), fontsize=8)
    ax.set_xlabel("|effect|")
    ax.set_ylabel("half-normal quantile")
    ax.set_title(title or "Half-normal plot")
    return _save(fig, path)


def envelopes(measured: MohrCoulombFit, seeds: dict[str, MohrCoulombFit], path: str | Path,
              label: str = "simulated at the optimum") -> Path:
    """The lab's Mohr-Coulomb envelope with its readings, and the simulated one: each seed's peak stresses
    and the envelope of the seeds' mean cohesion and mean friction angle (the confirmation's means)."""
    fig, ax = plt.subplots(figsize=(6, 4.2))
    fits = [measured, *seeds.values()]
    smax = max(max(f.normal_stress_kPa) for f in fits) * 1.1
    s = np.linspace(0, smax, 50)
    ax.plot(measured.normal_stress_kPa, measured.shear_stress_kPa, "ko", ms=4, label="lab readings")
    ax.plot(s, measured.cohesion_kPa + measured.slope * s, "k-",
            label=f"lab: c = {measured.cohesion_kPa:.1f} kPa, phi = {measured.friction_angle_deg:.2f} deg")
    if seeds:
        markers = "sv^D<>ph"
        for (name, f), m in zip(seeds.items(), markers * len(seeds), strict=False):
            ax.plot(f.normal_stress_kPa, f.shear_stress_kPa, m, color="tab:red", mfc="none", ms=5,
                    label=f"{name}: c = {f.cohesion_kPa:.1f} kPa, phi = {f.friction_angle_deg:.2f} deg")
        c = np.array([f.cohesion_kPa for f in seeds.values()])
        phi = np.array([f.friction_angle_deg for f in seeds.values()])
        sd = (f" (sd {c.std(ddof=1):.1f} kPa, {phi.std(ddof=1):.2f} deg)" if len(c) > 1 else "")
        ax.plot(s, c.mean() + np.tan(np.radians(phi.mean())) * s, "-", color="tab:red", lw=2,
                label=f"{label}, mean of {len(c)}: c = {c.mean():.1f} kPa, phi = {phi.mean():.2f} deg{sd}")
    ax.set_xlim(0, smax)
    ax.set_ylim(0, None)
    ax.set_xlabel("normal stress (kPa)")
    ax.set_ylabel("peak shear stress (kPa)")
    ax.legend(fontsize=7, loc="upper left")
    return _save(fig, path)


def _slices(fit: RSMFit, pairs, hold: dict[str, float] | None):
    """Each pair of factors with the others held at ``hold`` (coded, by symbol; the centre without it)."""
    k = len(fit.letters)
    syms = [f.symbol for f in fit.space.factors]
    pairs = pairs or [(i, j) for i in range(k) for j in range(i + 1, k)]
    base = np.array([(hold or {}).get(sy, 0.0) for sy in syms])
    g = np.linspace(-1, 1, 61)
    X, Y = np.meshgrid(g, g)
    for i, j in pairs:
        pts = np.tile(base, (X.size, 1))
        pts[:, i] = X.ravel()
        pts[:, j] = Y.ravel()
        held = [m for m in range(k) if m not in (i, j)]
        yield i, j, X, Y, pts, held, base


def _held_title(fit: RSMFit, held, base, hold, label: str = "optimum") -> str:
    where = label if hold else "centre"
    return ", ".join(f"{fit.space.factors[m].name} = {_value(fit.space.factors[m].to_natural(base[m]), fit.space.factors[m])}"
                     for m in held) + f" ({where})" if held else ""


def _design_points(ax, fit: RSMFit, design, i, j, held):
    """The design's runs projected on the slice, their marker by the held factor's coded level."""
    if design is None:
        return
    syms = [f.symbol for f in fit.space.factors]
    fi, fj = fit.space.factors[i], fit.space.factors[j]
    d = design.dropna(subset=[syms[i], syms[j]])
    if not held:
        ax.plot(fi.to_natural(d[syms[i]]), fj.to_natural(d[syms[j]]), "o", mfc="none", mec="k", ms=6,
                label="design runs", clip_on=False, zorder=4)
        return
    lev = d[syms[held[0]]].to_numpy()
    name = fit.space.factors[held[0]].name
    for sel, m, what in ((lev < -0.5, "v", "-1"), (np.abs(lev) <= 0.5, "o", "0"), (lev > 0.5, "^", "+1")):
        if sel.any():
            ax.plot(fi.to_natural(d[syms[i]][sel]), fj.to_natural(d[syms[j]][sel]), m, mfc="none", mec="k", ms=6,
                    label=f"runs, {name} coded {what}", clip_on=False, zorder=4)


def _optimum_point(ax, fit: RSMFit, optimum, i, j, label: str = "optimum"):
    if optimum:
        syms = [f.symbol for f in fit.space.factors]
        fi, fj = fit.space.factors[i], fit.space.factors[j]
        ax.plot([fi.to_natural(optimum[syms[i]])], [fj.to_natural(optimum[syms[j]])], "*", color="tab:red",
                mec="w", ms=14, label=label, zorder=5, clip_on=False)


def contours(fit: RSMFit, path: str | Path, pairs: Sequence[tuple[int, int]] | None = None,
             levels: Sequence[float] | None = None, target: float | None = None, design=None,
             optimum: dict[str, float] | None = None, optimum_label: str = "optimum") -> Path:
    """Contours of the fitted surface over each pair of factors, in natural units, the others held at the
    optimum (``optimum``: coded values by symbol) or, without one, at the centre; the colour bar names the
    response and its unit, the dashed line is ``target``, the markers the runs of ``design`` (a table with
    the coded columns) and the star the optimum."""
    sl = list(_slices(fit, pairs, optimum))
    drawn = False
    fig, axes = plt.subplots(1, len(sl), figsize=(4.6 * len(sl), 5.0), squeeze=False)
    for ax, (i, j, X, Y, pts, held, base) in zip(axes[0], sl, strict=True):
        Z = fit.predict_coded(pts).reshape(X.shape)
        fi, fj = fit.space.factors[i], fit.space.factors[j]
        xn, yn = fi.to_natural(X), fj.to_natural(Y)
        cs = ax.contourf(xn, yn, Z, levels=levels or 12, cmap="viridis")
        fig.colorbar(cs, ax=ax, shrink=0.85, label=response_label(fit.response) + ", fitted")
        if target is not None and Z.min() < target < Z.max():
            ax.contour(xn, yn, Z, levels=[target], colors="w", linewidths=1.5, linestyles="--")
            ax.plot([], [], "--", color="0.5", label=f"lab target {target:.4g}")
            drawn = True
        _design_points(ax, fit, design, i, j, held)
        _optimum_point(ax, fit, optimum, i, j, optimum_label)
        ax.set_xlabel(factor_label(fi))
        ax.set_ylabel(factor_label(fj))
        ax.set_title(_held_title(fit, held, base, optimum, optimum_label), fontsize=8)
        if ax.get_legend_handles_labels()[0]:  # nothing to name without a target, runs or optimum
            ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    where = "" if target is None else (f" (dashed: the lab's {target:.4g})" if drawn else
                                       f" (the lab's {target:.4g} is outside the values drawn)")
    fig.suptitle(f"{response_label(fit.response)}: the fitted second-order model{where}", fontsize=10)
    return _save(fig, path)


def desirability_overlay(fits: dict[str, RSMFit], goals, path: str | Path, optimum: dict[str, float],
                         design=None, weak: Sequence[str] = ()) -> Path:
    """Overall desirability D (Derringer-Suich, the goals of the optimisation) over each pair of factors,
    the others at the optimum; each goal's target as a line (dotted for a model that does not predict,
    ``weak``), the runs and the optimum."""
    fit0 = fits[goals[0].response]
    sl = list(_slices(fit0, None, optimum))
    colours = {g.response: c for g, c in zip(goals, ("tab:blue", "tab:orange", "tab:purple", "k"), strict=False)}
    fig, axes = plt.subplots(1, len(sl), figsize=(4.6 * len(sl), 5.0), squeeze=False)
    for ax, (i, j, X, Y, pts, held, base) in zip(axes[0], sl, strict=True):
        fi, fj = fit0.space.factors[i], fit0.space.factors[j]
        xn, yn = fi.to_natural(X), fj.to_natural(Y)
        preds = {g.response: fits[g.response].predict_coded(pts).reshape(X.shape) for g in goals}
        from soilstudy.desirability import overall

        D = overall([g.d(preds[g.response]) for g in goals], [g.importance for g in goals])
        cs = ax.contourf(xn, yn, D, levels=np.linspace(0, 1, 11), cmap="Greens")
        fig.colorbar(cs, ax=ax, shrink=0.85, label="overall desirability D (-)")
        for g in goals:
            y = preds[g.response]
            if g.target is not None and y.min() < g.target < y.max():
                ls = ":" if g.response in weak else "-"
                ax.contour(xn, yn, y, levels=[g.target], colors=[colours[g.response]], linewidths=1.4,
                           linestyles=ls)
                ax.plot([], [], ls, color=colours[g.response],
                        label=f"{g.response} = {g.target:.4g}" + (" (weak model)" if g.response in weak else ""))
            elif g.target is not None:
                ax.plot([], [], " ", label=f"{g.response} = {g.target:.4g}: not reached here")
        _design_points(ax, fit0, design, i, j, held)
        _optimum_point(ax, fit0, optimum, i, j)
        ax.set_xlabel(factor_label(fi))
        ax.set_ylabel(factor_label(fj))
        ax.set_title(_held_title(fit0, held, base, optimum), fontsize=8)
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    fig.suptitle("Desirability overlay: D of the target goals, and each response at its lab value", fontsize=10)
    return _save(fig, path)


def predicted_vs_actual(fits: dict[str, RSMFit], path: str | Path, confirmation: dict | None = None) -> Path:
    """Each model's fitted value against the simulated one for the design's runs, with the line of
    equality; ``confirmation`` (response -> (the model's prediction at the optimum, the confirmation
    runs' values)) adds the runs at the optimum."""
    fig, axes = plt.subplots(1, len(fits), figsize=(3.9 * len(fits), 3.9), squeeze=False)
    for ax, (r, f) in zip(axes[0], fits.items(), strict=True):
        y, yhat = np.asarray(f.y, float), np.asarray(f.coded_result.fittedvalues, float)
        ax.plot(y, yhat, "o", mfc="none", mec="tab:blue", label=f"design runs ({len(y)})")
        vals = [*y, *yhat]
        if confirmation and r in confirmation:
            pred, ys = confirmation[r]
            ys = np.asarray([v for v in ys if v is not None and np.isfinite(v)], float)
            if len(ys):
                ax.plot(ys, np.full(len(ys), pred), "s", color="tab:red", ms=5, label="confirmation runs")
                vals += [*ys, pred]
        lo, hi = min(vals), max(vals)
        pad = 0.05 * (hi - lo or 1.0)
        ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k-", lw=0.8, label="predicted = actual")
        ax.set_xlim(lo - pad, hi + pad)
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_aspect("equal")
        unit = RESPONSE_UNIT.get(r, "")
        ax.set_xlabel(f"actual, simulated ({unit})")
        ax.set_ylabel(f"predicted by the model ({unit})")
        st = f.stats
        ax.set_title(f"{response_label(r)}\nR² {st['r2']:.3f}, predicted R² {st['pred_r2']:.3f}", fontsize=8)
        ax.legend(fontsize=6, loc="upper left")
    return _save(fig, path)


def confirmation_vs_lab(confirmation: dict, targets: dict, runs, path: str | Path,
                        extra: dict[str, list[tuple[str, Sequence[float]]]] | None = None) -> Path:
    """For each response: the lab's value with its 95 % CI, the confirmation runs (one marker a seed),
    their mean with its 95 % CI (t on n - 1 df), and the model's prediction with its 95 % PI; ``extra``
    (response -> [(label, values), ...]) adds other runs beside them (the bonded soil's)."""
    rs = list(confirmation)
    fig, axes = plt.subplots(1, len(rs), figsize=(3.8 * len(rs), 4.2), squeeze=False)
    handles = {}
    for ax, r in zip(axes[0], rs, strict=True):
        c, t = confirmation[r], targets[r]
        band = ax.axhspan(t.ci95[0], t.ci95[1], color="0.8", alpha=0.6)
        line = ax.axhline(t.value, color="k", lw=1.2)
        handles["lab value and its 95 % CI"] = (band, line)
        vals = runs[r].dropna().to_numpy() if runs is not None and r in runs else np.array([])
        if len(vals):
            h, = ax.plot(np.linspace(-0.08, 0.08, len(vals)), vals, "o", color="tab:red", mfc="none", ms=5)
            handles["runs at the optimum, one a seed"] = h
        if c.get("mean") is not None:
            half = (stats.t.ppf(0.975, c["n"] - 1) * c["sd"] / np.sqrt(c["n"])) if c.get("sd") and c["n"] > 1 else 0
            h = ax.errorbar([0.25], [c["mean"]], yerr=[[half], [half]], fmt="o", color="tab:red", capsize=4)
            handles["their mean, 95 % CI"] = h
        if c.get("predicted") is not None:
            h = ax.errorbar([0.65], [c["predicted"]], yerr=[[c["predicted"] - c["pi_lower"]],
                                                           [c["pi_upper"] - c["predicted"]]],
                            fmt="s", color="tab:blue", capsize=4)
            handles["model prediction, 95 % PI"] = h
        ticks, names = [0.1, 0.65], ["simulated", "model"]
        for k, (label, values) in enumerate((extra or {}).get(r, [])):
            x = 1.05 + 0.35 * k
            v = np.asarray([u for u in values if u is not None and np.isfinite(u)], float)
            h, = ax.plot(np.full(len(v), x), v, "D", color="tab:green", mfc="none", ms=5)
            ax.plot([x - 0.1, x + 0.1], [v.mean()] * 2, "-", color="tab:green", lw=2)
            handles["bonded soil's runs and their mean"] = h
            ticks.append(x)
            names.append(label)
        ax.set_xlim(-0.3, max(ticks) + 0.3)
        ax.set_xticks(ticks, names, fontsize=7)
        ax.set_ylabel(response_label(r))
    fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=min(len(handles), 5), fontsize=7,
               frameon=False)
    fig.suptitle("Confirmation at the optimum against the lab", fontsize=10)
    return _save(fig, path, rect=(0, 0.07, 1, 1))


def _read_series(path) -> dict[str, np.ndarray]:
    import pandas as pd

    df = pd.read_csv(path)
    return {c: pd.to_numeric(df[c], errors="coerce").to_numpy() for c in df.columns}


def heap_profile(series_csv, metrics: dict, path) -> Path:
    """Surface profiles of the heap's sectors, with the mean flank angle drawn from the toe."""
    s = _read_series(series_csv)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    k = 0
    while f"sector{k}_r_m" in s:
        r, z = s[f"sector{k}_r_m"], s[f"sector{k}_z_m"]
        ok = np.isfinite(r)
        ax.plot(r[ok] * 1000, z[ok] * 1000, ".-", lw=0.8, ms=3, label=f"sector {k}" if k < 8 else None)
        k += 1
    th = np.radians(metrics["repose_angle_deg"])
    h = metrics["heap_height_m"] * 1000
    r0 = h / np.tan(th)
    ax.plot([0, r0], [h, 0], "k--", lw=1.5, label=f"mean flank {metrics['repose_angle_deg']:.1f} deg")
    ax.set_xlabel("distance from the axis (mm)")
    ax.set_ylabel("surface height (mm)")
    ax.set_aspect("equal")
    ax.legend(fontsize=6, ncol=3)
    return _save(fig, path)


def shear_curves(series: dict[str, str], path) -> Path:
    """Shear stress and vertical displacement against horizontal displacement, per load."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    for name, csv_path in sorted(series.items(), key=lambda kv: int(kv[0].replace("load", ""))):
        s = _read_series(csv_path)
        x = s["displacement_m"] * 1000
        a1.plot(x, s["shear_stress_kPa"], label=f"{name.replace('load', '')} kPa")
        if "apparatus_shear_stress_kPa" in s:
            a1.plot(x, s["apparatus_shear_stress_kPa"], ":", color=a1.lines[-1].get_color(), lw=0.8)
        a2.plot(x, s["vertical_displacement_m"] * 1000)
    a1.set_ylabel("shear stress (kPa)\n(dotted: ring reaction)")
    a2.set_ylabel("vertical displacement (mm)\n(+ dilation)")
    a2.set_xlabel("horizontal displacement (mm)")
    a1.legend(fontsize=8)
    return _save(fig, path)


def ridge_section(series_csv, path, field_m: float | None = None, title: str = "") -> Path:
    """The ridge's cross-section before and after the scraper, with the field's height after it."""
    s = _read_series(series_csv)
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    ax.step(s["y_m"], s["z_before_m"], where="mid", label="before the scraper")
    ax.step(s["y_m"], s["z_after_m"], where="mid", label="after")
    if field_m is not None:
        ax.axhline(field_m, color="k", ls="--", lw=1, label=f"field after the scraper, {field_m:.3f} m")
    ax.set_xlabel("across the ridge (m)")
    ax.set_ylabel("height (m)")
    ax.set_aspect("equal")
    ax.set_ylim(0, max(float(np.nanmax(s["z_before_m"])), field_m or 0.0) * 1.7)
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left", ncol=3, frameon=False)
    return _save(fig, path)


def ridge_model_sections(sections: dict, path, field_m: float | None = None) -> Path:
    """The ridge models' mean cross-sections after the scraper (soilstudy.ridge_models.sections) against
    the moulded trapezoid, with the field's height after the scraper."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    y = np.asarray(sections["y_m"])
    ax.fill_between(y, sections["moulded_m"], step="mid", color="0.85", label="moulded")
    for m in sections["models"]:
        label = m["model"].replace("_", "-") if m["model"] != "sweep" else f"bonds x {m['multiple']:g}"
        ax.step(y, m["after_m"], where="mid", lw=1.2 if m["model"] != "sweep" else 0.7,
                ls="-" if m["model"] != "sweep" else ":", label=f"{label}, after ({m['seeds']} seeds)")
    if field_m is not None:
        ax.axhline(field_m, color="k", ls="--", lw=1, label=f"field after the scraper, {field_m:.3f} m")
    ax.set_xlabel("across the ridge (m)")
    ax.set_ylabel("height (m)")
    ax.set_aspect("equal")
    ax.set_ylim(0, max(max(sections["moulded_m"]), field_m or 0.0) * 1.8)
    ax.legend(fontsize=6, loc="upper left", ncol=2, frameon=False)
    return _save(fig, path)


def bond_calibration(table, calibration: dict | None, target_kPa: float, target_se_kPa: float, path) -> Path:
    """Cohesion of the extension's shear runs against the bond strength: the linear-law runs at 0,
    the bonded ones, the least-squares line, the Hertz-Mindlin runs beside the axis, the lab's
    cohesion with its 95 % band (2 se) and sigma_b's 95 % interval where it is bounded; when the line's
    lack of fit rejects it, the broken line through the means, the strength read off it and its 95 % interval."""
    fig, ax = plt.subplots(figsize=(6, 4))
    on_line = line_points(table)
    x = on_line["strength_Pa"].to_numpy() / 1e6
    ax.plot(x, on_line["cohesion_kPa"], "o", label="bonded (linear law at 0)")
    hm = table[table["model"] == "hertz_mindlin"]
    xmax = max(float(np.nanmax(x)), 1e-9)
    ax.plot(np.full(len(hm), -0.04 * xmax), hm["cohesion_kPa"], "s", color="grey", label="Hertz-Mindlin")
    ax.axhspan(target_kPa - 2 * target_se_kPa, target_kPa + 2 * target_se_kPa, color="tab:green", alpha=0.15)
    ax.axhline(target_kPa, color="tab:green", lw=1, label=f"lab {target_kPa:.1f} kPa")
    if calibration:
        rejected = calibration.get("chosen_by") == "broken line"
        x0 = calibration["strength_Pa"] / 1e6
        xs = np.linspace(0, max(xmax, x0), 50)
        lof = calibration.get("lack_of_fit")
        why = f", rejected: lack of fit p = {lof['p']:.2g}" if rejected and lof else ""
        ax.plot(xs, calibration["intercept_kPa"] + 1e6 * calibration["slope_kPa_per_Pa"] * xs, ":" if rejected else "-",
                color="tab:blue", lw=1, label=f"least-squares line{why}: sigma_b = {x0:.4g} MPa")
        if calibration.get("strength_ci95_Pa"):
            lo, hi = (v / 1e6 for v in calibration["strength_ci95_Pa"])
            ax.errorbar([x0], [target_kPa], fmt="none", capsize=4, color="tab:blue", xerr=[[x0 - lo], [hi - x0]],
                        label="line's sigma_b, 95 % (Fieller)")
        if rejected:
            levels, means = zip(*calibration["strength_means_kPa"], strict=True)
            ax.plot(np.array(levels) / 1e6, means, "--", color="tab:red", lw=1, label="broken line through the means")
            ends = calibration.get("bracketed_ci95_Pa") or (None, None)
            if None not in ends:  # an end the runs leave open is not drawn
                ax.plot([v / 1e6 for v in ends], [target_kPa] * 2, "|-", color="tab:red", lw=1, ms=10,
                        label="broken line's sigma_b, 95 %")
        ax.plot([calibration["chosen_strength_Pa"] / 1e6], [target_kPa], "*", color="tab:red", ms=12, zorder=5,
                label=f"used: sigma_b = {calibration['chosen_strength_Pa'] / 1e6:.4g} MPa ({calibration['chosen_by']})")
    ax.set_xlabel("bond strength sigma_b (MPa)")
    ax.set_ylabel("cohesion, Mohr-Coulomb intercept (kPa)")
    ax.legend(fontsize=8)
    return _save(fig, path)


def simulation_figures(res, out_dir) -> list[Path]:
    out_dir = Path(out_dir)
    test = res.params["test"]
    if test == "repose" and "profile" in res.series:
        return [heap_profile(res.series["profile"], res.metrics, out_dir / "heap_profile.png")]
    if test == "shear":
        return [shear_curves({k: v for k, v in res.series.items() if k.startswith("load")},
                             out_dir / "shear_curves.png")]
    if test == "ridge" and "section" in res.series:
        return [ridge_section(res.series["section"], out_dir / "ridge_section.png")]
    return []
