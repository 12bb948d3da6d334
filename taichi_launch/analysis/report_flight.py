"""The report's flight sections: the clamp flags, orbit insertion and target errors, peaks on the
analysis window's edges, and the unguided flight (impact points and their ellipses, static
margin).

Split out of :mod:`taichi_launch.analysis.report` (issue 30), which re-exports every name.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from taichi_launch.analysis import plots
from taichi_launch.analysis import statistics as st
from taichi_launch.analysis.report_render import (
    LABELS,
    Figure,
    Heading,
    Table,
    Text,
    _fmt,
    _formatted,
    _member_order,
)
from taichi_launch.results import FLAG_COUNTERS, QUANTITIES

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
    """The insertion state and osculating orbit of an orbital ascent (finalize.insertion_columns);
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
