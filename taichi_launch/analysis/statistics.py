"""Host-only campaign statistics (thesis ch. 6 and §7.5): pure functions on result DataFrames.

Everything here reads the ``summary`` DataFrame of :mod:`taichi_launch.results` (one row per
member) and works in SI units (rad, Pa, N); :func:`to_display` converts a statistics table to the
report's units (deg, kPa, kN).

Definitions used throughout (docs/report.md repeats them):

* **Peak** of a quantity q in one member: ``{q}_max`` = max |q(t)| over the run; **RMS**:
  ``{q}_rms`` (both accumulated by the backend, §6.2).
* **Member filter**: statistics use the members whose ``status`` is in ``statuses`` (default
  ``("ok", "burnout")``: the member flew to the end of the window or to the end of burn).
  ``impact`` and ``diverged`` members are excluded and counted; per quantity, members with a
  non-finite value are also excluded and counted.
* **Standard deviation**: the sample standard deviation, ddof = 1 (NaN for n = 1).
* **Percentile** x_p: numpy's default ``method="linear"`` (Hyndman & Fan type 7):
  with sorted values x_(1) <= ... <= x_(n), h = (n - 1) p + 1, x_p = x_(floor h) +
  (h - floor h) (x_(floor h + 1) - x_(floor h)).
* **Percentile confidence interval** (distribution-free, from order statistics): with
  B ~ Binomial(n, p) the number of members below the true quantile, P(x_(l) <= x_p <= x_(u)) =
  P(l <= B <= u - 1) for a continuous distribution. We report the tightest equal-tailed interval:
  l = the largest index with P(B <= l - 1) <= (1 - conf) / 2, u = the smallest index with
  P(B >= u) <= (1 - conf) / 2, so the coverage is >= conf. Where no such l exists
  ((1 - p)^n > (1 - conf) / 2) the lower bound is NaN, where no such u exists
  (p^n > (1 - conf) / 2) the upper bound is NaN; the remaining bound is then a one-sided bound at
  level 1 - (1 - conf) / 2, and the table's ``note`` says which bound is missing and the member
  count that would provide it.
* **One-sided upper confidence bound** of x_p at level conf: x_(u) with u the smallest index such
  that P(x_(u) >= x_p) = P(B <= u - 1) >= conf (B ~ Binomial(n, p)); NaN where even u = n does
  not reach conf (p^n > 1 - conf), with the member count that would.
* **Drivers**: Spearman rank correlation r_s of each dispersed input with each peak, and the
  partial rank correlation coefficient (PRCC): the Pearson correlation of the residuals of the
  ranked input and of the ranked peak after least-squares regression (with intercept) on the
  ranks of the other dispersed inputs (Saltelli et al., "Sensitivity Analysis in Practice",
  2004, §5.2; Marino et al., J. Theor. Biol. 254, 2008). Confidence intervals by Fisher's z:
  tanh(atanh(r) -/+ z_{(1+conf)/2} / sqrt(n - 3 - k)), k = inputs partialled out (0 for r_s).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from taichi_launch.core.system import QUANTITY_DECL

__all__ = [
    "DEFAULT_STATUSES",
    "UNGUIDED_STATUSES",
    "statuses_for",
    "dispersion_ellipse",
    "flight_statistics",
    "PEAK_QUANTITIES",
    "CHAPTER6_QUANTITIES",
    "present_quantities",
    "DISPLAY_UNITS",
    "column_display",
    "SI_UNITS",
    "percentile_label",
    "member_filter",
    "binomial_cdf_sf",
    "order_statistic_ci",
    "percentile_ci",
    "peak_statistics",
    "convergence",
    "sensitivity_table",
    "to_display",
    "display_value",
    "worst_members",
    "history_envelope",
    "binned_bands",
    "binned_bands_many",
    "resize_envelopes",
    "REPORT_BINS",
    "upper_bound_index",
    "upper_bounds",
    "fisher_ci",
    "prcc",
    "drivers",
    "DEFAULT_LEVELS",
]

#: Member statuses used for statistics by default.
DEFAULT_STATUSES = ("ok", "burnout")
#: Member statuses used for the statistics of an unguided flight (issue 26, system.flight_kind):
#: its members fly to the ground, ``impact`` is how they end.
UNGUIDED_STATUSES = ("ok", "burnout", "impact")


def statuses_for(flight_kind: str | None) -> tuple[str, ...]:
    """The member statuses of the statistics for a kind of flight (system.flight_kind; None:
    unknown, e.g. a folder made by an older version): UNGUIDED_STATUSES for "unguided", else
    DEFAULT_STATUSES."""
    return UNGUIDED_STATUSES if flight_kind == "unguided" else DEFAULT_STATUSES


#: The peaks of every statistics table by default: every declared quantity (system.QUANTITY_DECL:
#: the chapter-6 four alpha, beta, q_dyn, F_y, then F_z, alpha_tot, q * alpha_tot, the resultant
#: normal force, the aerodynamic moments about the moment reference point, the load factors).
PEAK_QUANTITIES = tuple(q.name for q in QUANTITY_DECL)
#: The quantities of the thesis's chapter-6 tables and figures.
CHAPTER6_QUANTITIES = ("alpha", "beta", "q_dyn", "f_y")
#: Percentile levels (percent) of the report when a campaign does not set [statistics] levels;
#: 99.865 is the one-sided 3-sigma level of a normal distribution.
DEFAULT_LEVELS = (50.0, 90.0, 99.0, 99.865, 99.9)
#: SI units of the summary quantities (system.QUANTITY_DECL).
SI_UNITS = {q.name: q.unit for q in QUANTITY_DECL}
#: Report units: quantity -> (unit, factor from SI to that unit) (system.QUANTITY_DECL).
DISPLAY_UNITS = {q.name: q.display for q in QUANTITY_DECL}


def present_quantities(summary: pd.DataFrame) -> tuple[str, ...]:
    """Host-only. The PEAK_QUANTITIES whose peak column ``<q>_max`` the summary has (the
    default quantities of the statistics functions); ValueError when it has none."""
    qs = tuple(q for q in PEAK_QUANTITIES if f"{q}_max" in summary.columns)
    if not qs:
        raise ValueError(f"summary has no peak column; expected some of {[q + '_max' for q in PEAK_QUANTITIES]}")
    return qs


def percentile_label(p: float) -> str:
    """Host-only. Column label of probability p: 0.5 -> "P50", 0.999 -> "P99.9"."""
    return f"P{round(100.0 * p, 6):g}"


def _check_probs(probs) -> tuple[float, ...]:
    probs = tuple(float(p) for p in probs)
    if not all(0.0 < p < 1.0 for p in probs):
        raise ValueError(f"probabilities must lie in (0, 1), got {probs}")
    return probs


def member_filter(summary: pd.DataFrame, statuses=DEFAULT_STATUSES) -> tuple[np.ndarray, dict]:
    """Host-only. Which members enter the statistics.

    Returns (mask (N,) bool: status in ``statuses``, excluded: {status: count} of the others,
    statuses with zero count left out). ``statuses=None`` keeps every member.
    """
    if "status" not in summary.columns:
        raise ValueError("summary has no 'status' column; expected the results.summary_frame layout")
    status = summary["status"].astype(str).to_numpy()
    if statuses is None:
        return np.ones(len(status), dtype=bool), {}
    mask = np.isin(status, np.asarray(tuple(statuses), dtype=str))
    names, counts = np.unique(status[~mask], return_counts=True)
    return mask, {str(s): int(c) for s, c in zip(names, counts)}


def binomial_cdf_sf(n: int, p: float) -> tuple[np.ndarray, np.ndarray]:
    """Host-only. Exact Binomial(n, p) tails for k = 0..n: cdf[k] = P(B <= k), sf[k] = P(B >= k).

    Log-pmf from math.lgamma, summed from each end (no 1 - cdf cancellation in the upper tail).
    """
    k = np.arange(n + 1)
    lg = np.array([math.lgamma(i + 1.0) for i in range(n + 1)])
    logpmf = lg[n] - lg - lg[::-1] + k * math.log(p) + (n - k) * math.log1p(-p)
    pmf = np.exp(logpmf)
    return np.cumsum(pmf), np.cumsum(pmf[::-1])[::-1]


def order_statistic_ci(n: int, p: float, conf: float = 0.95) -> tuple[int | None, int | None]:
    """Host-only. 1-based order-statistic indices (l, u) of the distribution-free CI of x_p.

    The tightest equal-tailed interval (module docstring): l = max index with P(B <= l-1) <= a,
    u = min index with P(B >= u) <= a, a = (1 - conf) / 2, B ~ Binomial(n, p). A bound that does
    not exist for this n is None.
    """
    if n < 1:
        return None, None
    if not 0.0 < conf < 1.0:
        raise ValueError(f"conf must lie in (0, 1), got {conf}")
    (p,) = _check_probs((p,))
    a = 0.5 * (1.0 - conf)
    cdf, sf = binomial_cdf_sf(n, p)
    ok_l = np.flatnonzero(cdf[:n] <= a)  # candidate l - 1 in 0..n-1
    ok_u = np.flatnonzero(sf[1:] <= a) + 1  # candidate u in 1..n
    lower = int(ok_l[-1]) + 1 if ok_l.size else None
    upper = int(ok_u[0]) if ok_u.size else None
    return lower, upper


def _min_n_note(p: float, conf: float, lower: int | None, upper: int | None) -> str:
    a = 0.5 * (1.0 - conf)
    parts = []
    if lower is None:
        parts.append(f"no lower bound (needs n >= {math.ceil(math.log(a) / math.log1p(-p))})")
    if upper is None:
        parts.append(f"no upper bound (needs n >= {math.ceil(math.log(a) / math.log(p))})")
    return "; ".join(parts)


def percentile_ci(values, p: float, conf: float = 0.95) -> tuple[float, float, float, str]:
    """Host-only. (x_p type 7, CI lower, CI upper, note) of the finite entries of ``values``.

    Missing CI bounds are NaN and explained in ``note`` (empty when both exist).
    """
    x = np.sort(np.asarray(values, dtype=np.float64))
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, math.nan, "no data"
    lower, upper = order_statistic_ci(x.size, p, conf)
    lo = x[lower - 1] if lower is not None else math.nan
    hi = x[upper - 1] if upper is not None else math.nan
    return float(np.percentile(x, 100.0 * p)), float(lo), float(hi), _min_n_note(p, conf, lower, upper)


def peak_statistics(
    summary: pd.DataFrame,
    quantities=None,
    probs=(0.5, 0.9, 0.99, 0.999),
    conf: float = 0.95,
    statuses=DEFAULT_STATUSES,
) -> pd.DataFrame:
    """Host-only. Ensemble statistics of the per-member peaks ``{q}_max`` (Tables 6.4/6.5 extended).

    One row per quantity (index = quantity name), in SI units (column ``unit``): ``n`` (members
    used: status in ``statuses`` and a finite value), ``n_status_excluded``, ``n_nonfinite``,
    ``mean``, ``std`` (ddof = 1), ``min``, ``max``, and for each p the percentile ``P..``
    (type 7) with its order-statistic CI ``P.._lo``, ``P.._hi`` at level ``conf``; ``note``
    lists missing CI bounds. ``attrs["excluded"]`` holds the excluded statuses and counts.
    """
    probs = _check_probs(probs)
    mask, excluded = member_filter(summary, statuses)
    rows = {}
    quantities = present_quantities(summary) if quantities is None else quantities
    for q in quantities:
        col = f"{q}_max"
        if col not in summary.columns:
            raise ValueError(f"summary has no column {col!r}; expected one of the results.QUANTITIES peaks")
        x = summary.loc[mask, col].to_numpy(dtype=np.float64)
        finite = x[np.isfinite(x)]
        row = {
            "unit": SI_UNITS.get(q, ""),
            "n": finite.size,
            "n_status_excluded": int((~mask).sum()),
            "n_nonfinite": int(x.size - finite.size),
        }
        if finite.size:
            row.update(
                mean=finite.mean(),
                std=finite.std(ddof=1) if finite.size > 1 else math.nan,
                min=finite.min(),
                max=finite.max(),
            )
        else:
            row.update(mean=math.nan, std=math.nan, min=math.nan, max=math.nan)
        notes = []
        for p in probs:
            lab = percentile_label(p)
            row[lab], row[f"{lab}_lo"], row[f"{lab}_hi"], note = percentile_ci(finite, p, conf)
            if note:
                notes.append(f"{lab}: {note}")
        row["note"] = "; ".join(notes)
        rows[q] = row
    out = pd.DataFrame.from_dict(rows, orient="index")
    out.index.name = "quantity"
    out.attrs.update(excluded=excluded, conf=conf, probs=probs, statuses=statuses)
    return out


def _count_grid(n: int, n_points: int) -> np.ndarray:
    """Member counts 1..n, about n_points of them, geometrically spaced, always ending at n."""
    return np.unique(np.round(np.geomspace(1, n, max(int(n_points), 2))).astype(int))


def convergence(values, probs=(0.99,), n_points: int = 40, conf: float = 0.95) -> pd.DataFrame:
    """Host-only. Running mean and running percentiles against member count.

    values: (N,) peaks in the order the members were sampled (index order); non-finite entries
    are dropped first (the count is ``attrs["n_nonfinite"]``). Returns one row per member count
    m (about ``n_points`` counts from 1 to the number of finite values, geometric spacing):
    ``n``, ``mean`` (of the first m), and for each p ``P..`` (type 7 of the first m) with its
    order-statistic CI ``P.._lo``/``P.._hi`` (NaN where m is too small).
    """
    probs = _check_probs(probs)
    x = np.asarray(values, dtype=np.float64).ravel()
    keep = np.isfinite(x)
    x = x[keep]
    if x.size == 0:
        out = pd.DataFrame(columns=["n", "mean"])
    else:
        counts = _count_grid(x.size, n_points)
        running_mean = np.cumsum(x)[counts - 1] / counts
        cols = {"n": counts, "mean": running_mean}
        for p in probs:
            lab = percentile_label(p)
            est = np.array([percentile_ci(x[:m], p, conf)[:3] for m in counts])
            cols[lab], cols[f"{lab}_lo"], cols[f"{lab}_hi"] = est.T
        out = pd.DataFrame(cols)
    out.attrs["n_nonfinite"] = int((~keep).sum())
    return out


def sensitivity_table(
    summary: pd.DataFrame, parameter: str, quantities=("alpha", "q_dyn"), fixed: dict | None = None
) -> pd.DataFrame:
    """Host-only. Per-case max and RMS, in the form of Tables 6.1–6.3 (SI units).

    One row per member, sorted by ``parameter`` (then member): ``parameter``, ``member``,
    ``status``, and for each quantity ``{q}_max`` (max |q| over the run) and ``{q}_rms``.
    ``fixed`` ({column: value}) keeps only the members where those columns equal the value
    (one-at-a-time designs: hold the other dispersed parameters at nominal). Every status is
    listed (a sensitivity table is a listing, not a statistic); the ``status`` column shows it.
    """
    for col in (parameter, *(fixed or {})):
        if col not in summary.columns:
            raise ValueError(f"summary has no column {col!r}")
    rows = summary
    for col, value in (fixed or {}).items():
        rows = rows[np.isclose(rows[col].to_numpy(dtype=np.float64), value, rtol=1e-12, atol=0.0)]
    cols = [parameter, "member", "status"]
    for q in quantities:
        cols += [f"{q}_max", f"{q}_rms"]
    cols = list(dict.fromkeys(cols))
    missing = [c for c in cols if c not in rows.columns]
    if missing:
        raise ValueError(f"summary lacks column(s) {missing}")
    return rows[cols].sort_values([parameter, "member"], kind="stable").reset_index(drop=True)


def display_value(quantity: str) -> tuple[str, float]:
    """Host-only. (report unit, factor from SI) of a quantity; unknown ones stay in SI."""
    return DISPLAY_UNITS.get(quantity, (SI_UNITS.get(quantity, ""), 1.0))


def column_display(column: str) -> tuple[str, str, float]:
    """Host-only. (description, report unit, factor from SI) of a summary column.

    ``<q>_max`` and ``<q>_rms`` of a quantity, and their per-stage ``<q>_max_stage<k>`` /
    ``<q>_rms_stage<k>``, take the quantity's report unit (:data:`DISPLAY_UNITS`: deg, kPa, kN,
    kPa deg); any other column keeps its SI unit (``taichi_launch.analysis.export.column_unit``, "" when
    unknown) with factor 1. The description is the column's (``export.column_description``),
    e.g. "max |alpha| over the run"; the column name when it has none."""
    from taichi_launch.analysis import export

    base, sep, k = column.rpartition("_stage")
    name = base if sep and k.isdigit() else column
    for suffix in ("_max", "_rms"):
        q = name[: -len(suffix)] if name.endswith(suffix) else None
        if q in DISPLAY_UNITS:
            unit, factor = DISPLAY_UNITS[q]
            desc = export.column_description(name)
            if desc == name:
                desc = column
            elif name != column:
                desc = desc.replace("over the run", f"during stage {k}")
            return desc, unit, factor
    unit = export.column_unit(column, warn=False)
    desc = export.column_description(column)
    return (column if desc == column else desc), ("" if unit == "?" else unit), 1.0


def to_display(stats: pd.DataFrame) -> pd.DataFrame:
    """Host-only. A :func:`peak_statistics` table with its value columns in report units.

    Means, std, min, max, percentiles and CI bounds scale with the unit factor (all are
    equivariant under a positive scale); counts and notes are unchanged.
    """
    out = stats.copy()
    value_cols = [c for c in out.columns if c in ("mean", "std", "min", "max") or c.startswith("P")]
    for q in out.index:
        unit, factor = display_value(q)
        out.loc[q, value_cols] = out.loc[q, value_cols].to_numpy(dtype=np.float64) * factor
        out.loc[q, "unit"] = unit
    return out


def worst_members(
    summary: pd.DataFrame, quantity: str, k: int = 5, statuses=DEFAULT_STATUSES, extra=()
) -> pd.DataFrame:
    """Host-only. The k members with the largest ``{quantity}_max`` (tail cases to replay).

    Columns: member, seed, the ``extra`` columns, ``{q}_max`` and its ``_t_max`` [s],
    ``_h_max`` [m], ``_mach_max`` [-] (SI). Only members passing :func:`member_filter`.
    """
    mask, _ = member_filter(summary, statuses)
    col = f"{quantity}_max"
    cols = ["member", "seed", *extra, col, f"{quantity}_t_max", f"{quantity}_h_max", f"{quantity}_mach_max"]
    cols = [c for c in dict.fromkeys(cols) if c in summary.columns]
    rows = summary.loc[mask & np.isfinite(summary[col].to_numpy(dtype=np.float64)), cols]
    return rows.sort_values(col, ascending=False, kind="stable").head(k).reset_index(drop=True)


def history_envelope(
    history: pd.DataFrame, column: str, probs=(0.05, 0.25, 0.5, 0.75, 0.95), members=None, decimals: int = 6
) -> pd.DataFrame:
    """Host-only. Envelope of a history column across members at each sample time.

    history: long format (``member``, ``t`` [s], columns); samples are matched by t rounded to
    ``decimals`` (both backends sample on the same grid). members: optional member ids to keep.
    Returns one row per time: ``t``, ``n`` (members present: members that stopped drop out),
    ``min``, ``max`` and ``P..`` for each p (type 7 across the members present), in the
    column's units.
    """
    probs = _check_probs(probs)
    for col in ("member", "t", column):
        if col not in history.columns:
            raise ValueError(f"history has no column {col!r}")
    h = history if members is None else history[history["member"].isin(np.asarray(members))]
    h = h[np.isfinite(h[column].to_numpy(dtype=np.float64))]
    g = h[column].groupby(h["t"].round(decimals).to_numpy())
    out = pd.DataFrame({"n": g.size(), "min": g.min(), "max": g.max()})
    for p in probs:
        out[percentile_label(p)] = g.quantile(p)
    out.index.name = "t"
    return out.reset_index()


def binned_bands(envelopes: pd.DataFrame, axis: str, quantity: str, p: float = 0.999, members=None) -> pd.DataFrame:
    """Host-only. Percentile bands across members of the binned envelopes of one quantity.

    envelopes: the long table of results.envelope_frame (``member``, ``axis``, ``bin``, ``lo``,
    ``hi``, ``<q>_max``, ``<q>_min``, signed, SI); axis: ``time`` | ``altitude`` | ``mach``;
    p: the upper level (the band is P_p of the members' bin maxima and P_(1-p) of their bin
    minima, type 7); members: optional member ids to keep. Returns one row per bin reached by at
    least one member: ``bin``, ``lo``, ``hi``, ``n`` (members that reached the bin), ``max``,
    ``max_P<p>``, ``max_P50``, ``min_P50``, ``min_P<1-p>``, ``min`` (SI units of the quantity).
    """
    return binned_bands_many(envelopes, axis, (quantity,), p, members)[quantity]


def binned_bands_many(
    envelopes: pd.DataFrame, axis: str, quantities, p: float = 0.999, members=None
) -> dict[str, pd.DataFrame]:
    """Host-only. :func:`binned_bands` of several quantities at once: {quantity: its bands}.

    One grouping of the axis's rows by bin and one quantile pass over all the quantities'
    columns for each side (pandas sorts every group in each quantile call): a 10,000-member
    report's band tables took 1.5 s with four quantile calls per quantity."""
    p = _check_probs((p,))[0]
    e = envelopes[envelopes["axis"] == axis]
    if members is not None:
        e = e[e["member"].isin(np.asarray(members))]
    his, los = [f"{q}_max" for q in quantities], [f"{q}_min" for q in quantities]
    for hi in his:
        if hi not in e.columns:
            raise ValueError(f"envelopes have no column {hi!r}")
    g = e.groupby("bin")
    head = pd.DataFrame({"lo": g["lo"].first(), "hi": g["hi"].first(), "n": g.size()})
    q_lo = 1.0 - p
    upper = g[his].quantile([p, 0.5])  # index (bin, level)
    lower = g[los].quantile([0.5, q_lo])
    top, bottom = g[his].max(), g[los].min()
    out = {}
    for q, hi, lo in zip(quantities, his, los):
        b = head.copy()
        b["max"] = top[hi]
        b[f"max_{percentile_label(p)}"] = upper[hi].xs(p, level=1)
        b["max_P50"] = upper[hi].xs(0.5, level=1)
        b["min_P50"] = lower[lo].xs(0.5, level=1)
        b[f"min_{percentile_label(q_lo)}"] = lower[lo].xs(q_lo, level=1)
        b["min"] = bottom[lo]
        out[q] = b.reset_index()
    return out


#: The report shows about this many bins per envelope axis (:func:`resize_envelopes`).
REPORT_BINS = 60


def resize_envelopes(
    envelopes: pd.DataFrame, members=None, target: int = REPORT_BINS
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Host-only. The binned envelopes trimmed to the members' reach and merged to about ``target``
    bins per axis, and a table of what was done.

    envelopes: the long table of results.envelope_frame on the accumulated grid (uniform bins;
    only the bins a member reached have rows); members: optional member ids to keep. Per axis:
    the bins b_lo..b_hi between the lowest and the highest bin any kept member reached, n of
    them, are merged g = max(1, round(n / target)) at a time: shown bin k holds the accumulated
    bins b_lo + k g .. b_lo + (k + 1) g - 1, with per member the max of their ``<q>_max`` and the
    min of their ``<q>_min`` (exactly the envelope that one bin of g times the width would have
    accumulated: a max of maxima) and, for every member, the edges ``lo`` of its lowest and ``hi``
    of its highest bin reached by any member (the last shown bin ends at the reach). Returns
    (the merged table in the same layout, ``bin`` = k; a coverage table with one row per axis:
    ``axis``, ``grid_width`` (the accumulated bins' width), ``reach_lo``, ``reach_hi`` (the edges
    of the bins reached), ``grid_bins_reached`` n, ``merge`` g, ``bins_shown``), SI units."""
    e = envelopes
    if members is not None:
        e = e[e["member"].isin(np.asarray(members))]
    his = [c for c in e.columns if c.endswith("_max")]
    los = [c for c in e.columns if c.endswith("_min")]
    parts, cover = [], []
    for axis in dict.fromkeys(e["axis"]):
        a = e[e["axis"] == axis]
        b_lo, b_hi = int(a["bin"].min()), int(a["bin"].max())
        n = b_hi - b_lo + 1
        g = max(1, int(round(n / max(int(target), 1))))
        k = (a["bin"].to_numpy() - b_lo) // g
        if g == 1:
            m = a.assign(bin=k)
        else:
            agg = {"lo": "min", "hi": "max", **{c: "max" for c in his}, **{c: "min" for c in los}}
            m = a.assign(bin=k).groupby(["member", "bin"], sort=True).agg(agg).reset_index()
            m.insert(1, "axis", axis)
            edges = m.groupby("bin").agg(lo=("lo", "min"), hi=("hi", "max"))
            m["lo"] = m["bin"].map(edges["lo"]).to_numpy()
            m["hi"] = m["bin"].map(edges["hi"]).to_numpy()
        parts.append(m[list(e.columns)])
        w = float((a["hi"] - a["lo"]).iloc[0])
        cover.append(
            {
                "axis": axis,
                "grid_width": w,
                "reach_lo": float(a["lo"].min()),
                "reach_hi": float(a["hi"].max()),
                "grid_bins_reached": n,
                "merge": g,
                "bins_shown": int(k.max()) + 1,
            }
        )
    merged = pd.concat(parts, ignore_index=True) if parts else e.iloc[0:0]
    return merged, pd.DataFrame(cover)


def upper_bound_index(n: int, p: float, conf: float = 0.95) -> int | None:
    """Host-only. 1-based index u of the one-sided upper confidence bound x_(u) of x_p.

    u = min{u in 1..n: P(B <= u - 1) >= conf}, B ~ Binomial(n, p), so P(x_p <= x_(u)) >= conf
    for a continuous distribution; None when no u <= n reaches conf (p^n > 1 - conf).
    """
    if not 0.0 < conf < 1.0:
        raise ValueError(f"conf must lie in (0, 1), got {conf}")
    (p,) = _check_probs((p,))
    if n < 1:
        return None
    cdf, _ = binomial_cdf_sf(n, p)
    ok = np.flatnonzero(cdf[:n] >= conf)  # candidate u - 1 in 0..n-1
    return int(ok[0]) + 1 if ok.size else None


def upper_bounds(
    summary: pd.DataFrame,
    quantities=None,
    probs=(0.99, 0.99865),
    conf: float = 0.95,
    statuses=DEFAULT_STATUSES,
) -> pd.DataFrame:
    """Host-only. One-sided upper confidence bounds of the peak percentiles (SI units).

    One row per (quantity, p): ``quantity``, ``level`` (percent), ``n``, ``estimate`` (type 7),
    ``upper`` (x_(u) of :func:`upper_bound_index`, NaN where n is too small), ``u`` (its
    1-based order-statistic index, 0 where none), ``coverage`` (P(B <= u - 1), the exact
    confidence of the bound), ``note`` (the n needed where the bound does not exist).
    """
    probs = _check_probs(probs)
    mask, _ = member_filter(summary, statuses)
    rows = []
    quantities = present_quantities(summary) if quantities is None else quantities
    for q in quantities:
        x = np.sort(summary.loc[mask, f"{q}_max"].to_numpy(dtype=np.float64))
        x = x[np.isfinite(x)]
        for p in probs:
            u = upper_bound_index(x.size, p, conf) if x.size else None
            cov = float(binomial_cdf_sf(x.size, p)[0][u - 1]) if u else math.nan
            note = "" if u else f"needs n >= {math.ceil(math.log(1.0 - conf) / math.log(p))}"
            rows.append(
                {
                    "quantity": q,
                    "level": round(100.0 * p, 6),
                    "n": int(x.size),
                    "estimate": float(np.percentile(x, 100.0 * p)) if x.size else math.nan,
                    "upper": float(x[u - 1]) if u else math.nan,
                    "u": int(u or 0),
                    "coverage": cov,
                    "note": note,
                }
            )
    out = pd.DataFrame(rows)
    out.attrs.update(conf=conf, probs=probs)
    return out


def fisher_ci(r: float, n: int, conf: float = 0.95, k: int = 0) -> tuple[float, float]:
    """Host-only. Fisher-z confidence interval of a (partial) correlation r from n samples.

    tanh(atanh(r) -/+ z / sqrt(n - 3 - k)), z the (1 + conf) / 2 normal quantile, k the number
    of variables partialled out. (NaN, NaN) where n - 3 - k < 1 or r is NaN; |r| = 1 gives (r, r).
    """
    from scipy.stats import norm

    if not 0.0 < conf < 1.0:
        raise ValueError(f"conf must lie in (0, 1), got {conf}")
    dof = n - 3 - k
    if dof < 1 or not math.isfinite(r):
        return math.nan, math.nan
    if abs(r) >= 1.0:
        return float(r), float(r)
    half = float(norm.ppf(0.5 * (1.0 + conf))) / math.sqrt(dof)
    z = math.atanh(r)
    return math.tanh(z - half), math.tanh(z + half)


def _ranks(x: np.ndarray) -> np.ndarray:
    from scipy.stats import rankdata

    return rankdata(x, axis=0)


def prcc(X, y) -> np.ndarray:
    """Host-only. Partial rank correlation of each column of X (n, k) with y (n,).

    Ranks (average ranks for ties) of all columns and of y; for column j, the residuals of its
    ranks and of y's ranks after least-squares regression with intercept on the ranks of the
    other columns; PRCC_j = Pearson correlation of the two residuals. With k = 1 it is the
    Spearman coefficient. Returns (k,); NaN where a residual is constant.
    """
    X = np.asarray(X, dtype=np.float64)
    X = X[:, None] if X.ndim == 1 else X
    y = np.asarray(y, dtype=np.float64)
    R, ry = _ranks(X), _ranks(y)
    n, k = R.shape
    out = np.empty(k)
    for j in range(k):
        Z = np.column_stack([np.ones(n), np.delete(R, j, axis=1)])
        beta, *_ = np.linalg.lstsq(Z, np.column_stack([R[:, j], ry]), rcond=None)
        e = np.column_stack([R[:, j], ry]) - Z @ beta
        sx, sy = np.sqrt((e * e).sum(axis=0))
        out[j] = (e[:, 0] @ e[:, 1]) / (sx * sy) if sx > 0 and sy > 0 else math.nan
    return out


def drivers(
    summary: pd.DataFrame, inputs, quantities=None, conf: float = 0.95, statuses=DEFAULT_STATUSES
) -> pd.DataFrame:
    """Host-only. Which dispersed inputs drive which peaks: Spearman and PRCC with Fisher CIs.

    inputs: the dispersed member columns to correlate (the turbulence seed is not a
    meaningful input and is skipped, as is ``member``; inputs that are constant over the
    members used are skipped too and listed in ``attrs["skipped"]``). quantities: peaks
    ``{q}_max``. Members: :func:`member_filter`, then those with every used input and the
    peak finite. One row per (input, quantity): ``input``, ``quantity``, ``n``, ``spearman``,
    ``spearman_p`` (two-sided p-value, scipy.stats.spearmanr), ``spearman_lo``/``_hi``,
    ``prcc``, ``prcc_lo``/``_hi`` (Fisher z with k = number of other inputs).
    """
    from scipy.stats import spearmanr

    mask, _ = member_filter(summary, statuses)
    used = summary[mask]
    names, skipped = [], []
    for c in inputs:
        if c in ("seed", "member"):
            continue
        if c not in used.columns:
            raise ValueError(f"summary has no input column {c!r}")
        col = used[c].to_numpy(dtype=np.float64)
        col = col[np.isfinite(col)]
        if col.size and col.max() > col.min():
            names.append(c)
        else:
            skipped.append(c)
    rows = []
    quantities = present_quantities(summary) if quantities is None else quantities
    for q in quantities:
        y = used[f"{q}_max"].to_numpy(dtype=np.float64)
        X = used[names].to_numpy(dtype=np.float64) if names else np.empty((len(used), 0))
        ok = np.isfinite(y) & np.isfinite(X).all(axis=1)
        X, y = X[ok], y[ok]
        n, k = X.shape
        partial = prcc(X, y) if n > k + 1 and k else np.full(k, math.nan)
        for j, c in enumerate(names):
            if n >= 3 and np.ptp(y) > 0:
                res = spearmanr(X[:, j], y)
                r, pval = float(res.statistic), float(res.pvalue)
            else:
                r, pval = math.nan, math.nan
            lo, hi = fisher_ci(r, n, conf)
            plo, phi = fisher_ci(float(partial[j]), n, conf, k - 1)
            rows.append(
                {
                    "input": c,
                    "quantity": q,
                    "n": int(n),
                    "spearman": r,
                    "spearman_p": pval,
                    "spearman_lo": lo,
                    "spearman_hi": hi,
                    "prcc": float(partial[j]),
                    "prcc_lo": plo,
                    "prcc_hi": phi,
                }
            )
    out = pd.DataFrame(
        rows,
        columns=[
            "input",
            "quantity",
            "n",
            "spearman",
            "spearman_p",
            "spearman_lo",
            "spearman_hi",
            "prcc",
            "prcc_lo",
            "prcc_hi",
        ],
    )
    out.attrs.update(conf=conf, skipped=skipped, inputs=names)
    return out


def flight_statistics(summary: pd.DataFrame, columns, conf: float = 0.95) -> pd.DataFrame:
    """Host-only. Statistics of summary columns (issue 26: apogee, impact, rail exit): one row per
    (column, label, display scale) of ``columns`` with n (finite values), mean, the two-sided
    ``conf`` confidence interval of the mean (Student t, mean +- t s / sqrt(n)), std (ddof 1),
    min, median and max, all times the scale (display units)."""
    from scipy import stats as sps

    rows = []
    for col, label, scale in columns:
        if col not in summary.columns:
            continue
        x = summary[col].to_numpy(dtype=np.float64) * scale
        x = x[np.isfinite(x)]
        n = x.size
        mean = float(x.mean()) if n else np.nan
        sd = float(x.std(ddof=1)) if n > 1 else np.nan
        half = float(sps.t.ppf(0.5 + conf / 2, n - 1) * sd / np.sqrt(n)) if n > 1 else np.nan
        rows.append(
            {
                "quantity": label,
                "n": n,
                "mean": mean,
                "ci_lo": mean - half,
                "ci_hi": mean + half,
                "std": sd,
                "min": float(x.min()) if n else np.nan,
                "median": float(np.median(x)) if n else np.nan,
                "max": float(x.max()) if n else np.nan,
            }
        )
    return pd.DataFrame(rows)


def dispersion_ellipse(x, y, k: float = 1.0, n_points: int = 181) -> dict:
    """Host-only. The k-sigma dispersion ellipse of points (x, y) (N,) (N >= 3): centre (the
    mean), the sample covariance (ddof 1), semi-axes a >= b = k sqrt(eigenvalues), the azimuth
    of the major axis [deg, from +y towards +x: from north towards east for (east, north)], the
    probability a bivariate normal puts inside (1 - exp(-k^2 / 2)), the fraction of the points
    inside ((p - c)^T C^-1 (p - c) <= k^2) and the closed curve (n_points,) x, y."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.size < 3:
        raise ValueError(f"a dispersion ellipse needs at least 3 points, got {x.size}")
    c = np.array([x.mean(), y.mean()])
    C = np.cov(np.stack([x, y]), ddof=1)
    w, V = np.linalg.eigh(C)  # ascending
    a, b = k * np.sqrt(max(w[1], 0.0)), k * np.sqrt(max(w[0], 0.0))
    major = V[:, 1]
    th = np.linspace(0.0, 2.0 * np.pi, n_points)
    curve = c[:, None] + a * np.outer(major, np.cos(th)) + b * np.outer(V[:, 0], np.sin(th))
    d = np.stack([x, y], axis=1) - c
    m2 = np.einsum("ni,ij,nj->n", d, np.linalg.pinv(C), d)
    return {
        "centre": c,
        "cov": C,
        "a": float(a),
        "b": float(b),
        "azimuth_deg": float(np.degrees(np.arctan2(major[0], major[1])) % 180.0),
        "normal_probability": float(1.0 - np.exp(-k * k / 2.0)),
        "inside": float(np.mean(m2 <= k * k)),
        "x": curve[0],
        "y": curve[1],
    }
