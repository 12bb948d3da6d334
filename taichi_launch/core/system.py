"""The backend-neutral system layer: the static System, the data declarations, State and the
initial state (the finalisation of a run: :mod:`taichi_launch.core.finalize`).

Both backends (``reference.simulation`` in numpy, ``kernels.simulation`` in Taichi) import this
module; neither imports the other. Everything a backend stores per member or shares between
members is DECLARED here once:

* :data:`STATE_VARS` - per-member state (name, components, dtype, unit, initial value). The numpy
  :class:`State`, the Taichi fields, their upload/download and the summary's end-state columns
  come from it. A variable declared with ``integral_of="<output>"`` is integrated by both
  backends (``x += dt * output`` over each running step) with no code of its own.
* :data:`OUTPUTS` - the fields of one derivative evaluation (the numpy dict / the Taichi struct
  ``Eval``), :data:`ENV_FIELDS` - those of the environment record.
* :data:`QUANTITIES` and :data:`HISTORY` - the §6.2 accumulated quantities and the history
  columns, each naming the record field (and component) it comes from.
* :func:`runtime_constants` - the runtime scalars (uploaded, not compiled); :func:`structure_key`
  - what is compiled (options and array shapes).

Shapes: a leading member axis N on the numpy side; units SI (angles rad).
"""

from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from taichi_launch.reference import aero, airflow, frames, mass, thrust, turbulence
from taichi_launch.reference.staging import EVENT_VALUE_KEYS, jettison_constant, separation_constant

#: Lift-off is declared once the altitude exceeds the pad by this much [m]; afterwards an
#: altitude below the pad is ground contact. Below the pad by more than this is contact at any time.
LIFTOFF_MARGIN_M = 1.0

#: Events located inside a time step (issue 27, design.md "One time step" item 4): a step is
#: split at every known time where the derivatives jump (thrust-curve nodes, ignitions, time
#: thresholds) and at the located time of every state event (a tank running dry, release from
#: the pad, rail exit, tower clearance, ground contact, altitude and q_dyn thresholds), found by
#: bisection of the RK4 segment's length down to EVENT_TOL_S [s]; a step has at most
#: MAX_SEGMENTS segments and bisection trials together (a member that needs more diverges).
EVENT_TOL_S = 1e-12
MAX_SEGMENTS = 400

#: Member statuses. A member still flying at the end of the run is "ok".
STATUS = ("ok", "burnout", "impact", "diverged")
RUNNING, BURNOUT, IMPACT, DIVERGED = 0, 1, 2, 3


# --------------------------------------------------------------------------- declarations
@dataclass(frozen=True)
class Var:
    """One declared per-member variable.

    size: components (0 = a scalar) or the name of a System size (``"tanks"``, ``"turb"``,
    ``"quantities"``, ``"flags"``, ``"bins"``), or a pair of them for a 2-D array per member (a
    Taichi scalar field of shape (N, a, b)); dtype ``"f64"`` or ``"i32"``; unit: SI unit text;
    init: initial value (every component); integral_of: an OUTPUTS name whose time integral
    this variable is (both backends add ``dt * output`` each running step); summary: whether
    the variable's end value goes into the summary table (``<name>_end`` columns).
    """

    name: str
    size: int | str | tuple
    dtype: str
    unit: str
    doc: str
    init: float = 0.0
    integral_of: str | None = None
    summary: bool = False


#: Per-member state. Order is the field order of both backends.
STATE_VARS: tuple[Var, ...] = (
    Var("r_I", 3, "f64", "m", "position, ECI"),
    Var("v_I", 3, "f64", "m/s", "velocity, ECI (inertial)"),
    Var("w_I", 3, "f64", "rad/s", "angular velocity, inertial components"),
    Var("q", 4, "f64", "-", "attitude quaternion body -> ECI [w, x, y, z]", init=np.nan),
    Var("m_tank", "tanks", "f64", "kg", "propellant mass per tank"),
    Var("gimbal", 2, "f64", "rad", "TVC gimbal angles [pitch, yaw] held over the step"),
    Var("gimbal_cmd", 2, "f64", "rad", "TVC gimbal command [pitch, yaw] (held between controller samples)"),
    Var("act", 4, "f64", "rad, rad/s", "actuator [angle pitch, yaw, rate pitch, yaw] at the end of the step"),
    Var("turb", "turb", "f64", "-", "Dryden filter states"),
    Var("gust_B", 3, "f64", "m/s", "turbulence velocity, body axes, held over the step"),
    Var("status", 0, "i32", "-", "RUNNING or the stop reason (STATUS index)"),
    Var("lifted", 0, "i32", "-", "1 once the vehicle has left the pad"),
    Var("burning", 0, "i32", "-", "1 once any thruster has produced thrust"),
    Var("t_end", 0, "f64", "s", "time of the last completed step"),
    Var("peak", "quantities", "f64", "-", "max |x| of each QUANTITY", init=-1.0),
    Var("t_peak", "quantities", "f64", "s", "time of each peak"),
    Var("h_peak", "quantities", "f64", "m", "altitude of each peak"),
    Var("mach_peak", "quantities", "f64", "-", "Mach number at each peak"),
    Var("clock_f_n", 0, "f64", "rad", "clock angle of the normal force at its peak: atan2(F_y, F_z)", np.nan),
    Var("sumsq", "quantities", "f64", "-", "sum of x^2 w over the accumulated steps (w: the step in base steps)"),
    Var("count", 0, "i32", "-", "accumulated steps"),
    Var("w_acc", 0, "f64", "-", "RMS weight: the accumulated steps' lengths in base steps dt (issue 27)"),
    Var("member_steps", 0, "i32", "-", "time steps integrated (issue 27: per-phase steps)", summary=True),
    Var("flags", "flags", "i32", "-", "steps with each FLAG_COUNTER active"),
    Var("t_flag", "flags", "f64", "s", "time of the first step with each FLAG_COUNTER active", np.nan),
    Var("h_flag", "flags", "f64", "m", "altitude at the first step with each FLAG_COUNTER active", np.nan),
    Var("mach_flag", "flags", "f64", "-", "Mach number at the first step with each FLAG_COUNTER active", np.nan),
    Var("win", 0, "i32", "-", "analysis window: 0 not yet open, 1 open, 2 closed"),
    Var("t_win_first", 0, "f64", "s", "time of the window's first accumulated step", init=np.nan),
    Var("t_win_last", 0, "f64", "s", "time of the window's last accumulated step", init=np.nan),
    Var("env_max", ("bins", "quantities"), "f64", "-", "binned max of each QUANTITY (signed); NaN: bin empty", np.nan),
    Var("env_min", ("bins", "quantities"), "f64", "-", "binned min of each QUANTITY (signed); NaN: bin empty", np.nan),
    Var("env_out", 3, "i32", "-", "accumulated steps outside each ENVELOPE_AXES range"),
    Var("held", 0, "i32", "-", "1 while held on the pad (hold_down: at rest there, thrust <= weight)"),
    Var("pad_E", 3, "f64", "m", "position at t = 0, ECEF (the pad)"),
    Var("up_E", 3, "f64", "-", "local up at the pad (altitude model), ECEF"),
    Var("t_liftoff", 0, "f64", "s", "time of release from the pad (first step with thrust > weight)", np.nan),
    Var("t_tower", 0, "f64", "s", "time the height above the pad first reached the tower", np.nan),
    Var("tower_drift", 0, "f64", "m", "horizontal distance from the pad at t_tower", np.nan),
    # stages and separation events (issue 14; written only for a staged vehicle, Vehicle.staged)
    Var("stage", 0, "i32", "-", "the current stage, 1..S", init=1),
    Var("phase", 0, "i32", "-", "PHASES index: 0 coasting, 1 burning (thrust > 0 in the last step)"),
    Var("t_stage_start", 0, "f64", "s", "ignition time of the current stage (its thrust curves' zero)"),
    Var("t_ignition", "stages", "f64", "s", "ignition time of each stage (stage 1: 0)", np.nan),
    Var("t_burnout", "stages", "f64", "s", "burnout time of each stage (thrust 0 after burning)", np.nan),
    Var("t_separation", "stages", "f64", "s", "separation time of each stage (the last: never)", np.nan),
    Var("t_jettison", "jettisons", "f64", "s", "time of each jettison event (Vehicle.jet_body)", np.nan),
    Var("attached", "bodies", "i32", "-", "1 while each body is on the vehicle", init=1),
    Var("q_dyn_max", 0, "f64", "Pa", "max dynamic pressure of the running steps so far (staged only)"),
    # loads per stage (issue 14; accumulated only for a staged vehicle): the §6.2 accumulators of
    # the steps flown with each stage as the current one (its ignition or start to its separation,
    # the coast before an ignition with the stage that is attached), [stage - 1, quantity]
    Var("peak_stage", ("stages", "quantities"), "f64", "-", "max |x| of each QUANTITY per stage", init=-1.0),
    Var("t_peak_stage", ("stages", "quantities"), "f64", "s", "time of each per-stage peak"),
    Var("h_peak_stage", ("stages", "quantities"), "f64", "m", "altitude of each per-stage peak"),
    Var("mach_peak_stage", ("stages", "quantities"), "f64", "-", "Mach number at each per-stage peak"),
    Var("sumsq_stage", ("stages", "quantities"), "f64", "-", "sum of x^2 w over each stage's accumulated steps"),
    Var("count_stage", "stages", "i32", "-", "accumulated steps per stage"),
    Var("w_acc_stage", "stages", "f64", "-", "RMS weight per stage: its accumulated steps' lengths in base steps"),
    # tracked separated stages (issue 14; Vehicle.track_stage): 3-DOF unpowered point masses
    Var("deb_r", ("tracked", 3), "f64", "m", "position of each tracked separated stage, ECI", np.nan),
    Var("deb_v", ("tracked", 3), "f64", "m/s", "velocity of each tracked separated stage, ECI", np.nan),
    Var("deb_m", "tracked", "f64", "kg", "mass of each tracked stage at its separation"),
    Var("deb_h", "tracked", "f64", "m", "height above the ground of each tracked stage at the last step end"),
    Var("deb_flying", "tracked", "i32", "-", "1 from the separation of a tracked stage to its ground impact"),
    Var("t_impact", "tracked", "f64", "s", "ground-impact time of each tracked stage", np.nan),
    Var("r_impact", ("tracked", 3), "f64", "m", "ground-impact position of each tracked stage, ECI", np.nan),
    # ---- unguided flight products (issue 26 item 3): the launch rail (reference.rail; written
    # only with Numerics.rail), the apogee and max Mach over the whole flight (every running
    # step, not the analysis window: flight_accumulate) and the ground impact point (the step
    # of ground contact, interpolated in height). Summary columns: finalize.flight_columns.
    Var("on_rail", 0, "i32", "-", "1 while on the launch rail (from t = 0 until the last button leaves it)"),
    Var("rail_E", 3, "f64", "-", "rail direction (body x at t = 0), ECEF unit vector"),
    Var("s_rail", 0, "f64", "m", "travel along the rail at the last step end"),
    Var("sd_rail", 0, "f64", "m/s", "Earth-relative speed along the rail at the last step end"),
    Var("t_rail_exit", 0, "f64", "s", "time the travel reached the rail length (interpolated)", np.nan),
    Var("v_rail_exit", 0, "f64", "m/s", "Earth-relative speed along the rail at rail exit", np.nan),
    Var("h_apogee", 0, "f64", "m", "max altitude over the running steps", np.nan),
    Var("t_apogee", 0, "f64", "s", "time of the max altitude", np.nan),
    Var("r_apogee", 3, "f64", "m", "position at the max altitude, ECI", np.nan),
    Var("max_mach", 0, "f64", "-", "max Mach number over the running steps", np.nan),
    Var("max_n_x", 0, "f64", "g", "max axial load factor over the running steps", np.nan),
    Var("t_max_n_x", 0, "f64", "s", "time of the max axial load factor", np.nan),
    Var("t_ground", 0, "f64", "s", "time of ground impact (status impact; interpolated in height)", np.nan),
    Var("r_ground", 3, "f64", "m", "position at ground impact, ECI (interpolated in height)", np.nan),
    # ---- closed-loop upper-stage guidance (issue 27, reference.guidance; written only with
    # Gnc.closed_loop_stage > 0): the last cycle's solution, held below the freeze time
    Var(
        "guid",
        7,
        "f64",
        "-",
        "closed-loop solution [A (-), B (1/s), t0 (s), burn time left at t0 (s), f_n (-), stage, C at t0 (-)]",
        np.nan,
    ),
    Var("cutoff", 0, "i32", "-", "1 once guidance has cut the last stage's engine off (target energy reached)"),
    # ---- running loads (issue 28, reference.loads; accumulated only with Loads.on): per station
    # [|M|, |V|] the resultant bending moment [N m] and shear [N] peaks with their time, altitude
    # and Mach number, and the signed envelopes of the SECTION_COMPONENTS [N, N, N, N m, N m]
    Var("lds_peak", ("stations", 2), "f64", "-", "max |M| [N m] and |V| [N] at each station", init=-1.0),
    Var("lds_t", ("stations", 2), "f64", "s", "time of each station peak", np.nan),
    Var("lds_h", ("stations", 2), "f64", "m", "altitude of each station peak", np.nan),
    Var("lds_mach", ("stations", 2), "f64", "-", "Mach number at each station peak", np.nan),
    Var("lds_max", ("stations", "sections"), "f64", "-", "max of N, V_y, V_z, M_y, M_z at each station", np.nan),
    Var("lds_min", ("stations", "sections"), "f64", "-", "min of N, V_y, V_z, M_y, M_z at each station", np.nan),
)

#: The non-terminal flight phases of a staged vehicle (state ``phase``; with ``stage``: "stage k
#: burning" / "stage k coasting").
PHASES = ("coasting", "burning")

#: The axes of the binned envelopes (issue 10): (name, unit, the record field binned on).
ENVELOPE_AXES = (("time", "s", "t"), ("altitude", "m", "h"), ("mach", "-", "mach"))

#: Fields of the environment record (numpy dict / Taichi struct Env): (name, shape, dtype).
ENV_FIELDS = (
    ("theta", 0, "f64"),
    ("h", 0, "f64"),
    ("R_NE", (3, 3), "f64"),
    ("R_EI", (3, 3), "f64"),
    ("rho", 0, "f64"),
    ("a", 0, "f64"),
    ("wind_N", 3, "f64"),
    ("wind_B", 3, "f64"),
    ("v_air_B", 3, "f64"),
    ("atm_flag", 0, "i32"),
    ("wind_flag", 0, "i32"),
)

#: Fields of one derivative evaluation (numpy dict / Taichi struct Eval): (name, size, dtype, unit).
OUTPUTS = (
    ("dv", 3, "f64", "m/s^2"),
    ("dw", 3, "f64", "rad/s^2"),
    ("dq", 4, "f64", "1/s"),
    ("V", 0, "f64", "m/s"),
    ("alpha", 0, "f64", "rad"),
    ("beta", 0, "f64", "rad"),
    ("alpha_tot", 0, "f64", "rad"),
    ("mach", 0, "f64", "-"),
    ("q_dyn", 0, "f64", "Pa"),
    ("q_alpha_tot", 0, "f64", "Pa rad"),
    ("F_aero_B", 3, "f64", "N"),
    ("M_aero_B", 3, "f64", "N m"),
    ("F_n", 0, "f64", "N"),
    ("M_mrp_B", 3, "f64", "N m"),
    ("M_n", 0, "f64", "N m"),
    ("n_B", 3, "f64", "g"),
    ("n_lat", 0, "f64", "g"),
    ("aero_flag", 0, "i32", "-"),
    ("thrust", 0, "f64", "N"),
    ("mdot", "tanks", "f64", "kg/s"),
    ("mass", 0, "f64", "kg"),
    # issue 28: the section loads at the base station x_0 [V_y, V_z] and [M_y, M_z] (reference.loads),
    # set after the step's first evaluation where the running loads are computed, NaN elsewhere
    ("V_base", 2, "f64", "N"),
    ("M_base", 2, "f64", "N m"),
)


_DEG = float(np.degrees(1.0))


@dataclass(frozen=True)
class Quantity:
    """A §6.2 accumulated quantity: max |x| with time, altitude, Mach, and RMS.

    source, component: the OUTPUTS field (and component) it is read from; unit: SI; label: its
    printed name; display: (unit, factor from SI) of the report, CLI and compare."""

    name: str
    source: str
    component: int | None
    unit: str
    label: str
    display: tuple[str, float]
    frame: str = ""  # the axes of a component or resultant ("": a scalar without one)


_KN, _KNM, _G = ("kN", 1e-3), ("kN m", 1e-3), ("g", 1.0)

#: The §6.2 quantities accumulated per member (order of the summary columns). Every table,
#: figure, CLI line and comparison of peaks reads them from here.
QUANTITY_DECL = (
    Quantity("alpha", "alpha", None, "rad", "alpha", ("deg", _DEG), "body"),
    Quantity("beta", "beta", None, "rad", "beta", ("deg", _DEG), "body"),
    Quantity("q_dyn", "q_dyn", None, "Pa", "q_dyn", ("kPa", 1e-3)),
    Quantity("f_y", "F_aero_B", 1, "N", "F_y", _KN, "body"),
    Quantity("f_z", "F_aero_B", 2, "N", "F_z", _KN, "body"),
    Quantity("alpha_tot", "alpha_tot", None, "rad", "alpha_tot", ("deg", _DEG), "body"),
    Quantity("q_alpha_tot", "q_alpha_tot", None, "Pa rad", "q alpha_tot", ("kPa deg", 1e-3 * _DEG)),
    # the loads of a loads review (issue 26): resultant normal force, aerodynamic pitching and
    # yawing moments about the vehicle's moment reference point and their resultant, axial and
    # lateral load factor (non-gravitational specific force / g0, body axes; the axial one peaks at
    # burnout, outside the aerodynamic window: its max over the flight is a flight product, max_n_x)
    Quantity("f_n", "F_n", None, "N", "F_n", _KN, "body"),
    Quantity("m_y", "M_mrp_B", 1, "N m", "M_y,mrp", _KNM, "body"),
    Quantity("m_z", "M_mrp_B", 2, "N m", "M_z,mrp", _KNM, "body"),
    Quantity("m_n", "M_n", None, "N m", "M_n,mrp", _KNM, "body"),
    Quantity("n_lat", "n_lat", None, "g", "n_lat", _G, "body"),
)
QUANTITIES = tuple(q.name for q in QUANTITY_DECL)
QUANTITY_UNITS = {q.name: q.unit for q in QUANTITY_DECL}
#: Index of the resultant normal force in QUANTITIES: its clock angle is kept at its peak.
F_N_INDEX = QUANTITIES.index("f_n")

#: Per-member counters of flagged events (steps where a clamp or limit was active).
FLAG_COUNTERS = ("n_atm_clamp", "n_wind_clamp", "n_aero_clamp", "n_tvc_saturated", "n_actuator_limited")


@dataclass(frozen=True)
class Column:
    """One output column: record ("time", "state", "env", "out"; "host" for one derived after the
    run; "final" for an end-state column of the summary), field, component, unit (SI), frame (the
    axes or reference of the value, "" for a scalar without one) and doc (what it is)."""

    name: str
    record: str
    source: str
    component: int | None
    unit: str
    frame: str = ""
    doc: str = ""


def _vec(names, record, source, unit, frame="", doc=""):
    """The columns of a vector's components; ``{c}`` in doc is the component's name suffix."""
    return tuple(
        Column(n, record, source, j, unit, frame, doc.format(c=n.rsplit("_", 1)[-1])) for j, n in enumerate(names)
    )


#: ECI: the ECEF frame rotated back by the Earth rotation angle theta_era (a frame of the date
#: like CIRS, not J2000; docs/models/frames.md); NED: the local north-east-down frame of the
#: altitude model (spherical or WGS-84).
_ECI = "ECI"
_NED = "local NED of the altitude model"

#: The history sample, in column order (both backends write exactly these).
HISTORY: tuple[Column, ...] = (
    Column("t", "time", "t", None, "s", "", "time since the lift-off command (t = 0)"),
    Column("theta_era", "env", "theta", None, "rad", "", "Earth rotation angle (ECEF = R3(theta_era) ECI)"),
    *_vec(("r_x", "r_y", "r_z"), "state", "r_I", "m", _ECI, "position, {c} component"),
    *_vec(("v_x", "v_y", "v_z"), "state", "v_I", "m/s", _ECI, "inertial velocity, {c} component"),
    *_vec(("q_w", "q_x", "q_y", "q_z"), "state", "q", "-", "body -> ECI", "attitude quaternion, {c} component"),
    *_vec(("w_x", "w_y", "w_z"), "state", "w_I", "rad/s", _ECI, "inertial angular velocity, {c} component"),
    Column("altitude", "env", "h", None, "m", "altitude model", "altitude above the reference surface"),
    Column("mach", "out", "mach", None, "-", "air-relative", "Mach number"),
    Column("q_dyn", "out", "q_dyn", None, "Pa", "air-relative", "dynamic pressure"),
    Column("airspeed", "out", "V", None, "m/s", "air-relative", "airspeed |v_air|"),
    Column("alpha", "out", "alpha", None, "rad", "body", "angle of attack"),
    Column("beta", "out", "beta", None, "rad", "body", "sideslip angle"),
    Column("alpha_tot", "out", "alpha_tot", None, "rad", "body", "total angle of attack"),
    *_vec(("fa_x", "fa_y", "fa_z"), "out", "F_aero_B", "N", "body", "aerodynamic force, {c} component"),
    *_vec(
        ("ma_x", "ma_y", "ma_z"), "out", "M_aero_B", "N m", "body", "aerodynamic moment about the CoM, {c} component"
    ),
    *_vec(("gust_u", "gust_v", "gust_w"), "state", "gust_B", "m/s", "body", "turbulence gust, {c} component"),
    *_vec(("wind_n", "wind_e", "wind_d"), "env", "wind_N", "m/s", _NED, "mean wind, {c} component"),
    Column("mass", "out", "mass", None, "kg", "", "total mass"),
    *_vec(("gimbal_pitch", "gimbal_yaw"), "state", "gimbal", "rad", "body", "TVC gimbal angle, {c}"),
    Column("thrust", "out", "thrust", None, "N", "", "total thrust magnitude"),
    Column("q_alpha_tot", "out", "q_alpha_tot", None, "Pa rad", "body", "dynamic pressure times total angle of attack"),
    Column("f_n", "out", "F_n", None, "N", "body", "resultant normal force |(F_y, F_z)|"),
    *_vec(
        ("m_mrp_x", "m_mrp_y", "m_mrp_z"),
        "out",
        "M_mrp_B",
        "N m",
        "body",
        "aerodynamic moment about the moment reference point, {c} component",
    ),
    Column("m_n", "out", "M_n", None, "N m", "body", "resultant aerodynamic moment (m_y, m_z) at the reference point"),
    *_vec(("n_x", "n_y", "n_z"), "out", "n_B", "g", "body", "load factor (non-gravitational specific force / g0), {c}"),
    Column("n_lat", "out", "n_lat", None, "g", "body", "lateral load factor |(n_y, n_z)|"),
    *_vec(
        ("V_base_y", "V_base_z"),
        "out",
        "V_base",
        "N",
        "body",
        "running-load shear at the base station, {c} (the loads balance's residual: 0 to rounding)",
    ),
    *_vec(
        ("M_base_y", "M_base_z"),
        "out",
        "M_base",
        "N m",
        "body",
        "running-load bending moment at the base station, {c} (the loads balance's residual)",
    ),
)
HISTORY_COLUMNS = tuple(c.name for c in HISTORY)
HISTORY_INDEX = {name: i for i, name in enumerate(HISTORY_COLUMNS)}
HISTORY_UNITS = {c.name: c.unit for c in HISTORY}
#: The geodetic position of each history sample (results.history_frame, from r and theta_era).
HISTORY_GEODETIC: tuple[Column, ...] = (
    Column("lat", "host", "lat", None, "rad", "WGS-84", "geodetic latitude"),
    Column("lon", "host", "lon", None, "rad", "WGS-84", "longitude (east positive)"),
    Column("h_geodetic", "host", "h", None, "m", "WGS-84", "height above the ellipsoid"),
)
#: History columns users plot, derived on the host after the run from the recorded HISTORY
#: columns (``finalize.derived_history``; record "host"): the Earth-relative velocity in the local
#: NED frame of the altitude model [m/s], the 3-2-1 Euler angles yaw, pitch, roll of the body
#: w.r.t. that NED frame [rad], the body-axis components p, q, r of the inertial angular
#: velocity [rad/s] (the rates the gyros measure), and the atmosphere's density [kg/m^3] and
#: speed of sound [m/s] at the recorded altitude (the run's atmosphere table).
HISTORY_DERIVED: tuple[Column, ...] = (
    *_vec(("v_north", "v_east", "v_down"), "host", "v_N", "m/s", _NED, "velocity relative to the Earth, {c}"),
    Column("yaw", "host", "euler_NB", 0, "rad", "body w.r.t. " + _NED, "3-2-1 Euler yaw (from north towards east)"),
    Column("pitch", "host", "euler_NB", 1, "rad", "body w.r.t. " + _NED, "3-2-1 Euler pitch (nose above horizontal)"),
    Column("roll", "host", "euler_NB", 2, "rad", "body w.r.t. " + _NED, "3-2-1 Euler roll"),
    *(
        Column(n, "host", "w_B", j, "rad/s", "body", f"inertial angular velocity, body {a} (gyro rate)")
        for j, (n, a) in enumerate(zip("pqr", "xyz"))
    ),
    Column("rho", "host", "rho", None, "kg/m^3", "", "air density at the altitude (the run's atmosphere)"),
    Column("sound_speed", "host", "a", None, "m/s", "", "speed of sound at the altitude (the run's atmosphere)"),
)
HISTORY_DERIVED_COLUMNS = tuple(c.name for c in HISTORY_DERIVED)
HISTORY_DERIVED_UNITS = {c.name: c.unit for c in HISTORY_DERIVED}
#: The history column of each QUANTITY (the column of the same record field and component).
QUANTITY_HISTORY = {
    q.name: next(c.name for c in HISTORY if (c.source, c.component) == (q.source, q.component)) for q in QUANTITY_DECL
}

#: End-state columns of the summary (computed by ``finalize.finalize``), in order.
FINAL: tuple[Column, ...] = (
    Column("window_start_s", "final", "t_win_first", None, "s", "", "time of the analysis window's first step"),
    Column("window_end_s", "final", "t_win_last", None, "s", "", "time of the analysis window's last step"),
    Column("t_end", "final", "t_end", None, "s", "", "time at the end of the run or at the member's stop"),
    Column("altitude_end", "final", "h", None, "m", "altitude model", "altitude at the end"),
    Column("speed_rel_end", "final", "V", None, "m/s", "air-relative", "airspeed at the end"),
    Column("mach_end", "final", "mach", None, "-", "air-relative", "Mach number at the end"),
    Column("mass_end", "final", "mass", None, "kg", "", "mass at the end"),
    Column("lat_end", "final", "lat", None, "rad", "WGS-84", "geodetic latitude at the end"),
    Column("lon_end", "final", "lon", None, "rad", "WGS-84", "longitude at the end"),
    Column("h_geodetic_end", "final", "h_geodetic", None, "m", "WGS-84", "height above the ellipsoid at the end"),
    *(
        Column(f"v_{a}_end", "final", "v_N", j, "m/s", _NED, f"velocity relative to the Earth, {a}, at the end")
        for j, a in enumerate(("north", "east", "down"))
    ),
    Column("yaw_end", "final", "euler_NB", 0, "rad", "body w.r.t. " + _NED, "3-2-1 Euler yaw at the end"),
    Column("pitch_end", "final", "euler_NB", 1, "rad", "body w.r.t. " + _NED, "3-2-1 Euler pitch at the end"),
    Column("roll_end", "final", "euler_NB", 2, "rad", "body w.r.t. " + _NED, "3-2-1 Euler roll at the end"),
    *(
        Column(f"{n}_end", "final", "w_B", j, "rad/s", "body", f"inertial angular velocity, body {a}, at the end")
        for j, (n, a) in enumerate(zip("pqr", "xyz"))
    ),
    Column(
        "t_liftoff", "final", "t_liftoff", None, "s", "", "release from the hold-down: first step with thrust > weight"
    ),
    Column("t_tower", "final", "t_tower", None, "s", "", "the height above the pad first reached the tower height"),
    Column("tower_drift", "final", "tower_drift", None, "m", "local horizontal", "distance from the pad at t_tower"),
    Column(
        "f_n_clock",
        "final",
        "clock_f_n",
        None,
        "rad",
        "body",
        "clock angle of the resultant normal force at its peak, atan2(F_y, F_z): 0 along body +z",
    ),
)
FINAL_COLUMNS = tuple(c.name for c in FINAL)
FINAL_UNITS = {c.name: c.unit for c in FINAL}


# --------------------------------------------------------------------------- the static system
def _static():
    """A System field that is compiled into the kernel (part of structure_key), not uploaded."""
    return field(metadata={"static": True})


@dataclass(frozen=True)
class Earth:
    """Time, Earth and site. Angles rad, lengths m; ``omega_e`` 0 is a non-rotating Earth.

    radius: the sphere of the spherical altitude model and the J2 reference radius [m];
    mu [m^3/s^2]; j2 [-] (0 gives point-mass gravity); h_pad: ground altitude [m];
    lat, lon [rad], h_site [m]: the launch site (read on the host for the initial state; with
    ``azimuth`` and ``h_pad`` dispersible per member, issue 15).
    """

    jd_int: float
    jd_frac: float
    theta0: float
    omega_e: float
    radius: float
    mu: float
    j2: float
    azimuth: float
    h_pad: float
    tower_height: float
    rail_length: float  # issue 26: the launch rail's travel [m] (0: no rail), dispersible
    lat: float
    lon: float
    h_site: float
    cos_half: float  # cos, sin of omega_e dt / 2 and omega_e dt: the RK4 stages' Earth
    sin_half: float  # rotation from the step's (frames.rotation_advance)
    cos_step: float
    sin_step: float
    altitude_model: str = _static()


@dataclass(frozen=True)
class Atmosphere:
    """The atmosphere table (reference.atmosphere.AtmosphereTable): density rho (n,) [kg/m^3],
    speed of sound a (n,) [m/s]; step dh [m] of its first n_fine nodes (US76: 1 m to 100 km),
    step dh_coarse [m] above (US76: 10 m to 1,000 km; n_fine = n: one segment); hold_top: the
    factor on the top node's density above the top (US76: 0, vacuum above 1,000 km; a user
    table: 1)."""

    rho: np.ndarray
    a: np.ndarray
    dh: float
    n_fine: int
    dh_coarse: float
    hold_top: float
    interpolate: bool = _static()

    def segments(self) -> tuple[int, float, float]:
        """(n_fine, dh_coarse, hold_top): the last arguments of atmosphere.lookup."""
        return self.n_fine, self.dh_coarse, self.hold_top


@dataclass(frozen=True)
class Wind:
    """Mean wind: altitudes (K,) [m] and NED components (K, 3) [m/s] of profile 0; turbulence
    variant.

    Several profiles, one chosen per member (issue 15): ``n_profiles`` P (static; 1 = the
    single-profile lookup, the ``p_*`` arrays unused), ``p_alt`` (P, L) [m] and ``p_tab``
    (P, L, 3) [m/s]: row p holds profile p's own ``p_n[p]`` altitudes and winds (L the longest
    profile's rows; a shorter row is padded with its last row, never read), ``names`` (P,) the
    profiles' labels (not compiled). ``profile`` is the shared value of the runtime constant
    ``wind.profile`` (0.0: profile 0); a member's own index is its ``wind.profile`` constant.
    """

    alt: np.ndarray
    tab: np.ndarray
    p_alt: np.ndarray
    p_tab: np.ndarray
    p_n: np.ndarray
    names: tuple
    profile: float
    turbulence: str = _static()
    n_profiles: int = _static()


#: The sparse table's geometry constants of configuration 1 (the [vehicle] one): A_ref, l_ref, MRP.
_CONF1 = ("aero.a_ref", "aero.l_ref", ("aero.mrp_x", "aero.mrp_y", "aero.mrp_z"))


@dataclass(frozen=True)
class Aero:
    """The aero table (inputs.aero_csv.AeroTable), reference area [m^2], length [m], MRP (3,) [m];
    the N-dimensional model of issue 13 (reference.aero.AeroModel: its axes_tab, values and
    runtime constants); static: ``on``, ``legacy`` (the sparse table is evaluated) and ``spec``
    (the model's compile-time layout, reference.aero.ModelSpec with constant names).

    Per-stage configurations (issue 14): ``table`` stacks the sparse tables of the C
    configurations along the coefficient axis (6 C rows padded to a common M and A; the grid
    references mach_ref / angle_ref of table t offset by 6 t, so a reference r of row 6 t + k
    still means "coefficient r - 6 t of the same table"); ``conf`` (static) holds per
    configuration (row base 6 t, A_ref constant, l_ref constant, (MRP x, y, z constants)) - the
    names of runtime constants, ``aero.*`` for what the [vehicle] gives and ``stage<k>.*`` for
    what stage k gives (an item a stage does not give is the previous configuration's constant,
    so a dispersion of it follows); ``stage_conf`` (static, (S,) or () for one configuration)
    the configuration of each stage; ``geometry`` {name: value} the ``stage<k>.*`` constants
    [m^2, m, m]. One configuration (every vehicle without per-stage aero keys): ``table`` is
    the [vehicle] table itself and ``conf`` = ((0, *_CONF1),)."""

    table: Any
    a_ref: float
    l_ref: float
    mrp_B: np.ndarray
    model: Any
    axes_tab: np.ndarray
    on: bool = _static()
    legacy: bool = _static()
    spec: Any = _static()
    geometry: dict = field(default_factory=dict)
    conf: tuple = field(default=((0, *_CONF1),), metadata={"static": True})
    stage_conf: tuple = field(default=(), metadata={"static": True})

    @property
    def n_conf(self) -> int:
        """C, the number of aerodynamic configurations of the sparse table (compile-time)."""
        return len(self.conf)

    def stage_configuration(self, stage) -> np.ndarray:
        """The configuration index (N,) int64 of each member's current stage (N,) (1-based)."""
        if self.n_conf == 1:
            return np.zeros(np.shape(stage), dtype=np.int64)
        return np.asarray(self.stage_conf, dtype=np.int64)[np.asarray(stage, dtype=np.int64) - 1]

    def arrays(self) -> tuple:
        """The table arrays in the argument order of ``aero.coefficients`` (both twins), the
        index arrays as int32 (the kernel's field type)."""
        return tuple(a.astype(np.int32) if a.dtype.kind == "i" else a for a in self.table.arrays())

    @property
    def nd(self) -> bool:
        """Whether the model has N-dimensional contributions (compile-time)."""
        return self.on and len(self.spec.contributions) > 0


@dataclass(frozen=True)
class Vehicle:
    """Bodies (B,), tanks (T,), thrusters (J,) with padded thrust curves (J, C).

    A vehicle without tanks carries one empty placeholder tank (m0 = 0, no thruster) so every
    array keeps a non-zero length; it adds nothing to the mass properties. Per tank: propellant
    density tank_density (T,) [kg m^-3] and the fraction tank_roll (T,) [-] of a liquid's own
    I_xx counted (runtime constants ``tank<j>.density``, ``tank<j>.roll``), and (compile-time)
    its propellant model tank_model (T,), indices into reference.mass.TANK_MODELS.
    """

    body_m: np.ndarray
    body_p: np.ndarray
    body_I: np.ndarray
    tank_m0: np.ndarray
    tank_radius: np.ndarray
    tank_length: np.ndarray
    tank_center: np.ndarray
    tank_density: np.ndarray
    tank_roll: np.ndarray
    thr_pos: np.ndarray
    thr_isp: np.ndarray
    thr_t: np.ndarray
    thr_thrust: np.ndarray
    thr_n: np.ndarray
    thr_tank: tuple = _static()
    thrust_on: bool = _static()
    tank_model: tuple = _static()
    # stages (issue 14): per stage the coast delay before ignition (S,) [s] and the separation
    # threshold (S,) (reference.staging.EVENT_KINDS units; the last entry unused); per jettison
    # its threshold (max(J, 1),). Compile-time: S, each item's stage (1-based), the separation
    # kinds of stages 1..S-1, the jettisoned bodies' indices, their kinds and names.
    stage_delay: np.ndarray = field(default_factory=lambda: np.zeros(1))
    sep_value: np.ndarray = field(default_factory=lambda: np.zeros(1))
    jet_value: np.ndarray = field(default_factory=lambda: np.zeros(1))
    n_stages: int = field(default=1, metadata={"static": True})
    body_stage: tuple = field(default=(), metadata={"static": True})
    tank_stage: tuple = field(default=(1,), metadata={"static": True})
    thr_stage: tuple = field(default=(), metadata={"static": True})
    sep_kind: tuple = field(default=(), metadata={"static": True})
    jet_body: tuple = field(default=(), metadata={"static": True})
    jet_kind: tuple = field(default=(), metadata={"static": True})
    jet_names: tuple = field(default=(), metadata={"static": True})
    # tracked separated stages (issue 14): their stage numbers (compile-time) and C_D A [m^2]
    track_stage: tuple = field(default=(), metadata={"static": True})
    track_cda: np.ndarray = field(default_factory=lambda: np.zeros(1))

    @property
    def staged(self) -> bool:
        """Whether the staging events are compiled: several stages or a jettisoned body."""
        return self.n_stages > 1 or len(self.jet_body) > 0


@dataclass(frozen=True)
class Gnc:
    """Guidance and TVC control: pitch program (P,) [s, rad], gains, limits [rad, rad/s].
    Closed loop (issue 27, reference.guidance): from the ignition of closed_loop_stage (0: none)
    to the target orbit of perigee and apogee radii target_rp, target_ra [m] and inclination
    target_incl [rad] (NaN without one), coast_apogee [m] the apogee radius the stages before the
    last aim at (target_rp plus the target's coast_apogee_bias); freeze_time, apogee_freeze_time [s]
    the burn time left below which the insertion and the apogee law hold their solution; burn_end
    (S,) [s] the end of each
    stage's longest thrust curve on its burn clock. Issue 28: k_alpha [rad/rad] the load-relief
    gain (compiled in where load_relief), none below the dynamic pressure lr_q_on [Pa], full from
    lr_q [Pa] on; the
    second-order actuator (compiled in where actuator) of natural frequency act_wn [rad/s], damping
    act_zeta [-], position and rate
    limits act_max_angle [rad], act_max_rate [rad/s] (reference.actuator)."""

    pitch_t: np.ndarray
    pitch_rad: np.ndarray
    gravity_turn_start: float
    kp: float
    kd: float
    max_angle: float
    max_rate: float
    period: float  # the controller's sample period [s] (issue 27): control_every steps of dt
    target_rp: float
    target_ra: float
    target_incl: float
    coast_apogee: float
    freeze_time: float
    apogee_freeze_time: float
    burn_end: np.ndarray
    k_alpha: float
    lr_q_on: float
    lr_q: float
    act_wn: float
    act_zeta: float
    act_max_angle: float
    act_max_rate: float
    mode: str = _static()
    gravity_turn: bool = _static()
    closed_loop_stage: int = _static()
    load_relief: str = _static()
    actuator: bool = _static()


@dataclass(frozen=True)
class Numerics:
    """Time step dt [s], steps, history decimation, §6.2 airspeed gate [m/s], attitude scheme.

    Issue 27 item 4: dt is the base step (a *tick*) and n_steps the run's length in ticks; the
    time grid t_k = n_k dt has whole ticks n_k, each step n_k -> n_k+1 of the length that the
    phases of the live members ask for (``schedule``, :func:`next_tick`; () a uniform grid,
    n_k = k). ``schedule``: tuples (stage, coast, above_m, ticks) (:func:`dt_schedule`)."""

    dt: float
    n_steps: int
    decimation: int
    gate_airspeed: float
    control_every: int  # issue 27: guidance and TVC sampled at the ticks that are multiples of it (Gnc.period)
    schedule: tuple = _static()  # issue 27 item 4: the per-phase steps (dt_schedule), () uniform
    attitude_scheme: str = _static()
    stop_at_burnout: bool = _static()
    hold_down: bool = _static()
    rail: bool = _static()  # issue 26: the launch rail is compiled (some member starts on one)


@dataclass(frozen=True)
class Window:
    """The analysis window (setup.AnalysisWindow), runtime constants [s, Pa, -, m]."""

    start_time: float
    start_q_dyn: float
    start_mach: float
    start_height: float
    end_time: float
    end_mach: float
    end_altitude: float
    end_q_dyn: float
    stage_settle: float


@dataclass(frozen=True)
class Bins:
    """The binned envelopes' uniform bins (setup.EnvelopeBins): for each of ENVELOPE_AXES the
    lower edge lo [s, m, -], the inverse width inv [1/s, 1/m, -] and (static) the bin count n.
    With u = (x - lo) * inv, a value x falls in bin floor(u) when 0 <= u < n and in the last bin
    when u == n: every bin is half-open but the last, which is closed (numpy.histogram's rule)."""

    t_lo: float
    t_inv: float
    h_lo: float
    h_inv: float
    m_lo: float
    m_inv: float
    n_t: int = _static()
    n_h: int = _static()
    n_m: int = _static()

    def spec(self) -> tuple:
        """((lo constant name, inv constant name, n, offset), ...) per axis of ENVELOPE_AXES."""
        out, off = [], 0
        for a, n in zip("thm", (self.n_t, self.n_h, self.n_m)):
            out.append((f"bins.{a}_lo", f"bins.{a}_inv", int(n), off))
            off += int(n)
        return tuple(out)

    def edges(self) -> list[np.ndarray]:
        """The bin edges (n + 1,) of each axis [s, m, -]."""
        return [lo + np.arange(n + 1) / inv for lo, inv, n in self.axes()]

    def axes(self) -> list[tuple[float, float, int]]:
        return [(self.t_lo, self.t_inv, self.n_t), (self.h_lo, self.h_inv, self.n_h), (self.m_lo, self.m_inv, self.n_m)]


@dataclass(frozen=True)
class Dispersed:
    """The runtime constants that take one value per member (issue 15): their names, in the
    order of the per-member field (``Members.constants``). Compile-time: each backend reads a
    listed constant per member and every other one from the shared constants."""

    names: tuple = _static()


@dataclass(frozen=True)
class Loads:
    """The station model of the running loads (issue 28, inputs.stations, reference.loads):
    stations x_b (S+1,) [m], segment middles mid (S,) [m]; per body (B' = max(B, 1) rows) its
    mass fraction per segment body_frac (B', S), its pieces' own second moment along x per unit
    body mass body_long (B', S) [m^2] and its total one about its centre body_L2 (B',) [m^2]; the
    aero parts' fractions aero_frac (P, S), where each share acts aero_x (P, S) [m] and the
    parts' centroids aero_X (P,) [m]; axial_frac (S,); allowables M_allow, V_allow (S+1,) [N m, N]
    (NaN: none).
    Compile-time: on (computed at all), stage_parts ((p1, p2) per stage), stage_thruster (per
    stage the thruster whose position is the thrust point; -1: none)."""

    x_b: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0]))
    mid: np.ndarray = field(default_factory=lambda: np.array([0.5]))
    body_frac: np.ndarray = field(default_factory=lambda: np.zeros((1, 1)))
    body_long: np.ndarray = field(default_factory=lambda: np.zeros((1, 1)))
    body_L2: np.ndarray = field(default_factory=lambda: np.zeros(1))
    aero_frac: np.ndarray = field(default_factory=lambda: np.ones((2, 1)))
    aero_x: np.ndarray = field(default_factory=lambda: np.full((2, 1), 0.5))
    aero_X: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0]))
    axial_frac: np.ndarray = field(default_factory=lambda: np.ones(1))
    M_allow: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    V_allow: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    on: bool = field(default=False, metadata={"static": True})
    stage_parts: tuple = field(default=((0, 1),), metadata={"static": True})
    stage_thruster: tuple = field(default=(-1,), metadata={"static": True})


def loads_part(v, enabled: bool) -> Loads:
    """Host-only. The Loads part of a vehicle (vehicle_toml.Vehicle) with stations; off without
    them or when the running loads are not requested."""
    st = getattr(v, "stations", None)
    if st is None or not enabled:
        return Loads()
    mid, seg = st.mid, st.length
    nb = len(v.bodies)
    frac = np.zeros((max(nb, 1), mid.size))
    long_ = np.zeros_like(frac)
    L2 = np.zeros(frac.shape[0])
    for b, body in enumerate(v.bodies):
        if body.mass_kg > 0.0:
            frac[b] = st.body_mass_kg[b] / body.mass_kg
            long_[b] = frac[b] * seg * seg / 12.0
            L2[b] = float(np.sum(frac[b] * (mid - body.com_B[0]) ** 2 + long_[b]))
    parts = st.parts
    aero_frac = np.array([p.fraction / np.sum(p.fraction) for p in parts])
    aero_x = np.array([mid if p.x_m is None else p.x_m for p in parts])
    aero_X = np.sum(aero_frac * aero_x, axis=1)
    stage_parts, stage_thr = [], []
    for k in range(1, v.n_stages + 1):
        use = [i for i, p in enumerate(parts) if not p.stages or k in p.stages]
        stage_parts.append((use[0], use[1]))
        thr = [j for j, th in enumerate(v.thrusters) if getattr(th, "stage", 1) == k]
        stage_thr.append(thr[0] if thr else -1)
    return Loads(
        x_b=np.array(st.x_m),
        mid=np.array(mid),
        body_frac=frac,
        body_long=long_,
        body_L2=L2,
        aero_frac=aero_frac,
        aero_x=aero_x,
        aero_X=aero_X,
        axial_frac=np.array(st.axial_fraction) / np.sum(st.axial_fraction),
        M_allow=np.full(mid.size + 1, np.nan) if st.M_allow_Nm is None else np.array(st.M_allow_Nm),
        V_allow=np.full(mid.size + 1, np.nan) if st.V_allow_N is None else np.array(st.V_allow_N),
        on=True,
        stage_parts=tuple(stage_parts),
        stage_thruster=tuple(stage_thr),
    )


@dataclass(frozen=True)
class System:
    """Static data shared by all members, nested by part (host arrays, built once per setup)."""

    num: Numerics
    earth: Earth
    atm: Atmosphere
    wind: Wind
    aero: Aero
    vehicle: Vehicle
    gnc: Gnc
    win: Window
    bins: Bins
    disp: Dispersed = field(default_factory=lambda: Dispersed(names=()))
    loads: Loads = field(default_factory=Loads)

    @property
    def parts(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


def sizes(sys: System) -> dict[str, int]:
    """The named sizes of the declarations for a System."""
    return {
        "tanks": int(sys.vehicle.tank_m0.size),
        "turb": turbulence.STATE_SIZE,
        "quantities": len(QUANTITIES),
        "flags": len(FLAG_COUNTERS),
        "bins": int(sys.bins.n_t + sys.bins.n_h + sys.bins.n_m),
        "stages": int(sys.vehicle.n_stages),
        "jettisons": max(len(sys.vehicle.jet_body), 1),
        "bodies": max(int(sys.vehicle.body_m.size), 1),
        "tracked": max(len(sys.vehicle.track_stage), 1),
        "stations": int(sys.loads.x_b.size) if sys.loads.on else 1,
        "sections": 5,
    }


def var_shape(v, sys: System) -> tuple[int, ...]:
    """Per-member shape of a declared variable: () scalar, (k,) vector or (a, b) array."""
    size = v.size if isinstance(v, Var) else v[1]
    if isinstance(size, tuple):
        n = sizes(sys)
        return tuple(n[x] if isinstance(x, str) else int(x) for x in size)
    k = var_size(v, sys)
    return () if k == 0 else (k,)


def var_size(v, sys: System) -> int:
    """Components of a declared variable or output (0 for a scalar; the product for a 2-D one)."""
    s = v.size if isinstance(v, Var) else v[1]
    if isinstance(s, tuple):
        return int(np.prod(var_shape(v, sys)))
    return sizes(sys)[s] if isinstance(s, str) else int(s)


def control_every(period_s, dt: float) -> int:
    """Host-only. The controller's sample period in steps (issue 27): 1 for None (once per time
    step, the default); else period_s / dt, which must be a whole number >= 1 (within 1e-9), or
    ValueError naming ``control.period_s``."""
    if period_s is None:
        return 1
    n = period_s / dt
    if not (np.isfinite(n) and n >= 1.0 - 1e-9 and abs(n - round(n)) <= 1e-9 * max(n, 1.0)):
        raise ValueError(
            f"control.period_s: expected a whole number of time steps (dt = {dt!r} s) >= 1, found {period_s!r} s"
        )
    return int(round(n))


#: The keys of one entry of ``simulation.dt_schedule`` (issue 27 item 4): the step ``dt_s`` [s]
#: and the conditions on the member's phase at the step's start (each optional, all must hold):
#: ``stage`` (the current stage, 1-based), ``coast`` (true: not thrusting, false: thrusting),
#: ``above_m`` (altitude above, m).
SCHEDULE_KEYS = ("dt_s", "stage", "coast", "above_m")


def dt_schedule(entries, dt: float, control_every: int) -> tuple:
    """Host-only. The per-phase steps (issue 27 item 4) as Numerics.schedule: one tuple
    (stage (0: any), coast (-1 any, 0 thrusting, 1 coasting), above_m [m] (-inf: any), ticks)
    per entry of ``simulation.dt_schedule`` (dicts of SCHEDULE_KEYS). Each dt_s must be a whole
    number of base steps dt [s] (within 1e-9) whose tick count divides the controller period
    in ticks ``control_every`` or is a multiple of it (so the controller's sample times stay the
    multiples of its period); else ValueError naming the entry and key."""
    out = []
    for j, e in enumerate(entries or ()):
        where = f"simulation.dt_schedule[{j}]"
        bad = set(e) - set(SCHEDULE_KEYS)
        if bad or "dt_s" not in e:
            raise ValueError(f"{where}: expected the keys {SCHEDULE_KEYS} with dt_s, found {sorted(e)}")
        m = float(e["dt_s"]) / dt
        if not (np.isfinite(m) and m >= 1.0 - 1e-9 and abs(m - round(m)) <= 1e-9 * max(m, 1.0)):
            raise ValueError(
                f"{where}.dt_s: expected a whole number >= 1 of simulation.dt_s = {dt!r} s, found {e['dt_s']!r}"
            )
        n = int(round(m))
        c = int(control_every)
        if n % c and c % n:
            raise ValueError(
                f"{where}.dt_s: expected a divisor or a multiple of the controller period ({c} steps of {dt!r} s), "
                f"found {n} steps"
            )
        stage = int(e.get("stage", 0))
        coast = -1 if e.get("coast") is None else int(bool(e["coast"]))
        above = float(e.get("above_m", -np.inf))
        out.append((stage, coast, above, n))
    return tuple(out)


def phase_ticks(schedule: tuple, stage, coast, h):
    """The step in ticks (N,) int that each member's phase asks for (issue 27 item 4): the
    largest ``ticks`` of the schedule entries whose conditions hold for its current stage (N,)
    int, coast (N,) bool (not thrusting) and altitude h (N,) [m], 1 where none holds."""
    m = np.ones(np.shape(h), dtype=np.int64)
    for st, co, above, n in schedule:
        hold = ((st == 0) | (stage == st)) & ((co < 0) | (coast == bool(co))) & (h > above)
        m = np.where(hold & (n > m), n, m)
    return m


def next_tick(n: int, m: int, n_ignition: int, n_total: int) -> int:
    """Host-only. The end tick of the step that starts at tick n (issue 27 item 4): the next
    multiple of m (the campaign's step in ticks, the minimum over the live members' phase_ticks),
    at most n_ignition (the first tick at or after the earliest ignition still to come of a live
    member, so that a coarse coast step never flies a stage's first thrust) and n_total (the
    run's end). Multiples of m keep the grid on the controller's sample times (dt_schedule).
    Its kernel twin: Ensemble.next_scheduled_tick."""
    return max(n + 1, min((n // m + 1) * m, n_ignition, n_total))


def ignition_tick(t_ignition: float, dt: float) -> int:
    """Host-only. The first tick at or after time t_ignition [s] (inf: a huge tick)."""
    if not np.isfinite(t_ignition):
        return 2**62
    return int(np.ceil(t_ignition / dt - 1e-9))


def runtime_constants(sys: System) -> dict[str, float]:
    """Host-only. The runtime scalars (uploaded per setup, so setups of one structure share a
    compiled kernel), by name: every non-static float of the System parts, vectors and
    per-tank/per-thruster values expanded as ``name_j`` / ``name_x``."""
    out: dict[str, float] = {}
    for part, obj in sys.parts.items():
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if f.metadata.get("static") or not isinstance(v, (int, float, np.floating)):
                continue
            out[f"{part}.{f.name}"] = float(v) if np.isfinite(v) else 0.0
    a = sys.aero
    for j, c in enumerate("xyz"):
        out[f"aero.mrp_{c}"] = float(a.mrp_B[j])
    out.update(a.geometry)  # issue 14: stage<k>.a_ref | l_ref | mrp_<x|y|z> of per-stage configurations
    out.update(a.model.constants)  # aero.<contribution>.* (issue 13: scales, bands, geometry)
    veh = sys.vehicle
    for j in range(veh.tank_m0.size):
        out[f"tank{j}.radius"] = float(veh.tank_radius[j])
        out[f"tank{j}.length"] = float(veh.tank_length[j])
        out[f"tank{j}.density"] = float(veh.tank_density[j])
        out[f"tank{j}.roll"] = float(veh.tank_roll[j])
    for j in range(veh.thr_isp.size):
        for k, c in enumerate("xyz"):
            out[f"thr{j}.{c}"] = float(veh.thr_pos[j, k])
        out[f"thr{j}.isp"] = float(veh.thr_isp[j])
        out[f"thr{j}.scale"] = 1.0  # issue 15: thrust scale and misalignment [rad] per thruster
        out[f"thr{j}.mis_pitch"] = 0.0
        out[f"thr{j}.mis_yaw"] = 0.0
    if veh.staged:  # issue 14: coast delays, separation and jettison thresholds
        for k in range(1, veh.n_stages):
            out[separation_constant(k, veh.sep_kind[k - 1])] = float(veh.sep_value[k - 1])
            out[f"stage{k + 1}.delay"] = float(veh.stage_delay[k])
        for j in range(len(veh.jet_body)):
            out[jettison_constant(j, veh.jet_kind[j])] = float(veh.jet_value[j])
        for d, k in enumerate(veh.track_stage):
            out[f"stage{k}.drag_area"] = float(veh.track_cda[d])
    for j in range(veh.body_m.size):  # issue 15: per-member bodies (read on upload, not in the kernel)
        out[f"body{j}.m"] = float(veh.body_m[j])
        for k, c in enumerate("xyz"):
            out[f"body{j}.com_{c}"] = float(veh.body_p[j, k])
        for k, c in enumerate("xyz"):
            out[f"body{j}.I{c}{c}"] = float(veh.body_I[j, k, k])
    return out


def dispersible_constants(sys: System) -> tuple[str, ...]:
    """Host-only. The runtime constants a member may carry its own value of (issue 15): both
    backends read these through the per-member lookup (``member_constant`` in numpy, the
    Ensemble's ``mcst(i, name)``): TVC gains and limits, tank geometry, thruster position, Isp,
    thrust scale and misalignment, body masses, centres of mass and principal inertias; and the
    aero model's factors (issue 13: ``aero.<contribution>.scale``, ``.scale_<coef>``,
    ``.band<b>_<coef>``, read per member by ``aero.model_loads`` in both backends); the sparse
    table's reference geometry ``aero.a_ref``, ``aero.l_ref``, ``aero.mrp_<x|y|z>``; the site
    ``earth.lat``, ``earth.lon``, ``earth.h_site`` (read on the host for the initial state),
    ``earth.azimuth`` (guidance plane) and ``earth.h_pad`` (the ground); and, when the System
    holds several wind profiles, ``wind.profile`` (each member's profile index)."""
    consts = runtime_constants(sys)
    fixed = ("gnc.kp", "gnc.kd", "gnc.max_angle", "gnc.max_rate") + relief_actuator_constants(sys)
    prefixes = ("tank", "thr", "body")
    aero_factors = tuple(
        k for k in sys.aero.model.constants if k.rsplit(".", 1)[1].startswith(("scale", "band"))
    )  # fmt: skip
    more = GEOMETRY_CONSTANTS + SITE_CONSTANTS + RAIL_CONSTANTS + (("wind.profile",) if sys.wind.n_profiles > 1 else ())
    return (
        fixed
        + tuple(k for k in consts if k.startswith(prefixes) and k.split(".")[0][-1].isdigit())
        + aero_factors
        + more
        + stage_constants(sys)
    )


def relief_actuator_constants(sys: System) -> tuple[str, ...]:
    """Host-only. The dispersible constants of issue 28 that the System compiles in: the
    load-relief gain ``gnc.k_alpha`` and its schedule ``gnc.lr_q_on``, ``gnc.lr_q`` where
    Gnc.load_relief, the actuator's ``gnc.act_wn``,
    ``gnc.act_zeta``, ``gnc.act_max_angle``, ``gnc.act_max_rate`` where Gnc.actuator."""
    g = sys.gnc
    relief = ("gnc.k_alpha", "gnc.lr_q_on", "gnc.lr_q") if g.load_relief != "off" else ()
    return relief + (("gnc.act_wn", "gnc.act_zeta", "gnc.act_max_angle", "gnc.act_max_rate") if g.actuator else ())


def stage_constants(sys: System) -> tuple[str, ...]:
    """Host-only. The dispersible constants of the stages (issue 14): each per-stage aero
    configuration's own geometry ``stage<k>.a_ref``, ``.l_ref``, ``.mrp_<x|y|z>`` (where the
    sparse table is evaluated), the coast delays ``stage<k>.delay`` (k = 2..S) and the
    separation thresholds ``stage<k>.sep_<t_s | m | pa>`` of the separations that have one (not
    "burnout"; reference.staging.separation_constant), the jettison thresholds
    ``jettison<j>.<t_s | m | pa>`` (a fairing) and the tracked stages' C_D A
    ``stage<k>.drag_area``."""
    veh = sys.vehicle
    if not veh.staged:
        return ()
    geometry = tuple(sys.aero.geometry) if sys.aero.legacy else ()
    delays = tuple(f"stage{k}.delay" for k in range(2, veh.n_stages + 1))
    seps = tuple(separation_constant(k, veh.sep_kind[k - 1]) for k in range(1, veh.n_stages) if veh.sep_kind[k - 1])
    jets = tuple(jettison_constant(j, veh.jet_kind[j]) for j in range(len(veh.jet_body)))
    drag = tuple(f"stage{k}.drag_area" for k in veh.track_stage)
    return geometry + delays + seps + jets + drag


def check_stage_times(veh, members) -> None:
    """Host-only. Every member's stage events are in an order the simulation handles (issue 14):
    coast delays ``stage<k>.delay`` >= 0, ``q_dyn_below`` thresholds > 0, time thresholds >= 0,
    and each time separation later than the previous time separation plus the coast delays
    since (the loader's rule, vehicle_toml._stages, member by member); raises ValueError naming
    the constant and the first member that breaks it. veh: the Vehicle part (or the dict of
    :func:`stage_fields`, as attributes)."""
    from taichi_launch.reference.staging import QDYN_EVENT, late_time_separation

    if veh.n_stages < 2 or not getattr(members, "constants", {}):
        return

    def values(name, shared):
        return np.broadcast_to(np.asarray(member_constant(members, name, shared), dtype=np.float64), (members.n,))

    def fail(name, expected, x, bad):
        j = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"per-member constant {name}: {expected} for every member, found {float(x[j])!r} for member {j}"
        )

    delays = np.zeros((veh.n_stages, members.n))
    for k in range(2, veh.n_stages + 1):
        d = delays[k - 1] = values(f"stage{k}.delay", veh.stage_delay[k - 1])
        if np.any(~(d >= 0.0)):
            fail(f"stage{k}.delay", "a coast delay >= 0 s", d, ~(d >= 0.0))
    names = [separation_constant(k, veh.sep_kind[k - 1]) for k in range(1, veh.n_stages)]
    seps = np.array([values(names[k - 1], veh.sep_value[k - 1]) for k in range(1, veh.n_stages)])
    for k in range(1, veh.n_stages):
        if veh.sep_kind[k - 1] == QDYN_EVENT and np.any(~(seps[k - 1] > 0.0)):
            fail(names[k - 1], "a q_dyn_below threshold > 0 Pa", seps[k - 1], ~(seps[k - 1] > 0.0))
    bad = late_time_separation(veh.sep_kind[: veh.n_stages - 1], seps, delays)
    if bad is not None:
        k, late, earliest = bad
        j = int(np.flatnonzero(late)[0])
        fail(
            names[k - 1],
            f"a separation time > the previous time separation plus the coast delays since "
            f"({float(earliest[j])!r} s for member {j})",
            seps[k - 1],
            late,
        )


#: The sparse aero table's reference geometry, dispersible per member (issue 15).
GEOMETRY_CONSTANTS = ("aero.a_ref", "aero.l_ref", "aero.mrp_x", "aero.mrp_y", "aero.mrp_z")
#: The launch site's constants, dispersible per member (issue 15): geodetic (or spherical)
#: latitude and longitude [rad] and height [m] of the pad (initial state, host), launch azimuth
#: [rad] (guidance plane and default yaw) and the ground altitude [m] (window, lift-off, impact).
SITE_CONSTANTS = ("earth.lat", "earth.lon", "earth.h_site", "earth.azimuth", "earth.h_pad")
#: The launch rail's travel [m] (issue 26), dispersible per member (campaign key site.rail_length_m).
RAIL_CONSTANTS = ("earth.rail_length",)
#: Per-member constants that are categories, not quantities: a profile index (the report
#: groups by it instead of correlating with it).
CATEGORICAL_CONSTANTS = ("wind.profile",)


#: Units of the per-member runtime constants by the last part of their name (issue 15).
_CONSTANT_UNITS = {
    "m": "kg",
    "com_x": "m",
    "com_y": "m",
    "com_z": "m",
    "Ixx": "kg m^2",
    "Iyy": "kg m^2",
    "Izz": "kg m^2",
    "radius": "m",
    "length": "m",
    "density": "kg/m^3",
    "roll": "-",
    "x": "m",
    "y": "m",
    "z": "m",
    "isp": "s",
    "scale": "-",
    "mis_pitch": "rad",
    "mis_yaw": "rad",
    "kp": "rad/rad",
    "kd": "s",
    "max_angle": "rad",
    "max_rate": "rad/s",
    "k_alpha": "rad/rad",
    "lr_q_on": "Pa",
    "lr_q": "Pa",
    "act_wn": "rad/s",
    "act_zeta": "-",
    "act_max_angle": "rad",
    "act_max_rate": "rad/s",
    "a_ref": "m^2",
    "l_ref": "m",
    "mrp_x": "m",
    "mrp_y": "m",
    "mrp_z": "m",
    "lat": "rad",
    "lon": "rad",
    "h_site": "m",
    "azimuth": "rad",
    "h_pad": "m",
    "rail_length": "m",
    "profile": "-",
    "delay": "s",
    "drag_area": "m^2",
}
#: The unit of each event value key (issue 14: a threshold's constant is named by its kind).
_EVENT_UNITS = dict(spec for spec in EVENT_VALUE_KEYS if spec)


def constant_unit(name: str) -> str | None:
    """The SI unit of a dispersible runtime constant (``thr0.isp`` -> "s"), None for another name."""
    head, _, tail = name.partition(".")
    if head == "aero" and tail.rsplit(".", 1)[-1].startswith(("scale", "band")):
        return "-"  # the aero model's factors (issue 13)
    if head == "gnc" or (head[:-1].rstrip("0123456789") in ("body", "tank", "thr") and head[-1:].isdigit()):
        return _CONSTANT_UNITS.get(tail)
    if name in GEOMETRY_CONSTANTS + SITE_CONSTANTS + CATEGORICAL_CONSTANTS + RAIL_CONSTANTS:
        return _CONSTANT_UNITS[tail]
    if head.startswith("stage") and head[5:].isdigit():  # issue 14
        if tail in ("a_ref", "l_ref", "mrp_x", "mrp_y", "mrp_z", "delay", "drag_area"):
            return _CONSTANT_UNITS[tail]
        if tail.startswith("sep_") and tail[4:] in _EVENT_UNITS:
            return _EVENT_UNITS[tail[4:]]
    if head.startswith("jettison") and head[8:].isdigit() and tail in _EVENT_UNITS:
        return _EVENT_UNITS[tail]
    return None


def member_constant(members, name: str, shared):
    """The value of runtime constant ``name`` for the members: their (N,) values when the
    members disperse it (``members.constants``), else ``shared`` (the System's value)."""
    return getattr(members, "constants", {}).get(name, shared)


def per_member(x, n: int):
    """Host-only helper of the numpy twin: x as (n,) values, one per member. x itself when it
    already is an (n,) array, a filled (n,) array for a scalar, else np.broadcast_to(x, (n,)).
    Read it, never write it (it may be x or a broadcast view). The hot path's np.broadcast_to
    costs about 10 us a call; this about 1 us."""
    if type(x) is np.ndarray and x.shape == (n,):
        return x
    if np.ndim(x) == 0:
        return np.full(n, x)
    return np.broadcast_to(x, (n,))


def wind_profile_index(sys: System, members) -> np.ndarray:
    """Host-only. Each member's wind profile (N,) int64 in [0, P): its ``wind.profile``
    constant where the members carry one, else profile 0."""
    p = member_constant(members, "wind.profile", sys.wind.profile)
    return np.broadcast_to(np.asarray(p), (members.n,)).astype(np.int64)


def member_wind(sys: System, members, h):
    """Mean wind of each member's profile at its altitude h (N,) [m], scaled by its k_wind:
    (wind_N (N, 3) [m/s] NED, flag (N,) bool), reference.wind.wind_ned for one profile and
    reference.wind.wind_ned_profiles (the member's own row of the profile table) for several;
    both give the same bits for a member of a given profile (the same bracket and lerp)."""
    from taichi_launch.reference import wind as wind_model

    w = sys.wind
    if w.n_profiles == 1:
        return wind_model.wind_ned(w.alt, w.tab, h, members.k_wind)
    return wind_model.wind_ned_profiles(w.p_alt, w.p_tab, w.p_n, wind_profile_index(sys, members), h, members.k_wind)


def member_bodies(sys: System, members) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Host-only. Per-member body masses (N, B) [kg], centres of mass (N, B, 3) [m] and inertias
    (N, B, 3, 3) [kg m^2]: the vehicle's, with the dispersed ``body<j>.m``, ``body<j>.com_<x|y|z>``
    and ``body<j>.I<xx|yy|zz>`` of each member, masses and inertias times body_mass_scale.
    The arrays are read-only: the last answer is kept and returned again for the same System and
    members objects (_LAST_BODIES, both frozen dataclasses), so callers must not write into them."""
    last = _LAST_BODIES[0]  # one read of an immutable triple: safe with threads
    if last is not None and last[0] is sys and last[1] is members:
        return last[2]
    veh = sys.vehicle
    n, nb = members.n, veh.body_m.size
    m = np.broadcast_to(veh.body_m, (n, nb)).copy()
    p = np.broadcast_to(veh.body_p, (n, nb, 3)).copy()
    inertia = np.broadcast_to(veh.body_I, (n, nb, 3, 3)).copy()
    c = getattr(members, "constants", {})
    for j in range(nb):
        if f"body{j}.m" in c:
            m[:, j] = c[f"body{j}.m"]
        for k, ax in enumerate("xyz"):
            if f"body{j}.com_{ax}" in c:
                p[:, j, k] = c[f"body{j}.com_{ax}"]
            if f"body{j}.I{ax}{ax}" in c:
                inertia[:, j, k, k] = c[f"body{j}.I{ax}{ax}"]
    scale = members.body_mass_scale
    out = (m * scale[:, None], p, inertia * scale[:, None, None, None])
    for a in out:
        a.setflags(write=False)  # shared by every later call with this sys and members
    _LAST_BODIES[0] = (sys, members, out)
    return out


#: member_bodies' last (sys, members, result): a run asks for the same members' bodies at every
#: derivative evaluation, so the last answer is kept (read-only) and returned while both are the
#: same objects. One slot holding one tuple, read and replaced whole (threads see a consistent one).
_LAST_BODIES: list = [None]


def aero_model(sys: System, members=None):
    """Host-only. The aero model's spec with each runtime constant's position in
    :func:`runtime_constants` (reference.aero.resolve) and those constants as an array: (K,),
    or (N, K) when ``members`` carry their own values of some (``members.constants``, issue 15).
    What the numpy backend passes to ``aero.model_loads`` (the kernel reads the same positions
    through the Ensemble's per-member lookup). The constants are read-only: the last answer is
    kept and returned again for the same System and members objects (_LAST_AERO, as
    member_bodies), so callers must not write into them."""
    last = _LAST_AERO[0]  # one read of an immutable triple: safe with threads
    if last is not None and last[0] is sys and last[1] is members:
        return last[2]
    consts = runtime_constants(sys)
    names = tuple(consts)
    values = np.fromiter(consts.values(), dtype=np.float64)
    own = getattr(members, "constants", {}) if members is not None else {}
    hits = [(j, own[n]) for j, n in enumerate(names) if n in own]
    if hits:
        values = np.broadcast_to(values, (members.n, values.size)).copy()
        for j, v in hits:
            values[:, j] = v
    values.setflags(write=False)  # shared by every later call with this sys and members
    out = (aero.resolve(sys.aero.spec, names), values)
    _LAST_AERO[0] = (sys, members, out)
    return out


#: aero_model's last (sys, members, result): the numpy twin asks for it at every derivative
#: evaluation of a vehicle with [[aero]] contributions (runtime_constants and resolve took about
#: a sixth of such an evaluation); one slot holding one tuple, read and replaced whole.
_LAST_AERO: list = [None]


def _atmosphere_part(tab, interpolate: bool) -> Atmosphere:
    """Host-only. The Atmosphere part of an AtmosphereTable (its segments resolved)."""
    n_fine, dh_coarse, hold_top = tab.segments()
    return Atmosphere(
        rho=tab.rho,
        a=tab.a,
        dh=float(tab.dh),
        n_fine=int(n_fine),
        dh_coarse=float(dh_coarse),
        hold_top=float(hold_top),
        interpolate=interpolate,
    )


#: The dynamic pressure [Pa] from which the load relief has its full gain, where the vehicle file
#: does not say ([control] load_relief_q_pa; issue 28): the default loads window's start.
LOAD_RELIEF_Q_PA = 20000.0


def _check_relief_schedule(sys: System, members) -> None:
    """Host-only. Issue 28: every member's load-relief schedule ramps up, lr_q_on < lr_q (a
    one-line error naming the first member that does not)."""
    g = sys.gnc
    if g.load_relief == "off":
        return
    q_on = np.broadcast_to(member_constant(members, "gnc.lr_q_on", g.lr_q_on), (members.n,))
    q = np.broadcast_to(member_constant(members, "gnc.lr_q", g.lr_q), (members.n,))
    bad = np.flatnonzero(~(q_on < q))
    if bad.size:
        j = int(bad[0])
        raise ValueError(
            f"load relief (vehicle.control.load_relief_q_on_pa, load_relief_q_pa): q_on below q for every "
            f"member, found {float(q_on[j])!r} >= {float(q[j])!r} Pa for member {j}"
        )


def _relief_actuator_fields(v, dispersed: tuple) -> dict:
    """Host-only. The load-relief and actuator fields of Gnc (issue 28) from the vehicle's
    [control] load_relief_k_alpha and [tvc] actuator keys (absent: off, the results of before);
    the load relief is compiled in also where the members disperse ``gnc.k_alpha`` (dispersed:
    the members' runtime-constant names)."""
    k_alpha = getattr(v.control, "load_relief_k_alpha", None)
    tvc = v.tvc
    actuator = getattr(tvc, "actuator", "ideal") == "second_order"
    return dict(
        k_alpha=0.0 if k_alpha is None else float(k_alpha),
        lr_q_on=float(getattr(v.control, "load_relief_q_on_pa", 0.0)),
        lr_q=float(getattr(v.control, "load_relief_q_pa", LOAD_RELIEF_Q_PA)),
        act_wn=float(getattr(tvc, "actuator_wn_rad_s", 0.0)),
        act_zeta=float(getattr(tvc, "actuator_zeta", 0.0)),
        act_max_angle=float(getattr(tvc, "actuator_max_angle_rad", 0.0)),
        act_max_rate=float(getattr(tvc, "actuator_max_rate_rad_s", 0.0)),
        load_relief=(
            getattr(v.control, "load_relief_angle", "total")
            if k_alpha is not None or "gnc.k_alpha" in dispersed
            else "off"
        ),
        actuator=actuator,
    )


def _closed_loop_fields(setup, v) -> dict:
    """Host-only. The closed-loop fields of Gnc (issue 27) from the vehicle's guidance and the
    setup's target orbit, checked against each other (one-line errors naming the key)."""
    g = v.guidance
    stages = max(len(getattr(v, "stages", ())), 1)
    k = int(getattr(g, "closed_loop_stage", 0))
    target = getattr(setup, "target", None)
    if k and stages < 2:
        raise ValueError(
            "guidance.closed_loop_stage: closed-loop guidance needs a vehicle of at least 2 [[stage]]s "
            "(the cut-off is a staging event)"
        )
    if k > stages:
        raise ValueError(f"guidance.closed_loop_stage: {k} is beyond the vehicle's {stages} stage(s)")
    if k and target is None:
        raise ValueError(
            "target: the vehicle's guidance.closed_loop_stage needs a [target] orbit (perigee, apogee, inclination)"
        )
    if target is not None and not k:
        raise ValueError("target.perigee_altitude_m: a target orbit needs a vehicle with guidance.closed_loop_stage")
    if k and setup.options.guidance == "off":
        raise ValueError("guidance.closed_loop_stage: closed-loop guidance needs a guidance mode other than 'off'")
    ends = np.zeros(stages)
    for th in v.thrusters:
        j = int(getattr(th, "stage", 1)) - 1
        ends[j] = max(ends[j], float(th.curve_t_s[-1]))
    R = float(setup.earth.radius)
    return dict(
        target_rp=np.nan if target is None else R + target.perigee_altitude,
        target_ra=np.nan if target is None else R + target.apogee_altitude,
        target_incl=np.nan if target is None else float(target.inclination),
        coast_apogee=np.nan if target is None else R + target.perigee_altitude + target.coast_apogee_bias,
        freeze_time=float(getattr(g, "freeze_time_s", 30.0)),
        apogee_freeze_time=float(getattr(g, "apogee_freeze_time_s", 8.0)),
        burn_end=ends,
        closed_loop_stage=k,
    )


def structure_key(sys: System) -> tuple:
    """Host-only. What is compiled into the kernel: every static field and every array shape."""
    key = []
    for part, obj in sys.parts.items():
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if f.metadata.get("static"):
                key.append((part, f.name, v))
            elif isinstance(v, np.ndarray):
                key.append((part, f.name, v.shape))
    key.append(("aero", "table", tuple(a.shape for a in sys.aero.arrays())))
    key.append(("aero", "nd_values", tuple(v.shape for v in sys.aero.model.values)))
    return tuple(key)


def _aero_part(v, o) -> Aero:
    """Host-only. The Aero part: the sparse table and the N-dimensional model (issue 13), the
    per-stage configurations (issue 14, Aero's docstring)."""
    model = aero.build_model(getattr(v, "aero_contributions", ()))
    tables, stage_conf, geometry = [v.aero], [0], {}
    conf: list[tuple] = [(0, *_CONF1)]
    for k, st in enumerate(getattr(v, "stages", ())[1:], start=2):
        if getattr(st, "own_aero", False):
            base, a_ref, l_ref, mrp = conf[-1]
            if st.aero is not None:
                tables.append(st.aero)
                base = 6 * (len(tables) - 1)
            if st.radius_ref_m is not None:
                a_ref = f"stage{k}.a_ref"
                geometry[a_ref] = float(np.pi * st.radius_ref_m * st.radius_ref_m)
            if st.l_ref_m is not None:
                l_ref = f"stage{k}.l_ref"
                geometry[l_ref] = float(st.l_ref_m)
            if st.mrp_B is not None:
                mrp = tuple(f"stage{k}.mrp_{c}" for c in "xyz")
                geometry.update({n: float(x) for n, x in zip(mrp, st.mrp_B)})
            conf.append((base, a_ref, l_ref, mrp))
        stage_conf.append(len(conf) - 1)
    table = v.aero if len(tables) == 1 else stack_tables(tables)
    return Aero(
        table=table,
        a_ref=float(v.a_ref_m2),
        l_ref=float(v.l_ref_m),
        mrp_B=np.asarray(v.mrp_B, dtype=np.float64),
        model=model,
        axes_tab=model.axes_tab,
        on=bool(o.aero),
        legacy=bool(np.any(table.angle_kind >= 0)),
        spec=model.spec,
        geometry=geometry,
        conf=tuple(conf),
        stage_conf=tuple(stage_conf) if len(conf) > 1 else (),
    )


def stack_tables(tables):
    """Host-only. T sparse tables (inputs.aero_csv.AeroTable) as one of 6 T coefficient rows:
    table t in rows 6 t .. 6 t + 5, padded to the largest M and A (NaN / 0, never read), its
    grid references (mach_ref, angle_ref) offset by 6 t (padding levels refer to themselves;
    angle_below 0 there)."""
    from taichi_launch.inputs.aero_csv import AeroTable

    n_lev = max(t.mach_tab.shape[1] for t in tables)
    n_ang = max(t.angle_tab.shape[2] for t in tables)
    rows = 6 * len(tables)
    mach_tab, angle_tab = np.full((rows, n_lev), np.nan), np.full((rows, n_lev, n_ang), np.nan)
    value_tab = np.full((rows, n_lev, n_ang), np.nan)
    n_angle = np.zeros((rows, n_lev), dtype=np.int32)
    line_tab = np.zeros((rows, n_lev, n_ang), dtype=np.int64)
    angle_ref = np.tile(np.arange(rows, dtype=np.int32)[:, None], (1, n_lev))
    angle_below = np.zeros((rows, n_lev), dtype=np.int32)
    for t, tab in enumerate(tables):
        r, m, a = slice(6 * t, 6 * t + 6), tab.mach_tab.shape[1], tab.angle_tab.shape[2]
        mach_tab[r, :m] = tab.mach_tab
        angle_tab[r, :m, :a], value_tab[r, :m, :a] = tab.angle_tab, tab.value_tab
        n_angle[r, :m], line_tab[r, :m, :a] = tab.n_angle, tab.line_tab
        angle_ref[r, :m], angle_below[r, :m] = tab.angle_ref + 6 * t, tab.angle_below
    return AeroTable(
        angle_kind=np.concatenate([t.angle_kind for t in tables]).astype(np.int32),
        mach_tab=mach_tab,
        n_mach=np.concatenate([t.n_mach for t in tables]).astype(np.int32),
        angle_tab=angle_tab,
        value_tab=value_tab,
        n_angle=n_angle,
        mach_ref=np.concatenate([t.mach_ref + 6 * j for j, t in enumerate(tables)]).astype(np.int32),
        angle_ref=angle_ref,
        angle_below=angle_below,
        line_tab=line_tab,
        path=";".join(t.path for t in tables),
    )


def build_system(setup) -> System:
    """Host-only. The static arrays of a Setup, nested by part, in the layout both backends use."""
    v, o, e, w = setup.vehicle, setup.options, setup.earth, setup.window
    jd_int, jd_frac = setup.jd
    tanks = v.tanks
    if tanks:
        tank_m0 = np.array([t.mass0_kg for t in tanks])
        tank_radius = np.array([t.radius_m for t in tanks])
        tank_length = np.array([t.length_m for t in tanks])
        tank_center = np.array([t.center_B for t in tanks]).reshape(-1, 3)
        tank_density = np.array([t.density for t in tanks])
        tank_roll = np.array([1.0 if t.roll_inertia else 0.0 for t in tanks])
        tank_model = tuple(mass.TANK_MODELS.index(t.model) for t in tanks)
    else:  # an unpowered body: one empty placeholder tank (documented on Vehicle)
        tank_m0, tank_radius, tank_length = np.zeros(1), np.ones(1), np.ones(1)
        tank_center = np.zeros((1, 3))
        tank_density, tank_roll, tank_model = np.ones(1), np.ones(1), (0,)
    n_c = max([len(th.curve_t_s) for th in v.thrusters], default=1)
    thr_t = np.zeros((len(v.thrusters), n_c))
    thr_thrust = np.zeros((len(v.thrusters), n_c))
    for j, th in enumerate(v.thrusters):
        k = len(th.curve_t_s)
        t_j, T_j = thrust.check_thrust_table(th.curve_t_s, th.curve_thrust_n)
        thr_t[j, :k], thr_thrust[j, :k] = t_j, T_j
        thr_t[j, k:], thr_thrust[j, k:] = t_j[-1], T_j[-1]
    g = v.guidance
    sys = System(
        num=Numerics(
            dt=float(setup.dt),
            n_steps=int(setup.n_steps),
            decimation=int(setup.decimation),
            gate_airspeed=float(setup.gate_airspeed),
            control_every=control_every(v.control.period_s, float(setup.dt)),
            schedule=dt_schedule(
                setup.dt_schedule, float(setup.dt), control_every(v.control.period_s, float(setup.dt))
            ),
            attitude_scheme=o.attitude_scheme,
            stop_at_burnout=bool(o.stop_at_burnout),
            hold_down=bool(o.hold_down),
            rail=rail_compiled(setup),
        ),
        earth=Earth(
            jd_int=jd_int,
            jd_frac=jd_frac,
            theta0=float(frames.earth_rotation_angle(jd_int, jd_frac, 0.0)),
            omega_e=float(setup.omega_e),
            radius=float(e.radius),
            mu=float(e.mu),
            j2=float(e.j2),
            azimuth=float(setup.site.azimuth),
            h_pad=float(setup.site.h if setup.ground_altitude is None else setup.ground_altitude),
            tower_height=float(setup.tower_height),
            rail_length=float(setup.rail_length),
            lat=float(setup.site.lat),
            lon=float(setup.site.lon),
            h_site=float(setup.site.h),
            cos_half=float(np.cos(setup.omega_e * setup.dt / 2)),
            sin_half=float(np.sin(setup.omega_e * setup.dt / 2)),
            cos_step=float(np.cos(setup.omega_e * setup.dt)),
            sin_step=float(np.sin(setup.omega_e * setup.dt)),
            altitude_model=o.altitude_model,
        ),
        atm=_atmosphere_part(setup.atm, bool(o.atmosphere_interpolate)),
        wind=_wind_part(setup, o.turbulence),
        aero=_aero_part(v, o),
        vehicle=Vehicle(
            body_m=np.array([b.mass_kg for b in v.bodies]).reshape(-1),
            body_p=np.array([b.com_B for b in v.bodies]).reshape(-1, 3),
            body_I=np.array([b.inertia_B for b in v.bodies]).reshape(-1, 3, 3),
            tank_m0=tank_m0,
            tank_radius=tank_radius,
            tank_length=tank_length,
            tank_center=tank_center,
            tank_density=tank_density,
            tank_roll=tank_roll,
            tank_model=tank_model,
            thr_pos=np.array([th.position_B for th in v.thrusters]).reshape(-1, 3),
            thr_isp=np.array([th.isp_s for th in v.thrusters]).reshape(-1),
            thr_t=thr_t,
            thr_thrust=thr_thrust,
            thr_n=np.array([len(th.curve_t_s) for th in v.thrusters], dtype=np.int64).reshape(-1),
            thr_tank=tuple(int(th.tank_index) for th in v.thrusters),
            thrust_on=bool(o.thrust) and len(v.thrusters) > 0,
            **stage_fields(v),
        ),
        gnc=Gnc(
            pitch_t=np.asarray(g.pitch_t_s, dtype=np.float64),
            pitch_rad=np.asarray(g.pitch_rad, dtype=np.float64),
            gravity_turn_start=np.inf if g.gravity_turn_start_s is None else float(g.gravity_turn_start_s),
            kp=float(v.control.kp),
            kd=float(v.control.kd),
            max_angle=float(v.tvc.max_angle_rad),
            max_rate=float(v.tvc.max_rate_rad_s),
            period=control_every(v.control.period_s, float(setup.dt)) * float(setup.dt),
            mode=o.guidance,
            gravity_turn=g.gravity_turn_start_s is not None,
            **_closed_loop_fields(setup, v),
            **_relief_actuator_fields(v, tuple(getattr(setup.members, "constants", {}))),
        ),
        win=Window(
            start_time=float(w.start_time),
            start_q_dyn=float(w.start_q_dyn),
            start_mach=float(w.start_mach),
            start_height=max(float(w.start_height), float(setup.tower_height)),  # tower clearance
            end_time=float(w.end_time),
            end_mach=float(w.end_mach),
            end_altitude=float(w.end_altitude),
            end_q_dyn=float(w.end_q_dyn),
            stage_settle=float(w.stage_settle),
        ),
        bins=Bins(0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1, 1, 1),  # replaced below, once the kind is known
        loads=loads_part(v, bool(getattr(o, "running_loads", True))),
    )
    # the envelope grid where the setup leaves it open: the flight kind's (needs the System)
    sys = dataclasses.replace(sys, bins=_bins(setup.envelopes, setup.n_steps * setup.dt, envelope_defaults(sys)))
    names = tuple(getattr(setup.members, "constants", {}))
    if names:  # issue 15: per-member runtime constants
        allowed = dispersible_constants(sys)
        unknown = [k for k in names if k not in allowed]
        if unknown:
            raise ValueError(f"per-member constant(s) {unknown}: expected names of {list(allowed)}")
        if "wind.profile" in names:
            p = np.asarray(setup.members.constants["wind.profile"])
            bad = np.flatnonzero((p != np.round(p)) | (p < 0) | (p >= sys.wind.n_profiles))
            if bad.size:
                raise ValueError(
                    f"per-member constant wind.profile: a profile index in 0..{sys.wind.n_profiles - 1} "
                    f"for every member, found {float(p[bad[0]])!r} for member {int(bad[0])}"
                )
        sys = dataclasses.replace(sys, disp=Dispersed(names=names))
        _check_relief_schedule(sys, setup.members)
        _check_tank_capacity(sys, setup.members)
        check_stage_times(sys.vehicle, setup.members)
    return sys


def stage_fields(v) -> dict:
    """Host-only. The Vehicle part's stage fields (issue 14) of an inputs Vehicle."""
    from taichi_launch.reference.staging import EVENT_KINDS

    stages = getattr(v, "stages", ())
    n = max(len(stages), 1)
    jets = [(j, b) for j, b in enumerate(v.bodies) if getattr(b, "jettison", None) is not None]
    seps = [s.separation for s in stages[:-1]]
    return dict(
        stage_delay=np.array([s.ignition_delay_s for s in stages] or [0.0], dtype=np.float64),
        sep_value=np.array([e.value for e in seps] + [0.0], dtype=np.float64),
        jet_value=np.array([b.jettison.value for _, b in jets] or [0.0], dtype=np.float64),
        n_stages=n,
        body_stage=tuple(int(getattr(b, "stage", 1)) for b in v.bodies),
        tank_stage=tuple(int(getattr(t, "stage", 1)) for t in v.tanks) or (1,),
        thr_stage=tuple(int(getattr(th, "stage", 1)) for th in v.thrusters),
        sep_kind=tuple(EVENT_KINDS.index(e.at) for e in seps),
        jet_body=tuple(j for j, _ in jets),
        jet_kind=tuple(EVENT_KINDS.index(b.jettison.at) for _, b in jets),
        jet_names=tuple(b.name for _, b in jets),
        track_stage=tuple(k + 1 for k, s in enumerate(stages) if getattr(s, "track_after_separation", False)),
        track_cda=np.array(
            [s.drag_area_m2 for s in stages if getattr(s, "track_after_separation", False)] or [0.0], dtype=np.float64
        ),
    )


def _check_tank_capacity(sys: System, members) -> None:
    """Host-only. Every member's liquid or grain tank holds its propellant at lift-off:
    m0 <= rho pi R^2 L with the member's radius, length and density (dispersed or not), so the
    kernel never sees a column taller than its tank or a port radius^2 below 0."""
    veh = sys.vehicle
    for j, model in enumerate(veh.tank_model):
        if mass.TANK_MODELS[model] == "thesis":
            continue
        names = [f"tank{j}.{c}" for c in ("radius", "length", "density")]
        radius, length, density = (
            member_constant(members, k, v)
            for k, v in zip(names, (veh.tank_radius[j], veh.tank_length[j], veh.tank_density[j]))
        )
        capacity = np.broadcast_to(density * np.pi * radius * radius * length, (members.n,))
        bad = np.flatnonzero(veh.tank_m0[j] > capacity * (1.0 + 1e-12))
        if bad.size:
            k = int(bad[0])
            raise ValueError(
                f"tank {j} ({mass.TANK_MODELS[model]}): member {k}'s {'/'.join(names)} hold "
                f"{capacity[k]:.6g} kg < its propellant mass {veh.tank_m0[j]:.6g} kg (rho pi R^2 L >= m0 expected)"
            )


def _wind_part(setup, turbulence: str) -> Wind:
    """Host-only. The Wind part: profile 0 (setup.wind) and, for a Setup with several
    ``wind_profiles``, the padded profile table (P, L) / (P, L, 3) and the row counts (P,)."""
    profiles = tuple(getattr(setup, "wind_profiles", ()) or (setup.wind,))
    n = np.array([p.altitude_m.size for p in profiles], dtype=np.int64)
    width = int(n.max())
    p_alt = np.empty((len(profiles), width))
    p_tab = np.empty((len(profiles), width, 3))
    for j, prof in enumerate(profiles):
        k = prof.altitude_m.size
        p_alt[j, :k], p_tab[j, :k] = prof.altitude_m, prof.wind_N
        p_alt[j, k:], p_tab[j, k:] = prof.altitude_m[-1], prof.wind_N[-1]  # padding, never read
    return Wind(
        alt=np.asarray(profiles[0].altitude_m, dtype=np.float64),
        tab=np.asarray(profiles[0].wind_N, dtype=np.float64),
        p_alt=p_alt,
        p_tab=p_tab,
        p_n=n,
        names=wind_profile_names(profiles),
        profile=0.0,
        turbulence=turbulence,
        n_profiles=len(profiles),
    )


def wind_profile_names(profiles) -> tuple[str, ...]:
    """Host-only. Labels of wind profiles (WindProfile): each file's name (``"none"`` for a calm
    profile), the whole path where two files share a name."""
    from pathlib import Path

    paths = [str(getattr(p, "path", "")) for p in profiles]
    names = ["none" if x.startswith("<") else Path(x).name for x in paths]
    return tuple(nm if names.count(nm) == 1 or nm == "none" else x for nm, x in zip(names, paths))


#: The envelope grid of each flight kind where the setup leaves it open (setup.EnvelopeBins
#: None): bin counts over time [0, duration], altitude [altitude_min, altitude_max_m] and Mach
#: [0, mach_max]. The grid is fixed before the run (the same for every chunk and both backends),
#: finer than a figure needs and wide enough for the kind's reach; the report shows only the
#: part the members reached, merged to about statistics.REPORT_BINS bins (docs/report.md).
#: ascent: a first stage's loads ascent (the default campaign reaches ~66 km and Mach 5.9 at
#: burnout): 1 km and Mach 0.05 bins. orbital: altitude to 1,000 km (LEO insertions, 5 km bins)
#: and Mach to ``mach_max=None``: the speed no bound trajectory exceeds, the escape speed at
#: the surface plus the rotation speed at 1,000 km, over the atmosphere table's smallest speed
#: of sound (Mach ~43 with US76), see :func:`envelope_defaults`.
ENVELOPE_DEFAULTS: dict[str, dict[str, Any]] = {
    "ascent": {"time_bins": 120, "altitude_bins": 100, "altitude_max": 100e3, "mach_bins": 160, "mach_max": 8.0},
    "orbital": {"time_bins": 280, "altitude_bins": 200, "altitude_max": 1000e3, "mach_bins": 200, "mach_max": None},
}


def envelope_defaults(sys: System) -> dict:
    """Host-only. The envelope grid defaults (ENVELOPE_DEFAULTS) of the System's flight kind, the
    orbital Mach range worked out: ceil((sqrt(2 mu / R) + omega_e (R + altitude_max)) / min(a)).
    A window that closes on q_dyn (the default: below 10 kPa) ends inside the sensible
    atmosphere, where the envelopes are accumulated: the ascent grid then, whatever the kind."""
    kind = flight_kind(sys)
    if sys.win.end_q_dyn > 0.0:
        kind = "ascent"
    d = dict(ENVELOPE_DEFAULTS.get(kind, ENVELOPE_DEFAULTS["ascent"]))
    if d["mach_max"] is None:
        e = sys.earth
        v_max = np.sqrt(2.0 * e.mu / e.radius) + abs(e.omega_e) * (e.radius + d["altitude_max"])
        a = np.asarray(sys.atm.a, dtype=np.float64)
        a_min = float(np.min(a[np.isfinite(a) & (a > 0.0)]))  # the table's smallest speed of sound
        d["mach_max"] = float(np.ceil(v_max / a_min))
    return d


def _bins(b, duration: float, defaults: dict | None = None) -> Bins:
    """Host-only. The Bins of a setup.EnvelopeBins (time_max None: the run's duration; another
    None: its value in ``defaults``, envelope_defaults of the System, else the ascent kind's)."""
    d = ENVELOPE_DEFAULTS["ascent"] if defaults is None else defaults

    def pick(name):
        v = getattr(b, name)
        return d[name] if v is None else v

    t_max = duration if b.time_max is None else b.time_max
    h_max = pick("altitude_max")
    if not h_max > b.altitude_min:
        where = "" if b.altitude_max is not None else " (the flight kind's default top: set envelopes.altitude_max_m)"
        raise ValueError(f"envelope altitude range must be increasing, got [{b.altitude_min}, {h_max}]{where}")
    return Bins(
        t_lo=0.0,
        t_inv=pick("time_bins") / t_max,
        h_lo=float(b.altitude_min),
        h_inv=pick("altitude_bins") / (h_max - b.altitude_min),
        m_lo=0.0,
        m_inv=pick("mach_bins") / pick("mach_max"),
        n_t=int(pick("time_bins")),
        n_h=int(pick("altitude_bins")),
        n_m=int(pick("mach_bins")),
    )


# --------------------------------------------------------------------------- flight kind
#: The kinds of flight :func:`flight_kind` tells apart (the envelope bins' defaults and the
#: insertion columns follow the kind).
FLIGHT_KINDS = ("unguided", "ascent", "orbital")
#: A member "reached orbit" when the perigee of its insertion orbit is above this altitude over
#: the equatorial radius [m] (summary column ``orbit_reached``): below ~150 km a perigee passage
#: decays the orbit within a revolution or two.
ORBIT_PERIGEE_MIN_M = 150e3


def stage_delta_v(sys: System) -> np.ndarray:
    """Host-only. The ideal (Tsiolkovsky) velocity increment of each stage (S,) [m/s] with the
    nominal masses: g0 Isp ln(m0 / (m0 - m_prop)), m0 every body and tank of this stage and
    above at the stage's ignition (a jettisoned body counted to the end: a lower bound), Isp the
    mean of the stage's thrusters (0 for a stage without thruster or propellant)."""
    from taichi_launch.constants import G0

    veh = sys.vehicle
    S = veh.n_stages
    b_stage = np.asarray(veh.body_stage or (1,) * veh.body_m.size, dtype=np.int64)
    t_stage = np.asarray(veh.tank_stage, dtype=np.int64)
    j_stage = np.asarray(veh.thr_stage or (1,) * veh.thr_isp.size, dtype=np.int64)
    dv = np.zeros(S)
    for k in range(1, S + 1):
        m0 = veh.body_m[b_stage >= k].sum() + veh.tank_m0[t_stage >= k].sum()
        m_prop = veh.tank_m0[t_stage == k].sum()
        isp = veh.thr_isp[j_stage == k]
        if veh.thrust_on and isp.size and 0.0 < m_prop < m0:
            dv[k - 1] = G0 * float(isp.mean()) * np.log(m0 / (m0 - m_prop))
    return dv


def last_burnout_time(sys: System) -> float:
    """Host-only. The nominal end of the last stage's burn [s]: each stage's coast delay plus the
    end of its longest thrust curve, summed over the stages (an empty tank can end a burn sooner)."""
    veh = sys.vehicle
    j_stage = np.asarray(veh.thr_stage or (1,) * veh.thr_isp.size, dtype=np.int64)
    ends = veh.thr_t[np.arange(veh.thr_n.size), np.maximum(veh.thr_n - 1, 0)] if veh.thr_n.size else np.zeros(0)
    total = 0.0
    for k in range(1, veh.n_stages + 1):
        burn = ends[j_stage == k]
        total += (float(veh.stage_delay[k - 1]) if k > 1 else 0.0) + (float(burn.max()) if burn.size else 0.0)
    return total


def flight_kind(sys: System) -> str:
    """Host-only. The kind of flight a System describes, one of FLIGHT_KINDS, from the vehicle and
    the run (not from a campaign's name), which decides the report's products
    (report.build_report): ``"unguided"`` for a vehicle without guidance and thrust vector
    control (guidance mode "off": a fixed nozzle, e.g. a fin-stabilised sounding rocket; apogee,
    ground impact and its dispersion ellipse, rail exit and the static margin, and ``impact``
    members counted in the statistics); ``"orbital"`` where the vehicle is guided, its stages'
    ideal velocity increment (:func:`stage_delta_v`) reaches the circular speed at the surface
    sqrt(mu / R) (7.9 km/s for the Earth), and the run lasts to the nominal end of the last
    stage's burn (:func:`last_burnout_time`): the insertion state and its orbit; ``"ascent"``
    otherwise (a guided first stage's loads ascent, a suborbital flight): the loads alone."""
    e = sys.earth
    if sys.gnc.mode == "off":
        return "unguided"
    if not sys.vehicle.thrust_on:
        return "ascent"
    v_circ = float(np.sqrt(e.mu / e.radius))
    duration = sys.num.n_steps * sys.num.dt
    if stage_delta_v(sys).sum() >= v_circ and last_burnout_time(sys) <= duration:
        return "orbital"
    return "ascent"


# --------------------------------------------------------------------------- state
class State:
    """Per-member state (N leading axis): one attribute per :data:`STATE_VARS` entry."""

    def __init__(self, **arrays):
        for v in STATE_VARS:
            setattr(self, v.name, arrays[v.name])

    def as_dict(self) -> dict[str, np.ndarray]:
        return {v.name: getattr(self, v.name) for v in STATE_VARS}

    def __setattr__(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)

    def __getattr__(self, name: str) -> np.ndarray:
        # only reached for names __init__ did not set: the declared variables are attributes
        if any(v.name == name for v in STATE_VARS):
            raise AttributeError(f"State variable {name!r} is not allocated in this partial State (empty_state names=)")
        raise AttributeError(f"State has no variable {name!r}; declared: {[v.name for v in STATE_VARS]}")


def empty_state(n: int, sys: System, names: tuple[str, ...] | None = None) -> State:
    """Host-only. State arrays of n members filled with each variable's declared init value.

    names: the variables to allocate (default: every one), a tuple of declared names; the others
    are left out of this partial State (reading one raises AttributeError): see
    :data:`INITIAL_STATE_VARS`.
    """
    if names is not None:
        declared = {v.name for v in STATE_VARS}
        unknown = [names] if isinstance(names, str) else [x for x in names if x not in declared]
        if unknown:
            raise ValueError(f"empty_state: names must be declared State variables (a tuple), found {unknown!r}")
    arrays = {
        v.name: np.full((n, *var_shape(v, sys)), v.init, dtype=np.float64 if v.dtype == "f64" else np.int64)
        for v in STATE_VARS
        if names is None or v.name in names
    }
    if names is None:
        return State(**arrays)
    state = State.__new__(State)  # partial: only the named variables
    for name, a in arrays.items():
        setattr(state, name, a)
    return state


def initial_conditions_of(setup) -> dict[str, np.ndarray]:
    """Host-only. Per-member (N,) / (N, 3) initial yaw, pitch, roll [rad], velocity [m/s] and
    rates [rad/s]: the Setup's values, replaced member by member by ``members.initial``; the
    default yaw is each member's launch azimuth (``earth.azimuth``, dispersible)."""
    n = setup.n
    ini = setup.members.initial
    azimuth = member_constant(setup.members, "earth.azimuth", setup.site.azimuth)
    yaw = np.broadcast_to(azimuth if setup.yaw is None else setup.yaw, (n,)).astype(np.float64)
    out = {
        "yaw": yaw,
        "pitch": np.broadcast_to(setup.elevation, (n,)).astype(np.float64),
        "roll": np.broadcast_to(setup.roll, (n,)).astype(np.float64),
        "v0": np.broadcast_to(setup.v0, (n, 3)).astype(np.float64),
        "w0": np.broadcast_to(setup.w0, (n, 3)).astype(np.float64),
    }
    for key, (name, j, scale) in {
        "initial.yaw_deg": ("yaw", None, np.pi / 180),
        "initial.elevation_deg": ("pitch", None, np.pi / 180),
        "initial.roll_deg": ("roll", None, np.pi / 180),
        **{f"initial.velocity_mps.{j}": ("v0", j, 1.0) for j in range(3)},
        **{f"initial.rates_deg_s.{j}": ("w0", j, np.pi / 180) for j in range(3)},
    }.items():
        if key in ini:
            v = np.asarray(ini[key], dtype=np.float64) * scale
            if j is None:
                out[name] = v
            else:
                out[name] = out[name].copy()
                out[name][:, j] = v
    return out


#: The variables :func:`initial_state` sets from the setup (the others keep their declared init
#: values). A State of only these is what a check of the members' initial states needs
#: (batch.config._check_members): 0.2 kB a member for the default vehicle, where the whole State
#: is 78 kB (the envelopes' bins): 7.8 GB for a campaign of 10^5 members, 78 GB for 10^6.
INITIAL_STATE_VARS = (
    "r_I", "v_I", "q", "w_I", "m_tank", "status", "pad_E", "up_E", "held", "t_ignition", "rail_E", "on_rail",
)  # fmt: skip


def initial_state(setup, sys: System, names: tuple[str, ...] | None = None) -> State:
    """Host-only. State at t = 0 from the setup's initial conditions (airflow.initial_conditions),
    with the per-member initial values of ``members.initial`` where a campaign disperses them
    and each member's site (``earth.lat``, ``earth.lon``, ``earth.h_site``) and ground
    (``earth.h_pad``) where it carries its own (issue 15).

    names: the variables of the State (default: every one; :data:`INITIAL_STATE_VARS` for a
    check of the initial conditions alone, see :func:`empty_state`).
    """
    if names is not None and not set(INITIAL_STATE_VARS) <= set(names):
        raise ValueError(f"initial_state: names must include every INITIAL_STATE_VARS entry {INITIAL_STATE_VARS}")
    n = setup.n
    state = empty_state(n, sys, names)
    e = sys.earth
    c = initial_conditions_of(setup)
    m = setup.members
    state.r_I, state.v_I, state.q, state.w_I = airflow.initial_conditions(
        member_constant(m, "earth.lat", setup.site.lat),
        member_constant(m, "earth.lon", setup.site.lon),
        member_constant(m, "earth.h_site", setup.site.h),
        c["yaw"],
        c["pitch"],
        c["roll"],
        setup.q0,
        c["v0"],
        setup.v0_frame,
        c["w0"],
        setup.w0_frame,
        (setup.velocity_earth_relative, setup.rates_earth_relative),
        setup.r0,
        setup.r0_frame,
        e.jd_int,
        e.jd_frac,
        e.altitude_model,
        e.omega_e,
        e.radius,
    )
    state.m_tank = np.broadcast_to(sys.vehicle.tank_m0, (n, sys.vehicle.tank_m0.size)).copy()
    state.status[:] = RUNNING
    # the pad: ECEF position and local up at t = 0; held while at rest there (hold_down)
    state.pad_E = np.einsum("nij,nj->ni", frames.r_theta(np.full(n, e.theta0)), state.r_I)
    h0, R_NE = frames.altitude_ned(state.pad_E, e.altitude_model, e.radius)
    state.up_E = -R_NE[:, :, 2]
    # at rest on the rotating Earth: no velocity and no rates relative to it
    at_rest = (
        ~np.any(c["v0"] != 0.0, axis=1)
        & ~np.any(c["w0"] != 0.0, axis=1)
        & setup.velocity_earth_relative
        & setup.rates_earth_relative
    )
    on_pad = np.abs(h0 - member_constant(m, "earth.h_pad", e.h_pad)) <= LIFTOFF_MARGIN_M  # not dropped from a height
    state.held = (at_rest & on_pad & sys.num.hold_down).astype(np.int64)
    state.t_ignition[:, 0] = 0.0  # stage 1 ignites at t = 0 (issue 14)
    initial_rail(setup, sys, state, at_rest & on_pad)
    return state


def rail_compiled(setup) -> bool:
    """Host-only. Whether the launch rail (issue 26, reference.rail) is compiled for a Setup:
    its rail length is > 0, or some member carries its own ``earth.rail_length`` > 0."""
    own = getattr(setup.members, "constants", {}).get("earth.rail_length")
    return bool(setup.rail_length > 0.0 or (own is not None and np.any(np.asarray(own) > 0.0)))


def initial_rail(setup, sys: System, state: State, at_pad) -> None:
    """Host-only. The rail state at t = 0 (issue 26): the rail direction ``rail_E`` (body x of
    the initial attitude, ECEF) of every member and ``on_rail`` = 1 for the members with a rail
    length > 0 (their own ``earth.rail_length`` where dispersed). Such a member must start at
    rest at the pad (at_pad (N,) bool: zero Earth-relative velocity and rates, on the ground
    of ``earth.h_pad``): raises ValueError naming the first member that does not."""
    from taichi_launch.reference import quaternion

    n = setup.n
    R_IE = frames.r_theta(np.full(n, sys.earth.theta0))
    x_I = quaternion.rotate_b2i(state.q, np.broadcast_to(np.array([1.0, 0.0, 0.0]), (n, 3)))
    state.rail_E = np.einsum("nij,nj->ni", R_IE, x_I)
    if not sys.num.rail:
        return
    length = np.broadcast_to(member_constant(setup.members, "earth.rail_length", sys.earth.rail_length), (n,))
    if np.any(~(np.isfinite(length) & (length >= 0.0))):
        j = int(np.flatnonzero(~(np.isfinite(length) & (length >= 0.0)))[0])
        raise ValueError(
            f"earth.rail_length: a rail length >= 0 m for every member, found {length[j]!r} for member {j}"
        )
    on = length > 0.0
    bad = on & ~np.asarray(at_pad, dtype=bool)
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"site.rail_length_m: a member on the launch rail starts at rest at the pad (initial velocity and "
            f"rates 0 relative to the Earth, at the site on the ground), member {j} does not"
        )
    state.on_rail = on.astype(np.int64)


@contextlib.contextmanager
def extended(state_vars: tuple = (), history: tuple = ()):
    """Temporarily extend the declarations (tests and experiments; build backends inside).

    state_vars: extra :class:`Var` entries (e.g. ``integral_of=`` an OUTPUTS name, which both
    backends then integrate with no code of their own); history: extra :class:`Column` entries.
    Everything derived from the declarations (State, fields, history layout) follows.
    """
    global STATE_VARS, HISTORY, HISTORY_COLUMNS, HISTORY_INDEX, HISTORY_UNITS
    saved = STATE_VARS, HISTORY, HISTORY_COLUMNS, HISTORY_INDEX, HISTORY_UNITS
    outputs = {o[0] for o in OUTPUTS}
    for v in state_vars:
        if v.integral_of is not None and v.integral_of not in outputs:
            raise ValueError(f"{v.name}: integral_of={v.integral_of!r}, expected one of {sorted(outputs)}")
    names = [v.name for v in STATE_VARS + tuple(state_vars)]
    if len(set(names)) != len(names):
        raise ValueError("state variable names must be unique")
    try:
        STATE_VARS = STATE_VARS + tuple(state_vars)
        HISTORY = HISTORY + tuple(history)
        HISTORY_COLUMNS = tuple(c.name for c in HISTORY)
        HISTORY_INDEX = {name: i for i, name in enumerate(HISTORY_COLUMNS)}
        HISTORY_UNITS = {c.name: c.unit for c in HISTORY}
        yield
    finally:
        STATE_VARS, HISTORY, HISTORY_COLUMNS, HISTORY_INDEX, HISTORY_UNITS = saved


def describe(c: Column) -> str:
    """A column's one-line description: its doc and, where it has one, its frame."""
    return f"{c.doc} ({c.frame})" if c.frame else c.doc


#: Names that moved to :mod:`taichi_launch.core.finalize` (issue 30), still reachable here.
FINALIZE_NAMES = frozenset(
    (
        "EVENT_TIME_PREFIXES",
        "FLAG_FIRST_SUFFIXES",
        "FLIGHT",
        "FLIGHT_UNITS",
        "INSERTION_UNITS",
        "RawResults",
        "STAGE_LOAD_SUFFIXES",
        "count_weighted",
        "derived_history",
        "end_state_columns",
        "event_columns",
        "event_unit",
        "finalize",
        "flag_first_columns",
        "flag_first_unit",
        "flight_columns",
        "ground_track",
        "impact_columns",
        "insertion_columns",
        "member_labels",
        "n_samples",
        "running_load_arrays",
        "running_load_unit",
        "stage_load_arrays",
        "stage_load_unit",
    )
)


def __getattr__(name: str):
    """``system.finalize``, ``system.RawResults``, ...: the names that moved to core.finalize."""
    if name in FINALIZE_NAMES:
        from taichi_launch.core import finalize

        return getattr(finalize, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
