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

The report's jobs live in modules of their own (issue 30), whose names this module re-exports:
:mod:`taichi_launch.analysis.report_render` (the blocks and their Markdown and HTML, value
formatting, the one-file HTML), :mod:`taichi_launch.analysis.report_flight` (flags, orbit
insertion, window edges, unguided flights), :mod:`taichi_launch.analysis.report_loads`
(running loads, binned envelopes, stage peaks); here: the inputs, provenance and campaign
definition, the header, the sensitivity, Monte Carlo and global-sensitivity sections and
:func:`build_report`.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

from taichi_launch.analysis import plots
from taichi_launch.analysis import statistics as st
from taichi_launch.analysis.report_flight import (  # noqa: F401 (re-exported: the module's names before the split)
    ELLIPSE_SIGMAS,
    FLAG_MEANINGS,
    FLIGHT_TABLE,
    INSERTION_DISPLAY,
    INSERTION_LISTED,
    TARGET_ERRORS,
    _flag_blocks,
    _insertion_blocks,
    _unguided_blocks,
    _window_edge_blocks,
    flag_table,
    insertion_statistics,
    target_error_statistics,
    value_span,
    window_edge_counts,
)
from taichi_launch.analysis.report_loads import (  # noqa: F401 (re-exported: the module's names before the split)
    ENVELOPE_FIGURES,
    RUNNING_LOAD_LEVELS,
    RUNNING_LOAD_UNITS,
    _binned_envelope_blocks,
    _stage_blocks,
    envelope_band_tables,
    running_load_blocks,
    running_load_envelope_table,
    running_load_table,
    stage_peak_table,
)
from taichi_launch.analysis.report_render import (  # noqa: F401 (re-exported: the module's names before the split)
    LABELS,
    Alert,
    Code,
    Figure,
    Heading,
    Table,
    Text,
    _fmt,
    _formatted,
    _member_order,
    _unit_label,
    format_value,
    render_html,
    render_markdown,
    single_file_html,
)
from taichi_launch.batch import storage
from taichi_launch.core.setup import MEMBER_SCALARS
from taichi_launch.core.system import CATEGORICAL_CONSTANTS
from taichi_launch.results import QUANTITIES, STATUS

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
MAX_SCATTER = 2000
TAIL_MEMBERS = 5
#: Peaks shown wherever peaks are shown: every declared quantity (system.QUANTITY_DECL: the
#: chapter-6 four, F_z, alpha_tot, q * alpha_tot, the normal force, moments and load factors).
REPORT_QUANTITIES = QUANTITIES


def _quantities(summary) -> tuple:
    return tuple(q for q in REPORT_QUANTITIES if f"{q}_max" in summary.columns)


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
    drawn = any(np.isfinite(v).any() for v in peaks.values())  # else nothing to draw: no figure
    if drawn:
        blocks += _boxplot_blocks(peaks, fig_dir)
    else:
        blocks.append(Text(NO_PEAKS if len(used) else NO_MEMBERS))
    blocks += _category_blocks(used, peaks, categories, fig_dir, drawn)
    blocks += _stat_tables(disp, conf, used)
    blocks += _clock_blocks(used)
    blocks += _stage_blocks(used, qs)
    blocks += _upper_bound_blocks(summary, qs, probs, conf, statuses)
    blocks += _driver_blocks(summary, dispersed, qs, conf, statuses, fig_dir)
    blocks += _tail_blocks(summary, dispersed + [f"{c}_name" for c in categories], statuses)
    if drawn:
        blocks += _histogram_blocks(peaks, disp, fig_dir)
    blocks += _convergence_blocks(peaks, conf, fig_dir)
    if drawn:
        blocks += _scatter_blocks(used, peaks, dispersed, fig_dir)
    blocks += _binned_envelope_blocks(envelopes, used, max(probs), fig_dir)
    blocks += running_load_blocks(used, conf, fig_dir)
    blocks += _envelope_blocks(history, used, fig_dir)
    return blocks


#: What the Monte Carlo section says instead of its box plots, histograms and scatter plots when no member used
#: has a finite peak of any quantity (the analysis window never opened for them).
NO_PEAKS = (
    "No box plots, histograms or scatter plots: no member used has a finite peak of any quantity "
    "(the analysis window never opened for them; its rule is stated in the header above and in "
    "the campaign definition)."
)
#: ... and when no member is used for the statistics at all (every one excluded by its status).
NO_MEMBERS = (
    "No box plots, histograms or scatter plots: no member is used for the statistics (every member's "
    "status excludes it; see the member status table)."
)


def remove_stale_figures(fig_dir: Path, drawn: set[str]) -> None:
    """Delete the PNG files of fig_dir whose names are not in ``drawn`` (an earlier report's
    figures that this one does not draw, e.g. box plots of peaks that no member has now), so that
    figures/ holds what the report shows."""
    for stale in sorted(p for p in Path(fig_dir).glob("*.png") if p.name not in drawn):
        stale.unlink()
        log.debug("report: removed %s (an earlier report's figure, not drawn this time)", stale)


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


def _category_blocks(used, peaks, categories, fig_dir, drawn: bool = True) -> list:
    """Per value of each categorical input (a wind profile: its ``<c>_name`` label where the
    summary has one): member counts and peak medians / maxima, and boxplots of the peaks by
    category (not where no member has a peak: ``drawn`` False). ``peaks``: {quantity: (N,)
    display values of the members ``used``}."""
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
        blocks.append(
            Table(
                f"Peaks by {label} (a categorical input: grouped, not correlated)",
                _formatted(tab),
                "members: how many of the members used flew it; median and max of each peak over them.",
                data=tab,
                csv=f"peaks_by_{stem}.csv",
            )
        )
        if not drawn:
            continue
        qs = [q for q in ("q_dyn", "alpha_tot", "q_alpha_tot", "f_y") if q in peaks]
        path = plots.boxplot_panels(
            [(_unit_label(q, "peak "), {k: peaks[q][keys == k] for k in order}) for q in qs],
            fig_dir / f"box_by_{stem}.png",
            f"Peaks by {label}",
        )
        blocks.append(
            Figure(
                f"figures/{path.name}",
                f"Dispersion of the peaks for each {label}",
                "one box per category over the members that flew it (box = IQR, line = median, whiskers = 1.5 IQR).",
            )
        )
    return blocks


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
    remove_stale_figures(fig_dir, {Path(b.src).name for b in blocks if isinstance(b, Figure)})
    log.debug("report: written %s, %s and the tables' CSV in %s (%.2f s in all)", html_path, md_path.name, tab_dir,
              time.perf_counter() - t_start)  # fmt: skip
    return html_path, md_path
