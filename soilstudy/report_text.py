"""Text helpers of the reports: Markdown tables and ANOVAs, signed errors, and the HTML page with
its figures embedded."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from soilstudy.screening import format_anova


def md_table(df: pd.DataFrame, floatfmt: str = ".4g", index: bool = False) -> str:
    """A Markdown table of ``df``: its columns, without those that hold nothing (every cell empty or
    NaN, such as a ``missing`` column of a design whose runs all succeeded); the index only when
    ``index``, under its name ("term" when it has none)."""
    def blank(v) -> bool:
        return v is None or (isinstance(v, str) and not v.strip()) or (
            isinstance(v, float | np.floating) and not np.isfinite(v))

    keep = [c for c in df.columns if not all(blank(v) for v in df[c])]
    df = df[keep]
    head = ([str(df.index.name or "term")] if index else []) + [str(c) for c in df.columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for idx, row in df.iterrows():
        cells = [str(idx)] if index else []
        for v in row:
            if isinstance(v, float | np.floating):
                cells.append("" if not np.isfinite(v) else format(v, floatfmt))
            else:
                cells.append(str(v).replace("|", "/"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def anova_block(anova, names: dict[str, str] | None = None) -> list[str]:
    """An ANOVA as text, its sources named by ``names`` (a factor's symbol -> its name)."""
    if not names:
        return ["```", format_anova(anova), "```"]
    a = anova.rename(index=lambda k: f"{k} {names[k]}" if k in names else k)
    w = max(14, max(len(str(k)) for k in a.index) + 2)
    text = format_anova(a.rename(index=lambda k: f"{k:<{w}}"[:w]))
    return ["```", text.replace(f"{'Source':<14}", f"{'Source':<{w}}", 1), "```"]


def signed_pct(value, ref) -> str:
    return "-" if value is None or not ref else f"{100 * (value - ref) / abs(ref):+.1f} %"


HTML_STYLE = ("<style>body{font-family:sans-serif;max-width:80em;margin:auto;padding:0 1em;line-height:1.4}"
              "table{border-collapse:collapse;margin:0.5em 0;font-size:90%}th,td{border:1px solid #bbb;"
              "padding:0.15em 0.5em;text-align:left}th{background:#eee}img{max-width:100%}"
              "pre{background:#f6f6f6;padding:0.5em;overflow-x:auto}</style>")


def embed_images(html: str, folder: Path) -> str:
    """``html`` with every image of ``folder`` in it as a base64 data URI: one file, nothing to keep beside it."""
    import base64
    import mimetypes

    def inline(m):
        src = m.group(2)
        path = folder / src
        if src.startswith("data:") or not path.is_file():
            return m.group(0)
        mime = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        return f'{m.group(1)}data:{mime};base64,{base64.b64encode(path.read_bytes()).decode("ascii")}{m.group(3)}'

    return re.sub(r'(<img\b[^>]*?\bsrc=")([^"]+)(")', inline, html)


def html_page(text: str, title: str, folder: Path) -> str:
    try:
        import markdown

        body = markdown.markdown(text, extensions=["tables", "fenced_code"])
    except ImportError:
        import html as _h

        body = f"<pre>{_h.escape(text)}</pre>"
    return (f"<!doctype html><meta charset='utf-8'><title>{title}</title>{HTML_STYLE}"
            + embed_images(body, folder))


def pour_verdict(rep: dict) -> str:
    """A bonded soil's pours (``extension.repose_record``) against the lab's angle, as a clause: the
    mean and seed sd on the seeds that poured, whether the lab's angle lies within the 95 % interval
    of the difference, the seeds that gave no angle and the warnings of those that did."""
    n, k = len(rep["runs"]), rep["measured"]
    se = rep.get("target_se_deg")  # records written before it carried the lab's se have none
    lab = f"the lab's {rep['target_deg']:.2f}{'' if se is None else f' ± {se:.2f}'}°"
    if not k:
        where = "on its one pour" if n == 1 else f"on any of its {n} pours"
        return (f"**no angle of repose** {where}, against {lab}: "
                + "; ".join(f"seed {x['seed']}, {x['reason']}" for x in rep["runs"]))
    sd = "" if rep["repose_angle_deg_sd"] is None else f" ± {rep['repose_angle_deg_sd']:.2f}"
    text = f"{rep['repose_angle_deg_mean']:.2f}{sd}° on {k} of {n} seeds, against {lab} ({rep['error_pct']:+.1f} %)"
    if "meets" not in rep:  # a record written before it judged the difference
        pass
    elif rep["meets"] is None:
        text += "; one angle measures no seed scatter, so no interval is given"
    else:
        text += (f"; the lab's angle lies {'within' if rep['meets'] else '**outside**'} the 95 % interval of the "
                 f"difference (± {rep['half_width_deg']:.2f}°)")
    none = [x for x in rep["runs"] if x["repose_angle_deg"] is None]
    if none:
        text += "; **no angle** on " + "; ".join(f"seed {x['seed']} ({x['reason']})" for x in none) + \
            ": the soil does not pour on every seed"
    warned = [x for x in rep["runs"] if x.get("warnings")]
    if warned:
        text += "; warned: " + "; ".join(f"seed {x['seed']}, {', '.join(x['warnings'])}" for x in warned)
    return text
