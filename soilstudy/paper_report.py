"""The paper reproduced from its own tables, and audited: ``results/paper/report.md`` and
``audit.json`` (``soilstudy paper``)."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import pandas as pd

from soilstudy import plots, report_text, rsm
from soilstudy.paper import BBD_LETTERS, RESPONSE_LABEL, RESPONSES, PaperAnalysis
from soilstudy.screening import format_anova

VERDICT_MARK = {"reproduced": "reproduced", "differs": "**differs**", "inconsistent": "**inconsistent**",
                "method": "method"}


def _cell(v) -> str:
    if isinstance(v, dict):
        return ", ".join(f"{k}: {x}" for k, x in v.items())
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v).replace("|", "/")


def write(a: PaperAnalysis, out: str | Path) -> Path:
    out = Path(out)
    fig = out / "figures"
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    labels = {f.symbol: f"{f.symbol} {f.name}" for f in a.space.factors} if a.space else None
    for r, s in a.screening.items():
        paths[f"pareto_{r}"] = plots.pareto(s, fig / f"pareto_{r}.png", labels=labels)
    tg = {k: v.value for k, v in a.targets.items()}
    design = a.bbd_space.coded(a.tables["table8"].rename(columns=BBD_LETTERS))  # Table 8's runs
    optimum = a.extra.get("target_optimum", {}).get("optimum_coded")  # the target goals' optimum
    for r, f in a.bbd_fits.items():
        paths[f"contour_{r}"] = plots.contours(f, fig / f"contour_{r}.png", target=tg.get(r), design=design,
                                               optimum=optimum, optimum_label="target goals' optimum")
    counts = pd.Series([i.verdict for i in a.items]).value_counts()
    L = ["# The paper reproduced from its own tables, and audited", "",
         "Source: `data/paper/` (Tables 2, 3, 7, 8 as printed; Tables 4-6, 9 and the published results).",
         "Every number below is recomputed by `soilstudy paper`; nothing is copied from the paper except the "
         "'published' column.", "",
         "Verdicts: " + ", ".join(f"{n} {v}" for v, n in counts.items()) + ".", "",
         "## Audit", "",
         "| # | what | published | recomputed | difference | verdict |", "|---|---|---|---|---|---|"]
    for n, i in enumerate(a.items, 1):
        L.append(f"| {n} | {i.topic} | {_cell(i.published)} | {_cell(i.recomputed)} | {_cell(i.difference)} | "
                 f"{VERDICT_MARK.get(i.verdict, i.verdict)} |")
    L += ["", "### Notes", ""]
    for n, i in enumerate(a.items, 1):
        if i.note:
            L.append(f"{n}. **{i.topic}.** {i.note}")
    L += ["", "## Targets from the measured data (`data/measured/`)", "",
          "| target | value | se | 95 % CI | n | source |", "|---|---|---|---|---|---|"]
    for t in a.targets.values():
        L.append(f"| {t.name} | {t.value:.2f} {t.unit} | {t.se:.3f} | {t.ci95[0]:.2f} to {t.ci95[1]:.2f} | "
                 f"{t.n} | {t.source} |")
    L += ["", "The direct-shear readings and the repose replicates are reconstructed from the published "
          "summaries (see `data/README.md`): the targets equal the paper's by construction, and their "
          "uncertainties illustrate the method, not this soil.", "",
          "## Plackett-Burman screening (Tables 4-6 from Table 3)", ""]
    for r, s in a.screening.items():
        L += [f"### {RESPONSE_LABEL[r]}", "", "```", format_anova(s.anova), "```", "",
              report_text.md_table(s.effects.round(4), index=True), "",
              f"Lenth over all 11 columns: PSE {s.lenth.pse:.3f}, ME {s.lenth.margin_of_error:.3f}, "
              f"SME {s.lenth.simultaneous_margin_of_error:.3f}.", "",
              f"![Pareto chart of {r}]({paths[f'pareto_{r}'].relative_to(out)})", ""]
    L += ["## Box-Behnken response surfaces (Table 9 and the equation from Table 8)", ""]
    for r, f in a.bbd_fits.items():
        L += [f"### {RESPONSE_LABEL[r]}", "", "```", f.summary(), "```", "",
              f"![contours of {r}: Table 8's runs and the target goals' optimum (star), the factor not drawn held "
              f"there]({paths[f'contour_{r}'].relative_to(out)})", ""]
    opt = a.extra.get("target_optimum")
    if opt:
        L += ["## Target desirability on the paper's own surfaces", "",
              "Goals: each response at its measured value, limits the range observed over Table 8.", "",
              "| | " + " | ".join(opt["optimum"]) + " | D |", "|---|" + "---|" * (len(opt["optimum"]) + 1),
              "| optimum | " + " | ".join(f"{v:.4f}" for v in opt["optimum"].values()) + f" | {opt['desirability']:.4f} |",
              "", "| response | predicted | target | d |", "|---|---|---|---|"]
        for r in RESPONSES:
            # two decimals, as the targets: the repose angle's prediction is 32.1735 to ten digits, and
            # its third decimal flipped between BLAS kernels (one thread, Prescott against the default)
            L.append(f"| {RESPONSE_LABEL[r]} | {opt['predictions'][r]:.2f} | {tg[r]:.2f} | {opt['d'][r]:.4f} |")
        weak = rsm.weak_models(a.bbd_fits, RESPONSES)
        L += [""] + [f"Warning: {w}" for w in opt.get("warnings", [])]
        if weak:
            L.append(f"Warning: D = {opt['desirability']:.3f} rests on {len(weak)} of {len(RESPONSES)} models that "
                     f"predict no better than the mean of their runs ({', '.join(weak)}): the optimum is the "
                     "surfaces', not the soil's, until new runs confirm it.")
    text = "\n".join(L) + "\n"
    (out / "report.md").write_text(text, encoding="utf-8")
    (out / "audit.json").write_text(json.dumps([asdict(i) for i in a.items], indent=2, default=str),
                                    encoding="utf-8")
    return out / "report.md"
