"""The report's section on the posterior (soilstudy.posterior): for each set of targets, what the
targets identify and what they leave open, the factors' correlations, the mean response the runs
predict over the posterior for every target, against its tolerance, and a pair plot of the samples."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from soilstudy.posterior import IDENTIFIED_BELOW, Posterior  # noqa: E402


def pair_plot(post: Posterior, path: Path, title: str = "") -> Path:
    """Marginal histograms on the diagonal, pairwise scatter below it, over the prior's box."""
    names, k = post.names, len(post.names)
    fig, axes = plt.subplots(k, k, figsize=(2.6 * k, 2.6 * k), squeeze=False)
    s = post.samples
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            ax = axes[i][j]
            if j > i:
                ax.axis("off")
                continue
            if i == j:
                ax.hist(s[a], bins=30, range=post.bounds[a], color="0.4")
                ax.set_yticks([])
                lo, hi = post.credible[a]
                ax.axvspan(lo, hi, color="tab:blue", alpha=0.15, label="95 % credible")
            else:
                ax.plot(s[b], s[a], ".", ms=1.5, alpha=0.3, color="0.2")
                ax.set_xlim(post.bounds[b])
                ax.set_ylim(post.bounds[a])
            if i == k - 1:
                ax.set_xlabel(b)
            if j == 0 and i > 0:
                ax.set_ylabel(a)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


SURFACES = ("The fitted surfaces (section 4) taken as the simulator's mean responses, with the uncertainty of each "
            "fit's mean (x' Cov(b) x), and the lab's targets with their standard errors, give a posterior over the "
            "surface's box (uniform prior, no new runs; `soilstudy/posterior.py`).")
PROCESSES = ("The Gaussian processes fitted on every run of the route taken as the simulator's mean responses, with "
             "their own uncertainty of that mean, and the lab's targets with their standard errors, give a posterior "
             "over the factors' ranges (uniform prior; `soilstudy/posterior.py`).")


def lines(posteriors: dict[str, Posterior], out: Path, fig: Path, section: str = "9", how: str = SURFACES) -> list[str]:
    """The report's lines: one block per set of targets (``posteriors``: label -> Posterior); ``how`` says
    where the surrogate came from."""
    if not posteriors:
        return []
    L = [f"## {section}. What the targets identify: the posterior over the calibrated factors", "",
         how + " A factor whose posterior sd is "
         f"below {IDENTIFIED_BELOW:g} of its prior sd is identified by the targets; one above it is left open by "
         "them, whatever value the optimum gives it. The predicted mean response is the surrogate's, over "
         "the posterior: within tolerance when its central 95 % lies within the target ± the tolerance "
         "(`[calibration] tolerance`).", ""]
    for label, post in posteriors.items():
        targets = ", ".join(post.predictive)
        L += [f"### {label} ({targets})", "",
              "| factor | prior (uniform) | posterior median | 95 % credible | posterior sd / prior sd | identified |",
              "|---|---|---|---|---|---|"]
        for n in post.names:
            lo, hi = post.bounds[n]
            c = post.credible[n]
            edge = " (at the box's low edge)" if c[1] - lo < 0.05 * (hi - lo) else \
                " (at the box's high edge)" if hi - c[0] < 0.05 * (hi - lo) else ""
            L.append(f"| {n} | {lo:.4g} to {hi:.4g} | {post.estimate[n]:.4g} | {c[0]:.4g} to {c[1]:.4g}{edge} | "
                     f"{post.sd_ratio[n]:.2f} | {'yes' if post.identified[n] else 'no'} |")
        corr = post.correlation
        pairs = [(a, b, corr.loc[a, b]) for i, a in enumerate(post.names) for b in post.names[i + 1:]]
        if pairs:
            L += ["", "Posterior correlations: " + "; ".join(f"{a} with {b} {r:+.2f}" for a, b, r in pairs) + "."]
        L += ["", "| target | lab value | tolerance | predicted mean response | its 95 % | within |", "|---|---|---|---|---|---|"]
        for r, p in post.predictive.items():
            L.append(f"| {r} | {p['target']:.4g} | ± {p['tolerance']:.3g} | {p['mean']:.4g} | "
                     f"{p['lower']:.4g} to {p['upper']:.4g} | {'yes' if p['within'] else 'no'} |")
        slug = "_".join("".join(ch if ch.isalnum() else " " for ch in label.lower()).split())
        path = pair_plot(post, fig / f"posterior_{slug}.png", f"posterior: {label.lower()}")
        L += ["", f"![Posterior: {label.lower()}]({path.relative_to(out)})", ""]
        far = [r for r, p in post.predictive.items() if abs(p["mean"] - p["target"]) > p["tolerance"]]
        wide = [r for r, p in post.predictive.items() if not p["within"] and r not in far]
        if far:
            L += ["Off target over the posterior: " + "; ".join(
                f"{r} {post.predictive[r]['mean']:.3g} against {post.predictive[r]['target']:.3g}" for r in far)
                + ". No setting in the box meets these targets together with the others on the fitted surfaces: "
                "the posterior is a compromise weighted by the targets' standard errors, not a calibration.", ""]
        if wide:
            L += ["On target but wider than the tolerance: " + "; ".join(
                f"{r} ± {(post.predictive[r]['upper'] - post.predictive[r]['lower']) / 2:.2g} against ± "
                f"{post.predictive[r]['tolerance']:.2g}" for r in wide)
                + ". The spread is the fitted surfaces' own uncertainty over the posterior (with the lab's error): "
                "the runs do not fix the mean response that closely; more runs where the posterior lies would.", ""]
    return L


def summary(posteriors: dict[str, Posterior]) -> dict:
    return {label: {**p.to_dict(), "samples": len(p.samples)} for label, p in posteriors.items()}
