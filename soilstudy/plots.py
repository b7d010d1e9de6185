"""Figures: Pareto and half-normal charts, Mohr-Coulomb envelopes, response-surface
contours. Each function draws on a new figure, saves it and returns the path."""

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


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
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
    ax.set_title(f"Pareto chart: {result.response}")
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


def envelopes(fits: dict[str, MohrCoulombFit], path: str | Path) -> Path:
    """Mohr-Coulomb envelopes with their data, one per named fit (measured, simulated, ...)."""
    fig, ax = plt.subplots(figsize=(5.5, 4))
    smax = max(max(f.normal_stress_kPa) for f in fits.values()) * 1.1
    s = np.linspace(0, smax, 50)
    for (name, f), col in zip(fits.items(), plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False):
        ax.plot(f.normal_stress_kPa, f.shear_stress_kPa, "o", color=col, ms=4)
        ax.plot(s, f.cohesion_kPa + f.slope * s, "-", color=col,
                label=f"{name}: c = {f.cohesion_kPa:.1f} kPa, phi = {f.friction_angle_deg:.2f} deg")
    ax.set_xlim(0, smax)
    ax.set_ylim(0, None)
    ax.set_xlabel("normal stress (kPa)")
    ax.set_ylabel("shear stress (kPa)")
    ax.legend(fontsize=8)
    return _save(fig, path)


def contours(fit: RSMFit, path: str | Path, pairs: Sequence[tuple[int, int]] | None = None,
             levels: Sequence[float] | None = None, target: float | None = None) -> Path:
    """Contours of the fitted surface over each pair of factors, the others at their centre."""
    k = len(fit.letters)
    pairs = pairs or [(i, j) for i in range(k) for j in range(i + 1, k)]
    fig, axes = plt.subplots(1, len(pairs), figsize=(4.2 * len(pairs), 3.8), squeeze=False)
    g = np.linspace(-1, 1, 41)
    for ax, (i, j) in zip(axes[0], pairs, strict=True):
        X, Y = np.meshgrid(g, g)
        pts = np.zeros((X.size, k))
        pts[:, i] = X.ravel()
        pts[:, j] = Y.ravel()
        Z = fit.predict_coded(pts).reshape(X.shape)
        fi, fj = fit.space.factors[i], fit.space.factors[j]
        xn, yn = fi.to_natural(X), fj.to_natural(Y)
        cs = ax.contourf(xn, yn, Z, levels=levels or 12, cmap="viridis")
        fig.colorbar(cs, ax=ax, shrink=0.85)
        if target is not None and Z.min() < target < Z.max():
            ax.contour(xn, yn, Z, levels=[target], colors="w", linewidths=1.5, linestyles="--")
        ax.set_xlabel(fi.name)
        ax.set_ylabel(fj.name)
    fig.suptitle(f"{fit.response}" + (f" (dashed: {target:g})" if target is not None else ""), fontsize=10)
    return _save(fig, path)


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


def ridge_section(series_csv, path) -> Path:
    s = _read_series(series_csv)
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.step(s["y_m"], s["z_before_m"], where="mid", label="before the scraper")
    ax.step(s["y_m"], s["z_after_m"], where="mid", label="after")
    ax.set_xlabel("across the ridge (m)")
    ax.set_ylabel("height (m)")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    return _save(fig, path)


def bond_calibration(table, calibration: dict | None, target_kPa: float, target_se_kPa: float, path) -> Path:
    """Cohesion of the extension's shear runs against the bond strength: the linear-law runs at 0,
    the bonded ones, the least-squares line, the Hertz-Mindlin runs beside the axis, the lab's
    cohesion with its 95 % band (2 se) and sigma_b's 95 % interval where it is bounded; when the line's
    lack of fit rejects it, the broken line through the means, the strength read off it and its 95 % interval."""
    fig, ax = plt.subplots(figsize=(6, 4))
    on_line = line_points(table)
    x = on_line["strength_Pa"].to_numpy() / 1e3
    ax.plot(x, on_line["cohesion_kPa"], "o", label="bonded (linear law at 0)")
    hm = table[table["model"] == "hertz_mindlin"]
    xmax = max(float(np.nanmax(x)), 1e-9)
    ax.plot(np.full(len(hm), -0.04 * xmax), hm["cohesion_kPa"], "s", color="grey", label="Hertz-Mindlin")
    ax.axhspan(target_kPa - 2 * target_se_kPa, target_kPa + 2 * target_se_kPa, color="tab:green", alpha=0.15)
    ax.axhline(target_kPa, color="tab:green", lw=1, label=f"lab {target_kPa:.1f} kPa")
    if calibration:
        xs = np.linspace(0, max(xmax, calibration["strength_Pa"] / 1e3), 50)
        ax.plot(xs, calibration["intercept_kPa"] + 1e3 * calibration["slope_kPa_per_Pa"] * xs, "-", color="tab:blue",
                lw=1, label=f"line: sigma_b = {calibration['strength_Pa'] / 1e3:.4g} kPa")
        if calibration.get("strength_ci95_Pa"):
            lo, hi = (v / 1e3 for v in calibration["strength_ci95_Pa"])
            ax.errorbar([calibration["strength_Pa"] / 1e3], [target_kPa], fmt="none", capsize=4, color="tab:blue",
                        xerr=[[calibration["strength_Pa"] / 1e3 - lo], [hi - calibration["strength_Pa"] / 1e3]],
                        label="sigma_b, 95 % (Fieller)")
        if calibration.get("chosen_by") == "broken line":
            levels, means = zip(*calibration["strength_means_kPa"], strict=True)
            ax.plot(np.array(levels) / 1e3, means, "--", color="tab:red", lw=1, label="broken line through the means")
            ax.plot([calibration["chosen_strength_Pa"] / 1e3], [target_kPa], "*", color="tab:red", ms=10,
                    label=f"used: sigma_b = {calibration['chosen_strength_Pa'] / 1e3:.4g} kPa")
            ends = calibration.get("bracketed_ci95_Pa") or (None, None)
            if None not in ends:  # an end the runs leave open is not drawn
                ax.plot([v / 1e3 for v in ends], [target_kPa] * 2, "|-", color="tab:red", lw=1, ms=10,
                        label="broken line's sigma_b, 95 %")
    ax.set_xlabel("bond strength sigma_b (kPa)")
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
