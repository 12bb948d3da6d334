"""Write docs/columns.md: every output column (history, summary, end state, envelopes) with its
unit and frame, generated from the declarations in taichi_launch/core/system.py (HISTORY,
HISTORY_GEODETIC, HISTORY_DERIVED, QUANTITY_DECL, FINAL, STATE_VARS, FLAG_COUNTERS,
FLIGHT, the event and stage-load patterns) and the descriptions of taichi_launch/analysis/export.py.

    python scripts/make_column_docs.py            # writes docs/columns.md
    python scripts/make_column_docs.py --check    # exit 1 when docs/columns.md is not current

tests/test_docs_site.py fails when the page and the declarations differ.
"""

from __future__ import annotations

import sys
from pathlib import Path

from taichi_launch.analysis import export
from taichi_launch.core import finalize as F
from taichi_launch.core import system as S
from taichi_launch.core.setup import INITIAL_DISPERSIBLE, MEMBER_SCALARS
from taichi_launch.results import ENVELOPE_KEYS

PAGE = Path(__file__).resolve().parents[1] / "docs" / "columns.md"


def _table(head: tuple[str, ...], rows) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    out += ["| " + " | ".join(str(x).replace("|", "\\|") for x in row) + " |" for row in rows]
    return out + [""]


def _columns(cols) -> list[str]:
    return _table(("column", "unit", "frame", "meaning"), ((f"`{c.name}`", c.unit, c.frame, c.doc) for c in cols))


def _described(names) -> list[str]:
    rows = [(f"`{n}`", *export.SUMMARY_UNITS[n]) for n in names]
    return _table(("column", "unit", "meaning"), rows)


def _running_load_rows() -> list[tuple[str, str, str]]:
    """The running-load summary columns (results.running_load_columns) by kind, with units."""
    from taichi_launch.reference.loads import SECTION_COMPONENTS

    rows = [("x", "the station's body x")]
    for q, what in (("M", "bending moment |(M_y, M_z)|"), ("V", "shear |(V_y, V_z)|")):
        rows += [
            (f"{q}_max", f"the member's peak resultant {what}"),
            (f"{q}_t_max", f"time of the peak {q}"),
            (f"{q}_h_max", f"altitude at the peak {q}"),
            (f"{q}_mach_max", f"Mach number at the peak {q}"),
        ]
    for c in SECTION_COMPONENTS:
        rows += [(f"{c}_env_max", f"signed max of {c}"), (f"{c}_env_min", f"signed min of {c}")]
    rows += [("M_allow", "allowable bending moment (vehicle file)"), ("V_allow", "allowable shear (vehicle file)")]
    return [(f"`lds_{k}_s<k>`", F.running_load_unit(f"lds_{k}_s00") or "-", what) for k, what in rows]


def page() -> str:
    """The whole of docs/columns.md."""
    q_rows = [(f"`{q.name}`", q.unit, q.frame, f"`{q.source}`" + ("" if q.component is None else f"[{q.component}]"))
              for q in S.QUANTITY_DECL]  # fmt: skip
    suffix_rows = [
        (f"`<q>{sfx}`", "unit of q" if unit is None else unit, what)
        for (sfx, unit), what in zip(
            F.STAGE_LOAD_SUFFIXES,
            (
                "max |q| over the analysis window",
                "time of the peak",
                "altitude at the peak",
                "Mach number at the peak",
                "RMS of q over the window",
            ),
        )  # fmt: skip
    ]
    suffix_rows.append(("`<q>_on_edge`", "-", "the peak is on the window's first or last accumulated step"))
    suffix_rows.append(("`n_steps`", "-", "the steps accumulated in the peaks and RMS"))
    ends = [v for v in S.STATE_VARS if v.summary]
    events = ("stage_end phase_end t_ignition_<k> t_burnout_<k> t_separation_<k> t_jettison_<body> t_impact_<k> "
              "lat_impact_<k> lon_impact_<k> downrange_impact_<k> mass_tracked_<k>").split()  # fmt: skip
    lines = [
        "# Output columns",
        "",
        "Every column of a run's results, GENERATED from the declarations in `taichi_launch/core/system.py`",
        "by `scripts/make_column_docs.py` (`tests/test_docs_site.py` fails when this page and the",
        "declarations differ). Units are SI, angles in radians (degrees only in option names ending",
        "`_deg`). Frames: ECI is the ECEF frame rotated back by the Earth rotation angle `theta_era` (a",
        "frame of the date like CIRS, not J2000); NED is the local north-east-down frame of the altitude",
        "model (spherical or WGS-84); body: x towards the nose, the pitch plane x-z;",
        "air-relative values use the velocity relative to the wind and gusts.",
        "",
        "## History",
        "",
        "`Results.history` (and `history.csv` / `history.parquet` of a campaign): one row per member",
        "and recorded sample (every `outputs.decimation` steps), with `member` first.",
        "",
        "### Recorded by both backends (`system.HISTORY`)",
        "",
        *_columns(S.HISTORY),
        "### Geodetic position (`system.HISTORY_GEODETIC`)",
        "",
        *_columns(S.HISTORY_GEODETIC),
        "### Derived on the host after the run (`system.HISTORY_DERIVED`)",
        "",
        *_columns(S.HISTORY_DERIVED),
        "## Summary",
        "",
        "`Results.summary` (and `summary.csv` / `summary.parquet`): one row per member.",
        "",
        "### Member inputs",
        "",
        *_described(["member", "seed", "status", *MEMBER_SCALARS, *INITIAL_DISPERSIBLE, "wind.profile"]),
        "### Peaks and RMS of the §6.2 quantities (`system.QUANTITY_DECL`)",
        "",
        "For each quantity q below, the summary has the columns of the second table (over the",
        "steps of the analysis window, `[window]`); a staged vehicle also has each of them per stage,",
        "`<q><suffix>_stage<k>` (k = 1..S, over the steps flown with stage k).",
        "",
        *_table(("quantity q", "unit", "frame", "source (output record field)"), q_rows),
        *_table(("column", "unit", "meaning"), suffix_rows),
        "### Flags (`system.FLAG_COUNTERS`)",
        "",
        *_described(
            [*S.FLAG_COUNTERS]
            + [f"{k[2:]}{s}" for k in S.FLAG_COUNTERS for s in ("_t_first", "_h_first", "_mach_first")]
        ),
        "### End state (`system.FINAL`)",
        "",
        *_columns(S.FINAL),
        *(["### End values of the state (`system.STATE_VARS`, `summary=True`)", ""] if ends else []),
        *(_table(("column", "unit", "meaning"), ((f"`{v.name}_end`", v.unit, v.doc) for v in ends)) if ends else []),
        "### Flight products (`system.FLIGHT`)",
        "",
        *_columns(F.FLIGHT),
        "### Stages and events (a staged vehicle; `system.event_unit`)",
        "",
        *_table(
            ("column", "unit"), ((f"`{e}`", F.event_unit(e.replace("<k>", "1").replace("<body>", "b"))) for e in events)
        ),  # fmt: skip
        "### Running loads (a vehicle file with `[stations]`; `system.running_load_unit`)",
        "",
        "Per station j = 0..S (`_s<k>`: two digits, j from the base; body x, section loads of the",
        "part forward of the station: N > 0 tension; docs/models/loads.md).",
        "",
        *_table(("column", "unit", "meaning"), _running_load_rows()),
        "### Insertion and orbit (an orbital ascent)",
        "",
        *_described(export._INSERTION),
        "### Envelope counts",
        "",
        *_described([f"n_outside_{axis}" for axis, _, _ in S.ENVELOPE_AXES]),
        "## Envelopes",
        "",
        "`Results.envelopes`: one row per member, axis and bin reached in the window (`[envelopes]`).",
        "",
        *_table(
            ("column", "unit", "meaning"),
            [(f"`{k}`", *export.SUMMARY_UNITS[k]) for k in ENVELOPE_KEYS if k != "member"]
            + [("`<q>_max`, `<q>_min`", "unit of q", "signed max and min of quantity q in the bin")],
        ),
    ]
    return "\n".join(lines).rstrip("\n") + "\n"


if __name__ == "__main__":
    text = page()
    if "--check" in sys.argv[1:]:
        sys.exit(0 if PAGE.read_text() == text else 1)
    PAGE.write_text(text)
