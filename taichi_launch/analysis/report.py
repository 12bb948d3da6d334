"""Host-only campaign report (thesis ch. 6, §7.5): HTML + Markdown from saved campaign results.

    >>> from taichi_launch.analysis import report
    >>> html, md = report.build_report(summary, history, info, "reports/mc_seed")   # doctest: +SKIP

``summary`` and ``history`` follow :mod:`taichi_launch.results`; ``info`` describes the run:

* ``name`` (or ``campaign``): campaign name; ``kind``: ``"sensitivity"`` or ``"montecarlo"``;
* ``dispersed`` (or ``dispersed_parameters``): names of the summary columns that vary
  (inferred from the member parameters that take more than one value when absent);
* ``backend``, ``n_members``, ``wall_s`` (or ``wall_time_s``, ``wall_time``) [s]; any other
  scalar or dict entries (e.g. ``arch``, ``versions``) are listed in the header as they are.

Both files carry the same blocks (headings, text, tables, figures) rendered twice; figures are
PNG files in ``out_dir/figures/`` referenced by relative paths, and the full-precision tables
are CSV files in ``out_dir/tables/``. Units: deg, kPa, kN (statistics.DISPLAY_UNITS).
"""

from __future__ import annotations

import html
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from taichi_launch.analysis import plots
from taichi_launch.analysis import statistics as st
from taichi_launch.batch import storage
from taichi_launch.core.setup import MEMBER_SCALARS
from taichi_launch.core.system import CATEGORICAL_CONSTANTS, QUANTITY_DECL
from taichi_launch.results import FLAG_COUNTERS, QUANTITIES, STATUS

log = logging.getLogger("taichi_launch.report")  # debug: what the report is built from, each part's time

__all__ = [
    "build_report",
    "render_markdown",
    "render_html",
    "dispersed_parameters",
    "KINDS",
    "SENSITIVITY_QUANTITIES",
    "HISTORY_PANELS",
    "REPORT_QUANTITIES",
    "read_provenance",
    "format_value",
    "window_rule",
    "DEFINITION_FILE",
]

KINDS = ("sensitivity", "montecarlo")
#: Quantities of the sensitivity tables per parameter (Table 6.1: k_sigma; 6.2/6.3: k_e, k_n).
SENSITIVITY_QUANTITIES = {
    "k_sigma": ("alpha", "q_dyn"),
    "k_n": ("beta", "f_y", "q_dyn"),
    "k_e": ("beta", "f_y", "q_dyn"),
    "k_d": ("beta", "f_y", "q_dyn"),
}
# (every peak, q_alpha_tot included, is in the "Peaks per case" table above these)
#: (history column, quantity whose label and display unit apply) of the time-history figures.
HISTORY_PANELS = (("alpha", "alpha"), ("beta", "beta"), ("q_dyn", "q_dyn"), ("fa_y", "f_y"))
#: Printed names of the quantities (system.QUANTITY_DECL).
LABELS = {q.name: q.label for q in QUANTITY_DECL}
MAX_SCATTER = 2000
TAIL_MEMBERS = 5
#: Peaks shown wherever peaks are shown: every declared quantity (system.QUANTITY_DECL: the
#: chapter-6 four, F_z, alpha_tot, q * alpha_tot, the normal force, moments and load factors).
REPORT_QUANTITIES = QUANTITIES


def _quantities(summary) -> tuple:
    return tuple(q for q in REPORT_QUANTITIES if f"{q}_max" in summary.columns)


# --- blocks: one list, each block renders itself to Markdown and to HTML ---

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


# --- inputs ---


def _info_get(info: dict, *keys, default=None):
    for k in keys:
        if k in info and info[k] is not None:
            return info[k]
    return default


def dispersed_parameters(summary: pd.DataFrame, info: dict) -> list[str]:
    """The dispersed columns: info's list, or the member parameters that take several values."""
    names = _info_get(info, "dispersed", "dispersed_parameters")
    if names is None:
        names = [c for c in ("seed", *MEMBER_SCALARS) if c in summary.columns and summary[c].nunique() > 1]
    names = [names] if isinstance(names, str) else list(names)
    missing = [n for n in names if n not in summary.columns]
    if missing:
        raise ValueError(f"info['dispersed'] names {missing}, which the summary does not have")
    return names


def _unit_label(q: str, prefix: str = "") -> str:
    return f"{prefix}{LABELS.get(q, q)} [{st.display_value(q)[0]}]"


def _member_order(summary: pd.DataFrame) -> pd.DataFrame:
    return summary.sort_values("member", kind="stable") if "member" in summary.columns else summary


# --- provenance ---


def read_provenance(out_dir) -> dict:
    """Host-only. Provenance of a campaign folder from its manifest.json and campaign.toml.

    Returns {} when neither exists (a report built from DataFrames alone). Keys: description,
    vehicle, wind file, turbulence model, duration, dt, campaign seed, turbulence seed,
    members, fingerprint, version, git commit, command, created (values formatted for people
    by :func:`format_value`, units in the values: "1/60 s (0.01667 s)"; the git commit is
    "not a git checkout" where the package did not run from one), ``statistics`` (the
    [statistics] section: levels, confidence) when the campaign file has it, and
    ``definition``: the structured campaign definition as run (manifest.json's, else the
    sections of campaign.toml), plain data, or None.
    """
    import json
    import tomllib

    out_dir = Path(out_dir)
    man, cfg = {}, {}
    if (out_dir / "manifest.json").is_file():
        man = json.loads((out_dir / "manifest.json").read_text())
    if (out_dir / "campaign.toml").is_file():
        with (out_dir / "campaign.toml").open("rb") as fh:
            cfg = tomllib.load(fh)
    if not man and not cfg:
        return {}
    c, sim = cfg.get("campaign", {}), cfg.get("simulation", {})
    ident, ver = man.get("identity", {}), man.get("versions", {})

    def num(v, unit):
        return "n/a" if v is None else format_value(v, unit)

    prov = {
        "description": c.get("description", "n/a"),
        "vehicle": cfg.get("vehicle", {}).get("file", "n/a"),
        "wind file": cfg.get("environment", {}).get("wind_file", "n/a"),
        "turbulence model": cfg.get("turbulence", {}).get("model", "n/a"),
        "duration": num(sim.get("duration_s"), "s"),
        "dt": num(sim.get("dt_s"), "s"),
        "campaign seed": num(c.get("seed"), "-"),
        "turbulence seed": num(cfg.get("turbulence", {}).get("seed"), "-"),
        "members": _provenance_members(man, num(ident.get("n_members", c.get("members")), "-")),
        "fingerprint": ident.get("fingerprint", "n/a"),
        "version": ver.get("taichi_launch", "n/a"),
        "git commit": man.get("git_commit") or ("not a git checkout" if man else "n/a"),
        "command": " ".join(man["command"]) if isinstance(man.get("command"), list) else man.get("command", "n/a"),
        "created": man.get("created", "n/a"),
    }
    if "statistics" in cfg:
        prov["statistics"] = cfg["statistics"]
    if "window" in cfg:
        prov["window"] = cfg["window"]
    prov["definition"] = man.get("definition") or (_toml_definition(cfg) if cfg else None)
    return prov


def _toml_definition(cfg: dict) -> dict:
    """The definition of a folder whose manifest has none (made before it was recorded): the
    sections of its campaign.toml (the campaign as run), dispersions flattened to their names."""
    from taichi_launch.batch.config import _flatten_dispersions

    out = {k: dict(v) for k, v in cfg.items() if isinstance(v, dict)}
    if "dispersions" in out:
        out["dispersions"] = _flatten_dispersions(out["dispersions"])
    return out


def _provenance_members(man: dict, n) -> str:
    stopped = man.get("stopped")
    if not stopped:
        return str(n)
    how = "the stopping rule ended it" if stopped.get("met") else "the stopping rule was not met"
    return f"{stopped.get('members', '?')} run of campaign.members = {n} ({how})"


def _provenance_block(prov) -> list:
    if not prov:
        return [Text("Provenance: no manifest.json or campaign.toml in the report folder.")]
    rows = [(k, str(v)) for k, v in prov.items() if k not in ("statistics", "definition", "window")]
    return [
        Table(
            "Provenance (manifest.json and campaign.toml of this folder)", pd.DataFrame(rows, columns=["item", "value"])
        )
    ]


# --- the campaign definition (issue 26) ---

#: The file of the report's tables folder that holds the structured definition (JSON).
DEFINITION_FILE = "campaign_definition.json"
#: Sections shown in tables of their own (the rest are in the table of every model choice).
_OWN_TABLES = ("campaign", "dispersions", "correlations", "stopping", "window", "site")


def _unit(section: str, key: str) -> str:
    from taichi_launch.core import options

    try:
        return options.by_key(f"{section}.{key}").unit
    except KeyError:
        return ""


def _kv_table(caption: str, section: str, table: dict, note: str = "") -> Table:
    rows = [(k, format_value(v, _unit(section, k))) for k, v in table.items()]
    return Table(caption, pd.DataFrame(rows, columns=["key", "value"]), note)


def _dispersion_rows(disp: dict) -> pd.DataFrame:
    rows = []
    for name, spec in disp.items():
        params = ", ".join(f"{k} = {format_value(v)}" for k, v in spec.items() if k != "dist")
        rows.append((name, spec.get("dist", "?"), params))
    return pd.DataFrame(rows, columns=["parameter", "distribution", "parameters (the parameter's unit)"])


def _definition_blocks(definition: dict | None) -> list:
    """The structured definition as run in readable tables: design and sampling, dispersions,
    correlations, analysis window, site and azimuth, stopping rule (the model choices and the
    data to copy are in the appendix, :func:`_definition_appendix`)."""
    if not definition:
        return [Text("Campaign definition: none recorded in this folder (no manifest.json or campaign.toml).")]
    d = definition
    camp = dict(d.get("campaign", {}))
    camp.pop("description", None)
    design = {**camp, "turbulence seed": d.get("turbulence", {}).get("seed", "n/a")}
    blocks: list = [
        Heading("Campaign definition (as run, every default filled in)"),
        Text(
            "The structured definition this campaign ran from (manifest.json 'definition'; the same as "
            f"campaign.toml). The data to rebuild it are in tables/{DEFINITION_FILE} and in the appendix: "
            "campaign_config.campaign_from_definition(data) gives the same campaign, with the same fingerprint."
        ),
        Table(
            "Design and sampling",
            pd.DataFrame([(k, format_value(v)) for k, v in design.items()], columns=["key", "value"]),
        ),
    ]
    disp = d.get("dispersions") or {}
    if disp:
        blocks.append(
            Table(
                "Dispersions (each member's value drawn from the distribution; docs/uq.md)",
                _dispersion_rows(disp),
                "Units: those of the parameter's key (a scale factor: dimensionless; _deg: deg; _s: s; "
                "_kg: kg). normal_clipped clips, truncated_normal truncates.",
            )
        )
    else:
        blocks.append(Text("Dispersions: none (every member has the same inputs but its turbulence seed)."))
    corr = d.get("correlations")
    if corr:
        names = list(corr["names"])
        frame = pd.DataFrame(
            [[n, *(format_value(x) for x in row)] for n, row in zip(names, corr["matrix"])], columns=["", *names]
        )
        blocks.append(Table("Correlations (Gaussian copula over these dispersions)", frame))
    else:
        blocks.append(Text("Correlations: none (independent inputs)."))
    win = d.get("window", {})
    gate = d.get("simulation", {}).get("gate_airspeed_mps")
    table = _kv_table("Analysis window (the peaks and RMS accumulate inside it)", "window", win)
    table.frame = pd.concat([pd.DataFrame([("rule", window_rule(win, gate))], columns=["key", "value"]), table.frame])
    blocks.append(table)
    blocks.append(_kv_table("Site and launch azimuth", "site", d.get("site", {})))
    stop = d.get("stopping")
    if stop:
        blocks.append(_kv_table("Stopping rule", "stopping", stop))
    else:
        blocks.append(Text("Stopping rule: none (all campaign.members are run)."))
    return blocks


def _definition_appendix(definition: dict | None) -> list:
    """Every other model choice (one row per key, with its unit) and the definition as JSON."""
    if not definition:
        return []
    import json

    rows = []
    for section, table in definition.items():
        if section in _OWN_TABLES or not isinstance(table, dict):
            continue
        for k, v in table.items():
            rows.append((f"{section}.{k}", format_value(v, _unit(section, k))))
    return [
        Heading("Appendix: the campaign definition as data"),
        Table(
            "Every model choice (the other sections of the definition)", pd.DataFrame(rows, columns=["key", "value"])
        ),
        Code(
            "The campaign definition (JSON; units as in a campaign file: SI, angles in deg; also "
            f"tables/{DEFINITION_FILE})",
            json.dumps(definition, indent=2),
            "json",
        ),
    ]


# --- header ---


def _header_blocks(summary, info, kind, dispersed, statuses, window=None) -> list:
    name = str(_info_get(info, "name", "campaign", default="(unnamed campaign)"))
    wall = _info_get(info, "wall_s", "wall_time_s", "wall_time")
    rows = [
        ("campaign", name),
        ("kind", kind),
        ("members (summary rows)", len(summary)),
        ("members (info)", _info_get(info, "n_members", default="n/a")),
        *_stopped_rows(info.get("stopped")),
        ("dispersed parameters", ", ".join(dispersed) or "none"),
        ("backend", _info_get(info, "backend", default="n/a")),
        ("wall time [s]", _fmt(float(wall)) if wall is not None else "n/a"),
    ]
    known = {
        "name",
        "campaign",
        "kind",
        "dispersed",
        "dispersed_parameters",
        "backend",
        "n_members",
        "wall_s",
        "wall_time_s",
        "wall_time",
        "stopped",
    }
    for k, v in info.items():
        if k in known:
            continue
        if isinstance(v, dict):
            rows.append((k, ", ".join(f"{a}={b}" for a, b in v.items()) or "none"))
        elif isinstance(v, (str, int, float, bool, np.number)):
            rows.append((k, _fmt(v)))
    blocks = [
        Heading(f"Campaign report: {name}", 1),
        Table("Run", pd.DataFrame(rows, columns=["item", "value"]).astype(str)),
    ]
    status = summary["status"].astype(str)
    counts = [(s, int((status == s).sum())) for s in (*STATUS, *sorted(set(status) - set(STATUS)))]
    blocks.append(
        Table(
            "Member status",
            pd.DataFrame(counts, columns=["status", "members"]).astype(str),
            "ok: flying at the end of the window; burnout: stopped at end of burn; impact: ground "
            "contact after lift-off; diverged: NaN/Inf state.",
        )
    )
    blocks += _flag_blocks(summary)
    mask, excluded = st.member_filter(summary, statuses)
    blocks += stopping_blocks(info.get("stopped"), summary, statuses)
    blocks += _window_edge_blocks(summary[mask])
    blocks += _window_blocks(summary[mask], window)
    why = ", ".join(f"{s}: {c}" for s, c in excluded.items()) or "none"
    blocks.append(
        Text(
            f"Statistics use the members with status in {', '.join(statuses)}: {int(mask.sum())} "
            f"of {len(summary)}; excluded: {why}. Per quantity, members with a non-finite "
            "value are also left out (column n_nonfinite). Units: angles deg, pressure kPa, "
            "force kN."
        )
    )
    return blocks


def window_rule(window: dict | None, gate_airspeed_mps: float | None = None, why: bool = True) -> str:
    """Host-only. The analysis window's rule in words, from a campaign's [window] section (the
    option schema's keys, SI; a missing key takes its default, end_q_dyn_pa half the start gate)
    and the airspeed gate [m/s], with why it is the window used: "opens at the first step with
    q_dyn >= 20 kPa and airspeed >= 10 m/s (...); closes for good when q_dyn falls below
    10 kPa. Why: the default loads window: ..." (why=False: the rule alone)."""
    from taichi_launch.core import options

    keys = ("start_time_s", "start_q_dyn_pa", "start_mach", "start_height_m")
    ends = ("end_time_s", "end_mach", "end_altitude_m")
    w = {k: (window or {}).get(k, options.default(f"window_{k}")) for k in keys + ends}
    end_q = (window or {}).get("end_q_dyn_pa")
    w["end_q_dyn_pa"] = 0.5 * float(w["start_q_dyn_pa"]) if end_q is None else float(end_q)
    opens = []
    for key, text in (
        ("start_time_s", lambda v: f"t >= {format_value(v, 's')}"),
        ("start_q_dyn_pa", lambda v: f"q_dyn >= {format_value(v / 1e3, 'kPa')}"),
        ("start_mach", lambda v: f"Mach >= {format_value(v)}"),
        ("start_height_m", lambda v: f"height above the ground >= {format_value(v, 'm')}"),
    ):
        if w[key]:
            opens.append(text(w[key]))
    if gate_airspeed_mps:
        opens.append(f"airspeed >= {format_value(gate_airspeed_mps, 'm/s')}")
    closes = []
    if w["end_q_dyn_pa"]:
        closes.append(f"q_dyn falls below {format_value(w['end_q_dyn_pa'] / 1e3, 'kPa')}")
    for key, text in (
        ("end_time_s", lambda v: f"t > {format_value(v, 's')}"),
        ("end_mach", lambda v: f"Mach > {format_value(v)}"),
        ("end_altitude_m", lambda v: f"altitude > {format_value(v / 1e3, 'km')}"),
    ):
        if w[key] is not None:
            closes.append(text(w[key]))
    rule = (
        f"opens at the first step with {' and '.join(opens) or 'the airspeed gate'} (off the pad, the tower "
        f"cleared); closes for good when {' or '.join(closes) or 'the run ends'}"
    )
    if not why:
        return rule
    default = all(w[k] == options.default(f"window_{k}") for k in keys + ends) and w["end_q_dyn_pa"] == 0.5 * float(
        options.default("window_start_q_dyn_pa")
    )
    if default:
        reason = (
            "the default loads window: aerodynamically established flight, from q_dyn = 20 kPa (the lift-off "
            "transient, the angles of the wind over a low airspeed, left out) until the flight leaves the "
            "sensible atmosphere or an unguided flight slows towards apogee (q_dyn < 10 kPa)"
        )
    elif not w["start_q_dyn_pa"] and not w["end_q_dyn_pa"] and not any(w[k] for k in keys):
        reason = "the thesis's whole flight above the airspeed gate (its alpha and beta peaks: the low-speed start)"
    else:
        reason = "set by the campaign ([window])"
    return f"{rule}. Why: {reason}."


def _window_blocks(summary: pd.DataFrame, window: dict | None) -> list:
    """The analysis window used (its rule and why) and where it opened and closed."""
    t0 = summary["window_start_s"].to_numpy(dtype=float) if "window_start_s" in summary else np.array([])
    t1 = summary["window_end_s"].to_numpy(dtype=float) if "window_end_s" in summary else np.array([])
    ok = np.isfinite(t0)
    where = ""
    if ok.any():
        where = (
            f" Over the members used it opened at t = {value_span(t0)} s (median {np.median(t0[ok]):.4g} s) "
            f"and its last step was at t = {value_span(t1)} s (median {np.median(t1[ok]):.4g} s)."
        )
    never = int((~ok).sum())
    if never:
        where += f" It never opened for {never} member(s): their peaks are n/a (left out of the statistics)."
    return [Text(f"Analysis window of the peaks, RMS and envelopes: {window_rule(window)}{where}")]


def _stopped_rows(stopped) -> list:
    """Header rows of a campaign a [stopping] rule ended (none without one)."""
    if not stopped:
        return []
    verdict = "met" if stopped.get("met") else "not met: the member cap ended the campaign"
    rows = [("stopping rule", f"{verdict} after {stopped.get('members', '?')} members")]
    if "members_cap" in stopped:
        rows.append(("members cap (campaign.members)", stopped["members_cap"]))
    return rows


def stopping_blocks(stopped, summary: pd.DataFrame, statuses=st.DEFAULT_STATUSES) -> list:
    """Host-only. The "Stopping rule" section of a campaign run under a [stopping] rule (the
    manifest's ``stopped`` entry; [] without one): when and why the campaign ended (chunks and
    members run against the cap and the chunk size, the criterion with its numbers in display
    units), and how the members run, the summary rows, the members of the statistics and the
    members of the rule's interval relate."""
    if not stopped:
        return []
    from taichi_launch.batch import uq

    rule = stopped.get("rule") or {}
    run, cap = stopped.get("members"), stopped.get("members_cap")
    chunks, size, after = stopped.get("chunks"), stopped.get("chunk_size"), stopped.get("after_chunks")
    mask, excluded = st.member_filter(summary, statuses)
    met = bool(stopped.get("met"))
    rows = [
        ("verdict", "met: the rule ended the campaign" if met else "NOT met: every member up to the cap ran"),
        ("chunks run", f"{after} of {chunks}" if chunks else str(after)),
        ("members run", f"{run}" + (f" ({after} chunks of {size})" if size else "")),
        ("members cap (campaign.members)", str(cap) if cap is not None else "n/a"),
        ("summary rows", str(len(summary))),
        ("members in the statistics", f"{int(mask.sum())} (status {', '.join(statuses)})"),
    ]
    if rule:
        desc, unit, f = st.column_display(rule["quantity"])
        u = f" {unit}" if unit else ""

        def val(v, fmt=".6g"):
            return "not available yet" if v is None else f"{f * v:{fmt}}{u}"

        def bound(v, upper: bool) -> str:
            if v is not None:
                return val(v)
            need = uq.ci_members_needed(rule["quantile"], rule["confidence"], upper)
            return f"{'upper' if upper else 'lower'} bound not available yet (needs at least {need} members)"

        label = f"P{100 * rule['quantile']:g} of {rule['quantity']}" + (
            "" if desc == rule["quantity"] else f" ({desc})"
        )
        rows += [
            ("criterion", f"{100 * rule['confidence']:g} % CI of {label} narrower than {val(rule['target'], '.3g')}"),
            ("members in the rule's interval", f"{rule['n']} (those of the statistics with a finite value)"),
            ("estimate", val(rule["estimate"])),
            ("CI", f"[{bound(rule['lower'], False)}, {bound(rule['upper'], True)}]"),
            ("CI width", "not defined yet" if rule["width"] is None else val(rule["width"], ".3g")),
        ]
    if met:
        why = (
            f"The [stopping] rule ended this campaign after chunk {after}: {run} members ran, "
            f"not the {cap} of campaign.members (the cap). The rule is checked between chunks, on the "
            f"chunks already run, so the members run are a whole number of chunks"
            + (f" of {size}" if size else "")
            + ": the criterion was first met once those chunks had run."
        )
    else:
        why = (
            f"The [stopping] rule was not met: all {run} members of campaign.members ran and the "
            "campaign ended at its cap; the interval below is wider than asked, or a bound of it is not "
            "available yet."
        )
    if run is not None and len(summary) != run:
        why += f" The summary holds {len(summary)} rows for {run} members run: the results are incomplete."
    left = ", ".join(f"{k}: {v}" for k, v in excluded.items())
    if left:
        why += f" The statistics leave out the members with another status ({left})."
    blocks: list = [Heading("Stopping rule", 3), Text(why)]
    if not met:
        blocks.append(Alert("the stopping rule's criterion was not met; " + str(stopped.get("reason", ""))))
    blocks.append(Table("Stopping rule (manifest.json: stopped)", pd.DataFrame(rows, columns=["item", "value"])))
    return blocks


#: What each flag counter counts: the model that clamps, what it holds, where its limit is set.
FLAG_MEANINGS = {
    "n_atm_clamp": "atmosphere table: the altitude outside [0, the table's top] (the first flagged altitude is "
    "that top: 1,000 km for US76, the last row of an [environment] atmosphere_file); below 0 m the sea-level "
    "row is held; above the top of US76 the density is 0 (US76 ends there) and the speed of sound the top's, "
    "above a user table's top its top row's air is held (drag, q_dyn and Mach use it)",
    "n_wind_clamp": "mean-wind profile: the altitude outside the profile's rows; the end row's wind held "
    "([environment] wind_file)",
    "n_aero_clamp": "aero table: Mach or an angle outside the table's grid; the edge values held "
    "(the vehicle's aero_table)",
    "n_tvc_saturated": "TVC: the gimbal command at its angle or rate limit (the vehicle's [tvc])",
    "n_actuator_limited": "TVC actuator: the gimbal at its position or rate limit (the vehicle's [tvc] actuator_*)",
}


def value_span(x: np.ndarray, scale: float = 1.0) -> str:
    """'lo–hi' (or one value) of the finite entries of x times scale, 4 significant digits."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)] * scale
    if x.size == 0:
        return "n/a"
    lo, hi = float(x.min()), float(x.max())
    return f"{lo:.4g}" if f"{lo:.4g}" == f"{hi:.4g}" else f"{lo:.4g}–{hi:.4g}"


def flag_table(summary: pd.DataFrame) -> pd.DataFrame:
    """Host-only. The flag counters of a campaign explained: one row per counter of FLAG_COUNTERS
    in the summary with the members flagged, the flagged steps (total and median per flagged
    member) and, over the flagged members, the span of the time [s], altitude [km] and Mach
    number of each one's first flagged step (``<flag>_t_first`` ... columns; n/a without them)."""
    rows = []
    for f in FLAG_COUNTERS:
        if f not in summary:
            continue
        n = summary[f].to_numpy()
        hit = n > 0
        stem = f.removeprefix("n_")

        def first(suffix, scale=1.0, stem=stem, hit=hit):
            col = f"{stem}_{suffix}"
            return value_span(summary[col].to_numpy()[hit], scale) if col in summary and hit.any() else "n/a"

        rows.append(
            {
                "flag": f,
                "members flagged": int(hit.sum()),
                "flagged steps (total)": int(n.sum()),
                "median steps per flagged member": _fmt(float(np.median(n[hit]))) if hit.any() else "n/a",
                "first flagged at t [s]": first("t_first"),
                "altitude [km]": first("h_first", 1e-3),
                "Mach": first("mach_first"),
                "what clamps (and what is held)": FLAG_MEANINGS.get(f, ""),
            }
        )
    return pd.DataFrame(rows)


def _flag_blocks(summary: pd.DataFrame) -> list:
    tab = flag_table(summary)
    if tab.empty:
        return []
    blocks: list = [
        Table(
            "Flag counters: steps where a clamp or limit was active, and where each first acted",
            tab.astype(str),
            "Counted over every running step (not only the analysis window). The first flagged step's time, "
            "altitude and Mach number span the flagged members; a clamp that starts at a table's edge and "
            "stays on says the flight left that table there.",
            data=tab,
            csv="flags.csv",
        )
    ]
    hit = tab[tab["members flagged"] > 0]
    if len(hit):
        blocks.append(
            Text(
                "Clamped models: "
                + "; ".join(
                    f"{r['flag']} in {r['members flagged']} of {len(summary)} members, "
                    f"{r['flagged steps (total)']} steps, from t = {r['first flagged at t [s]']} s at "
                    f"{r['altitude [km]']} km (Mach {r['Mach']})"
                    for _, r in hit.iterrows()
                )
                + ". Results that depend on the clamped model past that point (drag and q_dyn above an "
                "atmosphere table's top, the Mach number there, loads past an aero table's edge) hold "
                "the edge's values, not physics."
            )
        )
    return blocks


#: The insertion and orbit columns of an orbital ascent shown by the report:
#: (column, label, display unit, factor from SI).
INSERTION_DISPLAY = (
    ("t_end", "insertion time", "s", 1.0),
    ("insertion_altitude", "insertion altitude (|r| - R_eq)", "km", 1e-3),
    ("insertion_speed", "inertial speed", "km/s", 1e-3),
    ("insertion_fpa", "flight-path angle", "deg", math.degrees(1.0)),
    ("orbit_perigee_altitude", "perigee altitude (r_p - R_eq)", "km", 1e-3),
    ("orbit_apogee_altitude", "apogee altitude (r_a - R_eq)", "km", 1e-3),
    ("orbit_a", "semi-major axis", "km", 1e-3),
    ("orbit_e", "eccentricity", "-", 1.0),
    ("orbit_i", "inclination", "deg", math.degrees(1.0)),
    ("orbit_raan", "RAAN", "deg", math.degrees(1.0)),
    ("orbit_argp", "argument of perigee", "deg", math.degrees(1.0)),
    ("orbit_nu", "true anomaly", "deg", math.degrees(1.0)),
)
#: Members listed one by one in the insertion table (all of them are in tables/insertion.csv).
INSERTION_LISTED = 20


def insertion_statistics(used: pd.DataFrame) -> pd.DataFrame:
    """Host-only. Statistics of the insertion state and orbit (INSERTION_DISPLAY) over the members
    ``used``, in display units: n (finite values), mean, std (ddof 1), min, P50, max."""
    shown = ["quantity", "unit", "n", "mean", "std (ddof=1)", "min", "P50", "max"]
    t = st.flight_statistics(used, [(col, label, f) for col, label, _, f in INSERTION_DISPLAY])
    if t.empty:
        return pd.DataFrame(columns=shown)
    t.insert(1, "unit", t["quantity"].map({label: unit for _, label, unit, _ in INSERTION_DISPLAY}))
    return t.rename(columns={"std": "std (ddof=1)", "median": "P50"})[shown]


#: Issue 27: the insertion errors against the target orbit: (column, label, unit, display factor).
TARGET_ERRORS = (
    ("insertion_perigee_error", "perigee altitude error", "km", 1e-3),
    ("insertion_apogee_error", "apogee altitude error", "km", 1e-3),
    ("insertion_inclination_error", "inclination error", "deg", math.degrees(1.0)),
)


def target_error_statistics(used: pd.DataFrame, p: float = 0.99, conf: float = 0.95) -> pd.DataFrame:
    """Host-only. Issue 27: per insertion error of TARGET_ERRORS over the members ``used``, in
    display units: n, mean and max of the signed error, and the P``p`` of |error| with its
    ``conf`` order-statistic confidence interval (statistics.percentile_ci; a bound that n
    members cannot give is NaN, and the note says why)."""
    rows = []
    for col, label, unit, f in TARGET_ERRORS:
        x = used[col].to_numpy(dtype=float) * f
        x = x[np.isfinite(x)]
        xp, lo, hi, note = st.percentile_ci(np.abs(x), p, conf)
        rows.append(
            {
                "quantity": label,
                "unit": unit,
                "n": x.size,
                "mean": float(x.mean()) if x.size else np.nan,
                "max |error|": float(np.abs(x).max()) if x.size else np.nan,
                f"{st.percentile_label(p)} |error|": xp,
                "CI lo": lo,
                "CI hi": hi,
                "note": note,
            }
        )
    return pd.DataFrame(rows)


def _target_blocks(used: pd.DataFrame) -> list:
    """Issue 27: the target orbit and the insertion errors against it (nothing without a target)."""
    if "target_perigee_altitude" not in used or not np.isfinite(used["target_perigee_altitude"].to_numpy(float)).any():
        return []
    row = used.iloc[0]
    reached = int(used["orbit_reached"].astype(bool).sum())
    tab = target_error_statistics(used)
    return [
        Text(
            f"Target orbit (closed-loop upper-stage guidance, campaign [target]): perigee "
            f"{row['target_perigee_altitude'] * 1e-3:.1f} km, apogee {row['target_apogee_altitude'] * 1e-3:.1f} km "
            f"(over R_eq), inclination {math.degrees(row['target_inclination']):.3f} deg. Members reaching orbit: "
            f"{reached} of {len(used)}. Errors are the osculating orbit at the end of the run less the target."
        ),
        Table(
            f"Insertion errors against the target over the {len(used)} members used",
            _formatted(tab),
            "P99 of |error| with its 95 % order-statistic confidence interval (statistics.percentile_ci; "
            "n/a where the members are too few for that bound, the note says how many it needs).",
            data=tab,
            csv="insertion_errors.csv",
        ),
    ]


def _insertion_blocks(used: pd.DataFrame, fig_dir) -> list:
    """The insertion state and osculating orbit of an orbital ascent (system.insertion_columns);
    nothing for another kind of flight (no ``orbit_*`` columns)."""
    if "orbit_perigee_altitude" not in used or len(used) == 0:
        return []
    from taichi_launch.core.system import ORBIT_PERIGEE_MIN_M

    n = len(used)
    reached = used["orbit_reached"].astype(bool).to_numpy()
    cutoff = used["insertion_cutoff"].astype(bool).to_numpy()
    thr_km = ORBIT_PERIGEE_MIN_M / 1e3
    stats = insertion_statistics(used)
    per = pd.DataFrame(
        {
            "member": used["member"].to_numpy(),
            "status": used["status"].astype(str).to_numpy(),
            "at cut-off": np.where(cutoff, "yes", "no"),
            **{f"{label} [{unit}]": used[col].to_numpy(dtype=float) * f for col, label, unit, f in INSERTION_DISPLAY},
            "reached orbit": np.where(reached, "yes", "no"),
        }
    )
    path = plots.orbit_scatter(
        used["orbit_perigee_altitude"].to_numpy(dtype=float) * 1e-3,
        used["orbit_apogee_altitude"].to_numpy(dtype=float) * 1e-3,
        np.degrees(used["orbit_i"].to_numpy(dtype=float)),
        reached,
        thr_km,
        fig_dir / "orbit_scatter.png",
        "Insertion orbits",
    )
    blocks: list = [
        Heading("Insertion state and orbit (an orbital ascent)"),
        Text(
            "The insertion state is each member's state at the end of its run: the final cut-off (the last "
            "stage's burnout) where it stopped there (status burnout with the last stage on, 'at cut-off'), "
            "else the end of the run. Its osculating two-body elements use the Earth model's mu (central "
            "gravity; J2 and drag after insertion are not in them). Altitudes of the insertion point, "
            "perigee and apogee are radii minus the equatorial radius R_eq = earth.radius (6,378.137 km by "
            "default), not geodetic heights. Angles: inclination to the ECI equator of date, RAAN from ECI "
            "x. "
            f"At the final cut-off: {int(cutoff.sum())} of {n} members. Reached orbit (e < 1 and a perigee "
            f"above {thr_km:g} km): {int(reached.sum())} of {n} members."
        ),
        Table(
            f"Insertion state and orbit over the {n} members used",
            _formatted(stats),
            "std: sample standard deviation (ddof = 1); P50: median.",
            data=stats,
            csv="insertion_statistics.csv",
        ),
    ]
    blocks += _target_blocks(used)
    shown = per if n <= INSERTION_LISTED else per.iloc[0:0]
    blocks.append(
        Table(
            "Insertion per member" if n <= INSERTION_LISTED else "Insertion per member: in the CSV",
            _formatted(shown) if len(shown) else pd.DataFrame({"members": [str(n)]}),
            "" if n <= INSERTION_LISTED else f"{n} members: one row each in the CSV.",
            data=per,
            csv="insertion.csv",
        )
    )
    blocks.append(
        Figure(
            f"figures/{path.name}",
            "Perigee against apogee altitude, and inclination, of the insertion orbits",
            f"one dot per member (filled: reached orbit, perigee above {thr_km:g} km; open: not); the dashed "
            "line is that threshold, the dotted diagonal a circular orbit (apogee = perigee). Altitudes over the "
            "equatorial radius.",
        )
    )
    return blocks


def window_edge_counts(summary: pd.DataFrame) -> pd.DataFrame:
    """Members whose peak of each quantity falls on the first or last step of the analysis
    window (``<q>_on_edge`` columns): quantity, members, percent of the members given."""
    rows = []
    for q in QUANTITIES:
        col = f"{q}_on_edge"
        if col in summary:
            k = int(summary[col].astype(bool).sum())
            rows.append((LABELS.get(q, q), k, 100.0 * k / max(len(summary), 1)))
    return pd.DataFrame(rows, columns=["quantity", "members with the peak on a window edge", "percent"])


def _window_edge_blocks(summary: pd.DataFrame) -> list:
    tab = window_edge_counts(summary)
    if tab.empty:
        return []
    blocks: list = [
        Table(
            "Peaks on the edge of the analysis window (first or last accumulated step)",
            tab.assign(percent=tab["percent"].map(lambda x: f"{x:.1f}")).astype(str),
        )
    ]
    worst = tab[tab.iloc[:, 1] > 0]
    if len(worst):
        blocks.append(
            Text(
                "Warning: a peak on a window edge is where the window starts or ends, not a "
                "maximum of the flight; widen the window (campaign keys [window]) or read these "
                "peaks as bounds: " + ", ".join(f"{r.quantity} {r.percent:.1f} %" for r in worst.itertuples())
            )
        )
    return blocks


# --- sensitivity ---


def _sensitivity_blocks(summary, history, dispersed, fig_dir) -> list:
    blocks: list = [Heading("Sensitivity (thesis §6.4, Tables 6.1–6.3)")]
    params = [p for p in dispersed if p != "seed"] or ["member"]
    qs_all = _quantities(summary)
    cases = _member_order(summary)
    peaks = pd.DataFrame(
        {
            "member": cases["member"].to_numpy() if "member" in cases else np.arange(len(cases)),
            **{p: cases[p].to_numpy() for p in params if p in cases},
            "status": cases["status"].astype(str).to_numpy(),
        }
    )
    for q in qs_all:
        unit, factor = st.display_value(q)
        peaks[f"{LABELS[q]} max [{unit}]"] = cases[f"{q}_max"].to_numpy(dtype=float) * factor
    edge_cols = [q for q in qs_all if f"{q}_on_edge" in cases]
    if edge_cols:  # the peaks a window edge bounds, marked in the table itself
        on_edge = cases[[f"{q}_on_edge" for q in edge_cols]].astype(bool).to_numpy()
        peaks["peaks on a window edge"] = [
            ", ".join(LABELS[q] for q, e in zip(edge_cols, row) if e) or "none" for row in on_edge
        ]
    blocks.append(
        Table(
            "Peaks per case (one row per case: the varied parameters and every peak)",
            _formatted(peaks),
            "A deterministic sensitivity study: each row is one case, not a "
            "statistic over members; max |x| over the analysis window. Peaks on a window edge: the "
            "quantities whose peak is on the window's first or last step, bounds set by the window "
            "rather than maxima of the flight.",
            data=peaks,
            csv="sensitivity_peaks.csv",
        )
    )
    for p, tab, shown, held in sensitivity_tables(summary, params):
        blocks.append(
            Table(
                f"Sensitivity to {p}: max |x| and RMS over the run per case",
                _formatted(shown),
                f"Other dispersed parameters held at {held}." if held else "",
                data=shown,
                csv=f"sensitivity_{p}.csv",
            )
        )
        blocks += _overlay_blocks(history, tab, p, fig_dir)
    return blocks


def sensitivity_tables(summary, params) -> list[tuple[str, pd.DataFrame, pd.DataFrame, str]]:
    """Host-only. The Tables 6.1–6.3 of a sensitivity campaign, one per varied parameter p:
    (p, the SI table of statistics.sensitivity_table, the table in report units with labelled
    columns, the other parameters' held values as text). Shown by the report and the CLI."""
    out = []
    for p in params:
        qs = SENSITIVITY_QUANTITIES.get(p, st.PEAK_QUANTITIES)
        fixed = {o: summary[o].mode().iloc[0] for o in params if o not in (p, "member")}
        tab = st.sensitivity_table(summary, p, qs, fixed=fixed)
        shown = tab.copy()
        rename = {}
        for q in qs:
            unit, factor = st.display_value(q)
            for stat, name in (("max", "max"), ("rms", "RMS")):
                shown[f"{q}_{stat}"] = shown[f"{q}_{stat}"] * factor
                rename[f"{q}_{stat}"] = f"{LABELS[q]} {name} [{unit}]"
        out.append((p, tab, shown.rename(columns=rename), ", ".join(f"{o} = {_fmt(v)}" for o, v in fixed.items())))
    return out


def _overlay_blocks(history, tab, p, fig_dir) -> list:
    members = [m for m in tab["member"] if (history["member"] == m).any()] if len(history) else []
    if not members:
        return [Text(f"No time histories were recorded for the {p} cases.")]
    value = dict(zip(tab["member"], tab[p]))
    series = {f"{p} = {_fmt(value[m])} (member {m})": history[history["member"] == m] for m in members}
    panels = [(col, _unit_label(q), st.display_value(q)[1]) for col, q in HISTORY_PANELS]
    path = plots.overlay_panels(series, panels, fig_dir / f"overlay_{p}.png", title=f"Time histories per {p} case")
    missing = len(tab) - len(members)
    return [
        Figure(
            f"figures/{path.name}",
            f"Time histories of the {p} cases",
            "one line per case (legend: parameter value and member); alpha, beta, q_dyn and F_y "
            "against time. Where the lines separate is where the parameter acts."
            + (f" {missing} case(s) have no recorded history." if missing else ""),
        )
    ]


# --- unguided flight (issue 26 item 3) ---

#: The summary columns of the unguided flight table: (column, label with display unit, scale from SI).
FLIGHT_TABLE = (
    ("t_rail_exit", "rail exit time [s]", 1.0),
    ("v_rail_exit", "rail exit speed [m/s]", 1.0),
    ("altitude_apogee", "apogee altitude [km]", 1e-3),
    ("t_apogee", "apogee time [s]", 1.0),
    ("range_apogee", "ground range at apogee [km]", 1e-3),
    ("max_mach", "max Mach [-]", 1.0),
    ("max_n_x", "max axial load factor [g]", 1.0),
    ("t_impact", "impact time [s]", 1.0),
    ("range_impact", "impact range [km]", 1e-3),
    ("downrange_impact", "impact downrange [km]", 1e-3),
    ("crossrange_impact", "impact cross-range [km]", 1e-3),
)
#: The k of the k-sigma impact dispersion ellipses.
ELLIPSE_SIGMAS = (1.0, 2.0, 3.0)


def _unguided_blocks(summary, statuses, conf, fig_dir, margin=None) -> list:
    mask, _ = st.member_filter(summary, statuses)
    used = _member_order(summary[mask])
    blocks: list = [
        Heading("Flight: rail exit, apogee, impact, static margin (unguided flight)"),
        Text(
            "The kind of flight is decided from the vehicle (system.flight_kind: no guidance or thrust vector "
            "control). Per member: the rail exit (the last rail button leaving the rail, interpolated in the "
            "step; speed relative to the Earth along the rail), the apogee (max altitude of the altitude model "
            "over every running step, not the analysis window, at the 1/60 s steps), the max Mach number over "
            "the flight, and the ground impact point (the step of ground contact, interpolated linearly in the "
            "height). Ranges are great-circle distances from the pad on the sphere of the Earth model's radius; "
            "downrange along the launch azimuth, cross-range to its right; east / north the azimuthal "
            "equidistant coordinates about the pad."
        ),
    ]
    stats = st.flight_statistics(used, FLIGHT_TABLE, conf)
    if len(stats):
        show = stats.copy()
        show.insert(
            3, f"{conf:.0%} CI of the mean", [f"[{_fmt(a)}, {_fmt(b)}]" for a, b in zip(stats.ci_lo, stats.ci_hi)]
        )
        show = show.drop(columns=["ci_lo", "ci_hi"])
        blocks.append(
            Table(
                f"Flight statistics over the {len(used)} members used (n: members with a value)",
                _formatted(show),
                note="The mean's interval is Student's t over the members; n smaller than the members used: "
                "members without that event (no rail, or still flying at the end of the run).",
                data=stats,
                csv="flight_statistics.csv",
            )
        )
    blocks += _impact_blocks(used, fig_dir)
    blocks += _static_margin_blocks(margin, fig_dir)
    return blocks


def _impact_blocks(used, fig_dir) -> list:
    if "east_impact" not in used.columns:
        return []
    hit = used[np.isfinite(used["east_impact"].to_numpy(dtype=float))]
    if len(hit) < 3:
        return [Text(f"Impact dispersion: {len(hit)} member(s) reached the ground (at least 3 needed): none shown.")]
    e, n = hit["east_impact"].to_numpy(dtype=float) * 1e-3, hit["north_impact"].to_numpy(dtype=float) * 1e-3
    ells = [st.dispersion_ellipse(e, n, k) for k in ELLIPSE_SIGMAS]
    path = plots.impact_scatter(
        e,
        n,
        [
            (f"{k:g}-sigma ({el['normal_probability']:.1%} if normal)", el["x"], el["y"])
            for k, el in zip(ELLIPSE_SIGMAS, ells)
        ],
        fig_dir / "impact_dispersion.png",
        title=f"Ground impact points of {len(hit)} members",
        centre=tuple(ells[0]["centre"]),
    )
    rows = [
        {
            "ellipse": f"{k:g}-sigma",
            "centre east [km]": el["centre"][0],
            "centre north [km]": el["centre"][1],
            "semi-major [km]": el["a"],
            "semi-minor [km]": el["b"],
            "major axis azimuth [deg]": el["azimuth_deg"],
            "normal probability": el["normal_probability"],
            "members inside": el["inside"],
        }
        for k, el in zip(ELLIPSE_SIGMAS, ells)
    ]
    data = pd.DataFrame(rows)
    return [
        Figure(
            f"figures/{path.name}",
            "Impact dispersion",
            "each dot is one member's ground impact in local east / north [km] from the pad (triangle); the "
            "ellipses are the 1-, 2- and 3-sigma ellipses of the sample covariance of the points about their "
            "mean (+): a bivariate normal puts 39.3 %, 86.5 % and 98.9 % of the impacts inside them; the table "
            "gives the fraction of members actually inside (a check of the normal assumption).",
        ),
        Table(
            f"Impact dispersion ellipses from the sample covariance of {len(hit)} impact points (east / north km)",
            _formatted(data),
            note="Azimuth of the major axis from north towards east (0-180 deg). With few members the covariance, "
            "hence the ellipses, is uncertain: the semi-axes' relative standard error is about 1 / sqrt(2 (n - 1)).",
            data=data,
            csv="impact_ellipses.csv",
        ),
    ]


def _static_margin_blocks(margin, fig_dir) -> list:
    if margin is None or len(margin) == 0:
        return [
            Text(
                "Static margin: not computed (no saved histories, a staged vehicle, or the campaign's files "
                "could not be read back from this folder)."
            )
        ]
    series = {f"member {m}": g for m, g in margin.groupby("member")}
    panels = [("static_margin", "static margin [cal]", 1.0), ("mach", "Mach [-]", 1.0), ("x_cm", "x_cm [m]", 1.0),
              ("x_cp", "x_cp [m]", 1.0)]  # fmt: skip
    path = plots.overlay_panels(
        series, panels, fig_dir / "static_margin.png", title="Static margin of the saved members"
    )
    per = margin.loc[margin.groupby("member")["static_margin"].idxmin()]
    data = per[["member", "t", "mach", "x_cm", "x_cp", "static_margin"]].rename(
        columns={
            "t": "t [s]",
            "mach": "Mach",
            "x_cm": "x_cm [m]",
            "x_cp": "x_cp [m]",
            "static_margin": "min static margin [cal]",
        }
    )
    worst = data.loc[data["min static margin [cal]"].idxmin()]
    return [
        Figure(
            f"figures/{path.name}",
            "Static margin against time",
            "one line per saved member: static margin = (x_cm - x_cp) / l_ref in calibres (reference lengths), "
            "positive is statically stable; x_cp is the centre of pressure of the aero model at 0.5 deg angle of "
            "attack at the member's Mach number (the C_N_alpha-weighted centre of pressure of the contributions), "
            "x_cm the mass model's centre of mass at the member's recorded mass (body x from the base).",
        ),
        Table(
            f"Minimum static margin per saved member (lowest: {_fmt(worst['min static margin [cal]'])} cal, member "
            f"{int(worst['member'])} at {_fmt(worst['t [s]'])} s, Mach {_fmt(worst['Mach'])})",
            _formatted(data),
            note="Over the recorded samples (every history decimation step) of each saved member, from t = 0 to "
            "its end; nominal aero model and body masses (stability module).",
            data=data,
            csv="static_margin_min.csv",
        ),
    ]


# --- Monte Carlo ---


def _mc_blocks(
    summary, history, dispersed, statuses, conf, fig_dir, probs=(0.5, 0.9, 0.99, 0.999), envelopes=None
) -> list:
    mask, _ = st.member_filter(summary, statuses)
    used = _member_order(summary[mask])
    qs = _quantities(summary)
    stats = st.peak_statistics(summary, qs, probs=probs, conf=conf, statuses=statuses)
    disp = st.to_display(stats)
    peaks = {q: used[f"{q}_max"].to_numpy(dtype=float) * st.display_value(q)[1] for q in qs}
    blocks: list = [Heading("Monte Carlo dispersion (thesis §6.5)")]
    # a categorical input (a wind profile's index) is grouped by, never correlated with
    categories = [d for d in dispersed if d in CATEGORICAL_CONSTANTS]
    dispersed = [d for d in dispersed if d not in CATEGORICAL_CONSTANTS]
    if len(dispersed) > (1 if "seed" in dispersed else 0):
        blocks.append(_input_table(used, [d for d in dispersed if d != "seed"]))
    blocks += _boxplot_blocks(peaks, fig_dir)
    blocks += _category_blocks(used, peaks, categories, fig_dir)
    blocks += _stat_tables(disp, conf, used)
    blocks += _clock_blocks(used)
    blocks += _stage_blocks(used, qs)
    blocks += _upper_bound_blocks(summary, qs, probs, conf, statuses)
    blocks += _driver_blocks(summary, dispersed, qs, conf, statuses, fig_dir)
    blocks += _tail_blocks(summary, dispersed + [f"{c}_name" for c in categories], statuses)
    blocks += _histogram_blocks(peaks, disp, fig_dir)
    blocks += _convergence_blocks(peaks, conf, fig_dir)
    blocks += _scatter_blocks(used, peaks, dispersed, fig_dir)
    blocks += _binned_envelope_blocks(envelopes, used, max(probs), fig_dir)
    blocks += running_load_blocks(used, conf, fig_dir)
    blocks += _envelope_blocks(history, used, fig_dir)
    return blocks


#: The running loads' design levels (issue 28) and their display (unit, factor from SI).
RUNNING_LOAD_LEVELS = (0.99, 0.99865)
RUNNING_LOAD_UNITS = {"M": ("kN m", 1e-3), "V": ("kN", 1e-3), "N": ("kN", 1e-3)}


def running_load_table(used: pd.DataFrame, load: str, conf: float = 0.95) -> pd.DataFrame:
    """Host-only. The design values of one running load (``M`` bending moment or ``V`` shear, the
    resultants of issue 28) per station over the members ``used``, display units
    (RUNNING_LOAD_UNITS): x_m, n, P50 (the median member: the nominal line), for each level of
    RUNNING_LOAD_LEVELS its percentile (type 7) with its distribution-free order-statistic CI at
    ``conf`` (statistics.percentile_ci; NaN where n is too small for a bound), the extreme member
    (its peak, number, and the time, Mach and altitude of its peak), the driver of the highest
    level (the member with the smallest peak at or above it: its number, time, Mach, altitude),
    and where the vehicle file gives one the allowable and the design value's share of it
    (margin consumption). Empty without running-load columns."""
    from taichi_launch.results import station_columns

    cols = station_columns(used, f"{load}_max")
    if not cols:
        return pd.DataFrame()
    unit, f = RUNNING_LOAD_UNITS[load]
    xs = station_columns(used, "x")
    allow = station_columns(used, f"{load}_allow")
    top = RUNNING_LOAD_LEVELS[-1]
    members = used["member"].to_numpy()
    rows = []
    for j, col in enumerate(cols):
        v = used[col].to_numpy(dtype=float)
        ok = np.isfinite(v)
        row: dict = {"station": j, "x_m": float(used[xs[j]].iloc[0]) if len(used) else np.nan, "n": int(ok.sum())}
        row["P50"] = st.percentile_ci(v[ok], 0.5, conf)[0] * f
        for p in RUNNING_LOAD_LEVELS:
            lab = st.percentile_label(p)
            val, lo, hi, _ = st.percentile_ci(v[ok], p, conf)
            row[lab], row[f"{lab}_lo"], row[f"{lab}_hi"] = val * f, lo * f, hi * f
        suffix = col[len(f"lds_{load}_max") :]
        for key, sel in (("extreme", None), ("driver", top)):
            if not ok.any():
                row.update({key: np.nan, f"{key} member": -1})
                continue
            if sel is None:
                k = int(np.nanargmax(np.where(ok, v, -np.inf)))
            else:
                design = st.percentile_ci(v[ok], sel, conf)[0]
                k = int(np.nanargmin(np.where(ok & (v >= design), v, np.inf)))
            row[key if sel is None else f"{key} peak"] = v[k] * f
            row[f"{key} member"] = int(members[k])
            for what, name in (("t", "t [s]"), ("mach", "Mach"), ("h", "h [km]")):
                x = float(used[f"lds_{load}_{what}_max{suffix}"].iloc[k])
                if v[k] == 0.0:  # a free end (base, nose): no load, no driver
                    x = np.nan
                row[f"{key} {name}"] = x * (1e-3 if what == "h" else 1.0)
        if allow:
            a = float(used[allow[j]].iloc[0]) * f
            row["allowable"] = a
            row["consumption"] = row[st.percentile_label(top)] / a
        rows.append(row)
    out = pd.DataFrame(rows)
    out.attrs["unit"] = unit
    return out


def running_load_envelope_table(used: pd.DataFrame) -> pd.DataFrame:
    """Host-only. The signed running-load envelopes per station over the members ``used``
    (issue 28, display units): the smallest member minimum and the largest member maximum of the
    axial force N (tension > 0), the pitch-plane shear V_z and moment M_y and the yaw-plane V_y,
    M_z (docs/models/loads.md: the net load forward of the cut, body axes)."""
    from taichi_launch.results import station_columns

    xs = station_columns(used, "x")
    rows = []
    for j, xc in enumerate(xs):
        s = xc[len("lds_x") :]
        row = {"station": j, "x_m": float(used[xc].iloc[0])}
        for c in ("N", "V_y", "V_z", "M_y", "M_z"):
            f = RUNNING_LOAD_UNITS[c[0]][1]
            row[f"{c} min"] = float(np.nanmin(used[f"lds_{c}_env_min{s}"].to_numpy(dtype=float), initial=np.inf)) * f
            row[f"{c} max"] = float(np.nanmax(used[f"lds_{c}_env_max{s}"].to_numpy(dtype=float), initial=-np.inf)) * f
        rows.append(row)
    return pd.DataFrame(rows)


def running_load_blocks(used: pd.DataFrame, conf: float, fig_dir) -> list:
    """The running-load section of a report (issue 28; [] without running-load columns): the
    envelope figure of |M| and |V| against the station, the design-value tables with their
    drivers, the signed envelopes and, with allowables, the station of the largest margin
    consumption."""
    tables = {k: running_load_table(used, k, conf) for k in ("M", "V")}
    if tables["M"].empty:
        return []
    if not np.isfinite(tables["M"]["extreme"].to_numpy(dtype=float)).any():
        return [
            Heading("Running loads along the vehicle"),
            Text(
                "The vehicle file has stations, but no member accumulated a step of the analysis window off the pad "
                "and the rail, so there are no running loads to show (a flight shorter than the window's start?)."
            ),
        ]
    n = int(tables["M"]["n"].max())
    hi = st.percentile_label(RUNNING_LOAD_LEVELS[-1])
    blocks: list = [
        Heading("Running loads along the vehicle"),
        Text(
            f"Quasi-static running loads at the vehicle file's stations (issue 28, docs/models/loads.md), once per "
            f"step of the analysis window, from the distributed aerodynamic load, the thrust and gimbal side force at "
            f"the gimbal, gravity and the inertial relief of the rigid body's linear and angular accelerations. At a "
            f"station the loads are the net load forward of the cut (nose side), body axes: the resultant bending "
            f"moment M = sqrt(M_y^2 + M_z^2) and shear V = sqrt(V_y^2 + V_z^2) (both planes); per member its peak "
            f"over the window at each station; the design lines are percentiles across the {n} members (type 7) with "
            f"distribution-free 95 % confidence bounds (a bound needs enough members: none is shown where n is too "
            f"small). Both free ends (base, nose) carry no load."
        ),
    ]
    panels = []
    for k, label in (("M", "bending moment M"), ("V", "shear V")):
        t = tables[k]
        panels.append((f"{label} [{t.attrs['unit']}]", t))
    path = plots.running_load_panels(panels, fig_dir / "running_loads.png", "Running loads against the station")
    blocks.append(
        Figure(
            f"figures/{path.name}",
            f"Running-load envelopes: the resultant bending moment and shear against the station ({n} members)",
            f"blue: the median member (nominal); orange/red: the P99 and {hi} design lines with their 95 % "
            "confidence bands (an upper bound that needs more members drawn to the sample max); dotted: the extreme "
            "member at each station; dashed green: the allowable where the vehicle file gives one.",
        )
    )
    for k, what in (("M", "resultant bending moment"), ("V", "resultant shear")):
        t = tables[k]
        unit = t.attrs["unit"]
        show = t.drop(columns=[c for c in t.columns if c.endswith("member") and c.startswith("extreme")])
        blocks.append(
            Table(
                f"Design values of the {what} per station [{unit}]; driver: the member with the smallest peak at or "
                f"above the {hi} value (its time, Mach and altitude at that peak)",
                _formatted(show),
                f"P.._lo / P.._hi: the 95 % confidence bounds of each percentile; extreme: the largest member peak "
                f"(member {int(t['extreme member'].iloc[int(np.nanargmax(t['extreme'].to_numpy()))])} at the station "
                f"of the largest one).",
                data=t,
                csv=f"running_loads_{k}.csv",
            )
        )
    env = running_load_envelope_table(used)
    blocks.append(
        Table(
            "Signed running-load envelopes per station (smallest member minimum, largest member maximum) [kN, kN m]",
            _formatted(env),
            "N: axial force, tension > 0 (compression < 0); V_z, M_y: the pitch plane (a +z load forward of the cut "
            "gives M_y < 0); V_y, M_z: the yaw plane.",
            data=env,
            csv="running_loads_signed.csv",
        )
    )
    for k, what in (("M", "bending moment"), ("V", "shear")):
        t = tables[k]
        if "consumption" in t and np.isfinite(t["consumption"]).any():
            j = int(np.nanargmax(t["consumption"].to_numpy()))
            r = t.iloc[j]
            text = (
                f"Largest {what} margin consumption: station {int(r['station'])} (x = {r['x_m']:.4g} m), the {hi} "
                f"design value {r[hi]:.4g} {t.attrs['unit']} is {100 * r['consumption']:.1f} % of the allowable "
                f"{r['allowable']:.4g} {t.attrs['unit']} (margin of safety {1 / r['consumption'] - 1:+.3f})."
            )
            blocks.append(Alert(text) if r["consumption"] > 1.0 else Text(text))
    return blocks


#: The axes of the binned-envelope figures: (axis, x label, x scale from SI).
ENVELOPE_FIGURES = (("time", "time [s]", 1.0), ("altitude", "altitude [km]", 1e-3), ("mach", "Mach", 1.0))


def envelope_band_tables(envelopes, members, p: float) -> dict[str, pd.DataFrame]:
    """Host-only. {axis: the bands of every quantity per bin} in report units (the CSV
    ``tables/envelope_bands_<axis>.csv``): statistics.binned_bands_many over the members used,
    one row per (quantity, bin)."""
    out = {}
    for axis, _, xs in ENVELOPE_FIGURES:
        parts = []
        present = [q for q in QUANTITIES if f"{q}_max" in envelopes.columns]
        for q, b in st.binned_bands_many(envelopes, axis, present, p=p, members=members).items():
            f = st.display_value(q)[1]
            vals = [c for c in b.columns if c.startswith(("max", "min"))]
            b[vals] = b[vals] * f
            b[["lo", "hi"]] = b[["lo", "hi"]] * xs
            b.insert(0, "quantity", q)
            b.insert(1, "unit", st.display_value(q)[0])
            parts.append(b)
        out[axis] = pd.concat(parts, ignore_index=True)
    return out


def _binned_envelope_blocks(envelopes, used, p: float, fig_dir) -> list:
    if envelopes is None or len(envelopes) == 0:
        return [Text("No binned envelopes were saved in this folder (made by an older version): none shown.")]
    members = used["member"].to_numpy()
    envelopes, cover = st.resize_envelopes(envelopes, members)
    tables = envelope_band_tables(envelopes, members, p)
    plab, qlab = st.percentile_label(p), st.percentile_label(1.0 - p)
    blocks: list = [
        Heading("Envelopes over all members"),
        Text(
            f"Per member, the kernel keeps the largest and smallest (signed) value of every quantity in each "
            f"bin of time, altitude and Mach over the analysis window's steps, for all {len(members)} members "
            f"used (not only those with recorded histories); the bands are percentiles across the members "
            f"(type 7) of those bin maxima and minima. A bin only counts the members that reached it."
        ),
        *_bin_coverage_blocks(cover, used),
    ]
    rows = []
    for axis, xlabel, _ in ENVELOPE_FIGURES:
        t = tables[axis]
        panels = []
        for q in QUANTITIES:
            b = t[t.quantity == q]
            if len(b):
                panels.append((_unit_label(q), b, plab, qlab))
                i_hi, i_lo = b[f"max_{plab}"].idxmax(), b[f"min_{qlab}"].idxmin()
                rows.append(
                    {
                        "quantity": LABELS.get(q, q),
                        "unit": b.unit.iloc[0],
                        "axis": axis,
                        f"largest {plab} of max": b.loc[i_hi, f"max_{plab}"],
                        "in bin": f"[{b.loc[i_hi, 'lo']:.4g}, {b.loc[i_hi, 'hi']:.4g})",
                        f"smallest {qlab} of min": b.loc[i_lo, f"min_{qlab}"],
                        "in bin ": f"[{b.loc[i_lo, 'lo']:.4g}, {b.loc[i_lo, 'hi']:.4g})",
                    }
                )
        path = plots.band_panels(panels, xlabel, fig_dir / f"envelopes_{axis}.png", f"Binned envelopes against {axis}")
        blocks.append(
            Figure(
                f"figures/{path.name}",
                f"Binned envelopes against {axis} ({len(members)} members)",
                f"per bin: light band = {qlab} of the members' minima to {plab} of their maxima, dark band = "
                "median minimum to median maximum, dotted = the extreme member; signed values.",
            )
        )
        tab_dir = fig_dir.parent / "tables"
        tab_dir.mkdir(parents=True, exist_ok=True)
        t.to_csv(tab_dir / f"envelope_bands_{axis}.csv", index=False)
    blocks.append(
        Text(
            "Every band of every bin, full precision: tables/envelope_bands_time.csv, envelope_bands_altitude.csv "
            "and envelope_bands_mach.csv (bin edges lo/hi in s, km and Mach; values in the units above)."
        )
    )
    peaks = pd.DataFrame(rows)
    blocks.insert(
        2,
        Table(
            f"Where the envelopes peak: the bin with the largest {plab} of the members' maxima and the one with "
            f"the smallest {qlab} of their minima, per quantity and axis",
            _formatted(peaks),
            data=peaks,
            csv="envelope_peaks.csv",
        ),
    )
    return blocks


#: (axis, display unit, factor from SI) of the envelope bin coverage table.
_AXIS_UNITS = {"time": ("s", 1.0), "altitude": ("km", 1e-3), "mach": ("-", 1.0)}


def _bin_coverage_blocks(cover: pd.DataFrame, used: pd.DataFrame) -> list:
    """How the envelope bins cover the members' reach (statistics.resize_envelopes) and the
    window steps that fell outside the accumulated grid (``n_outside_<axis>``)."""
    rows = []
    outside = []
    for r in cover.itertuples(index=False):
        unit, f = _AXIS_UNITS.get(r.axis, ("SI", 1.0))
        col = f"n_outside_{r.axis}"
        n_out = int(used[col].sum()) if col in used else 0
        m_out = int((used[col] > 0).sum()) if col in used else 0
        if n_out:
            outside.append(f"{r.axis}: {n_out} steps of {m_out} members")
        rows.append(
            {
                "axis": r.axis,
                "unit": unit,
                "reach (bins reached)": f"[{r.reach_lo * f:.4g}, {r.reach_hi * f:.4g}]",
                "accumulated bin width": f"{r.grid_width * f:.4g}",
                "accumulated bins in the reach": r.grid_bins_reached,
                "merged": r.merge,
                "bins shown": r.bins_shown,
                "shown bin width": f"{r.grid_width * r.merge * f:.4g}",
                "window steps outside the grid": n_out,
            }
        )
    tab = pd.DataFrame(rows)
    blocks: list = [
        Table(
            "Envelope bins: the accumulated grid, the members' reach and the bins shown",
            tab.astype(str),
            "The kernel accumulates on a grid fixed before the run (the same for every chunk and both backends: "
            "[envelopes], else the defaults of the flight kind, system.ENVELOPE_DEFAULTS). The figures and "
            "tables show the bins between the lowest and the highest any member used reached, merged "
            f"'merged' at a time (max of the maxima, min of the minima: exact) to about {st.REPORT_BINS} bins.",
        )
    ]
    if outside:
        blocks.append(
            Text(
                "Warning: window steps fell outside the envelope grid and are in no bin ("
                + "; ".join(outside)
                + "): widen the grid ([envelopes] time_max_s, altitude_min_m/altitude_max_m, mach_max)."
            )
        )
    return blocks


def _input_table(used, params) -> Table:
    d = used[params].astype(float).describe().T[["mean", "std", "min", "max"]]
    d.insert(0, "parameter", d.index)
    return Table("Dispersed inputs over the members used (sample mean, std ddof = 1, min, max)", _formatted(d))


def _boxplot_blocks(peaks, fig_dir) -> list:
    read = (
        "box = interquartile range (25–75 %), line = median, whiskers = the furthest members within 1.5 "
        "IQR of the box, dots = members beyond (outliers)."
    )
    a = plots.boxplot_panels(
        [("peak angle [deg]", {"alpha max": peaks["alpha"], "beta max": peaks["beta"]})],
        fig_dir / "box_angles.png",
        "Peak aerodynamic angles",
    )
    b = plots.boxplot_panels(
        [
            (_unit_label(q, "peak "), {f"{LABELS.get(q, q)} max": peaks[q]})
            for q in ("q_dyn", "q_alpha_tot", "f_y", "f_z", "f_n")
            if q in peaks
        ],
        fig_dir / "box_loads.png",
        "Peak aerodynamic loads",
    )
    c = plots.boxplot_panels(
        [(_unit_label(q, "peak "), {f"{LABELS.get(q, q)} max": peaks[q]}) for q in ("m_n", "n_lat") if q in peaks],
        fig_dir / "box_moments.png",
        "Peak aerodynamic moment and load factors",
    )
    return [
        Figure(
            f"figures/{a.name}",
            "Dispersion of peak aerodynamic angles (as Figs. 6.1/6.3)",
            "one value per member, max |alpha| and max |beta| over the analysis window. " + read,
        ),
        Figure(
            f"figures/{b.name}",
            "Dispersion of peak aerodynamic loads (as Figs. 6.2/6.4)",
            "one value per member, max q_dyn, q alpha_tot, |F_y|, |F_z| and the resultant normal force F_n "
            "over the analysis window. " + read,
        ),
        Figure(
            f"figures/{c.name}",
            "Dispersion of the peak aerodynamic moment and load factors",
            "one value per member: the resultant pitch/yaw aerodynamic moment about the moment reference point "
            "(M_n,mrp) and the lateral load factor n_lat [g] over the analysis window (the axial load factor "
            "peaks at burnout: its max over the flight, max_n_x, is in the summary). " + read,
        ),
    ]


def _category_blocks(used, peaks, categories, fig_dir) -> list:
    """Per value of each categorical input (a wind profile: its ``<c>_name`` label where the
    summary has one): member counts and peak medians / maxima, and boxplots of the peaks by
    category. ``peaks``: {quantity: (N,) display values of the members ``used``}."""
    blocks: list = []
    for c in categories:
        label = f"{c}_name" if f"{c}_name" in used else c
        keys = used[label].astype(str).to_numpy()
        order = list(dict.fromkeys(used.sort_values(c, kind="stable")[label].astype(str)))
        rows = []
        for k in order:
            sel = keys == k
            row = {label: k, "members": int(sel.sum())}
            for q, v in peaks.items():
                unit = st.display_value(q)[0]
                x = v[sel][np.isfinite(v[sel])]
                row[f"{LABELS.get(q, q)} median [{unit}]"] = float(np.median(x)) if x.size else math.nan
                row[f"{LABELS.get(q, q)} max [{unit}]"] = float(np.max(x)) if x.size else math.nan
            rows.append(row)
        tab = pd.DataFrame(rows)
        stem = c.replace(".", "_")
        qs = [q for q in ("q_dyn", "alpha_tot", "q_alpha_tot", "f_y") if q in peaks]
        path = plots.boxplot_panels(
            [(_unit_label(q, "peak "), {k: peaks[q][keys == k] for k in order}) for q in qs],
            fig_dir / f"box_by_{stem}.png",
            f"Peaks by {label}",
        )
        blocks += [
            Table(
                f"Peaks by {label} (a categorical input: grouped, not correlated)",
                _formatted(tab),
                "members: how many of the members used flew it; median and max of each peak over them.",
                data=tab,
                csv=f"peaks_by_{stem}.csv",
            ),
            Figure(
                f"figures/{path.name}",
                f"Dispersion of the peaks for each {label}",
                "one box per category over the members that flew it (box = IQR, line = median, whiskers = 1.5 IQR).",
            ),
        ]
    return blocks


def stage_peak_table(used: pd.DataFrame, qs) -> pd.DataFrame:
    """Host-only. The loads per stage of a staged campaign (issue 14; an empty frame when the
    summary has no ``<q>_max_stage<k>`` columns), over the members ``used``, in report units:
    one row per (stage, quantity) with the members with a finite peak (n), the median and max of
    the members' peaks, the median time [s] and Mach number of the peak and the median RMS."""
    rows = []
    k = 1
    while qs and f"{qs[0]}_max_stage{k}" in used.columns:
        for q in qs:
            factor = st.display_value(q)[1]
            x = used[f"{q}_max_stage{k}"].to_numpy(dtype=float)
            ok = np.isfinite(x)

            def med(col: str, ok=ok) -> float:
                return float(np.median(used[col].to_numpy(dtype=float)[ok])) if ok.any() else np.nan

            rows.append(
                {
                    "stage": k,
                    "quantity": _unit_label(q, "peak "),
                    "n": int(ok.sum()),
                    "median": med(f"{q}_max_stage{k}") * factor,
                    "max": float(x[ok].max()) * factor if ok.any() else np.nan,
                    "median t of peak [s]": med(f"{q}_t_max_stage{k}"),
                    "median Mach at peak": med(f"{q}_mach_max_stage{k}"),
                    "median RMS": med(f"{q}_rms_stage{k}") * factor,
                }
            )
        k += 1
    return pd.DataFrame(rows)


def _stage_blocks(used, qs) -> list:
    table = stage_peak_table(used, qs)
    if table.empty:
        return []
    return [
        Table(
            "Loads per stage (the steps flown with each stage as the current one)",
            _formatted(table),
            "Stage k: from its ignition (stage 1: t = 0) to its separation; the coast before an ignition "
            "counts with the stage that is attached. n: members with an accumulated step in that stage; "
            "the whole-flight peak is the max over the stages.",
            data=table,
            csv="stage_peaks.csv",
        )
    ]


def clock_summary(clock) -> dict | None:
    """Host-only. The clock angles (N,) [rad] of the normal force at its peak (summary column
    ``f_n_clock``, atan2(F_y, F_z): 0 along body +z, +90 deg along +y): n, the circular mean
    [deg] and mean resultant length R (1: all alike, 0: spread around the clock), and the share
    of members within 45 deg of the mean; None when no member has one."""
    x = np.asarray(clock, dtype=float)
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    c, s_ = np.mean(np.cos(x)), np.mean(np.sin(x))
    mean = math.atan2(s_, c)
    near = np.abs(np.angle(np.exp(1j * (x - mean)))) <= math.radians(45.0)
    return {
        "n": int(x.size),
        "mean_deg": math.degrees(mean),
        "R": float(math.hypot(c, s_)),
        "within_45": float(near.mean()),
    }


def _clock_blocks(used: pd.DataFrame) -> list:
    if "f_n_clock" not in used:
        return []
    c = clock_summary(used["f_n_clock"])
    if c is None:
        return []
    return [
        Text(
            f"Clock angle of the resultant normal force F_n at its peak (about body x from +z towards +y): "
            f"circular mean {c['mean_deg']:.1f} deg over {c['n']} members, mean resultant length "
            f"{c['R']:.2f} (1: every member peaks in the same direction, 0: spread around the clock); "
            f"{100 * c['within_45']:.0f} % of the members within 45 deg of it (summary column f_n_clock)."
        )
    ]


def edge_marks(used: pd.DataFrame, qs) -> list[str]:
    """Host-only. For each quantity of ``qs``, the members of ``used`` whose peak is on the
    analysis window's first or last step, as "k (x %)" ("0" when none, "" without the column)."""
    out = []
    for q in qs:
        col = f"{q}_on_edge"
        if col not in used:
            out.append("")
            continue
        k = int(used[col].astype(bool).sum())
        out.append(f"{k} ({100.0 * k / max(len(used), 1):.1f} %)" if k else "0")
    return out


def _stat_tables(disp, conf, used=None) -> list:
    name = [_unit_label(q, "peak ") for q in disp.index]
    edges = edge_marks(used, disp.index) if used is not None else [""] * len(name)
    # a quantity whose peak sits on a window edge for any member is marked in the table itself
    name = [f"{n} (!)" if e not in ("", "0") else n for n, e in zip(name, edges)]
    basic = pd.DataFrame(
        {
            "quantity": name,
            "n": disp["n"].astype(int),
            "mean": disp["mean"],
            "std (ddof=1)": disp["std"],
            "min": disp["min"],
            "max": disp["max"],
            "peaks on a window edge": edges,
        }
    )
    pct_cols = [c for c in disp.columns if c.startswith("P") and not c.endswith(("_lo", "_hi"))]
    pct = pd.DataFrame({"quantity": name})
    for c in pct_cols:
        pct[c] = disp[c].to_numpy()
        pct[f"{c} CI"] = [f"[{_fmt(lo)}, {_fmt(hi)}]" for lo, hi in zip(disp[f"{c}_lo"], disp[f"{c}_hi"])]
    by_note: dict[str, list[str]] = {}
    for q, n in disp["note"].items():
        if n:
            by_note.setdefault(n, []).append(LABELS.get(q, q))
    notes = "; ".join(f"{', '.join(qs)}: {n}" for n, qs in by_note.items())
    level = f"{100 * conf:g} %"
    return [
        Table(
            "Statistics of the member peaks (Tables 6.4/6.5)",
            _formatted(basic),
            "n: members used; std: sample standard deviation (ddof = 1). Peaks on a window edge: members "
            "whose peak is on the analysis window's first or last step, where the window and not the flight "
            "bounds it; (!) marks such a quantity: read its peaks as bounds set by the window.",
            data=disp.reset_index(),
            csv="peak_statistics.csv",
        ),
        Table(
            f"Percentiles of the member peaks with {level} distribution-free confidence intervals",
            _formatted(pct),
            "Percentile: numpy 'linear' (Hyndman-Fan type 7). CI: the tightest equal-tailed interval "
            f"[x_(l), x_(u)] between order statistics with binomial coverage >= {level}; n/a = that bound "
            "does not exist at this n (the other is then a one-sided bound). "
            + (f"Missing bounds: {notes}." if notes else ""),
        ),
    ]


def _upper_bound_blocks(summary, qs, probs, conf, statuses) -> list:
    ub = st.upper_bounds(summary, qs, probs, conf, statuses)
    shown = pd.DataFrame(
        {
            "quantity": [_unit_label(q, "peak ") for q in ub["quantity"]],
            "level [%]": ub["level"],
            "n": ub["n"],
            "estimate": [v * st.display_value(q)[1] for v, q in zip(ub["estimate"], ub["quantity"])],
            f"upper bound ({100 * conf:g} %)": [
                v * st.display_value(q)[1] for v, q in zip(ub["upper"], ub["quantity"])
            ],
            "order statistic u": ub["u"],
            "coverage": ub["coverage"],
            "note": ub["note"],
        }
    )
    return [
        Table(
            f"One-sided upper {100 * conf:g} % confidence bounds of the peak percentiles",
            _formatted(shown),
            "Upper bound: the order statistic x_(u) with u the smallest index with "
            f"P(B <= u - 1) >= {conf:g}, B ~ Binomial(n, p) (distribution-free); coverage: that exact "
            "probability. P99.865 is the one-sided 3-sigma level. n/a: needs more members (note).",
            data=ub,
            csv="upper_bounds.csv",
        )
    ]


def _driver_blocks(summary, dispersed, qs, conf, statuses, fig_dir) -> list:
    inputs = [d for d in dispersed if d not in ("seed", "member")]
    if not inputs:
        return [
            Text(
                "Drivers: no dispersed input other than the turbulence seed (the seed is not a "
                "meaningful input for a correlation)."
            )
        ]
    d = st.drivers(summary, inputs, qs, conf, statuses)
    if d.empty:
        return [Text("Drivers: every dispersed input is constant over the members used.")]
    level = f"{100 * conf:g} %"
    shown = pd.DataFrame(
        {
            "input": d["input"],
            "peak": [LABELS.get(q, q) for q in d["quantity"]],
            "n": d["n"],
            "Spearman r_s": d["spearman"],
            f"r_s {level} CI": [f"[{_fmt(a)}, {_fmt(b)}]" for a, b in zip(d["spearman_lo"], d["spearman_hi"])],
            "p-value": d["spearman_p"],
            "PRCC": d["prcc"],
            f"PRCC {level} CI": [f"[{_fmt(a)}, {_fmt(b)}]" for a, b in zip(d["prcc_lo"], d["prcc_hi"])],
        }
    )
    path = _driver_heatmap(d, fig_dir / "drivers.png")
    return [
        Heading("Drivers of the peaks", 3),
        Table(
            "Rank correlations of the dispersed inputs with the peaks",
            _formatted(shown),
            "Spearman r_s (scipy.stats.spearmanr) and partial rank correlation PRCC (ranks; residuals after "
            "regression on the other inputs' ranks). CI: Fisher z, tanh(atanh(r) -/+ z/sqrt(n - 3 - k)). "
            "The turbulence seed is not an input here.",
            data=d,
            csv="drivers.csv",
        ),
        Figure(
            f"figures/{path.name}",
            "PRCC of each dispersed input with each peak",
            "colour and number = PRCC (-1 to 1); a cell near 0 means the input does not drive that peak "
            "once the other inputs are accounted for; the spread left comes from the turbulence realisation.",
        ),
    ]


def _driver_heatmap(d, path) -> Path:
    """The PRCC heatmap (plots.prcc_heatmap) of a statistics.drivers frame ``d``."""
    inputs = list(dict.fromkeys(d["input"]))
    qs = list(dict.fromkeys(d["quantity"]))
    M = np.array([[d[(d["input"] == i) & (d["quantity"] == q)]["prcc"].iloc[0] for q in qs] for i in inputs])
    return plots.prcc_heatmap(M, inputs, [LABELS.get(q, q) for q in qs], path)


def _tail_blocks(summary, dispersed, statuses) -> list:
    extra = [d for d in dispersed if d not in ("seed", "member")]
    frames = []
    for q in _quantities(summary):
        w = st.worst_members(summary, q, TAIL_MEMBERS, statuses, extra)
        unit, factor = st.display_value(q)
        frames.append(
            pd.DataFrame(
                {
                    "quantity": LABELS[q],
                    "rank": np.arange(1, len(w) + 1),
                    **{c: w[c] for c in ("member", "seed", *extra) if c in w},
                    "peak": w[f"{q}_max"] * factor,
                    "unit": unit,
                    "t [s]": w[f"{q}_t_max"],
                    "h [km]": w[f"{q}_h_max"] * 1e-3,
                    "Mach": w[f"{q}_mach_max"],
                }
            )
        )
    tail = pd.concat(frames, ignore_index=True)
    return [
        Heading("Tail cases (thesis §7.5)", 3),
        Table(
            f"The {TAIL_MEMBERS} members with the largest peak of each quantity",
            _formatted(tail),
            "Replay a member from its seed and inputs to inspect a sizing-relevant case; t, h and Mach "
            "are the time, altitude and Mach number at that member's peak.",
            data=tail,
            csv="tail_members.csv",
        ),
    ]


def _histogram_blocks(peaks, disp, fig_dir) -> list:
    panels = [
        (
            _unit_label(q, "peak "),
            peaks[q],
            {
                lab: disp.loc[q, lab]
                for lab in ("P50", "P99", "P99.9")
                if lab in disp and math.isfinite(disp.loc[q, lab])
            },
        )
        for q in peaks
    ]
    path = plots.histogram_panels(panels, fig_dir / "histograms.png", "Distribution of member peaks")
    return [
        Figure(
            f"figures/{path.name}",
            "Histograms of the member peaks",
            "bar height = number of members in the bin; dashed lines mark P50, P99 and P99.9 "
            "(type 7). A long right tail means rare, severe cases.",
        )
    ]


def _convergence_blocks(peaks, conf, fig_dir) -> list:
    panels = []
    for q, v in peaks.items():
        c = st.convergence(v, probs=(0.99,), conf=conf)
        if len(c):
            panels.append((_unit_label(q, "peak "), c["n"], c["mean"], c["P99"], c["P99_lo"], c["P99_hi"], "P99"))
    if not panels:
        return []
    path = plots.convergence_panels(panels, fig_dir / "convergence.png", "Convergence with member count")
    return [
        Figure(
            f"figures/{path.name}",
            "Running mean and P99 of the peaks against member count",
            "members taken in sampling order; the statistic has converged where the line is flat. "
            "The band is the P99 confidence interval; its upper edge appears once the members "
            "allow a two-sided interval (n >= 368 at 95 %).",
        )
    ]


def _scatter_blocks(used, peaks, dispersed, fig_dir) -> list:
    params = [d for d in dispersed if d not in ("seed", "member")]
    if not params:
        return [Text("No dispersed parameter other than the turbulence seed: no scatter plots.")]
    idx = np.arange(len(used))
    if len(idx) > MAX_SCATTER:
        idx = np.sort(np.random.default_rng(0).choice(len(idx), MAX_SCATTER, replace=False))
    xs = {p: used[p].to_numpy(dtype=float)[idx] for p in params}
    ys = {_unit_label(q, "peak "): v[idx] for q, v in peaks.items()}
    path = plots.scatter_grid(xs, ys, fig_dir / "scatter.png", "Peaks against the dispersed parameters")
    sub = f" ({len(idx)} of {len(used)} members, a seeded random subsample)" if len(idx) < len(used) else ""
    return [
        Figure(
            f"figures/{path.name}",
            "Member peaks against each dispersed parameter" + sub,
            "one dot per member; a trend means the parameter drives that peak, a flat cloud "
            "means the spread comes from elsewhere (e.g. the turbulence realisation).",
        )
    ]


def _envelope_blocks(history, used, fig_dir) -> list:
    members = np.intersect1d(history["member"].unique(), used["member"]) if len(history) else np.array([])
    if len(members) == 0:
        return [Text("No time histories were recorded for the members used: no envelopes.")]
    panels = []
    for col, q in HISTORY_PANELS:
        env = st.history_envelope(history, col, members=members)
        env[["min", "max", "P5", "P25", "P50", "P75", "P95"]] *= st.display_value(q)[1]
        panels.append((_unit_label(q), env))
    path = plots.envelope_panels(panels, fig_dir / "envelopes.png", "Time-history envelopes")
    few = " With fewer than about 20 members the 5–95 % band is close to min/max." if len(members) < 20 else ""
    return [
        Figure(
            f"figures/{path.name}",
            f"Envelopes of the time histories ({len(members)} members with recorded histories)",
            "at each time: dotted = min/max over the members, light band = 5–95 %, "
            "dark band = 25–75 %, line = median (type 7), of the signed value; members that stopped drop out." + few,
        )
    ]


# --- global sensitivity (issue 15): Sobol indices / Morris screening of saltelli and morris ---
# --- designs, from taichi_launch.analysis.uq_report; nothing for the other designs ----------------------


def _uq_blocks(summary, out_dir, fig_dir) -> list:
    from taichi_launch.analysis import uq_report

    table, fig = uq_report.folder_sensitivity(out_dir, summary)
    if table is None:
        return []
    return global_sensitivity_blocks(table, fig, fig_dir)


def global_sensitivity_blocks(table: pd.DataFrame, fig, fig_dir) -> list:
    """Host-only. The report's global-sensitivity section from a uq_report table (sobol_table,
    saltelli_table or morris_table) and its figure (saved as ``fig_dir/sensitivity_indices.png``
    and closed). A polynomial-chaos surrogate's indices appear beside its degree and
    leave-one-out error; where that error is above uq.PCE_LOO_MAX a warning line above the table
    says so and why, its cells read "not usable" (greyed in HTML) and the figure leaves them out;
    a usable surrogate whose band misses the sampled interval is warned about too."""
    import matplotlib.pyplot as plt

    from taichi_launch.analysis import uq_report
    from taichi_launch.batch import uq

    path = Path(fig_dir) / "sensitivity_indices.png"
    with storage.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    sobol = "S1" in table
    alerts: list = []
    if sobol:
        text = (
            "Variance-based indices of each peak over the design's inputs (Saltelli design; first order "
            "S1, Saltelli 2010; total ST, Jansen 1999; 95 % percentile bootstrap intervals over the base "
            "samples). S1: the share of the peak's variance the input explains alone; ST: with all its "
            "interactions; ST >> S1 means interactions; indices near 0 within their interval: no influence."
        )
        checks = uq_report.pce_checks(table)
        if len(checks):
            text += (
                " Beside them, the indices of a polynomial-chaos surrogate fitted to all members "
                "(docs/uq.md): each with its worst-case band from the surrogate's leave-one-out error "
                f"E_LOO (the share of the variance it misses on members it was not fitted to); with E_LOO > "
                f"{uq.PCE_LOO_MAX:g} they are not usable. The sampled indices with their intervals are the estimates."
            )
            bad = checks[~checks["pce_usable"].astype(bool)]
            if len(bad):
                seed = (
                    " (the turbulence seed is an input of this design: a peak that depends on the "
                    "turbulence realisation is not a smooth function of the seed's coordinate, and no "
                    "polynomial follows it)"
                    if "seed" in set(table["input"])
                    else ""
                )
                alerts.append(
                    Alert(
                        "the surrogate's indices are NOT USABLE for "
                        + ", ".join(f"{r.quantity} (E_LOO {r.pce_loo:.2g})" for r in bad.itertuples())
                        + f": their leave-one-out error is above {uq.PCE_LOO_MAX:g}, so the surrogate misses "
                        f"more than {100 * uq.PCE_LOO_MAX:g} % of the peak's variance on members it was not "
                        f'fitted to{seed}. They are not estimates: the table shows "not usable" in their '
                        "place and the figure leaves them out; read the sampled S1 and ST with their intervals."
                    )
                )
            off = checks[checks["disagree"].map(len) > 0]
            if len(off):
                alerts.append(
                    Alert(
                        "the surrogate's band and the sampled 95 % interval do not overlap for "
                        + "; ".join(f"{r.quantity}: {', '.join(r.disagree)}" for r in off.itertuples())
                        + ". One of the two is wrong there (too few base samples, or a surrogate that fits "
                        "the members but not the function); neither is to be trusted without more members."
                    )
                )
        shown, muted, grey = uq_report.display_table(table)
    else:
        text = (
            "Morris screening of each peak: mu* (mean |elementary effect|, per unit of the input's "
            "quantile scale) ranks the inputs; sigma large against mu* means non-linearity or interactions."
        )
        shown, muted, grey = _formatted(table), None, ()
    how = "one panel per peak quantity, one group of bars per input"
    if sobol:
        how += "; whiskers: the bootstrap intervals"
        if "pce_loo" in table:
            how += (
                "; black diamonds: a usable surrogate's indices with their leave-one-out bands (a panel "
                "whose surrogate is not usable says so and draws none)"
            )
        how += "; the axis covers every whisker end."
    else:
        how += "; whiskers: bootstrap interval of mu*."
    return [
        Heading("Global sensitivity (Sobol indices)" if sobol else "Global sensitivity (Morris screening)"),
        Text(text),
        *alerts,
        Table(
            "Sobol indices per peak quantity" if sobol else "Morris screening per peak quantity",
            shown,
            data=table,
            csv="sensitivity_indices.csv",
            muted=muted,
            muted_columns=grey,
        ),
        Figure(
            f"figures/{path.name}",
            "Sobol indices of the peaks" if sobol else "Morris screening of the peaks",
            how,
        ),
    ]


def build_report(
    summary: pd.DataFrame,
    history: pd.DataFrame,
    info: dict,
    out_dir,
    statuses=None,
    conf: float | None = None,
    levels=None,
    envelopes: pd.DataFrame | None = None,
    figure_workers: int = 0,
) -> tuple[Path, Path]:
    """Host-only. Write ``out_dir/report.html`` and ``out_dir/report.md`` (same content).

    summary/history: the results tables (results.summary_frame / history_frame layouts);
    info: campaign description (module docstring; ``flight_kind``, system.flight_kind of the
    campaign's System, "unguided" adds the flight products of :func:`_unguided_blocks`, with
    ``static_margin`` a stability.static_margin_history frame or None); statuses: member
    statuses used for statistics (default: statistics.UNGUIDED_STATUSES for an unguided flight,
    whose members end at ground impact, else statistics.DEFAULT_STATUSES);
    conf: confidence level of the percentile intervals and upper bounds, levels: percentile
    levels in percent; both default to the [statistics] section of ``out_dir/campaign.toml``,
    else 0.95 and statistics.DEFAULT_LEVELS. A provenance table is read from
    ``out_dir/manifest.json`` and ``campaign.toml`` (:func:`read_provenance`). envelopes: the binned
    envelopes (results.envelope_frame layout) of a Monte Carlo campaign, shown over all members
    used. Figures go to ``out_dir/figures/*.png``, full-precision tables to ``out_dir/tables/*.csv``;
    figure_workers > 0 draws the figures in that many worker processes while the statistics are
    computed here (plots.parallel; the same PNG bytes). Returns (html_path, md_path).
    """
    kind = _info_get(info, "kind")
    if kind not in KINDS:
        raise ValueError(f"info['kind'] = {kind!r}; expected one of {KINDS}")
    out_dir = Path(out_dir)
    fig_dir, tab_dir = out_dir / "figures", out_dir / "tables"
    fig_dir.mkdir(parents=True, exist_ok=True)
    tab_dir.mkdir(parents=True, exist_ok=True)
    dispersed = dispersed_parameters(summary, info)
    flight = _info_get(info, "flight_kind", default="ascent")
    if statuses is None:
        statuses = st.statuses_for(flight)
    statuses = tuple(statuses)
    prov = read_provenance(out_dir)
    cfg_stats = prov.get("statistics", {})
    if levels is None:
        levels = cfg_stats.get("levels", st.DEFAULT_LEVELS)
    if conf is None:
        conf = float(cfg_stats.get("confidence", 0.95))
    probs = tuple(float(v) / 100.0 for v in levels)
    log.debug(
        "report of %s: kind %s, flight %s, %d members, %d history rows, envelopes %s, dispersed %s, levels %s, "
        "confidence %g",
        out_dir, kind, flight, len(summary), len(history), "yes" if envelopes is not None else "no",
        ", ".join(dispersed) or "none", list(levels), conf,
    )  # fmt: skip
    t_start = time.perf_counter()
    with plots.parallel(figure_workers):
        blocks = _header_blocks(summary, info, kind, dispersed, statuses, prov.get("window"))
        definition = prov.get("definition") if prov else None
        blocks[1:1] = _provenance_block(prov)
        blocks += _definition_blocks(definition) if prov else []
        blocks += _insertion_blocks(summary[st.member_filter(summary, statuses)[0]], fig_dir)
        if kind == "sensitivity":
            blocks += _sensitivity_blocks(summary, history, dispersed, fig_dir)
        else:
            if flight == "unguided":  # issue 26: apogee, impact, rail exit, static margin first
                blocks += _unguided_blocks(summary, statuses, conf, fig_dir, info.get("static_margin"))
            blocks += _mc_blocks(summary, history, dispersed, statuses, conf, fig_dir, probs, envelopes)
            blocks += _uq_blocks(summary, out_dir, fig_dir)  # issue 15: saltelli / morris designs only
        blocks += _definition_appendix(definition)
    n_tab = sum(isinstance(b, Table) for b in blocks)
    log.debug(
        "report: %d blocks (%d tables) with their figures in %.2f s", len(blocks), n_tab, time.perf_counter() - t_start
    )
    for b in blocks:
        if isinstance(b, Table) and b.csv and b.data is not None:
            with storage.atomic_path(tab_dir / b.csv) as tmp:
                b.data.to_csv(tmp, index=False)
    if definition:
        import json

        storage.atomic_write_text(tab_dir / DEFINITION_FILE, json.dumps(definition, indent=2) + "\n")
    md_path, html_path = out_dir / "report.md", out_dir / "report.html"
    storage.atomic_write_text(md_path, render_markdown(blocks))
    title = str(_info_get(info, "name", "campaign", default="campaign report"))
    storage.atomic_write_text(html_path, render_html(blocks, title))
    log.debug("report: written %s, %s and the tables' CSV in %s (%.2f s in all)", html_path, md_path.name, tab_dir,
              time.perf_counter() - t_start)  # fmt: skip
    return html_path, md_path


# --- one-file report (taichi-launch report OUT --single-file) ---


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
