"""The one option schema: every user-settable option of a simulation or campaign, declared once.

Each :class:`Option` has its campaign-file key (``section.name``), default, checker, unit, help
text and, where the Python API takes it, its ``api.make_setup`` keyword and the CLI flag of
``taichi-launch simulate``. From :data:`OPTIONS` come

* the campaign TOML validation (:data:`SCHEMA`, read by ``campaign_config``; every key can also be
  set with ``campaign --set KEY=VALUE``),
* the defaults and checks of ``api.make_setup`` (:func:`default`, :func:`check_keywords`),
* the mapping of a validated campaign onto ``make_setup`` (:func:`setup_keywords`),
* the ``simulate`` command-line flags with help text and units (:func:`add_cli_flags`), and
* the options table of the docs (:func:`markdown_table`, written to docs/options.md and checked
  by a test).

A checker takes ``(value, key, ctx)`` and returns the normalised value or raises
``ctx.error(key, expected, found)`` (an InputError naming the file and key for campaign files,
a ValueError naming the keyword for the API).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from taichi_launch import constants
from taichi_launch.core import setup as _setup
from taichi_launch.errors import InputError

__all__ = [
    "Option",
    "OPTIONS",
    "SCHEMA",
    "default",
    "check_keywords",
    "setup_keywords",
    "Section",
    "SETUP_SECTIONS",
    "api_keywords",
    "add_cli_flags",
    "cli_keywords",
    "markdown_table",
    "by_key",
    "extended",
]


# --------------------------------------------------------------------------- value checkers
def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(lo=None, hi=None, lo_open=False):
    def check(v, key, ctx):
        if not _is_number(v) or not math.isfinite(v):
            raise ctx.error(key, "a finite number", v)
        bad = (lo is not None and (v <= lo if lo_open else v < lo)) or (hi is not None and v > hi)
        if bad:
            lo_txt = "" if lo is None else f"{'>' if lo_open else '>='} {lo}"
            hi_txt = "" if hi is None else f"<= {hi}"
            raise ctx.error(key, "a number " + " and ".join(t for t in (lo_txt, hi_txt) if t), v)
        return float(v)

    return check


#: The largest member count (and chunk size) accepted: far above what any machine holds (the
#: memory check refuses much less), small enough that every count is an exact float64 and int64.
MAX_MEMBERS = 10**9
#: The largest bin count of an envelope axis (setup.EnvelopeBins): 1e5 bins x 3 axes x the
#: quantities is already ~100 MB per chunk.
MAX_BINS = 100_000
#: The largest 64-bit unsigned seed.
MAX_SEED = 2**64 - 1


def _short(v) -> object:
    """A value as an error message shows it: an integer of many digits by its digit count."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**30:
        return f"an integer of {len(str(abs(v)))} digits"
    return v


def _integer(lo, hi=None):
    def check(v, key, ctx):
        if not isinstance(v, int) or isinstance(v, bool) or v < lo or (hi is not None and v > hi):
            raise ctx.error(key, f"an integer >= {lo}" + ("" if hi is None else f" and <= {hi:,}"), _short(v))
        return int(v)

    check.integer = True  # type: ignore[attr-defined]  # check_keywords keeps ints for it
    return check


def _boolean(v, key, ctx):
    if not isinstance(v, bool):
        raise ctx.error(key, "true or false", v)
    return v


def _string(v, key, ctx):
    if not isinstance(v, str):
        raise ctx.error(key, "a string", v)
    return v


def _choice(allowed, optional=False):
    def check(v, key, ctx):
        if optional and v is None:
            return None
        if v not in allowed:
            raise ctx.error(key, f"one of {list(allowed)}", v)
        return v

    check.choices = tuple(allowed)  # type: ignore[attr-defined]
    return check


def _vector3(v, key, ctx):
    if not isinstance(v, list) or len(v) != 3 or not all(_is_number(x) and math.isfinite(x) for x in v):
        raise ctx.error(key, "an array of 3 finite numbers", v)
    return [float(x) for x in v]


def _epoch(v, key, ctx):
    from taichi_launch.reference import frames

    if isinstance(v, _dt.datetime):
        v = v.isoformat()
    try:
        frames.julian_date(v)
    except (ValueError, OverflowError):  # OverflowError: a year 1 or 9999 instant shifted out of range
        raise ctx.error(key, "an ISO-8601 UTC date-time with an offset, e.g. '2026-06-01T12:00:00Z'", v) from None
    return v


def _path_or_none(v, key, ctx):
    if not isinstance(v, str) or not v.strip():
        raise ctx.error(key, 'a file path (relative to the campaign file) or "none"', v)
    return v


def _turbulence_seed(v, key, ctx):
    if v == "per_member":
        return v
    if isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= MAX_SEED:
        return int(v)
    raise ctx.error(key, '"per_member" or an integer in 0..2**64 - 1 (one realisation for all members)', _short(v))


def campaign_name_problem(name: str) -> str | None:
    """Why ``name`` cannot be a campaign name (None when it can): a name is one folder and file
    name, used as ``reports/<name>/`` and ``<name>.nc``, so no path separator, no ``..``, no
    leading dot or ``~``, no control character, at most 100 characters."""
    if not name.strip():
        return "it is empty"
    if len(name) > 100:
        return f"it has {len(name)} characters"
    if "/" in name or "\\" in name:
        return "it has a path separator"
    if ".." in name:
        return "it has '..'"
    if name[0] in ".~":
        return f"it starts with {name[0]!r}"
    if any(ord(ch) < 32 or ord(ch) == 127 for ch in name):
        return "it has a control character"
    return None


def _campaign_name(v, key, ctx):
    if not isinstance(v, str):
        raise ctx.error(key, "a string", v)
    why = campaign_name_problem(v)
    if why is not None:
        raise ctx.error(key, f"a name (a file name, not a path: no '/', '\\', '..' or leading '.'; {why})", v)
    return v


def _levels(v, key, ctx):
    """[statistics] levels: percentile levels in percent, strictly inside (0, 100), distinct."""
    if (
        not isinstance(v, list)
        or not v
        or not all(_is_number(x) and math.isfinite(x) and 0.0 < x < 100.0 for x in v)
        or len(set(v)) != len(v)
    ):
        raise ctx.error(key, "a non-empty array of distinct percentile levels in (0, 100), e.g. [50, 99, 99.865]", v)
    return sorted(float(x) for x in v)


def _confidence(v, key, ctx):
    if not _is_number(v) or not 0.0 < v < 1.0:
        raise ctx.error(key, "a confidence level strictly between 0 and 1, e.g. 0.95", v)
    return float(v)


def _history_members(v, key, ctx):
    if isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= MAX_MEMBERS:
        return v
    if (
        isinstance(v, list)
        and all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i <= MAX_MEMBERS for i in v)
        and len(set(v)) == len(v)
    ):
        return list(v)
    raise ctx.error(key, "a count >= 0 (the first N members) or a list of distinct member indices >= 0", v)


# check_keywords keeps an API integer an integer for these (a seed, member indices)
_turbulence_seed.integer = True  # type: ignore[attr-defined]
_history_members.integer = True  # type: ignore[attr-defined]


def _dt_schedule(v, key, ctx):
    """A list of tables {dt_s > 0, stage (int >= 1), coast (bool), above_m (number)} (issue 27)."""
    ok = isinstance(v, list) and all(isinstance(e, dict) for e in v)
    for e in v if ok else ():
        ok = ok and set(e) <= {"dt_s", "stage", "coast", "above_m"} and _is_number(e.get("dt_s")) and e["dt_s"] > 0
        ok = ok and (
            ("stage" not in e) or (isinstance(e["stage"], int) and not isinstance(e["stage"], bool) and e["stage"] >= 1)
        )
        ok = ok and (("coast" not in e) or isinstance(e["coast"], bool))
        ok = ok and (("above_m" not in e) or _is_number(e["above_m"]))
    if not ok:
        raise ctx.error(key, "a list of tables {dt_s > 0, stage >= 1, coast = true|false, above_m}", _short(v))
    return [dict(e) for e in v]


def _optional(check):
    def wrapped(v, key, ctx):
        return None if v is None else check(v, key, ctx)

    wrapped.integer = getattr(check, "integer", False)  # type: ignore[attr-defined]
    return wrapped


_optional_boolean = _optional(_boolean)
_optional_boolean.boolean = True  # type: ignore[attr-defined]  # a true|false CLI flag


def _quaternion(v, key, ctx):
    if (
        not isinstance(v, list)
        or len(v) != 4
        or not all(_is_number(x) and math.isfinite(x) for x in v)
        or abs(math.sqrt(sum(x * x for x in v)) - 1.0) > 1e-9
    ):
        raise ctx.error(key, "a unit quaternion [w, x, y, z] (body -> NED, |q| = 1 within 1e-9)", v)
    return [float(x) for x in v]


# --------------------------------------------------------------------------- the options
@dataclass(frozen=True)
class Option:
    """One option: campaign key ``section.name``, default, checker, unit, help; ``kw`` the
    api.make_setup flat keyword (None: campaign-only); ``flag`` the simulate CLI flag (None: none);
    ``per_member``: the API also takes one value per member (a leading member axis);
    ``campaign_only``: why make_setup's section of this key does not take it ("" when it does)."""

    key: str
    default: Any
    check: Callable
    unit: str
    help: str
    kw: str | None = None
    flag: str | None = None
    per_member: bool = False
    n: int = 0  # components of a vector value (CLI: nargs)
    #: why api.make_setup does not take this key of a Setup section ("": it does)
    campaign_only: str = ""

    @property
    def section(self) -> str:
        return self.key.split(".")[0]

    @property
    def name(self) -> str:
        return self.key.split(".", 1)[1]


#: Default launch site: Kourou (ELV pad, approx.), northward launch (polar/SSO-like azimuth).
_SITE = dict(lat_deg=5.236, lon_deg=-52.775, h_m=0.0, azimuth_deg=0.0, epoch="2026-06-01T12:00:00Z")
_ANGLE = _number(-360.0, 360.0)

OPTIONS: tuple[Option, ...] = (
    # [campaign] (campaign files only)
    Option("campaign.name", None, _campaign_name, "-", "campaign name (default: the file name)"),
    Option("campaign.description", "", _string, "-", "free text shown in the report"),
    Option(
        "campaign.kind",
        "montecarlo",
        _choice(("montecarlo", "sensitivity")),
        "-",
        "Monte Carlo statistics, or a few deterministic sensitivity cases",
    ),
    Option("campaign.members", None, _integer(1, MAX_MEMBERS), "-", "member count (default: list length or 1)"),
    Option("campaign.seed", 0, _integer(0, MAX_SEED), "-", "campaign seed of all dispersions"),
    Option("campaign.chunk_size", 1000, _integer(1, MAX_MEMBERS), "-", "members per saved chunk"),
    Option(
        "campaign.design",
        "mc",
        _choice(("mc", "lhs", "sobol", "saltelli", "morris")),  # = uq.DESIGNS (issue 15)
        "-",
        "sampling design of the dispersions: Monte Carlo, Latin hypercube, scrambled Sobol', "
        "Saltelli (Sobol indices) or Morris screening (docs/uq.md)",
    ),
    # [vehicle]
    Option("vehicle.file", None, _path_or_none, "-", "vehicle TOML (default: the reference launcher)", kw="vehicle"),
    Option(
        "vehicle.guidance",
        None,
        _choice(_setup.GUIDANCE_MODES, True),
        "-",
        "guidance mode (default: the vehicle file's)",
        kw="guidance",
        flag="--guidance",
    ),
    # [environment]
    Option("environment.wind_file", None, _path_or_none, "-", 'mean-wind CSV, or "none" (calm)', kw="wind"),
    Option(
        "environment.wind_frame",
        None,
        _choice(("NED", "ENU"), True),
        "-",
        "frame of the wind file when it does not say",
        kw="wind_frame",
        flag="--wind-frame",
    ),
    Option(
        "environment.altitude_model",
        "spherical",
        _choice(_setup.ALTITUDE_MODELS),
        "-",
        "altitude and local vertical: |r| - R (thesis) or WGS-84 geodetic",
        kw="altitude_model",
        flag="--altitude-model",
    ),
    Option(
        "environment.earth_rotation",
        True,
        _boolean,
        "-",
        "rotate the Earth (false: omega_e = 0)",
        kw="earth_rotation",
        flag="--earth-rotation",
    ),
    Option(
        "environment.atmosphere_file",
        None,
        _path_or_none,
        "-",
        "atmosphere CSV (altitude_m, density_kg_m3, speed_of_sound_mps; default: US76)",
        kw="atmosphere_file",
        flag="--atmosphere",
    ),
    Option(
        "environment.atmosphere_interpolate",
        True,
        _boolean,
        "-",
        "interpolate the US76 table (1 m nodes to 100 km, 10 m to 1,000 km) linearly "
        "(false: nearest lower node, the thesis's)",
        kw="atmosphere_interpolate",
        flag="--atmosphere-interpolate",
    ),
    # [earth]
    Option(
        "earth.rotation_rate_rad_s",
        constants.OMEGA_E,
        _number(),
        "rad/s",
        "Earth rotation rate (0: non-rotating)",
        kw="omega_e",
        flag="--omega-e",
    ),
    Option(
        "earth.radius_m",
        constants.R_EQ,
        _number(0.0, lo_open=True),
        "m",
        "radius of the spherical altitude model and of J2",
        kw="earth_radius_m",
        flag="--earth-radius",
    ),
    Option(
        "earth.mu_m3_s2",
        constants.MU_E,
        _number(0.0, lo_open=True),
        "m^3/s^2",
        "gravitational parameter",
        kw="mu",
        flag="--mu",
    ),
    Option("earth.j2", constants.J2, _number(), "-", "J2 zonal harmonic (0: point-mass gravity)", kw="j2", flag="--j2"),
    # [turbulence]
    Option(
        "turbulence.model",
        "milspec",
        _choice(_setup.TURBULENCE_MODELS),
        "-",
        "turbulence: MIL-F-8785C Dryden (milspec), von Karman, the thesis's printed filters, off",
        kw="turbulence",
        flag="--turbulence",
    ),
    Option(
        "turbulence.seed",
        "per_member",
        _turbulence_seed,
        "-",
        '"per_member" (one realisation each) or one seed for all members',
        kw="turbulence_seed",
    ),
    # [site]
    Option(
        "site.lat_deg",
        _SITE["lat_deg"],
        _number(-90.0, 90.0),
        "deg",
        "site latitude (geodetic for wgs84)",
        kw="lat_deg",
        flag="--lat",
    ),
    Option("site.lon_deg", _SITE["lon_deg"], _ANGLE, "deg", "site longitude", kw="lon_deg", flag="--lon"),
    Option("site.h_m", _SITE["h_m"], _number(-1e5, 1e8), "m", "site height", kw="h_m", flag="--height"),
    Option(
        "site.azimuth_deg",
        _SITE["azimuth_deg"],
        _ANGLE,
        "deg",
        "launch azimuth from north (guidance plane; default yaw)",
        kw="azimuth_deg",
        flag="--azimuth",
    ),
    Option(
        "site.tower_height_m",
        0.0,
        _number(0.0),
        "m",
        "launch tower height above the pad: the tower clearance time and drift (0: leaving the pad)",
        kw="tower_height_m",
        flag="--tower",
    ),
    Option(
        "site.rail_length_m",
        0.0,
        _number(0.0),
        "m",
        "launch rail: the travel along body x of t = 0 (initial.elevation_deg, yaw / site.azimuth_deg) "
        "until the last rail button leaves the rail, from rest at the pad (0: no rail); dispersible",
        kw="rail_length_m",
        flag="--rail",
    ),
    Option("site.epoch", _SITE["epoch"], _epoch, "-", "launch epoch, ISO-8601 UTC", kw="epoch", flag="--epoch"),
    # [initial]
    Option(
        "initial.velocity_mps",
        [0.0, 0.0, 0.0],
        _vector3,
        "m/s",
        "initial velocity",
        kw="v0",
        flag="--v0",
        per_member=True,
        n=3,
    ),
    Option(
        "initial.velocity_frame",
        "body",
        _choice(_setup.VELOCITY_FRAMES),
        "-",
        "axes of the initial velocity",
        kw="v0_frame",
        flag="--v0-frame",
    ),
    Option(
        "initial.elevation_deg",
        90.0,
        _number(-90.0, 90.0),
        "deg",
        "initial pitch of body x above the local horizontal",
        kw="elevation_deg",
        flag="--pitch",
        per_member=True,
    ),
    Option(
        "initial.yaw_deg",
        None,
        _optional(_ANGLE),
        "deg",
        "initial yaw from north (default: azimuth)",
        kw="yaw_deg",
        flag="--yaw",
        per_member=True,
    ),
    Option(
        "initial.roll_deg",
        0.0,
        _ANGLE,
        "deg",
        "initial roll about body x",
        kw="roll_deg",
        flag="--roll",
        per_member=True,
    ),
    Option(
        "initial.quaternion",
        None,
        _optional(_quaternion),
        "-",
        "initial attitude body -> NED [w, x, y, z] (instead of yaw, pitch, roll)",
        kw="q0",
        flag="--quaternion",
        per_member=True,
        n=4,
    ),
    Option(
        "initial.rates_deg_s",
        [0.0, 0.0, 0.0],
        _vector3,
        "deg/s",
        "initial angular rates",
        kw="w0_deg_s",
        flag="--rates",
        per_member=True,
        n=3,
    ),
    Option(
        "initial.rates_frame",
        None,
        _choice(_setup.RATE_FRAMES, True),
        "-",
        "axes of the initial rates (required with rates)",
        kw="w0_frame",
        flag="--rates-frame",
    ),
    Option(
        "initial.earth_relative",
        True,
        _boolean,
        "-",
        "initial velocity and rates relative to the rotating Earth (false: inertial); the shorthand of "
        "velocity_earth_relative and rates_earth_relative",
        kw="earth_relative",
        flag="--earth-relative",
    ),
    Option(
        "initial.velocity_earth_relative",
        None,
        _optional_boolean,
        "-",
        "initial velocity relative to the rotating Earth (false: inertial; default: earth_relative)",
        kw="v0_earth_relative",
        flag="--velocity-earth-relative",
    ),
    Option(
        "initial.rates_earth_relative",
        None,
        _optional_boolean,
        "-",
        "initial rates relative to the rotating Earth (false: inertial; default: earth_relative)",
        kw="w0_earth_relative",
        flag="--rates-earth-relative",
    ),
    Option(
        "initial.position_m",
        None,
        _optional(_vector3),
        "m",
        "Cartesian initial position instead of the site (with position_frame)",
        kw="r0_m",
        flag="--position",
        per_member=True,
        n=3,
    ),
    Option(
        "initial.position_frame",
        None,
        _choice(("ecef", "eci"), True),
        "-",
        "axes of the Cartesian initial position",
        kw="r0_frame",
        flag="--position-frame",
    ),
    # [simulation]
    Option(
        "simulation.duration_s",
        120.0,
        _number(0.0, lo_open=True),
        "s",
        "simulated time",
        kw="duration",
        flag="--duration",
    ),
    Option("simulation.dt_s", 1.0 / 60.0, _number(0.0, lo_open=True), "s", "time step", kw="dt", flag="--dt"),
    Option(
        "simulation.dt_schedule",
        [],
        _dt_schedule,
        "-",
        "per-phase time steps (issue 27): a list of {dt_s, stage, coast, above_m} tables, each dt_s a whole "
        "number of dt_s; a member flies the largest dt_s whose conditions hold at the step's start, the campaign "
        "the smallest over its members (docs/models/events.md)",
        kw="dt_schedule",
    ),
    Option(
        "simulation.allow_coarse_dt",
        False,
        _boolean,
        "-",
        "accept a time step above 0.1 s (not resolved by the TVC loop, attitude and turbulence models)",
        campaign_only="make_setup runs any time step > 0; campaign files and simulate refuse one above 0.1 s "
        "without this key",
    ),
    Option(
        "simulation.attitude_scheme",
        "rk4",
        _choice(_setup.ATTITUDE_SCHEMES),
        "-",
        "attitude inside RK4 (rk4), or the thesis's updates (improved 5.7-5.11, previous 5.3-5.4)",
        kw="attitude_scheme",
        flag="--attitude-scheme",
    ),
    Option(
        "simulation.stop_at_burnout",
        True,
        _boolean,
        "-",
        "stop a member at the end of burn",
        kw="stop_at_burnout",
        flag="--stop-at-burnout",
    ),
    Option(
        "simulation.hold_down",
        True,
        _boolean,
        "-",
        "a member at rest on its ground (within 1 m of ground_altitude_m) is held there until its thrust "
        "exceeds its weight; one at rest above its ground falls",
        kw="hold_down",
        flag="--hold-down",
    ),
    Option(
        "simulation.running_loads",
        True,
        _boolean,
        "-",
        "running loads N(x), V(x), M(x) at the vehicle file's [stations] in the analysis window (issue 28)",
        kw="running_loads",
        flag="--running-loads",
    ),
    Option("simulation.aero", True, _boolean, "-", "aerodynamic forces on", kw="aero", flag="--aero"),
    Option("simulation.thrust", True, _boolean, "-", "thrust on", kw="thrust", flag="--thrust"),
    Option(
        "simulation.gate_airspeed_mps",
        10.0,
        _number(0.0),
        "m/s",
        "peaks and RMS accumulate over steps with at least this airspeed",
        kw="gate_airspeed",
        flag="--gate-airspeed",
    ),
    Option(
        "simulation.ground_altitude_m",
        None,
        _optional(_number()),
        "m",
        "ground altitude for impact (default: the site height)",
        kw="ground_m",
        flag="--ground",
    ),
    # [window] (the analysis window of the peaks and RMS, setup.AnalysisWindow)
    Option(
        "window.start_time_s",
        0.0,
        _number(0.0),
        "s",
        "window opens no earlier than this time",
        kw="window_start_time_s",
        flag="--window-start-time",
    ),
    Option(
        "window.start_q_dyn_pa",
        20000.0,
        _number(0.0),
        "Pa",
        "window opens once q_dyn reaches this (default 20 kPa: aerodynamically established flight, "
        "the lift-off transient left out; 0: from the airspeed gate, the thesis's whole flight)",
        kw="window_start_q_dyn_pa",
        flag="--window-start-q",
    ),
    Option(
        "window.start_mach",
        0.0,
        _number(0.0),
        "-",
        "window opens once the Mach number reaches this",
        kw="window_start_mach",
        flag="--window-start-mach",
    ),
    Option(
        "window.start_height_m",
        0.0,
        _number(0.0),
        "m",
        "window opens once the height above the ground reaches this (tower clearance)",
        kw="window_start_height_m",
        flag="--window-start-height",
    ),
    Option(
        "window.end_q_dyn_pa",
        None,
        _optional(_number(0.0)),
        "Pa",
        "window closes for good once q_dyn falls below this after it opened (default: half the start "
        "gate, 10 kPa: leaving the sensible atmosphere, or an unguided flight slowing towards apogee; "
        "below the start gate, a hysteresis against gusts; 0: never)",
        kw="window_end_q_dyn_pa",
        flag="--window-end-q",
    ),
    Option(
        "window.stage_settle_s",
        2.0,
        _number(0.0),
        "s",
        "a staged vehicle's steps this long after each separation and each upper-stage ignition are "
        "left out of the window (their transients; default 2 s, a few time constants of the attitude loop)",
        kw="window_stage_settle_s",
        flag="--window-stage-settle",
    ),
    Option(
        "window.end_time_s",
        None,
        _optional(_number(0.0)),
        "s",
        "window closes after this time (default: never)",
        kw="window_end_time_s",
        flag="--window-end-time",
    ),
    Option(
        "window.end_mach",
        None,
        _optional(_number(0.0)),
        "-",
        "window closes above this Mach number",
        kw="window_end_mach",
        flag="--window-end-mach",
    ),
    Option(
        "window.end_altitude_m",
        None,
        _optional(_number()),
        "m",
        "window closes above this altitude",
        kw="window_end_altitude_m",
        flag="--window-end-altitude",
    ),
    # [envelopes] (the binned envelopes of every member, setup.EnvelopeBins; None: by flight kind)
    Option(
        "envelopes.time_bins",
        None,
        _optional(_integer(1, MAX_BINS)),
        "-",
        "time bins of the envelopes (default: by flight kind, system.ENVELOPE_DEFAULTS)",
        kw="envelope_time_bins",
    ),
    Option(
        "envelopes.time_max_s",
        None,
        _optional(_number(0.0, lo_open=True)),
        "s",
        "upper end of the time bins (default: the duration)",
        kw="envelope_time_max_s",
    ),
    Option(
        "envelopes.altitude_bins",
        None,
        _optional(_integer(1, MAX_BINS)),
        "-",
        "altitude bins (default: by flight kind)",
        kw="envelope_altitude_bins",
    ),
    Option(
        "envelopes.altitude_min_m", 0.0, _number(), "m", "lower end of the altitude bins", kw="envelope_altitude_min_m"
    ),
    Option(
        "envelopes.altitude_max_m",
        None,
        _optional(_number()),
        "m",
        "upper end of the altitude bins (default: by flight kind)",
        kw="envelope_altitude_max_m",
    ),
    Option(
        "envelopes.mach_bins",
        None,
        _optional(_integer(1, MAX_BINS)),
        "-",
        "Mach bins (default: by flight kind)",
        kw="envelope_mach_bins",
    ),  # fmt: skip
    Option(
        "envelopes.mach_max",
        None,
        _optional(_number(0.0, lo_open=True)),
        "-",
        "upper end of the Mach bins (default: by flight kind)",
        kw="envelope_mach_max",
    ),
    # [target] (issue 27: the target orbit of closed-loop upper-stage guidance, setup.TargetOrbit)
    Option(
        "target.perigee_altitude_m",
        None,
        _optional(_number(0.0, lo_open=True)),
        "m",
        "target orbit's perigee altitude above the equatorial radius (with the vehicle's "
        "guidance.closed_loop_stage; all three target keys or none)",
        kw="target_perigee_altitude_m",
    ),
    Option(
        "target.apogee_altitude_m",
        None,
        _optional(_number(0.0, lo_open=True)),
        "m",
        "target orbit's apogee altitude above the equatorial radius (>= the perigee's)",
        kw="target_apogee_altitude_m",
    ),
    Option(
        "target.inclination_deg",
        None,
        _optional(_number(0.0, 180.0)),
        "deg",
        "target orbit's inclination (the plane through the vehicle on its branch: ascending northbound)",
        kw="target_inclination_deg",
    ),
    Option(
        "target.coast_apogee_bias_m",
        0.0,
        _number(),
        "m",
        "added to the target perigee where the solid stages aim the coast's two-body apogee (mission "
        "analysis: J2 over the coast lowers the osculating apogee)",
        kw="target_coast_apogee_bias_m",
    ),
    # [outputs]
    Option(
        "outputs.decimation",
        6,
        _integer(1, MAX_MEMBERS),
        "-",
        "history every N steps",
        kw="decimation",
        flag="--decimation",
    ),
    Option(
        "outputs.history_members",
        None,
        _history_members,
        "-",
        "members whose histories are saved: a count or a list (default: min(members, 16))",
        kw="history_members",
    ),
    # [statistics] (report settings only: not part of the fingerprint)
    Option("statistics.levels", [50.0, 90.0, 99.0, 99.865, 99.9], _levels, "%", "percentile levels"),
    Option("statistics.confidence", 0.95, _confidence, "-", "confidence of intervals and bounds"),
)

_BY_KEY = {o.key: o for o in OPTIONS}
_BY_KW = {o.kw: o for o in OPTIONS if o.kw}

#: section -> name -> (default, checker): the campaign-file schema, derived from OPTIONS.
SCHEMA: dict[str, dict[str, tuple[Any, Callable]]] = {}
for _o in OPTIONS:
    SCHEMA.setdefault(_o.section, {})[_o.name] = (_o.default, _o.check)


@contextlib.contextmanager
def extended(*extra: Option):
    """Temporarily add options to the schema (as if declared in :data:`OPTIONS`): the campaign
    validation, ``--set``, the sections of make_setup, the CLI flags and the docs table see them
    (a new contributor's check that one declaration reaches every door; tests/test_api_sections.py)."""
    global OPTIONS
    saved = OPTIONS
    OPTIONS = (*OPTIONS, *extra)
    for o in extra:
        _BY_KEY[o.key] = o
        if o.kw:
            _BY_KW[o.kw] = o
        SCHEMA.setdefault(o.section, {})[o.name] = (o.default, o.check)
    try:
        yield
    finally:
        OPTIONS = saved
        for o in extra:
            _BY_KEY.pop(o.key)
            if o.kw:
                _BY_KW.pop(o.kw)
            SCHEMA[o.section].pop(o.name)


def by_key(key: str) -> Option:
    return _BY_KEY[key]


def default(kw: str):
    """The default of a make_setup keyword (from its option)."""
    return _BY_KW[kw].default


class _ApiCtx:
    def error(self, key, expected, found=None):
        o = _BY_KW.get(key)
        where = f"{key} ({o.flag}, campaign key {o.key})" if o is not None and o.flag else key
        return ValueError(f"make_setup: {where}: expected {expected}, found {found!r}")


def _plain(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def check_keywords(given: dict, names: dict | None = None, together: bool = True) -> None:
    """Check make_setup keywords with their options' checkers (ValueError naming the keyword,
    or ``names[keyword]``: the campaign key of a section's value).

    Per-member options may carry a leading member axis: each member's value is checked. A file
    option (vehicle, wind) given as an object (a loaded Vehicle, WindProfile, a list) is not a
    path to check. together: also the checks of keywords together (rates need their frame)."""
    ctx = _ApiCtx()
    for kw, v in given.items():
        o = _BY_KW.get(kw)
        if o is None or v is None:
            continue
        if o.check is _path_or_none:
            if not isinstance(v, str | os.PathLike):
                continue
            v = str(v)
        v = _plain(v)
        kw = (names or {}).get(kw, kw)
        per_member = o.per_member and isinstance(v, list) and len(v) > 0 and (isinstance(v[0], list) if o.n else True)
        for item in v if per_member else [v]:
            if isinstance(item, int) and not isinstance(item, bool) and o.check is not _boolean:
                integer = getattr(o.check, "integer", False) or (
                    isinstance(o.default, int) and not isinstance(o.default, bool)
                )
                item = item if integer else float(item)
            o.check(item, kw, ctx)
    if not together:
        return
    rates = np.asarray(given.get("w0_deg_s", 0.0), dtype=np.float64)
    if np.any(rates != 0.0) and given.get("w0_frame") is None:
        raise ValueError(
            "make_setup: w0_frame: expected the axes of w0_deg_s, 'body' or 'inertial' (rates without a frame)"
        )
    if given.get("r0_m") is not None and given.get("r0_frame") in (None, "site"):
        raise ValueError("make_setup: r0_frame: expected 'ecef' or 'eci' with a Cartesian r0_m")


#: make_setup keywords a campaign resolves itself (files relative to the campaign file, the
#: members' seeds from campaign.seed, a chunk's own history members): not in setup_keywords.
CAMPAIGN_RESOLVED = ("vehicle", "wind", "turbulence_seed", "history_members")


def setup_keywords(cfg: dict) -> dict:
    """make_setup keywords of a validated campaign config (every option with a keyword but
    those of CAMPAIGN_RESOLVED)."""
    return {o.kw: cfg[o.section][o.name] for o in OPTIONS if o.kw and o.kw not in CAMPAIGN_RESOLVED}


# --------------------------------------------------------------------------- the API's sections
#: Sections of the campaign file that set how a campaign runs and is reported, not a Setup.
CAMPAIGN_ONLY_SECTIONS = ("campaign", "statistics")
#: The sections of a Setup: api.make_setup takes each as a dict or a :class:`Section`
#: (``site={"lat_deg": 5.2}``), with the campaign file's keys, units and checks.
SETUP_SECTIONS = tuple(s for s in SCHEMA if s not in CAMPAIGN_ONLY_SECTIONS)


def nearest(name: str, candidates) -> str:
    """The candidate closest to ``name`` (difflib's ratio; the first candidate when none is close)."""
    import difflib

    candidates = list(candidates)
    close = difflib.get_close_matches(name, candidates, n=1, cutoff=0.0)
    return close[0] if close else candidates[0]


def unknown_key(section: str, name: str) -> str:
    """What a campaign file, a --set or an API section with the unknown key ``section.name``
    expected: the nearest key of the section and, when the name is a key of another section,
    that one."""
    elsewhere = [o.key for o in OPTIONS if o.name == name and o.section != section]
    also = f"; {name} is a key of [{elsewhere[0].split('.')[0]}]" if elsewhere else ""
    return f"a key of [{section}]: nearest {section}.{nearest(name, SCHEMA[section])}{also} (all: docs/options.md)"


def unknown_section(name: str, sections) -> str:
    """What a campaign file or the API expected of an unknown section ``name``."""
    return f"a section of the campaign file: nearest [{nearest(name, sections)}] (all: {', '.join(sections)})"


class Section:
    """One section of the campaign file as a record: ``Section("site", lat_deg=5.2, h_m=10.0)``.

    The keys, units and checks are the campaign file's (docs/options.md): each value is checked
    when the record is made (ValueError naming ``section.key``; an unknown key names the nearest
    one). ``api.make_setup(site=...)`` takes a Section or the same keys as a plain dict.

    Parameters
    ----------
    name : str
        A section of :data:`SETUP_SECTIONS` (``"site"``, ``"initial"``, ``"earth"``, ...).
    **values
        The keys set; the others keep their defaults (:meth:`as_dict`).
    """

    def __init__(self, name: str, **values):
        if name not in SETUP_SECTIONS:
            raise ValueError(f"make_setup: [{name}]: expected {unknown_section(name, SETUP_SECTIONS)}")
        self.name = name
        self.values = dict(values)
        section_keywords(name, self.values)  # checks every key and value

    def as_dict(self) -> dict:
        """Every key of the section: the values set, the others' defaults."""
        return {k: self.values.get(k, default) for k, (default, _) in SCHEMA[self.name].items()}

    def __getattr__(self, key: str):
        if key in ("name", "values") or key.startswith("__"):
            raise AttributeError(key)
        if key not in SCHEMA[self.name]:
            raise AttributeError(f"{self.name}.{key}: expected {unknown_key(self.name, key)}")
        return self.as_dict()[key]

    def __eq__(self, other) -> bool:
        return isinstance(other, Section) and self.name == other.name and self.as_dict() == other.as_dict()

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"Section({self.name!r}, " + ", ".join(f"{k}={v!r}" for k, v in self.values.items()) + ")"


def section_keywords(name: str, values) -> dict:
    """The make_setup keywords of one section's values ({key: value} or a :class:`Section`),
    each checked by its option's checker. ValueError for an unknown key (naming the nearest)
    or a key make_setup does not take (saying why)."""
    if isinstance(values, Section):
        if values.name != name:
            raise ValueError(f"make_setup: {name}=: expected a Section({name!r}, ...), found Section({values.name!r})")
        values = values.values
    if not isinstance(values, dict):
        raise ValueError(f"make_setup: {name}=: expected a dict or a Section of [{name}], found {values!r}")
    out = {}
    for key, v in values.items():
        o = _BY_KEY.get(f"{name}.{key}")
        if o is None:
            raise ValueError(f"make_setup: {name}.{key}: expected {unknown_key(name, key)}")
        if o.campaign_only or o.kw is None:
            raise ValueError(f"make_setup: {o.key}: a campaign-file key only ({o.campaign_only})")
        out[o.kw] = v
    check_keywords(out, names={o.kw: o.key for o in OPTIONS if o.kw}, together=False)
    return out


def api_keywords(sections: dict, flat: dict, member_params=()) -> dict:
    """The make_setup keywords given as sections (``{section: dict | Section}``) and as flat
    keywords, merged: ValueError for an unknown keyword (naming the nearest keyword, member
    parameter (``member_params``, setup.MEMBER_SCALARS) or section) and for an option given
    twice (a section key and its flat keyword)."""
    out = dict(flat)
    unknown = sorted(set(flat) - set(_BY_KW))
    if unknown:
        k = unknown[0]
        near = nearest(k, [*_BY_KW, *member_params, *SETUP_SECTIONS])
        if near in SETUP_SECTIONS:
            where = f"[{near}] (a section)"
        elif near in member_params:
            where = f"{near!r} (a member parameter)"
        else:
            where = f"{near!r} (campaign key {_BY_KW[near].key})"
        raise ValueError(f"make_setup: unknown keyword {k!r}: nearest {where}; all: docs/options.md")
    for name, values in sections.items():
        for kw, v in section_keywords(name, values).items():
            if kw in out:
                raise ValueError(f"make_setup: {_BY_KW[kw].key} given twice: as {name}= and as the keyword {kw}")
            out[kw] = v
    return out


def _cli_type(o: Option):
    d = o.default
    if isinstance(d, bool) or o.check is _boolean or getattr(o.check, "boolean", False):
        return "bool"
    if o.n:
        return "vector"
    if isinstance(d, int) and o.check is not _number:
        return int
    if isinstance(d, str) or d is None and o.unit == "-":
        return str
    return float


def _parse_bool(text: str) -> bool:
    t = text.strip().lower()
    if t in ("true", "yes", "on", "1"):
        return True
    if t in ("false", "no", "off", "0"):
        return False
    raise ValueError(f"expected true or false, found {text!r}")


def add_cli_flags(parser, skip=()) -> None:
    """Add the ``--flag`` of every option that has one (help text with unit and default).

    Parsed values land in ``args.<kw>`` (None when not given, so make_setup's defaults apply)."""
    import argparse

    for o in OPTIONS:
        if o.flag is None or o.kw in skip:
            continue
        t = _cli_type(o)
        unit = f" [{o.unit}]" if t in (int, float, "vector") else ""
        dflt = "" if o.default is None else f" (default {o.default})"
        kwargs: dict[str, Any] = dict(dest=o.kw, default=None, help=f"{o.help}{unit}{dflt}; campaign key {o.key}")
        choices = getattr(o.check, "choices", None)
        if t == "bool":
            kwargs["type"] = _parse_bool
            kwargs["metavar"] = "true|false"
        elif t == "vector":
            kwargs.update(type=float, nargs=o.n, metavar=("X", "Y", "Z") if o.n == 3 else ("W", "X", "Y", "Z"))
        else:
            kwargs["type"] = t
            if choices:
                kwargs["choices"] = [c for c in choices]
            elif t in (int, float):
                kwargs["metavar"] = "N" if t is int else "X"
        parser.add_argument(o.flag, **kwargs)
    del argparse


def cli_keywords(args) -> dict:
    """The make_setup keywords given on the command line (flags added by add_cli_flags). A NaN
    or infinite number (argparse's float() takes "nan" and "inf") is an InputError naming the
    flag; every other check is make_setup's."""
    out = {o.kw: getattr(args, o.kw) for o in OPTIONS if o.flag and o.kw and getattr(args, o.kw, None) is not None}
    flags = {o.kw: o.flag for o in OPTIONS if o.flag and o.kw}
    for kw, v in out.items():
        values = v if isinstance(v, list | tuple) else [v]
        if any(isinstance(x, float) and not math.isfinite(x) for x in values):
            raise InputError("a finite number", column=flags[kw], found=v)
    return out


def markdown_table() -> str:
    """The options table of docs/options.md."""
    lines = [
        "| campaign key | unit | default | `make_setup` keyword | `simulate` flag | meaning |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for o in OPTIONS:
        d = "(computed)" if o.default is None else f"`{o.default!r}`".replace("|", "\\|")
        lines.append(
            f"| `{o.key}` | {o.unit} | {d} | {f'`{o.kw}`' if o.kw else ''} | "
            f"{f'`{o.flag}`' if o.flag else ''} | {o.help} |"
        )
    return "\n".join(lines) + "\n"


def docs_page() -> str:
    """The whole of docs/options.md (regenerate: ``python -m taichi_launch.core.options docs/options.md``)."""
    return (
        "# Options\n\n"
        "Every option of a simulation or campaign, generated from the one schema in\n"
        "`taichi_launch/core/options.py` (`python -m taichi_launch.core.options docs/options.md`;\n"
        "`tests/test_options.py` fails when this page and the schema differ). The same option is a\n"
        "campaign-file key (`[section] name = value`, or `taichi-launch campaign ... --set section.name=value`),\n"
        "a keyword of `api.make_setup` and a flag of `taichi-launch simulate` where those columns say so.\n"
        "Units: SI, angles in degrees at this edge (radians inside).\n\n" + markdown_table()
    )


if __name__ == "__main__":
    import sys
    from pathlib import Path

    Path(sys.argv[1]).write_text(docs_page())
