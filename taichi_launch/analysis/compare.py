"""Host-only comparison of two complete campaign folders (``taichi-launch compare A B``).

Writes ``compare.html`` and ``compare.md`` (same blocks, rendered by taichi_launch.analysis.report),
``figures/box_angles.png`` and ``figures/box_loads.png`` (the per-member peaks of both
campaigns side by side),
``figures/envelopes.png`` (the time-history envelopes of both overlaid) and
``tables/compare_peak_statistics.csv`` (both campaigns' statistics.peak_statistics, SI, full
precision) into the output folder. Statistics use each campaign's members whose status is in
statistics.DEFAULT_STATUSES; units are the report's (deg, kPa, kN).

    >>> from taichi_launch.analysis import compare
    >>> res = compare.compare("reports/mc_seed", "reports/mc_seed-1a2b3c4d", "reports/cmp")  # doctest: +SKIP
    >>> res.table                                                                          # doctest: +SKIP
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from taichi_launch.analysis import plots  # noqa: F401  (selects the Agg backend before pyplot)
from taichi_launch.analysis import report as rp
from taichi_launch.analysis import statistics as st

log = logging.getLogger("taichi_launch.compare")

__all__ = ["Comparison", "compare", "side_by_side", "per_campaign", "trajectory_deviation", "CI_PROB"]

#: The percentile whose confidence intervals are compared.
CI_PROB = 0.99


@dataclass
class Comparison:
    """The written page, the side-by-side table (display units), both campaigns' statistics
    (SI, long format) and the two campaigns' labels."""

    html: Path
    markdown: Path
    table: pd.DataFrame
    stats: pd.DataFrame
    labels: tuple[str, str]


def _load(out_dir: Path):
    from taichi_launch.batch import run as camp

    manifest = camp.read_manifest(out_dir, complete=True)
    camp.check_verified(out_dir, manifest)  # compared only from verified files (issue 31)
    return (manifest, pd.read_parquet(out_dir / "summary.parquet"), pd.read_parquet(out_dir / "history.parquet"))


def _labels(dir_a: Path, dir_b: Path, man_a: dict, man_b: dict) -> tuple[str, str]:
    a, b = man_a.get("campaign", dir_a.name), man_b.get("campaign", dir_b.name)
    if a == b:
        a, b = dir_a.name, dir_b.name
    if a == b:
        a, b = f"A ({a})", f"B ({b})"
    return a, b


def _overlap(lo_a, hi_a, lo_b, hi_b) -> str:
    if np.isfinite([lo_a, hi_a, lo_b, hi_b]).all():
        return "yes" if (lo_a <= hi_b and lo_b <= hi_a) else "no"
    return "n/a"


def side_by_side(
    stats_a: pd.DataFrame, stats_b: pd.DataFrame, label_a: str, label_b: str, probs=(0.5, CI_PROB)
) -> pd.DataFrame:
    """One row per quantity: n, mean, std and for each p in ``probs`` the percentile with its CI
    for both campaigns (display units), whether the two CIs overlap ("yes", "no", or "n/a"
    when a bound is missing at that member count) and the ratio of the percentiles (B / A).
    Inputs: statistics.peak_statistics tables (SI) that include ``probs``."""
    labs = [st.percentile_label(p) for p in probs]
    da, db = st.to_display(stats_a), st.to_display(stats_b)
    rows = []
    for q in da.index:
        unit = da.loc[q, "unit"]
        row: dict[str, object] = {"quantity": f"peak {rp.LABELS.get(q, q)} [{unit}]"}
        for name, d in ((label_a, da), (label_b, db)):
            row[f"n {name}"] = int(d.loc[q, "n"])
            row[f"mean {name}"] = d.loc[q, "mean"]
            row[f"std {name}"] = d.loc[q, "std"]
            for lab in labs:
                row[f"{lab} {name}"] = d.loc[q, lab]
                row[f"{lab} CI {name}"] = f"[{rp._fmt(d.loc[q, lab + '_lo'])}, {rp._fmt(d.loc[q, lab + '_hi'])}]"
        for lab in labs:
            row[f"{lab} CIs overlap"] = _overlap(
                da.loc[q, lab + "_lo"], da.loc[q, lab + "_hi"], db.loc[q, lab + "_lo"], db.loc[q, lab + "_hi"]
            )
            with np.errstate(invalid="ignore", divide="ignore"):
                row[f"{lab} ratio B/A"] = float(db.loc[q, lab]) / float(da.loc[q, lab])
        rows.append(row)
    return pd.DataFrame(rows)


def per_campaign(table: pd.DataFrame, la: str, lb: str) -> pd.DataFrame:
    """The side-by-side table as rows (quantity, campaign): n, mean, std, P.. and P.. CI."""
    rows = []
    for _, r in table.iterrows():
        for name in (la, lb):
            cols = [c for c in table.columns if c.endswith(f" {name}")]
            rows.append({"quantity": r["quantity"], "campaign": name, **{c[: -len(name) - 1]: r[c] for c in cols}})
    return pd.DataFrame(rows)


def _used(summary: pd.DataFrame) -> pd.DataFrame:
    mask, _ = st.member_filter(summary)
    return summary[mask]


def _peaks_figures(sa, sb, la, lb, fig_dir: Path) -> list[Path]:
    out = []
    for name, group, title in (
        ("box_angles.png", ("alpha", "beta"), "Peak aerodynamic angles"),
        ("box_loads.png", ("q_dyn", "q_alpha_tot", "f_y", "f_z", "f_n"), "Peak aerodynamic loads"),
        ("box_moments.png", ("m_n", "n_lat"), "Peak moment and lateral load factor"),
    ):
        panels = []
        for q in group:
            unit, factor = st.display_value(q)
            panels.append(
                (
                    f"peak {rp.LABELS.get(q, q)} [{unit}]",
                    {la: sa[f"{q}_max"].to_numpy(float) * factor, lb: sb[f"{q}_max"].to_numpy(float) * factor},
                )
            )
        out.append(plots.boxplot_panels(panels, fig_dir / name, f"{title}: {la} vs {lb}"))
    return out


def _envelopes_figure(ha, hb, ua, ub, la, lb, path: Path) -> Path | None:

    sets = []
    for h, used, label, color in ((ha, ua, la, "tab:blue"), (hb, ub, lb, "tab:orange")):
        members = np.intersect1d(h["member"].unique(), used["member"]) if len(h) else np.array([])
        if len(members):
            sets.append((h, members, label, color))
    if not sets:
        return None
    fig, axes = plots._grid(len(rp.HISTORY_PANELS), 2)
    for ax, (col, q) in zip(axes, rp.HISTORY_PANELS):
        unit, factor = st.display_value(q)
        for h, members, label, color in sets:
            env = st.history_envelope(h, col, members=members)
            t = env["t"].to_numpy()
            ax.fill_between(
                t, env["P5"] * factor, env["P95"] * factor, color=color, alpha=0.25, lw=0, label=f"{label} 5–95 %"
            )
            ax.plot(t, env["P50"] * factor, color=color, lw=1.2, label=f"{label} median")
            ax.plot(t, env["min"] * factor, color=color, lw=0.6, ls=":")
            ax.plot(t, env["max"] * factor, color=color, lw=0.6, ls=":")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{rp.LABELS.get(q, q)} [{unit}]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return plots._finish(fig, path, f"Time-history envelopes: {la} vs {lb}")


#: The mean Earth radius [m] of the ground distance between the two campaigns' end points.
_R_MEAN = 6371008.8


def _end_state(summary: pd.DataFrame) -> pd.DataFrame:
    """Per member: the run's end altitude [km], Earth-relative speed [m/s], flight-path angle and
    heading [deg] (from the NED velocity), latitude and longitude [rad], indexed by member."""
    vn, ve, vd = (summary[f"v_{c}_end"].to_numpy() for c in ("north", "east", "down"))
    horizontal = np.hypot(vn, ve)
    return pd.DataFrame(
        {
            "altitude_end [km]": summary["altitude_end"].to_numpy() / 1e3,
            "speed_end [m/s]": np.sqrt(horizontal**2 + vd**2),
            "flight_path_angle_end [deg]": np.degrees(np.arctan2(-vd, horizontal)),
            "heading_end [deg]": np.degrees(np.arctan2(ve, vn)),
            "lat": summary["lat_end"].to_numpy(),
            "lon": summary["lon_end"].to_numpy(),
        },
        index=summary["member"].to_numpy(),
    )


def trajectory_deviation(sa: pd.DataFrame, sb: pd.DataFrame, la: str, lb: str) -> pd.DataFrame:
    """Issue 28: what campaign B's trajectory deviates from A's at the runs' end (a design change
    such as load relief costs trajectory): per quantity the medians of A and B, their difference
    and, over the members both campaigns fly (same member numbers: the same draws where the
    campaigns share seed and dispersions), the largest |B - A| member by member. The ground
    distance between the end points is the haversine distance on the mean Earth radius [km]
    (between the median end points, and member by member). sa, sb: the summaries' used members."""
    a, b = _end_state(sa), _end_state(sb)
    common = a.index.intersection(b.index)
    rows = []
    for q in [c for c in a.columns if c not in ("lat", "lon")]:
        d = (b.loc[common, q] - a.loc[common, q]).abs()
        rows.append([q, float(a[q].median()), float(b[q].median()), float(b[q].median() - a[q].median()), d.max()])

    def dist(lat1, lon1, lat2, lon2):
        h = np.sin((lat2 - lat1) / 2) ** 2 + np.cos(lat1) * np.cos(lat2) * np.sin((lon2 - lon1) / 2) ** 2
        return 2 * _R_MEAN * np.arcsin(np.sqrt(h)) / 1e3

    med = dist(a["lat"].median(), a["lon"].median(), b["lat"].median(), b["lon"].median())
    pair = dist(a.loc[common, "lat"], a.loc[common, "lon"], b.loc[common, "lat"], b.loc[common, "lon"])
    rows.append(["end point distance [km]", np.nan, np.nan, float(med), float(np.max(pair)) if len(common) else np.nan])
    cols = ["quantity", f"{la} median", f"{lb} median", f"{lb} - {la} (medians)", "max |B - A| per member"]
    return pd.DataFrame(rows, columns=cols)


def compare(dir_a, dir_b, out_dir) -> Comparison:
    """Compare two complete campaign folders; write the page into ``out_dir``.

    Raises InputError when either folder is not a complete campaign folder.
    """
    dir_a, dir_b, out_dir = Path(dir_a), Path(dir_b), Path(out_dir)
    man_a, sum_a, hist_a = _load(dir_a)
    man_b, sum_b, hist_b = _load(dir_b)
    la, lb = _labels(dir_a, dir_b, man_a, man_b)
    log.debug(
        "compare %s (%s: %d summary rows, %d history rows) with %s (%s: %d, %d) into %s",
        dir_a, la, len(sum_a), len(hist_a), dir_b, lb, len(sum_b), len(hist_b), out_dir,
    )  # fmt: skip
    fig_dir, tab_dir = out_dir / "figures", out_dir / "tables"
    fig_dir.mkdir(parents=True, exist_ok=True)
    tab_dir.mkdir(parents=True, exist_ok=True)
    stats_a, stats_b = st.peak_statistics(sum_a), st.peak_statistics(sum_b)
    table = side_by_side(stats_a, stats_b, la, lb)
    full = pd.concat([stats_a.assign(campaign=la), stats_b.assign(campaign=lb)]).reset_index()
    full.to_csv(tab_dir / "compare_peak_statistics.csv", index=False)
    ua, ub = _used(sum_a), _used(sum_b)
    lab = st.percentile_label(CI_PROB)
    blocks = [
        rp.Heading(f"Comparison: {la} vs {lb}", 1),
        rp.Text(
            f"{la}: {dir_a.resolve()} ({man_a['identity']['n_members']} members, backend "
            f"{man_a['identity']['backend']}, created {man_a.get('created', '?')}). "
            f"{lb}: {dir_b.resolve()} ({man_b['identity']['n_members']} members, backend "
            f"{man_b['identity']['backend']}, created {man_b.get('created', '?')})."
        ),
        rp.Text(
            f"Statistics over the members with status in {', '.join(st.DEFAULT_STATUSES)} "
            f"({len(ua)} of {len(sum_a)} in {la}, {len(ub)} of {len(sum_b)} in {lb})."
        ),
        rp.Heading("Peak statistics side by side"),
        rp.Table(
            f"Member peaks per campaign: mean, std (ddof = 1), P50 and {lab} with their "
            "95 % distribution-free confidence intervals",
            rp._formatted(per_campaign(table, la, lb)),
            "CI: the tightest equal-tailed interval between order statistics with "
            "binomial coverage >= 95 % (docs/report.md); n/a: that bound does not exist "
            f"at this member count ({lab} needs n >= 368 for an upper bound).",
            data=full,
            csv="compare_peak_statistics.csv",
        ),
        rp.Table(
            f"Differences: do the confidence intervals overlap, and the ratio {lb} / {la}",
            rp._formatted(table[["quantity", *[c for c in table.columns if c.endswith(("CIs overlap", "ratio B/A"))]]]),
            "'no': the two campaigns' percentiles differ at the 95 % level of each "
            "interval (a conservative check); 'yes': no difference shown; n/a: a CI "
            "bound is missing.",
        ),
        rp.Heading("Trajectory deviation at the end of the runs"),
        rp.Table(
            f"Where {lb} ends against {la}: altitude, Earth-relative speed, flight-path angle and "
            "heading at each run's end, and the ground distance between the end points",
            rp._formatted(trajectory_deviation(ua, ub, la, lb)),
            "Medians over each campaign's members; max |B - A|: member by member over the member "
            "numbers both campaigns fly (the same draws where they share seed and dispersions). "
            "The cost in trajectory of a change to the vehicle or its control (e.g. load relief).",
        ),
        rp.Heading("Dispersion of the peaks"),
    ]
    for box, what in zip(_peaks_figures(ua, ub, la, lb, fig_dir), ("angles", "loads")):
        blocks.append(
            rp.Figure(
                f"figures/{box.name}",
                f"Peak aerodynamic {what} of {la} and {lb} side by side",
                "one box per campaign and quantity: box = "
                "interquartile range, line = median, whiskers = 1.5 IQR, dots = "
                "members beyond.",
            )
        )
    blocks.append(rp.Heading("Time-history envelopes"))
    env = _envelopes_figure(hist_a, hist_b, ua, ub, la, lb, fig_dir / "envelopes.png")
    if env is None:
        blocks.append(rp.Text("Neither campaign recorded time histories: no envelopes."))
    else:
        blocks.append(
            rp.Figure(
                f"figures/{env.name}",
                f"Envelopes of {la} and {lb} overlaid",
                "per campaign: band = 5–95 % of the members at each time, line = "
                "median, dotted = min and max; members that stopped drop out.",
            )
        )
    html_path, md_path = out_dir / "compare.html", out_dir / "compare.md"
    md_path.write_text(rp.render_markdown(blocks), encoding="utf-8")
    html_path.write_text(rp.render_html(blocks, f"{la} vs {lb}"), encoding="utf-8")
    return Comparison(html=html_path, markdown=md_path, table=table, stats=full, labels=(la, lb))
