"""The report's blocks (heading, text, table, alert, figure, code) and their two renderings,
Markdown and HTML, from one list; value formatting and the quantities' printed labels; the
one-file HTML (``taichi-launch report OUT --single-file``).

Split out of :mod:`taichi_launch.analysis.report` (issue 30), which re-exports every name.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from taichi_launch.analysis import statistics as st
from taichi_launch.batch import storage
from taichi_launch.core.system import QUANTITY_DECL

#: Printed names of the quantities (system.QUANTITY_DECL).
LABELS = {q.name: q.label for q in QUANTITY_DECL}


_e = html.escape


def _md_cell(s) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


@dataclass
class Heading:
    text: str
    level: int = 2

    def markdown(self) -> str:
        return f"{'#' * self.level} {self.text}\n"

    def html(self) -> str:
        return f"<h{self.level}>{_e(self.text)}</h{self.level}>"


@dataclass
class Text:
    text: str

    def markdown(self) -> str:
        return f"{self.text}\n"

    def html(self) -> str:
        return f"<p>{_e(self.text)}</p>"


@dataclass
class Table:
    caption: str
    frame: pd.DataFrame  # cells already formatted as strings
    note: str = ""
    data: pd.DataFrame | None = None  # full-precision values, written to tables/<csv>
    csv: str = ""
    muted: list[bool] | None = None  # rows whose cells are greyed (HTML): not valid estimates
    muted_columns: tuple[str, ...] = ()  # the columns greyed in those rows; () = the whole row

    def markdown(self) -> str:
        cols = list(self.frame.columns)
        lines = [
            f"**{self.caption}**",
            "",
            "| " + " | ".join(_md_cell(c) for c in cols) + " |",
            "| " + " | ".join("---" for _ in cols) + " |",
        ]
        lines += ["| " + " | ".join(_md_cell(v) for v in row) + " |" for row in self.frame.itertuples(index=False)]
        if self.note:
            lines += ["", f"*{self.note}*"]
        if self.csv:
            lines += ["", f"Full precision: [tables/{self.csv}](tables/{self.csv})"]
        return "\n".join(lines) + "\n"

    def html(self) -> str:
        out = [
            f"<table><caption>{_e(self.caption)}</caption><thead><tr>"
            + "".join(f"<th>{_e(str(c))}</th>" for c in self.frame.columns)
            + "</tr></thead><tbody>"
        ]
        muted = self.muted or [False] * len(self.frame)
        grey = [not self.muted_columns or c in self.muted_columns for c in self.frame.columns]
        out += [
            "<tr>"
            + "".join(
                f'<td class="muted">{_e(str(v))}</td>' if m and g else f"<td>{_e(str(v))}</td>"
                for v, g in zip(row, grey)
            )
            + "</tr>"
            for row, m in zip(self.frame.itertuples(index=False), muted)
        ]
        out.append("</tbody></table>")
        if self.note:
            out.append(f'<p class="note">{_e(self.note)}</p>')
        if self.csv:
            link = _e(f"tables/{self.csv}")
            out.append(f'<p class="note">Full precision: <a href="{link}">{link}</a></p>')
        return "\n".join(out)


@dataclass
class Alert:
    """A warning line: what in the next table or figure is not to be read as an estimate, and why."""

    text: str

    def markdown(self) -> str:
        return f"> **Warning:** {self.text}\n"

    def html(self) -> str:
        return f'<p class="warning"><b>Warning:</b> {_e(self.text)}</p>'


@dataclass
class Figure:
    src: str  # relative to the report folder
    caption: str
    how_to_read: str

    def markdown(self) -> str:
        return f"![{self.caption}]({self.src})\n\n**{self.caption}.** *How to read:* {self.how_to_read}\n"

    def html(self) -> str:
        return (
            f'<figure><img src="{_e(self.src)}" alt="{_e(self.caption)}"><figcaption>'
            f"<b>{_e(self.caption)}.</b> <i>How to read:</i> {_e(self.how_to_read)}</figcaption></figure>"
        )


@dataclass
class Code:
    """A block of text to copy as it is (a fenced block in Markdown, <pre> in HTML)."""

    caption: str
    text: str
    lang: str = ""

    def markdown(self) -> str:
        return f"**{self.caption}**\n\n```{self.lang}\n{self.text}\n```\n"

    def html(self) -> str:
        return f'<p><b>{_e(self.caption)}</b></p>\n<pre class="code"><code>{_e(self.text)}</code></pre>'


def format_value(v, unit: str = "") -> str:
    """Host-only. A provenance value for people: numbers in their shortest exact decimal form
    (at most 10 significant digits; ``120.0`` -> "120 s"), a number that is a simple fraction
    with a long decimal form as the fraction and its value (``1/60`` -> "1/60 s (0.01667 s)"),
    else 6 significant digits; None -> "none"; booleans "true"/"false"; lists element by element
    ("[0, 0, 0] deg/s"); tables as "key = value, ...". ``unit``: appended to numbers (not for
    "-" or "")."""
    import fractions

    u = "" if unit in ("", "-", None) else f" {unit}"
    if v is None:
        return "none"
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return f"{int(v)}{u}"
    if isinstance(v, (float, np.floating)):
        x = float(v)
        if not math.isfinite(x):
            return "n/a" if math.isnan(x) else ("inf" if x > 0 else "-inf") + u
        if x == int(x) and abs(x) < 1e15:  # the shorter exact form: 120, 6378137, 1e+12
            g = f"{x:.10g}"
            return (g if float(g) == x and len(g) < len(str(int(x))) else str(int(x))) + u
        short = repr(x)
        digits = len(short.lower().split("e")[0].replace("-", "").replace(".", "").lstrip("0"))
        if digits <= 10:
            return f"{short}{u}"
        f = fractions.Fraction(x).limit_denominator(1000)
        if f.denominator > 1 and abs(float(f) - x) <= 1e-12 * abs(x):
            return f"{f.numerator}/{f.denominator}{u} ({x:.4g}{u})"
        return f"{x:.6g}{u}"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(format_value(x) for x in list(v)) + "]" + u
    if isinstance(v, dict):
        return ", ".join(f"{k} = {format_value(x)}" for k, x in v.items()) or "none"
    return str(v)


def _fmt(v) -> str:
    """A number with 5 significant digits; NaN as 'n/a'; integers as they are."""
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "n/a" if not math.isfinite(v) else f"{float(v):.5g}"
    return str(v)


def _formatted(frame: pd.DataFrame) -> pd.DataFrame:
    return pd.DataFrame({c: [_fmt(v) for v in frame[c].tolist()] for c in frame.columns})


def render_markdown(blocks) -> str:
    """The report as Markdown (one block after the other)."""
    return "\n".join(b.markdown() for b in blocks)


_CSS = """body{font-family:sans-serif;max-width:1200px;margin:1em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:0.5em 0 1.2em 0;font-size:0.9em}
th,td{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eee}
td:first-child,th:first-child{text-align:left}caption{font-weight:bold;text-align:left;padding:4px 0}
figure{margin:1em 0 2em 0}img{max-width:100%}figcaption{font-size:0.9em}.note{font-size:0.85em;color:#555}
pre.code{background:#f6f6f6;border:1px solid #ddd;padding:6px 10px;font-size:0.8em;overflow:auto;max-height:30em}
td.muted{color:#999;background:#f2f2f2;font-style:italic}
.warning{border-left:4px solid #c0392b;background:#fdf0ee;padding:6px 10px;margin:0.6em 0}"""


def render_html(blocks, title: str) -> str:
    """The report as one self-contained HTML page (inline CSS, no scripts, relative image paths)."""
    head = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f"<title>{_e(title)}</title>",
        f"<style>{_CSS}</style>",
        "</head>",
        "<body>",
    ]
    return "\n".join([*head, *(b.html() for b in blocks), "</body>", "</html>"]) + "\n"


def _unit_label(q: str, prefix: str = "") -> str:
    return f"{prefix}{LABELS.get(q, q)} [{st.display_value(q)[0]}]"


def _member_order(summary: pd.DataFrame) -> pd.DataFrame:
    return summary.sort_values("member", kind="stable") if "member" in summary.columns else summary


def single_file_html(html_path, dest=None) -> Path:
    """Host-only. A copy of a written HTML page with every local reference embedded.

    Reads ``html_path`` (e.g. report.html), replaces each ``src="..."`` and ``href="..."`` that
    names a file relative to the page (figures/*.png, tables/*.csv) by a ``data:`` URI (base64,
    MIME type from the file name), leaves in-page anchors (``#...``) as they are, and writes
    ``dest`` (default: ``<stem>-single.html`` next to it). Raises ValueError for a reference
    to another site (http:, //...) or to a missing file, so the result has no external
    reference. Returns the written path.
    """
    import base64
    import mimetypes
    import re

    html_path = Path(html_path)
    dest = Path(dest) if dest else html_path.with_name(f"{html_path.stem}-single.html")
    text = html_path.read_text(encoding="utf-8")
    pattern = re.compile(r'(?P<attr>\b(?:src|href))="(?P<url>[^"]*)"')

    def embed(m):
        url = html.unescape(m["url"])
        if url.startswith(("#", "data:")):
            return m[0]
        if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:|^//", url):
            raise ValueError(f"{html_path}: external reference {url!r} cannot be embedded")
        target = html_path.parent / url
        if not target.is_file():
            raise ValueError(f"{html_path}: referenced file {url!r} is missing")
        mime = mimetypes.guess_type(target.name)[0] or "application/octet-stream"
        data = base64.b64encode(target.read_bytes()).decode("ascii")
        extra = f' download="{_e(target.name)}"' if m["attr"] == "href" else ""
        return f'{m["attr"]}="data:{mime};base64,{data}"{extra}'

    storage.atomic_write_text(dest, pattern.sub(embed, text))
    return dest
