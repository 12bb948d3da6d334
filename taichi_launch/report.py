"""Host-only campaign report (thesis ch. 6, §7.5): HTML + Markdown from saved campaign results.

    >>> from taichi_launch import report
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
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from taichi_launch import plots, storage
from taichi_launch import statistics as st
from taichi_launch.results import FLAG_COUNTERS, QUANTITIES, STATUS
from taichi_launch.setup import MEMBER_SCALARS
from taichi_launch.system import CATEGORICAL_CONSTANTS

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
#: Printed names of the quantities.
LABELS = {
    "alpha": "alpha",
    "beta": "beta",
    "q_dyn": "q_dyn",
    "f_y": "F_y",
    "f_z": "F_z",
    "alpha_tot": "alpha_tot",
    "q_alpha_tot": "q alpha_tot",
}
MAX_SCATTER = 2000
TAIL_MEMBERS = 5
#: Peaks shown wherever peaks are shown: the chapter-6 four and q * alpha_tot (when present).
REPORT_QUANTITIES = (*st.PEAK_QUANTITIES, "q_alpha_tot")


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
        out += [
            "<tr>" + "".join(f"<td>{_e(str(v))}</td>" for v in row) + "</tr>"
            for row in self.frame.itertuples(index=False)
        ]
        out.append("</tbody></table>")
        if self.note:
            out.append(f'<p class="note">{_e(self.note)}</p>')
        if self.csv:
            link = _e(f"tables/{self.csv}")
            out.append(f'<p class="note">Full precision: <a href="{link}">{link}</a></p>')
        return "\n".join(out)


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
figure{margin:1em 0 2em 0}img{max-width:100%}figcaption{font-size:0.9em}.note{font-size:0.85em;color:#555}"""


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
    vehicle, wind file, turbulence model, duration [s], dt [s], campaign seed, turbulence seed,
    members, fingerprint, version, git commit, command, created, and ``statistics`` (the
    [statistics] section: levels, confidence) when the campaign file has it.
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
    prov = {
        "description": c.get("description", "n/a"),
        "vehicle": cfg.get("vehicle", {}).get("file", "n/a"),
        "wind file": cfg.get("environment", {}).get("wind_file", "n/a"),
        "turbulence model": cfg.get("turbulence", {}).get("model", "n/a"),
        "duration [s]": sim.get("duration_s", "n/a"),
        "dt [s]": sim.get("dt_s", "n/a"),
        "campaign seed": c.get("seed", "n/a"),
        "turbulence seed": cfg.get("turbulence", {}).get("seed", "n/a"),
        "members": ident.get("n_members", c.get("members", "n/a")),
        "fingerprint": ident.get("fingerprint", "n/a"),
        "version": ver.get("taichi_launch", "n/a"),
        "git commit": man.get("git_commit", "n/a"),
        "command": " ".join(man["command"]) if isinstance(man.get("command"), list) else man.get("command", "n/a"),
        "created": man.get("created", "n/a"),
    }
    if "statistics" in cfg:
        prov["statistics"] = cfg["statistics"]
    return prov


def _provenance_block(prov) -> list:
    if not prov:
        return [Text("Provenance: no manifest.json or campaign.toml in the report folder.")]
    rows = [(k, str(v)) for k, v in prov.items() if k != "statistics"]
    return [
        Table(
            "Provenance (manifest.json and campaign.toml of this folder)", pd.DataFrame(rows, columns=["item", "value"])
        )
    ]


# --- header ---


def _header_blocks(summary, info, kind, dispersed, statuses) -> list:
    name = str(_info_get(info, "name", "campaign", default="(unnamed campaign)"))
    wall = _info_get(info, "wall_s", "wall_time_s", "wall_time")
    rows = [
        ("campaign", name),
        ("kind", kind),
        ("members (summary rows)", len(summary)),
        ("members (info)", _info_get(info, "n_members", default="n/a")),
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
    blocks += _window_edge_blocks(summary[mask])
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


#: What each flag counter counts: the model that clamps, what it holds, where its limit is set.
FLAG_MEANINGS = {
    "n_atm_clamp": "atmosphere table: the altitude outside [0, the table's top] (the first flagged altitude is "
    "that top); density and speed of sound held at the end row's values, so drag, q_dyn and Mach above "
    "it use the top's air ([environment] atmosphere_file, or the US76 table)",
    "n_wind_clamp": "mean-wind profile: the altitude outside the profile's rows; the end row's wind held "
    "([environment] wind_file)",
    "n_aero_clamp": "aero table: Mach or an angle outside the table's grid; the edge values held "
    "(the vehicle's aero_table)",
    "n_tvc_saturated": "TVC: the gimbal command at its angle or rate limit (the vehicle's [tvc])",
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
    rows = []
    for col, label, unit, f in INSERTION_DISPLAY:
        if col not in used:
            continue
        x = used[col].to_numpy(dtype=float) * f
        x = x[np.isfinite(x)]
        rows.append(
            {
                "quantity": label,
                "unit": unit,
                "n": int(x.size),
                "mean": float(x.mean()) if x.size else math.nan,
                "std (ddof=1)": float(x.std(ddof=1)) if x.size > 1 else math.nan,
                "min": float(x.min()) if x.size else math.nan,
                "P50": float(np.median(x)) if x.size else math.nan,
                "max": float(x.max()) if x.size else math.nan,
            }
        )
    return pd.DataFrame(rows)


def _insertion_blocks(used: pd.DataFrame, fig_dir) -> list:
    """The insertion state and osculating orbit of an orbital ascent (system.insertion_columns);
    nothing for another kind of flight (no ``orbit_*`` columns)."""
    if "orbit_perigee_altitude" not in used or len(used) == 0:
        return []
    from taichi_launch.system import ORBIT_PERIGEE_MIN_M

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
    blocks.append(
        Table(
            "Peaks per case (one row per case: the varied parameters and every peak)",
            _formatted(peaks),
            "A deterministic sensitivity study: each row is one case, not a "
            "statistic over members; max |x| over the run.",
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
    blocks += _stat_tables(disp, conf)
    blocks += _stage_blocks(used, qs)
    blocks += _upper_bound_blocks(summary, qs, probs, conf, statuses)
    blocks += _driver_blocks(summary, dispersed, qs, conf, statuses, fig_dir)
    blocks += _tail_blocks(summary, dispersed + [f"{c}_name" for c in categories], statuses)
    blocks += _histogram_blocks(peaks, disp, fig_dir)
    blocks += _convergence_blocks(peaks, conf, fig_dir)
    blocks += _scatter_blocks(used, peaks, dispersed, fig_dir)
    blocks += _binned_envelope_blocks(envelopes, used, max(probs), fig_dir)
    blocks += _envelope_blocks(history, used, fig_dir)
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
            (_unit_label("q_dyn", "peak "), {"q_dyn max": peaks["q_dyn"]}),
            (_unit_label("f_y", "peak "), {"F_y max": peaks["f_y"]}),
            *(
                [(_unit_label("q_alpha_tot", "peak "), {"q alpha_tot max": peaks["q_alpha_tot"]})]
                if "q_alpha_tot" in peaks
                else []
            ),
        ],
        fig_dir / "box_loads.png",
        "Peak aerodynamic loads",
    )
    return [
        Figure(
            f"figures/{a.name}",
            "Dispersion of peak aerodynamic angles (as Figs. 6.1/6.3)",
            "one value per member, max |alpha| and max |beta| over the run. " + read,
        ),
        Figure(
            f"figures/{b.name}",
            "Dispersion of peak aerodynamic loads (as Figs. 6.2/6.4)",
            "one value per member, max q_dyn and max |F_y| over the run. " + read,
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


def _stat_tables(disp, conf) -> list:
    name = [_unit_label(q, "peak ") for q in disp.index]
    basic = pd.DataFrame(
        {
            "quantity": name,
            "n": disp["n"].astype(int),
            "mean": disp["mean"],
            "std (ddof=1)": disp["std"],
            "min": disp["min"],
            "max": disp["max"],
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
            "n: members used; std: sample standard deviation (ddof = 1).",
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
# --- designs, from taichi_launch.uq_report; nothing for the other designs ----------------------


def _uq_blocks(summary, out_dir, fig_dir) -> list:
    from taichi_launch import uq_report

    table, fig = uq_report.folder_sensitivity(out_dir, summary)
    if table is None:
        return []
    import matplotlib.pyplot as plt

    path = fig_dir / "sensitivity_indices.png"
    with storage.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    sobol = "S1" in table
    if sobol:
        text = (
            "Variance-based indices of each peak over the design's inputs (Saltelli design; first order "
            "S1, Saltelli 2010; total ST, Jansen 1999; 95 % percentile bootstrap intervals over the base "
            "samples). S1: the share of the peak's variance the input explains alone; ST: with all its "
            "interactions; ST >> S1 means interactions; indices near 0 within their interval: no influence."
        )
    else:
        text = (
            "Morris screening of each peak: mu* (mean |elementary effect|, per unit of the input's "
            "quantile scale) ranks the inputs; sigma large against mu* means non-linearity or interactions."
        )
    return [
        Heading("Global sensitivity (Sobol indices)" if sobol else "Global sensitivity (Morris screening)"),
        Text(text),
        Table(
            "Sobol indices per peak quantity" if sobol else "Morris screening per peak quantity",
            _formatted(table),
            data=table,
            csv="sensitivity_indices.csv",
        ),
        Figure(
            f"figures/{path.name}",
            "Sobol indices of the peaks" if sobol else "Morris screening of the peaks",
            "one panel per peak quantity, one group of bars per input"
            + ("; whiskers: the bootstrap intervals." if sobol else "; whiskers: bootstrap interval of mu*."),
        ),
    ]


def build_report(
    summary: pd.DataFrame,
    history: pd.DataFrame,
    info: dict,
    out_dir,
    statuses=st.DEFAULT_STATUSES,
    conf: float | None = None,
    levels=None,
    envelopes: pd.DataFrame | None = None,
    figure_workers: int = 0,
) -> tuple[Path, Path]:
    """Host-only. Write ``out_dir/report.html`` and ``out_dir/report.md`` (same content).

    summary/history: the results tables (results.summary_frame / history_frame layouts);
    info: campaign description (module docstring); statuses: member statuses used for statistics;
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
    statuses = tuple(statuses)
    prov = read_provenance(out_dir)
    cfg_stats = prov.get("statistics", {})
    if levels is None:
        levels = cfg_stats.get("levels", st.DEFAULT_LEVELS)
    if conf is None:
        conf = float(cfg_stats.get("confidence", 0.95))
    probs = tuple(float(v) / 100.0 for v in levels)
    with plots.parallel(figure_workers):
        blocks = _header_blocks(summary, info, kind, dispersed, statuses)
        blocks[1:1] = _provenance_block(prov)
        blocks += _insertion_blocks(summary[st.member_filter(summary, statuses)[0]], fig_dir)
        if kind == "sensitivity":
            blocks += _sensitivity_blocks(summary, history, dispersed, fig_dir)
        else:
            blocks += _mc_blocks(summary, history, dispersed, statuses, conf, fig_dir, probs, envelopes)
            blocks += _uq_blocks(summary, out_dir, fig_dir)  # issue 15: saltelli / morris designs only
    for b in blocks:
        if isinstance(b, Table) and b.csv and b.data is not None:
            with storage.atomic_path(tab_dir / b.csv) as tmp:
                b.data.to_csv(tmp, index=False)
    md_path, html_path = out_dir / "report.md", out_dir / "report.html"
    storage.atomic_write_text(md_path, render_markdown(blocks))
    title = str(_info_get(info, "name", "campaign", default="campaign report"))
    storage.atomic_write_text(html_path, render_html(blocks, title))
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
