"""After the run: a finished State turned into the backend-neutral results (issue 30: split out
of ``core.system`` by job).

Both backends end a run with :func:`finalize` (the summary's end-state, event, impact, flight,
insertion, stage-load and running-load columns; the history's derived columns), so both give the
same columns from the same declarations. The declarations are read from ``core.system`` at call
time (``S.STATE_VARS``, ``S.HISTORY_INDEX``, ...), so :func:`taichi_launch.core.system.extended`
applies here too. Shapes: a leading member axis N; units SI (angles rad).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from taichi_launch.core import system as S
from taichi_launch.core.system import (
    BURNOUT,
    DIVERGED,
    FLAG_COUNTERS,
    HISTORY_DERIVED,
    ORBIT_PERIGEE_MIN_M,
    QUANTITIES,
    QUANTITY_UNITS,
    Bins,
    Column,
    State,
    System,
    flight_kind,
    member_bodies,
    member_constant,
    member_wind,
    wind_profile_index,
)
from taichi_launch.reference import airflow, frames


@dataclass
class RawResults:
    """What a backend returns, in SI units.

    peak, t_peak, h_peak, mach_peak, sumsq: (N, Q) float64 over QUANTITIES; count (N,) steps
    accumulated; sumsq is count times the time-weighted mean of x^2 (issue 27 item 4: each
    sample weighted by its step, :func:`count_weighted`), so sqrt(sumsq / count) is the RMS in
    time on any grid (on a uniform one, the plain sum of x^2); status (N,) int (STATUS index);
    flags (N, len(FLAG_COUNTERS)) int;
    final (N, len(FINAL_COLUMNS)); extra: {name: (N,) or (N, k)} end values of the state
    variables declared with summary=True; history (H, S, len(S.HISTORY_COLUMNS)) for the members
    history_members (H,), S samples each (NaN after a member stopped); env_max, env_min
    (N, B, Q) binned envelopes (signed, NaN where a bin is empty; the bins of ``bins``, axes
    ENVELOPE_AXES one after the other), env_out (N, 3) accumulated steps outside each axis;
    labels: {column: (N,)} categorical member inputs that the System resolves (with several
    wind profiles: ``wind.profile`` int64 index and ``wind.profile_name`` its label);
    events: {column: (N,)} the stage and event columns (:func:`event_columns`); stage_loads:
    for a staged vehicle, {"peak", "t_peak", "h_peak", "mach_peak", "sumsq": (N, S, Q),
    "count": (N, S)} the accumulators per stage (peak NaN where a stage accumulated no step),
    {} otherwise (:func:`stage_load_arrays`); insertion: for an orbital flight
    (:func:`flight_kind`), {column: (N,)} the insertion state and its osculating elements
    (:func:`insertion_columns`), {} otherwise; flag_first: {column: (N,)} the time, altitude
    and Mach number of each flag counter's first flagged step (:func:`flag_first_columns`);
    history_derived: (H, S, len(HISTORY_DERIVED)) the host-derived history columns
    (:func:`derived_history`; None: not computed).
    """

    peak: np.ndarray
    t_peak: np.ndarray
    h_peak: np.ndarray
    mach_peak: np.ndarray
    sumsq: np.ndarray
    count: np.ndarray
    status: np.ndarray
    flags: np.ndarray
    final: np.ndarray
    history: np.ndarray
    history_members: np.ndarray
    extra: dict = field(default_factory=dict)
    env_max: np.ndarray | None = None
    env_min: np.ndarray | None = None
    env_out: np.ndarray | None = None
    bins: Bins | None = None
    labels: dict = field(default_factory=dict)
    events: dict = field(default_factory=dict)
    stage_loads: dict = field(default_factory=dict)
    insertion: dict = field(default_factory=dict)
    flag_first: dict = field(default_factory=dict)
    history_derived: np.ndarray | None = None
    running_loads: dict = field(default_factory=dict)


def n_samples(sys: System) -> int:
    """History samples per member: steps k = 0, d, 2d, ... up to and including n_steps."""
    return sys.num.n_steps // sys.num.decimation + 1


def end_state_columns(sys: System, state: State, members) -> np.ndarray:
    """Host-only. The FINAL_COLUMNS (N, F) of a finished state: time, altitude, airspeed
    without gusts, Mach, mass, WGS-84 geodetic position, Earth-relative NED velocity, 3-2-1
    Euler angles of the body w.r.t. NED of the altitude model, body rates."""
    from taichi_launch.reference import atmosphere, quaternion
    from taichi_launch.reference import wind as wind_model

    e = sys.earth
    t = state.t_end
    theta = e.theta0 + e.omega_e * t
    R_IE_T = frames.r_theta(np.broadcast_to(theta, t.shape))
    r_E = np.einsum("nij,nj->ni", R_IE_T, state.r_I)
    h, R_NE = frames.altitude_ned(r_E, e.altitude_model, e.radius)
    rho, a, _ = atmosphere.lookup(sys.atm.rho, sys.atm.a, h, sys.atm.dh, sys.atm.interpolate, *sys.atm.segments())
    wind_N, _ = member_wind(sys, members, h)
    R_EI = np.swapaxes(R_IE_T, 1, 2)
    wind_B = wind_model.wind_to_body(wind_N, R_NE, R_EI, state.q)
    v_air_B = airflow.relative_airflow(state.v_I, state.r_I, wind_B, np.zeros_like(wind_B), state.q, e.omega_e)
    V = np.linalg.norm(v_air_B, axis=1)
    m_b = member_bodies(sys, members)[0]
    if sys.vehicle.staged:  # issue 14: the bodies still on the vehicle
        m_b = np.where(state.attached[:, : m_b.shape[1]] == 1, m_b, 0.0)
    m_total = m_b.sum(axis=1) + state.m_tank.sum(axis=1)
    lat, lon, hg = frames.geodetic_from_ecef(r_E)
    v_rel_I = state.v_I - frames.corotation_velocity(state.r_I, e.omega_e)
    R_NI = np.swapaxes(R_EI @ R_NE, 1, 2)
    v_N = np.einsum("nij,nj->ni", R_NI, v_rel_I)
    C_NB = R_NI @ quaternion.quat_to_dcm(state.q)
    yaw, pitch, roll = airflow.euler_from_dcm(C_NB)
    w_B = quaternion.rotate_i2b(state.q, state.w_I)
    return np.stack(
        [
            state.t_win_first,
            state.t_win_last,
            t,
            h,
            V,
            V / a,
            m_total,
            lat,
            lon,
            hg,
            v_N[:, 0],
            v_N[:, 1],
            v_N[:, 2],
            yaw,
            pitch,
            roll,
            w_B[:, 0],
            w_B[:, 1],
            w_B[:, 2],
            state.t_liftoff,
            state.t_tower,
            state.tower_drift,
            np.where(state.count > 0, state.clock_f_n, np.nan),
        ],
        axis=1,
    )


def count_weighted(sumsq_w, w_acc, count):
    """Host-only. The step-weighted sums of squares (..., Q) (each sample's x^2 times its step
    w_k = dt_k / dt in base steps) over their weight w_acc (...) as ``count`` (...) times their
    time mean (issue 27 item 4), so that sqrt(result / count) = sqrt(sum x_k^2 dt_k / sum dt_k);
    0 where nothing accumulated. On a uniform grid w_k = 1 exactly: the plain sum of x^2."""
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(w_acc[..., None] > 0, sumsq_w / w_acc[..., None], 0.0)
    return mean * count[..., None]


def derived_history(sys: System, history: np.ndarray) -> np.ndarray:
    """Host-only. The HISTORY_DERIVED columns (H, S, D) of a recorded history (H, S, C) in the
    S.HISTORY layout (rows after a member stopped are NaN and stay NaN): from theta_era, r, v, q,
    w and altitude, with the run's Earth (omega_e, altitude model, radius) and atmosphere
    table; the formulas of the end state's (end_state_columns)."""
    from taichi_launch.reference import atmosphere, quaternion

    h_, s_, c_ = history.shape
    flat = history.reshape(h_ * s_, c_)
    out = np.full((flat.shape[0], len(HISTORY_DERIVED)), np.nan)
    col = S.HISTORY_INDEX
    used = [col[n] for n in ("theta_era", "r_x", "r_y", "r_z", "v_x", "v_y", "v_z", "q_w", "q_x", "q_y", "q_z")]
    used += [col[n] for n in ("w_x", "w_y", "w_z", "altitude")]
    ok = np.all(np.isfinite(flat[:, used]), axis=1)
    if np.any(ok):
        x = flat[ok]
        e = sys.earth
        r_I, v_I = x[:, col["r_x"] : col["r_x"] + 3], x[:, col["v_x"] : col["v_x"] + 3]
        q, w_I = x[:, col["q_w"] : col["q_w"] + 4], x[:, col["w_x"] : col["w_x"] + 3]
        R_IE_T = frames.r_theta(x[:, col["theta_era"]])
        r_E = np.einsum("nij,nj->ni", R_IE_T, r_I)
        _, R_NE = frames.altitude_ned(r_E, e.altitude_model, e.radius)
        R_NI = np.swapaxes(np.swapaxes(R_IE_T, 1, 2) @ R_NE, 1, 2)
        v_N = np.einsum("nij,nj->ni", R_NI, v_I - frames.corotation_velocity(r_I, e.omega_e))
        yaw, pitch, roll = airflow.euler_from_dcm(R_NI @ quaternion.quat_to_dcm(q))
        w_B = quaternion.rotate_i2b(q, w_I)
        rho, a, _ = atmosphere.lookup(
            sys.atm.rho, sys.atm.a, x[:, col["altitude"]], sys.atm.dh, sys.atm.interpolate, *sys.atm.segments()
        )
        out[ok] = np.column_stack([v_N, yaw, pitch, roll, w_B, rho, a])
    return out.reshape(h_, s_, len(HISTORY_DERIVED))


def running_load_arrays(sys: System, state: State) -> dict[str, np.ndarray]:
    """Host-only. The running loads of a finished run (issue 28; {} without them): ``x`` (S+1,)
    the stations [m]; ``peak`` (N, S+1, 2) max [|M| N m, |V| N] (NaN where no step was
    accumulated), ``t``, ``h``, ``mach`` (N, S+1, 2) at each peak; ``max``, ``min`` (N, S+1, 5)
    the signed envelopes of reference.loads.SECTION_COMPONENTS; ``M_allow``, ``V_allow`` (S+1,)
    the allowables (NaN without)."""
    ld = sys.loads
    if not ld.on:
        return {}
    none = (state.lds_peak < 0.0) | (state.status == DIVERGED)[:, None, None]
    return {
        "x": np.array(ld.x_b),
        "peak": np.where(none, np.nan, state.lds_peak),
        "t": np.where(none, np.nan, state.lds_t),
        "h": np.where(none, np.nan, state.lds_h),
        "mach": np.where(none, np.nan, state.lds_mach),
        "max": np.where(none[..., :1], np.nan, state.lds_max),
        "min": np.where(none[..., :1], np.nan, state.lds_min),
        "M_allow": np.array(ld.M_allow),
        "V_allow": np.array(ld.V_allow),
    }


def finalize(sys: System, members, state: State, history, history_members) -> RawResults:
    """Host-only. The RawResults of a finished run (the end-state columns and the derived
    history columns computed here)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        final = end_state_columns(sys, state, members)
        derived = derived_history(sys, np.asarray(history, dtype=np.float64))
    peak = np.where(state.count[:, None] > 0, state.peak, np.nan)
    extra = {v.name: getattr(state, v.name) for v in S.STATE_VARS if v.summary}
    return RawResults(
        peak=peak,
        t_peak=state.t_peak,
        h_peak=state.h_peak,
        mach_peak=state.mach_peak,
        sumsq=count_weighted(state.sumsq, state.w_acc, state.count),
        count=state.count,
        status=state.status,
        flags=state.flags,
        final=final,
        history=history,
        history_members=np.asarray(history_members),
        extra=extra,
        env_max=state.env_max,
        env_min=state.env_min,
        env_out=state.env_out,
        bins=sys.bins,
        labels=member_labels(sys, members),
        events={**event_columns(sys, state), **flight_columns(sys, state, members)},
        stage_loads=stage_load_arrays(sys, state),
        insertion=insertion_columns(sys, state) if flight_kind(sys) == "orbital" else {},
        flag_first=flag_first_columns(state),
        history_derived=derived,
        running_loads=running_load_arrays(sys, state),
    )


#: The suffixes of the first-flagged-step columns ``<flag>_<suffix>`` (flag_first_columns) and units.
FLAG_FIRST_SUFFIXES = (("t_first", "s"), ("h_first", "m"), ("mach_first", "-"))


def flag_first_columns(state: State) -> dict[str, np.ndarray]:
    """Host-only. Where each clamp or limit of FLAG_COUNTERS first acted, (N,) each: for a counter
    ``n_<flag>``, ``<flag>_t_first`` [s], ``<flag>_h_first`` [m] and ``<flag>_mach_first`` [-], the
    time, altitude and Mach number of the first running step it flagged (NaN: never flagged)."""
    out = {}
    for j, name in enumerate(FLAG_COUNTERS):
        flag = name.removeprefix("n_")
        for (suffix, _), arr in zip(FLAG_FIRST_SUFFIXES, (state.t_flag, state.h_flag, state.mach_flag)):
            out[f"{flag}_{suffix}"] = arr[:, j]
    return out


def flag_first_unit(name: str) -> str | None:
    """The unit of a column of :func:`flag_first_columns` (None for another name)."""
    for counter in FLAG_COUNTERS:
        for suffix, unit in FLAG_FIRST_SUFFIXES:
            if name == f"{counter.removeprefix('n_')}_{suffix}":
                return unit
    return None


#: The insertion columns of :func:`insertion_columns` with their units, in column order.
INSERTION_UNITS = {
    "insertion_cutoff": "-",
    **{f"insertion_r_{a}": "m" for a in "xyz"},
    **{f"insertion_v_{a}": "m/s" for a in "xyz"},
    "insertion_altitude": "m",
    "insertion_speed": "m/s",
    "insertion_fpa": "rad",
    "orbit_a": "m",
    "orbit_e": "-",
    "orbit_i": "rad",
    "orbit_raan": "rad",
    "orbit_argp": "rad",
    "orbit_nu": "rad",
    "orbit_perigee_altitude": "m",
    "orbit_apogee_altitude": "m",
    "orbit_reached": "-",
    # issue 27: the target orbit of closed-loop guidance and the errors against it (NaN without one)
    "target_perigee_altitude": "m",
    "target_apogee_altitude": "m",
    "target_inclination": "rad",
    "insertion_perigee_error": "m",
    "insertion_apogee_error": "m",
    "insertion_inclination_error": "rad",
}


def insertion_columns(sys: System, state: State) -> dict[str, np.ndarray]:
    """Host-only. The insertion state of an orbital ascent and its osculating two-body elements
    (reference.gravity.orbital_elements with the System's ``earth.mu``), (N,) each, INSERTION_UNITS:

    * ``insertion_cutoff``: whether the end state is the final cut-off (status ``burnout`` with
      the last stage current): members stop at the last burnout by default
      (``simulation.stop_at_burnout``); otherwise the end state is that of the run's end;
    * ``insertion_r_x|y|z`` [m], ``insertion_v_x|y|z`` [m/s]: the ECI state at the end (t_end);
    * ``insertion_altitude`` = |r| - R [m] and the perigee and apogee altitudes
      ``orbit_perigee_altitude``, ``orbit_apogee_altitude`` = r_p - R, r_a - R [m] above the
      sphere of the equatorial radius R = ``earth.radius`` (6,378,137 m by default; not the
      geodetic height: an altitude over the equator's radius, as orbits are quoted);
    * ``insertion_speed`` = |v_I| [m/s] (inertial), ``insertion_fpa`` [rad] the inertial
      flight-path angle atan2(r . v, |r x v|) (above the local horizontal, > 0 climbing);
    * ``orbit_a`` [m], ``orbit_e`` [-], ``orbit_i``, ``orbit_raan``, ``orbit_argp``, ``orbit_nu`` [rad];
    * ``orbit_reached``: e < 1 and a perigee altitude above ORBIT_PERIGEE_MIN_M (150 km);
    * issue 27, with a target orbit (Gnc.target_rp, target_ra, target_incl; NaN without one):
      ``target_perigee_altitude``, ``target_apogee_altitude`` [m] (over R, as the orbit's) and
      ``target_inclination`` [rad], and the errors ``insertion_perigee_error``,
      ``insertion_apogee_error`` [m] (orbit less target) and ``insertion_inclination_error`` [rad].
    """
    from taichi_launch.reference import gravity

    e = sys.earth
    r_I, v_I = state.r_I, state.v_I
    el = gravity.orbital_elements(r_I, v_I, e.mu)
    r = np.linalg.norm(r_I, axis=1)
    fpa = np.arctan2(np.einsum("ni,ni->n", r_I, v_I), np.linalg.norm(np.cross(r_I, v_I), axis=1))
    last = state.stage == sys.vehicle.n_stages if sys.vehicle.staged else np.ones(r.shape, dtype=bool)
    perigee = el["r_perigee"] - e.radius
    out = {
        "insertion_cutoff": (state.status == BURNOUT) & last,
        **{f"insertion_r_{a}": r_I[:, j] for j, a in enumerate("xyz")},
        **{f"insertion_v_{a}": v_I[:, j] for j, a in enumerate("xyz")},
        "insertion_altitude": r - e.radius,
        "insertion_speed": np.linalg.norm(v_I, axis=1),
        "insertion_fpa": fpa,
        "orbit_a": el["a"],
        "orbit_e": el["e"],
        "orbit_i": el["i"],
        "orbit_raan": el["raan"],
        "orbit_argp": el["argp"],
        "orbit_nu": el["nu"],
        "orbit_perigee_altitude": perigee,
        "orbit_apogee_altitude": el["r_apogee"] - e.radius,
        "orbit_reached": (el["e"] < 1.0) & (perigee > ORBIT_PERIGEE_MIN_M),
    }
    g = sys.gnc
    tgt = np.full(r.shape, 1.0)
    out["target_perigee_altitude"] = tgt * (g.target_rp - e.radius)
    out["target_apogee_altitude"] = tgt * (g.target_ra - e.radius)
    out["target_inclination"] = tgt * g.target_incl
    out["insertion_perigee_error"] = perigee - out["target_perigee_altitude"]
    out["insertion_apogee_error"] = out["orbit_apogee_altitude"] - out["target_apogee_altitude"]
    out["insertion_inclination_error"] = el["i"] - g.target_incl
    assert tuple(out) == tuple(INSERTION_UNITS)
    return out


def stage_load_arrays(sys: System, state: State) -> dict[str, np.ndarray]:
    """Host-only. The per-stage accumulators of a finished staged run (RawResults.stage_loads):
    ``peak``, ``t_peak`` [s], ``h_peak`` [m], ``mach_peak`` [-], ``sumsq`` (N, S, Q) over
    QUANTITIES (peak NaN where the stage accumulated no step) and ``count`` (N, S); {} for a
    vehicle that is not staged (Vehicle.staged)."""
    if not sys.vehicle.staged:
        return {}
    count = state.count_stage
    return {
        "peak": np.where(count[:, :, None] > 0, state.peak_stage, np.nan),
        "t_peak": state.t_peak_stage,
        "h_peak": state.h_peak_stage,
        "mach_peak": state.mach_peak_stage,
        "sumsq": count_weighted(state.sumsq_stage, state.w_acc_stage, count),
        "count": count,
    }


#: The per-stage load columns of the summary (issue 14): ``<q><suffix>_stage<k>``, in the order
#: of the whole-flight ``<q><suffix>`` columns, with the unit of q or the one given here.
STAGE_LOAD_SUFFIXES = (("_max", None), ("_t_max", "s"), ("_h_max", "m"), ("_mach_max", "-"), ("_rms", None))


def stage_load_unit(name: str) -> str | None:
    """The unit of a per-stage load column ``<q><suffix>_stage<k>`` (None for another name)."""
    base, sep, k = name.rpartition("_stage")
    if not sep or not k.isdigit():
        return None
    for q in QUANTITIES:
        for suffix, unit in STAGE_LOAD_SUFFIXES:
            if base == q + suffix:
                return QUANTITY_UNITS[q] if unit is None else unit
    return None


def running_load_unit(name: str) -> str | None:
    """The unit of a running-load summary column ``lds_<kind>_s<jj>`` (results.running_load_columns;
    issue 28), None for another name: x [m]; M and M_y, M_z values [N m]; V, V_y, V_z, N [N]; the
    peaks' times [s], altitudes [m], Mach numbers [-]."""
    base, sep, j = name.rpartition("_s")
    if not base.startswith("lds_") or not sep or not j.isdigit():
        return None
    kind = base[4:]
    for suffix, unit in (("_t_max", "s"), ("_h_max", "m"), ("_mach_max", "-")):
        if kind.endswith(suffix):
            return unit
    if kind == "x":
        return "m"
    load = kind.split("_env")[0].split("_max")[0].split("_allow")[0]
    return {"M": "N m", "M_y": "N m", "M_z": "N m", "V": "N", "V_y": "N", "V_z": "N", "N": "N"}.get(load)


#: The prefixes of the event-time columns of event_columns (all in s).
EVENT_TIME_PREFIXES = ("t_ignition_", "t_burnout_", "t_separation_", "t_jettison_", "t_impact_")


def event_unit(name: str) -> str | None:
    """The unit of a summary column of :func:`event_columns` (None for another name): "-" for
    ``stage_end`` and ``phase_end``, "s" for the event times."""
    if name in ("stage_end", "phase_end"):
        return "-"
    if name.startswith(("lat_impact_", "lon_impact_")):
        return "rad"
    if name.startswith("downrange_impact_"):
        return "m"
    if name.startswith("mass_tracked_"):
        return "kg"
    return "s" if name.startswith(EVENT_TIME_PREFIXES) else None


def event_columns(sys: System, state: State) -> dict[str, np.ndarray]:
    """Host-only. The summary columns of the stages and events (issue 14), {} for a vehicle of
    one stage without jettison: ``stage_end`` (1..S) and ``phase_end`` (PHASES index) at the
    end, ``t_ignition_<k>``, ``t_burnout_<k>`` for k = 1..S, ``t_separation_<k>`` for
    k = 1..S-1 and ``t_jettison_<body name>`` [s], NaN for an event that did not happen."""
    veh = sys.vehicle
    if not veh.staged:
        return {}
    out = {"stage_end": state.stage, "phase_end": state.phase}
    for k in range(veh.n_stages):
        out[f"t_ignition_{k + 1}"] = state.t_ignition[:, k]
        out[f"t_burnout_{k + 1}"] = state.t_burnout[:, k]
    for k in range(veh.n_stages - 1):
        out[f"t_separation_{k + 1}"] = state.t_separation[:, k]
    for j, name in enumerate(veh.jet_names):
        out[f"t_jettison_{name}"] = state.t_jettison[:, j]
    out.update(impact_columns(sys, state))
    return out


def impact_columns(sys: System, state: State) -> dict[str, np.ndarray]:
    """Host-only. The ground impacts of the tracked separated stages (issue 14; {} without one):
    for each tracked stage k, ``t_impact_<k>`` [s], the WGS-84 geodetic ``lat_impact_<k>``,
    ``lon_impact_<k>`` [rad] of the impact point (ECEF at the impact time) and
    ``downrange_impact_<k>`` [m], the great-circle distance on the sphere of ``earth.radius``
    from the pad (state ``pad_E``) to it; NaN where the stage did not reach the ground in the run;
    ``mass_tracked_<k>`` [kg] its mass at the separation (NaN: not separated)."""
    out: dict[str, np.ndarray] = {}
    for d, k in enumerate(sys.vehicle.track_stage):
        t = state.t_impact[:, d]
        g = ground_track(sys, state.pad_E, state.r_impact[:, d], t, np.zeros_like(t))
        out[f"t_impact_{k}"] = t
        out[f"lat_impact_{k}"] = g["lat"]
        out[f"lon_impact_{k}"] = g["lon"]
        out[f"downrange_impact_{k}"] = g["range"]
        out[f"mass_tracked_{k}"] = np.where(state.deb_flying[:, d] + np.isfinite(t) > 0, state.deb_m[:, d], np.nan)
    return out


#: The summary columns of the unguided flight products (issue 26, :func:`flight_columns`), with
#: unit, frame and meaning; FLIGHT_UNITS (read by export.column_unit through ``_schema_unit``).
_TRACK = "great circle from the pad (sphere of earth.radius)"
_ALONG = "downrange along the launch azimuth, crossrange to its right"
FLIGHT: tuple[Column, ...] = (
    Column("t_rail_exit", "final", "t_rail_exit", None, "s", "", "the last rail button leaves the rail (NaN: no rail)"),
    Column("v_rail_exit", "final", "v_rail_exit", None, "m/s", "Earth-relative", "speed along the rail at its exit"),
    Column("altitude_apogee", "final", "h", None, "m", "altitude model", "max altitude over the running steps"),
    Column("t_apogee", "final", "t", None, "s", "", "time of the apogee"),
    Column("range_apogee", "final", "range", None, "m", _TRACK, "ground distance of the apogee from the pad"),
    Column("downrange_apogee", "final", "downrange", None, "m", _ALONG, "downrange of the apogee"),
    Column("crossrange_apogee", "final", "crossrange", None, "m", _ALONG, "crossrange of the apogee"),
    Column("max_mach", "final", "mach", None, "-", "air-relative", "max Mach number over the running steps"),
    Column("max_n_x", "final", "n_B", 0, "g", "body", "max axial load factor over the running steps"),
    Column("t_max_n_x", "final", "t", None, "s", "", "time of max_n_x"),
    Column("t_impact", "final", "t", None, "s", "", "time of ground contact (status impact; NaN otherwise)"),
    Column("lat_impact", "final", "lat", None, "rad", "WGS-84", "geodetic latitude of the impact point"),
    Column("lon_impact", "final", "lon", None, "rad", "WGS-84", "longitude of the impact point"),
    Column("range_impact", "final", "range", None, "m", _TRACK, "ground distance of the impact from the pad"),
    Column("bearing_impact", "final", "bearing", None, "rad", "from north towards east", "bearing of the impact"),
    Column("downrange_impact", "final", "downrange", None, "m", _ALONG, "downrange of the impact"),
    Column("crossrange_impact", "final", "crossrange", None, "m", _ALONG, "crossrange of the impact"),
    Column("east_impact", "final", "east", None, "m", "azimuthal equidistant about the pad", "east of the impact"),
    Column("north_impact", "final", "north", None, "m", "azimuthal equidistant about the pad", "north of the impact"),
    Column("propellant_left", "final", "m_tank", None, "kg", "", "propellant still in the tanks at the end"),
)
FLIGHT_UNITS = {c.name: c.unit for c in FLIGHT}


def ground_track(sys: System, pad_E, r_I, t, azimuth) -> dict[str, np.ndarray]:
    """Host-only. Where ECI positions r_I (N, 3) [m] at times t (N,) [s] lie relative to the
    pad pad_E (N, 3, ECEF) and the launch azimuth (N,) [rad from north]: the WGS-84 geodetic
    ``lat``, ``lon`` [rad] (of the ECEF position at t); on the sphere of ``earth.radius`` the
    great-circle ``range`` [m] from the pad (geocentric directions) and the initial ``bearing``
    [rad, from north towards east] of that great circle at the pad; ``downrange`` = range
    cos(bearing - azimuth) and ``crossrange`` = range sin(bearing - azimuth) [m] (positive to
    the right of the launch azimuth); ``east`` = range sin(bearing), ``north`` = range
    cos(bearing) [m] (the azimuthal equidistant projection about the pad: the distance from the
    pad exact). NaN where t is NaN."""
    e = sys.earth
    t = np.asarray(t, dtype=np.float64)
    theta = e.theta0 + e.omega_e * np.where(np.isnan(t), 0.0, t)
    r_E = np.einsum("nij,nj->ni", frames.r_theta(theta), r_I)
    lat, lon, _ = frames.geodetic_from_ecef(r_E)
    c = np.linalg.norm(np.cross(pad_E, r_E), axis=1)
    angle = np.arctan2(c, np.einsum("ni,ni->n", pad_E, r_E))
    lat1 = np.arctan2(pad_E[:, 2], np.hypot(pad_E[:, 0], pad_E[:, 1]))
    lat2 = np.arctan2(r_E[:, 2], np.hypot(r_E[:, 0], r_E[:, 1]))
    dlon = np.arctan2(r_E[:, 1], r_E[:, 0]) - np.arctan2(pad_E[:, 1], pad_E[:, 0])
    bearing = np.arctan2(
        np.sin(dlon) * np.cos(lat2), np.cos(lat1) * np.sin(lat2) - np.sin(lat1) * np.cos(lat2) * np.cos(dlon)
    )
    rng = e.radius * angle
    off = bearing - np.asarray(azimuth, dtype=np.float64)
    out = {
        "lat": lat,
        "lon": lon,
        "range": rng,
        "bearing": bearing,
        "downrange": rng * np.cos(off),
        "crossrange": rng * np.sin(off),
        "east": rng * np.sin(bearing),
        "north": rng * np.cos(bearing),
    }
    return {k: np.where(np.isnan(t), np.nan, v) for k, v in out.items()}


def flight_columns(sys: System, state: State, members) -> dict[str, np.ndarray]:
    """Host-only. The summary columns of the unguided flight products (issue 26, FLIGHT_UNITS),
    for every run: the rail exit (``t_rail_exit`` [s], ``v_rail_exit`` [m/s], the
    Earth-relative speed along the rail when the last button leaves it; NaN without a rail or
    before the exit), the apogee (``altitude_apogee`` [m], the max altitude of the altitude
    model over the running steps, ``t_apogee`` [s] and its ground track: ``range_apogee``,
    ``downrange_apogee``, ``crossrange_apogee`` [m], :func:`ground_track`), ``max_mach``
    (max Mach over the running steps, not the analysis window), ``max_n_x`` [g] and
    ``t_max_n_x`` [s] (the max axial load factor over the running steps and its time: the
    axial acceleration peaks at burnout, outside the aerodynamic window) and the ground impact of a
    member with status ``impact`` (``t_impact`` [s] and the point, interpolated linearly in the
    height over the step of ground contact: ``lat_impact``, ``lon_impact``, ``bearing_impact``
    [rad], ``range_impact``, ``downrange_impact``, ``crossrange_impact``, ``east_impact``,
    ``north_impact`` [m]; NaN for the other members); ``propellant_left`` [kg]: the propellant
    still in the tanks at the end (the propellant of mass_end; > 0 where a thrust curve ended
    before its tank was empty, or the run before burnout)."""
    azimuth = np.broadcast_to(member_constant(members, "earth.azimuth", sys.earth.azimuth), state.t_end.shape)
    apo = ground_track(sys, state.pad_E, state.r_apogee, state.t_apogee, azimuth)
    hit = ground_track(sys, state.pad_E, state.r_ground, state.t_ground, azimuth)
    out = {
        "t_rail_exit": state.t_rail_exit,
        "v_rail_exit": state.v_rail_exit,
        "altitude_apogee": state.h_apogee,
        "t_apogee": state.t_apogee,
        **{f"{k}_apogee": apo[k] for k in ("range", "downrange", "crossrange")},
        "max_mach": state.max_mach,
        "max_n_x": state.max_n_x,
        "t_max_n_x": state.t_max_n_x,
        "t_impact": state.t_ground,
        **{
            f"{k}_impact": hit[k]
            for k in ("lat", "lon", "range", "bearing", "downrange", "crossrange", "east", "north")
        },
        # the propellant of mass_end: what a thrust curve ending before its tank is empty leaves
        # (vehicle_toml warns when a curve's impulse / (g0 Isp) is below its tank's propellant)
        "propellant_left": state.m_tank.sum(axis=1).astype(np.float64),
    }
    return out


def member_labels(sys: System, members) -> dict[str, np.ndarray]:
    """Host-only. The categorical member inputs of a run (RawResults.labels): with several wind
    profiles, each member's profile index ``wind.profile`` (N,) int64 and its label
    ``wind.profile_name`` (N,) str (Wind.names); {} otherwise."""
    if sys.wind.n_profiles == 1:
        return {}
    p = wind_profile_index(sys, members)
    return {"wind.profile": p, "wind.profile_name": np.asarray(sys.wind.names, dtype=object)[p]}
