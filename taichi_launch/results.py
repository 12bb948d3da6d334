"""Backend-neutral result layouts and the assembly of result tables.

Both backends fill the same raw arrays (accumulators, final state, decimated histories in the
flat layout HISTORY_COLUMNS) and hand them to :func:`assemble`, so nothing downstream knows
which backend ran.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from taichi_launch.core import system as S
from taichi_launch.core.finalize import RawResults
from taichi_launch.core.system import (
    BURNOUT,
    DIVERGED,
    FINAL_COLUMNS,
    FINAL_UNITS,
    FLAG_COUNTERS,
    IMPACT,
    QUANTITIES,
    QUANTITY_UNITS,
    RUNNING,
    STATUS,
)
from taichi_launch.reference import frames

__all__ = [
    "QUANTITIES",
    "QUANTITY_UNITS",
    "STATUS",
    "RUNNING",
    "BURNOUT",
    "IMPACT",
    "DIVERGED",
    "FLAG_COUNTERS",
    "FINAL_COLUMNS",
    "FINAL_UNITS",
    "RawResults",
    "Results",
    "summary_frame",
    "stage_load_columns",
    "running_load_columns",
    "station_columns",
    "history_frame",
    "assemble",
]


def __getattr__(name):
    # HISTORY_COLUMNS / HISTORY_INDEX follow the (extensible) declaration in taichi_launch.core.system
    if name in ("HISTORY_COLUMNS", "HISTORY_INDEX", "HISTORY_UNITS"):
        return getattr(S, name)
    raise AttributeError(name)


@dataclass
class Results:
    """Results of a run (:func:`assemble`; every column with its unit and frame: docs/columns.md).

    Attributes
    ----------
    summary : pandas.DataFrame
        One row per member (N rows): the member's inputs, status, the peaks and RMS of every
        §6.2 quantity over the analysis window, flags, the end state and the flight products.
    history : pandas.DataFrame
        Long format, one row per recorded member and sample (every ``decimation`` steps from
        t = 0, none after a member stopped), sorted by member then time: ``member``, the
        recorded columns (ECI state, air data, loads), the geodetic position and the derived
        NED velocity, Euler angles, body rates, density and speed of sound. Plot one line per
        member: ``for m, h in res.history.groupby("member"): ax.plot(h["t"], h["q_dyn"])``.
    raw : RawResults
        The backends' arrays the tables are made from.
    envelopes : pandas.DataFrame or None
        The binned envelopes (one row per member, axis and bin reached), None without bins.
    """

    summary: pd.DataFrame
    history: pd.DataFrame
    raw: RawResults
    envelopes: pd.DataFrame | None = None


def summary_frame(raw: RawResults, members) -> pd.DataFrame:
    """One row per member: inputs, status, flags, and for each quantity max|x|, its t/h/Mach, RMS.

    Members with no accumulated step and diverged members have NaN peaks (and peak times,
    heights, Mach numbers, RMS); ``t_end`` is the time of a stopped member's last step (for a
    diverged one, the step whose new state was not finite; for an impact, ground contact)."""
    cols: dict[str, np.ndarray] = {"member": np.asarray(members.index, dtype=np.int64)}
    for name, arr in members.to_dict().items():
        cols[name] = arr
    for name, arr in getattr(raw, "labels", {}).items():  # categorical inputs (a wind profile's index, name)
        cols[name] = arr
    cols["status"] = np.asarray(STATUS, dtype=object)[raw.status]
    for j, q in enumerate(QUANTITIES):
        cols[f"{q}_max"] = raw.peak[:, j]
        cols[f"{q}_t_max"] = raw.t_peak[:, j]
        cols[f"{q}_h_max"] = raw.h_peak[:, j]
        cols[f"{q}_mach_max"] = raw.mach_peak[:, j]
        with np.errstate(invalid="ignore", divide="ignore"):
            cols[f"{q}_rms"] = np.sqrt(raw.sumsq[:, j] / raw.count)
    cols["n_steps"] = raw.count
    for j, name in enumerate(FLAG_COUNTERS):
        cols[name] = raw.flags[:, j]
    for name, arr in getattr(raw, "flag_first", {}).items():  # where each flag first acted
        cols[name] = np.asarray(arr)
    for j, name in enumerate(FINAL_COLUMNS):
        cols[name] = raw.final[:, j]
    # a peak on the first or last accumulated step of the analysis window: flagged per quantity
    first = raw.final[:, FINAL_COLUMNS.index("window_start_s")]
    last = raw.final[:, FINAL_COLUMNS.index("window_end_s")]
    for j, q in enumerate(QUANTITIES):
        tp = raw.t_peak[:, j]
        cols[f"{q}_on_edge"] = (raw.count > 0) & ((tp == first) | (tp == last))
    # a diverged member's accumulators saw non-finite values (inf, or no update from the
    # tracker's initial -1): its peaks, their times/heights/Mach numbers and RMS are NaN, never
    # a sentinel; its status says why and t_end when (the step that gave a non-finite state)
    bad = np.asarray(raw.status) == DIVERGED
    if bad.any():
        for q in QUANTITIES:
            for suffix in ("_max", "_t_max", "_h_max", "_mach_max", "_rms"):
                cols[f"{q}{suffix}"] = np.where(bad, np.nan, np.asarray(cols[f"{q}{suffix}"], dtype=np.float64))
            cols[f"{q}_on_edge"] = np.where(bad, False, cols[f"{q}_on_edge"])
    if raw.env_out is not None:
        for j, (axis, _, _) in enumerate(S.ENVELOPE_AXES):
            cols[f"n_outside_{axis}"] = raw.env_out[:, j]
    for name, arr in raw.events.items():  # issue 14: stages and event times
        cols[name] = np.asarray(arr)
    cols.update(stage_load_columns(raw))
    cols.update(running_load_columns(raw))
    for name, arr in getattr(raw, "insertion", {}).items():  # an orbital ascent: insertion and orbit
        cols[name] = np.asarray(arr)
    for name, arr in raw.extra.items():
        arr = np.asarray(arr)
        if arr.ndim == 1:
            cols[f"{name}_end"] = arr
        else:
            for j in range(arr.shape[1]):
                cols[f"{name}_{j}_end"] = arr[:, j]
    return pd.DataFrame(cols)


def stage_load_columns(raw: RawResults) -> dict[str, np.ndarray]:
    """The loads per stage of a staged run (issue 14; {} otherwise): for each stage k = 1..S and
    quantity q, ``<q>_max_stage<k>``, ``<q>_t_max_stage<k>``, ``<q>_h_max_stage<k>``,
    ``<q>_mach_max_stage<k>`` and ``<q>_rms_stage<k>`` (N,) over the accumulated steps flown with
    stage k as the current one; NaN where the stage accumulated no step and for a diverged
    member (as the whole-flight columns)."""
    loads = getattr(raw, "stage_loads", {})
    if not loads:
        return {}
    bad = np.asarray(raw.status) == DIVERGED
    count = loads["count"]
    cols: dict[str, np.ndarray] = {}
    for k in range(count.shape[1]):
        for j, q in enumerate(QUANTITIES):
            with np.errstate(invalid="ignore", divide="ignore"):
                rms = np.sqrt(loads["sumsq"][:, k, j] / count[:, k])
            none = bad | (count[:, k] == 0)
            for suffix, arr in (
                ("_max", loads["peak"][:, k, j]),
                ("_t_max", loads["t_peak"][:, k, j]),
                ("_h_max", loads["h_peak"][:, k, j]),
                ("_mach_max", loads["mach_peak"][:, k, j]),
                ("_rms", rms),
            ):
                cols[f"{q}{suffix}_stage{k + 1}"] = np.where(none, np.nan, arr)
    return cols


def station_columns(summary, kind: str) -> list[str]:
    """The summary's columns of one running-load kind (e.g. ``M_max``, ``x``, ``V_allow``) in
    station order (running_load_columns); [] without running loads."""
    pre = f"lds_{kind}_s"
    cols = [c for c in summary.columns if c.startswith(pre) and c[len(pre) :].isdigit()]
    return sorted(cols, key=lambda c: int(c[len(pre) :]))


def running_load_columns(raw: RawResults) -> dict[str, np.ndarray]:
    """The running loads of a run as summary columns (issue 28; {} without them), per station
    j = 0..S (suffix ``_s<jj>``, two digits): ``lds_x`` [m] (the station, every row alike);
    ``lds_M_max`` [N m] and ``lds_V_max`` [N], the member's peak resultant bending moment and
    shear, with ``_t_max`` [s], ``_h_max`` [m], ``_mach_max`` [-] at the peak; ``lds_<c>_env_max``
    and ``lds_<c>_env_min`` for c in N, V_y, V_z, M_y, M_z (reference.loads.SECTION_COMPONENTS,
    signed, SI); ``lds_M_allow``, ``lds_V_allow`` where the vehicle file gives allowables."""
    from taichi_launch.reference.loads import SECTION_COMPONENTS

    rl = getattr(raw, "running_loads", {})
    if not rl:
        return {}
    n = rl["peak"].shape[0]
    cols: dict[str, np.ndarray] = {}
    for j, x in enumerate(rl["x"]):
        s = f"_s{j:02d}"
        cols[f"lds_x{s}"] = np.full(n, float(x))
        for k, q in enumerate(("M", "V")):
            cols[f"lds_{q}_max{s}"] = rl["peak"][:, j, k]
            cols[f"lds_{q}_t_max{s}"] = rl["t"][:, j, k]
            cols[f"lds_{q}_h_max{s}"] = rl["h"][:, j, k]
            cols[f"lds_{q}_mach_max{s}"] = rl["mach"][:, j, k]
        for k, c in enumerate(SECTION_COMPONENTS):
            cols[f"lds_{c}_env_max{s}"] = rl["max"][:, j, k]
            cols[f"lds_{c}_env_min{s}"] = rl["min"][:, j, k]
        for q in ("M", "V"):
            a = rl[f"{q}_allow"]
            if np.isfinite(a[j]):
                cols[f"lds_{q}_allow{s}"] = np.full(n, float(a[j]))
    return cols


def history_frame(raw: RawResults, members=None) -> pd.DataFrame:
    """Long-format history: one row per (member, sample), sorted by member then time: the
    recorded HISTORY columns, the geodetic lat/lon/height, and the host-derived columns
    (system.HISTORY_DERIVED: NED velocity, Euler angles, body rates p, q, r, density, speed
    of sound) where the run computed them."""
    if raw.history.size == 0:  # typed like a full one: chunk files of one schema (a Parquet dataset)
        names = (*S.HISTORY_COLUMNS, *(c.name for c in S.HISTORY_GEODETIC), *S.HISTORY_DERIVED_COLUMNS)
        empty = {c: np.zeros(0, np.float64) for c in names}
        return pd.DataFrame({"member": np.zeros(0, np.int64), **empty})
    h, s, c = raw.history.shape
    flat = raw.history.reshape(h * s, c)
    keep = np.isfinite(flat[:, 0])
    flat = flat[keep]
    df = pd.DataFrame(flat, columns=list(S.HISTORY_COLUMNS))
    number = raw.history_members if members is None else np.asarray(members.index)[raw.history_members]
    df.insert(0, "member", np.repeat(number, s)[keep])
    r_I = flat[:, 2:5]
    r_E = np.einsum("nij,nj->ni", frames.r_theta(flat[:, 1]), r_I)
    lat, lon, hg = frames.geodetic_from_ecef(r_E)
    for c, values in zip(S.HISTORY_GEODETIC, (lat, lon, hg)):
        df[c.name] = values
    derived = getattr(raw, "history_derived", None)
    if derived is not None and derived.shape[:2] == (h, s):
        for j, name in enumerate(S.HISTORY_DERIVED_COLUMNS):
            df[name] = derived.reshape(h * s, -1)[keep, j]
    return df


#: Columns of the envelope table before the quantities' ``<q>_max`` / ``<q>_min``.
ENVELOPE_KEYS = ("member", "axis", "bin", "lo", "hi")


def envelope_frame(raw: RawResults, members) -> pd.DataFrame:
    """The binned envelopes in long format: one row per (member, axis, bin) reached in the window,
    columns ENVELOPE_KEYS (axis: a name of ENVELOPE_AXES; lo, hi: the bin's edges [s, m, -]) and
    the signed ``<q>_max`` / ``<q>_min`` of every quantity [SI]. Empty bins have no row."""
    assert raw.env_max is not None and raw.env_min is not None and raw.bins is not None
    n = raw.env_max.shape[0]
    edges = raw.bins.edges()
    axis = np.concatenate([np.full(e.size - 1, a[0], dtype=object) for a, e in zip(S.ENVELOPE_AXES, edges)])
    b = np.concatenate([np.arange(e.size - 1) for e in edges])
    lo = np.concatenate([e[:-1] for e in edges])
    hi = np.concatenate([e[1:] for e in edges])
    reached = np.isfinite(raw.env_max).any(axis=2)  # (N, B)
    m, k = np.nonzero(reached)
    cols: dict[str, np.ndarray] = {
        "member": np.asarray(members.index, dtype=np.int64)[m] if n else np.zeros(0, np.int64),
        "axis": axis[k],
        "bin": b[k],
        "lo": lo[k],
        "hi": hi[k],
    }
    for j, q in enumerate(QUANTITIES):
        cols[f"{q}_max"] = raw.env_max[m, k, j]
        cols[f"{q}_min"] = raw.env_min[m, k, j]
    return pd.DataFrame(cols)


def assemble(raw: RawResults, members) -> Results:
    """Results tables from a backend's raw arrays."""
    env = None if raw.env_max is None else envelope_frame(raw, members)
    return Results(summary=summary_frame(raw, members), history=history_frame(raw, members), raw=raw, envelopes=env)
