"""The report's structural-load sections: running loads along the body (station peaks, their
upper bounds and envelopes), the binned envelopes over time, altitude and Mach, and the peaks
per stage.

Split out of :mod:`taichi_launch.analysis.report` (issue 30), which re-exports every name.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from taichi_launch.analysis import plots
from taichi_launch.analysis import statistics as st
from taichi_launch.analysis.report_render import LABELS, Alert, Figure, Heading, Table, Text, _formatted, _unit_label
from taichi_launch.results import QUANTITIES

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


#: The binned envelopes' line where the folder has them but no member reached a bin (each bin
#: fills only with steps inside the analysis window).
NO_BINS = (
    "No binned envelopes: no member reached a bin (a bin fills with the steps inside the analysis "
    "window that fall in its range: the window never opened, or every such step was outside the "
    "ranges of the bins, [envelopes])."
)


def _binned_envelope_blocks(envelopes, used, p: float, fig_dir) -> list:
    if envelopes is None:
        return [Text("No binned envelopes were saved in this folder (made by an older version): none shown.")]
    if len(envelopes) == 0:
        return [Text(NO_BINS)]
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
