"""The Python API: build a Setup from files and options, run it on a backend.

>>> from taichi_launch import api
>>> res = api.simulate(duration=30.0, seed=1, turbulence="thesis")   # doctest: +SKIP
>>> res.summary[["alpha_max", "q_dyn_max", "status"]]                # doctest: +SKIP
>>> res.history.plot(x="t", y="q_dyn")                               # doctest: +SKIP
"""

from __future__ import annotations

import logging

import numpy as np

from taichi_launch import options as _options
from taichi_launch import resources as _resources
from taichi_launch import results as _results
from taichi_launch.constants import G0
from taichi_launch.errors import InputError
from taichi_launch.setup import (
    NO_END,
    AnalysisWindow,
    EarthModel,
    EnvelopeBins,
    Members,
    Options,
    Setup,
    Site,
    TargetOrbit,
    default_atmosphere,
    make_members,
)

#: The shipped data folder (installed package data or the checkout's data/, see resources).
REPO_DATA = _resources.shipped_dir("data")
DEFAULT_VEHICLE = REPO_DATA / "vehicles" / "reference_launcher.toml"
DEFAULT_WIND = REPO_DATA / "wind" / "moderate_ned.csv"
_opt = _options.default
#: Default launch site: Kourou (ELV pad, approx.), northward launch (polar/SSO-like azimuth).
DEFAULT_SITE = {k: _opt(k) for k in ("lat_deg", "lon_deg", "h_m", "azimuth_deg", "epoch")}
BACKENDS = ("numpy", "taichi")


def calm_wind():
    """A zero mean-wind profile (one row)."""
    from taichi_launch.inputs.wind_csv import WindProfile

    return WindProfile(altitude_m=np.array([0.0]), wind_N=np.zeros((1, 3)), frame_in="NED", path="<no wind>")


def load_wind(wind, wind_frame=None):
    """A WindProfile from a path (or ``shipped:wind/<file>``, resources.shipped_path), None
    (calm), or an existing WindProfile."""
    from taichi_launch.inputs.wind_csv import WindProfile, load_wind_csv

    if wind is None:
        return calm_wind()
    if isinstance(wind, WindProfile):
        return wind
    return load_wind_csv(_resources.shipped_path(wind) or wind, frame=wind_frame)


def load_vehicle(vehicle):
    """A Vehicle from a path or an existing Vehicle."""
    from taichi_launch.inputs.vehicle_toml import Vehicle
    from taichi_launch.inputs.vehicle_toml import load_vehicle as _load

    return vehicle if isinstance(vehicle, Vehicle) else _load(vehicle)


_WARNED: set[str] = set()


def _warn_once(message: str) -> None:
    """Log a warning (logger ``taichi_launch.setup``) once per process: a campaign builds a
    Setup per chunk."""
    if message not in _WARNED:
        _WARNED.add(message)
        logging.getLogger("taichi_launch.setup").warning(message)


def _target(perigee_m, apogee_m, incl_deg, bias_m=0.0):
    """The TargetOrbit of the three target keywords (issue 27): all three or none."""
    given = {
        "target.perigee_altitude_m": perigee_m,
        "target.apogee_altitude_m": apogee_m,
        "target.inclination_deg": incl_deg,
    }
    if all(v is None for v in given.values()):
        return None
    missing = [k for k, v in given.items() if v is None]
    if missing:
        raise ValueError(f"{missing[0]}: required with the other [target] keys (perigee, apogee, inclination)")
    return TargetOrbit(float(perigee_m), float(apogee_m), float(np.radians(incl_deg)), float(bias_m))


def make_setup(
    vehicle=DEFAULT_VEHICLE,
    wind=DEFAULT_WIND,
    *,
    wind_frame=None,
    members: Members | None = None,
    seed=None,
    n_members: int | None = None,
    duration: float = _opt("duration"),
    dt: float = _opt("dt"),
    dt_schedule=_opt("dt_schedule"),
    decimation: int = _opt("decimation"),
    turbulence: str = _opt("turbulence"),
    altitude_model: str = _opt("altitude_model"),
    attitude_scheme: str = _opt("attitude_scheme"),
    atmosphere_interpolate: bool = _opt("atmosphere_interpolate"),
    guidance: str | None = None,
    aero: bool = True,
    thrust: bool = True,
    earth_rotation: bool = True,
    stop_at_burnout: bool = True,
    hold_down: bool = True,
    tower_height_m: float = 0.0,
    rail_length_m: float = 0.0,
    lat_deg: float = _opt("lat_deg"),
    lon_deg: float = _opt("lon_deg"),
    h_m: float = _opt("h_m"),
    azimuth_deg: float = _opt("azimuth_deg"),
    epoch: str = _opt("epoch"),
    elevation_deg=_opt("elevation_deg"),
    v0=(0.0, 0.0, 0.0),
    v0_frame: str = _opt("v0_frame"),
    gate_airspeed: float = _opt("gate_airspeed"),
    ground_m: float | None = None,
    history_members=None,
    omega_e: float = _opt("omega_e"),
    earth_radius_m: float = _opt("earth_radius_m"),
    mu: float = _opt("mu"),
    j2: float = _opt("j2"),
    yaw_deg=None,
    roll_deg=_opt("roll_deg"),
    q0=None,
    w0_deg_s=(0.0, 0.0, 0.0),
    w0_frame: str | None = None,
    earth_relative: bool = _opt("earth_relative"),
    v0_earth_relative: bool | None = None,
    w0_earth_relative: bool | None = None,
    r0_m=None,
    r0_frame: str | None = None,
    atmosphere_file=None,
    window_start_time_s: float = _opt("window_start_time_s"),
    window_start_q_dyn_pa: float = _opt("window_start_q_dyn_pa"),
    window_start_mach: float = _opt("window_start_mach"),
    window_start_height_m: float = _opt("window_start_height_m"),
    window_end_time_s: float | None = None,
    window_end_mach: float | None = None,
    window_end_altitude_m: float | None = None,
    window_end_q_dyn_pa: float | None = None,
    window_stage_settle_s: float = _opt("window_stage_settle_s"),
    envelope_time_bins: int | None = _opt("envelope_time_bins"),
    envelope_time_max_s: float | None = None,
    envelope_altitude_bins: int | None = _opt("envelope_altitude_bins"),
    envelope_altitude_min_m: float = _opt("envelope_altitude_min_m"),
    envelope_altitude_max_m: float | None = _opt("envelope_altitude_max_m"),
    envelope_mach_bins: int | None = _opt("envelope_mach_bins"),
    envelope_mach_max: float | None = _opt("envelope_mach_max"),
    target_perigee_altitude_m: float | None = None,
    target_apogee_altitude_m: float | None = None,
    target_inclination_deg: float | None = None,
    target_coast_apogee_bias_m: float = 0.0,
    **member_scalars,
) -> Setup:
    """Build a validated Setup (SI inside; degrees only in these keyword names).

    members: a Members object, or built from seed / n_members / member_scalars (k_sigma, k_e, ...).
    duration [s] is rounded to a whole number of steps dt [s]. history_members: indices whose
    decimated histories are recorded (default: the first 16 members). ground_m [m]: altitude of
    the ground for contact detection (default: the pad height h_m).
    Earth: omega_e [rad/s] (0: non-rotating), earth_radius_m (spherical model and J2 radius),
    mu [m^3/s^2], j2 (0: point-mass gravity).
    Initial state: position at the site (lat_deg, lon_deg, h_m) or r0_m (3,)/(N, 3) [m] in
    r0_frame "ecef" | "eci"; attitude yaw_deg (default azimuth_deg), elevation_deg (pitch),
    roll_deg from the local NED frame, or q0 (4,)/(N, 4) unit quaternion body -> NED; velocity
    v0 [m/s] in v0_frame "body" | "ned" | "ecef" | "eci"; rates w0_deg_s [deg/s] in w0_frame
    "body" | "inertial"; earth_relative: v0 and w0 relative to the rotating Earth (default) or
    inertial, the shorthand of v0_earth_relative and w0_earth_relative, which set each apart
    (None: earth_relative's; e.g. v0_earth_relative=True, w0_earth_relative=False for an
    Earth-relative velocity with inertial rates). Every initial-state array may carry a leading
    member axis.
    hold_down: a member at rest on its ground (within 1 m of ground_m, at zero Earth-relative
    velocity and rates) is held there until its thrust exceeds its weight; a body at rest above
    its ground (e.g. h_m=9144, ground_m=0: a drop test) is not held and falls. Without ground_m
    the ground is the site: a vehicle at rest there whose thrust cannot lift it (or with thrust
    off) would never move, and make_setup warns (logger taichi_launch.setup);
    aero: with aero off the vehicle needs no aerodynamic table (with it on, ValueError without one);
    tower_height_m: the tower above the pad (its clearance time and drift in the summary).
    rail_length_m: the launch rail (issue 26, reference.rail): a member starting at rest at the
    pad moves along body x of t = 0 until it has travelled this far (0: no rail).
    wind: a wind CSV path, a WindProfile or None (calm); or a list / tuple of them, the profiles
    each member chooses among (issue 15: member i flies profile
    ``members.constants["wind.profile"][i]``, profile 0 when the members carry no such index).
    atmosphere_file: a user atmosphere CSV (inputs.atmosphere_csv; default: US76).
    window_*: the analysis window of the peaks and RMS (setup.AnalysisWindow; None: no end;
    window_end_q_dyn_pa None: half of window_start_q_dyn_pa).
    envelope_*: the bins of the per-member binned envelopes (setup.EnvelopeBins; None: the
    default of the flight kind, system.ENVELOPE_DEFAULTS).
    """
    given = {k: v for k, v in locals().items() if k != "member_scalars"}  # every keyword as passed
    if atmosphere_file is not None:
        given["atmosphere_file"] = str(atmosphere_file)
    _options.check_keywords(given)  # the schema's checker of each option keyword
    veh = load_vehicle(vehicle)
    if members is None:
        members = make_members(n_members, seed=seed, **member_scalars)
    elif member_scalars or seed is not None:
        raise ValueError("give either members or seed/member parameters, not both")
    if not (duration > 0):
        raise ValueError(f"duration must be > 0 s, got {duration}")
    if not (dt > 0 and np.isfinite(dt)):
        raise ValueError(f"dt must be > 0 s, got {dt}")
    n_steps = int(round(duration / dt))
    options = Options(
        turbulence=turbulence,
        altitude_model=altitude_model,
        attitude_scheme=attitude_scheme,
        atmosphere_interpolate=atmosphere_interpolate,
        guidance=guidance or veh.guidance.mode,
        aero=aero,
        thrust=thrust,
        earth_rotation=earth_rotation,
        stop_at_burnout=stop_at_burnout,
        hold_down=hold_down,
    )
    site = Site(
        lat=np.radians(lat_deg), lon=np.radians(lon_deg), h=float(h_m), azimuth=np.radians(azimuth_deg), epoch=epoch
    )
    if history_members is None:
        history_members = np.arange(min(members.n, 16))
    if atmosphere_file is None:
        atm = default_atmosphere()
    else:
        from taichi_launch.inputs.atmosphere_csv import load_atmosphere_csv

        atm = load_atmosphere_csv(atmosphere_file)
    if aero and not veh.has_aero:
        raise InputError(
            "an aero table (or [[aero]] contributions) for a flight with aero on; a vehicle without one "
            "flies with aero off (aero=False; campaign simulation.aero = false)",
            file=veh.path,
            column="vehicle.aero_table",
            found="none",
        )
    if hold_down and ground_m is None and r0_m is None and not np.any(v0) and not np.any(w0_deg_s):
        lift = sum(float(np.max(k.curve_thrust_n)) for k in veh.thrusters if k.stage == 1) if thrust else 0.0
        if lift <= veh.liftoff_mass_kg * G0:
            _warn_once(
                f"the vehicle starts at rest on its ground (ground_m not given: the site height h_m = {h_m:g} m) "
                f"and is held there by hold_down, but its thrust ({lift:.0f} N) never exceeds its weight "
                f"({veh.liftoff_mass_kg * G0:.0f} N), so it never moves: give ground_m (the ground below it) to "
                "release it above the ground (a drop test), or hold_down=False"
            )
    target = _target(
        target_perigee_altitude_m, target_apogee_altitude_m, target_inclination_deg, target_coast_apogee_bias_m
    )
    profiles = tuple(load_wind(w, wind_frame) for w in wind) if isinstance(wind, (list, tuple)) else ()
    if isinstance(wind, (list, tuple)) and not profiles:
        raise ValueError("wind: a list of wind profiles needs at least one")
    return Setup(
        vehicle=veh,
        wind=profiles[0] if profiles else load_wind(wind, wind_frame),
        wind_profiles=profiles if len(profiles) > 1 else (),
        atm=atm,
        site=site,
        options=options,
        members=members,
        dt=dt,
        n_steps=n_steps,
        dt_schedule=tuple(dict(e) for e in (dt_schedule or ())),
        decimation=decimation,
        v0=np.asarray(v0, dtype=np.float64),
        v0_frame=v0_frame,
        elevation=np.radians(elevation_deg),
        gate_airspeed=gate_airspeed,
        ground_altitude=ground_m,
        tower_height=float(tower_height_m),
        rail_length=float(rail_length_m),
        history_members=history_members,
        target=target,
        earth=EarthModel(omega_e=omega_e, radius=earth_radius_m, mu=mu, j2=j2),
        yaw=None if yaw_deg is None else np.radians(yaw_deg),
        roll=np.radians(roll_deg),
        q0=None if q0 is None else np.asarray(q0, dtype=np.float64),
        w0=np.radians(np.asarray(w0_deg_s, dtype=np.float64)),
        w0_frame=w0_frame or "body",
        earth_relative=earth_relative,
        v0_earth_relative=v0_earth_relative,
        w0_earth_relative=w0_earth_relative,
        r0=None if r0_m is None else np.asarray(r0_m, dtype=np.float64),
        r0_frame=r0_frame or "site",
        window=_window(
            window_start_time_s,
            window_start_q_dyn_pa,
            window_start_mach,
            window_start_height_m,
            window_end_time_s,
            window_end_mach,
            window_end_altitude_m,
            window_end_q_dyn_pa,
            window_stage_settle_s,
        ),
        envelopes=EnvelopeBins(
            time_bins=envelope_time_bins,
            time_max=envelope_time_max_s,
            altitude_bins=envelope_altitude_bins,
            altitude_min=envelope_altitude_min_m,
            altitude_max=envelope_altitude_max_m,
            mach_bins=envelope_mach_bins,
            mach_max=envelope_mach_max,
        ),
    )


def _window(t0, q0, m0, h0, t1, m1, h1, q1, settle) -> AnalysisWindow:
    """The AnalysisWindow of make_setup's window keywords (None: no end)."""

    def end(x):
        return NO_END if x is None else float(x)

    return AnalysisWindow(
        start_time=float(t0),
        start_q_dyn=float(q0),
        start_mach=float(m0),
        start_height=float(h0),
        end_time=end(t1),
        end_mach=end(m1),
        end_altitude=end(h1),
        end_q_dyn=0.5 * float(q0) if q1 is None else float(q1),
        stage_settle=float(settle),
    )


def run(setup: Setup, backend: str = "numpy", arch: str = "cpu", progress=None, session=None) -> _results.Results:
    """Run a Setup on a backend ("numpy" reference or "taichi" kernel); same inputs, same outputs.

    session: an optional ``taichi_launch.kernels.backend.Session`` that keeps the compiled kernel
    between calls (campaign chunks); ignored by the numpy backend.
    """
    if backend == "numpy":
        from taichi_launch.reference import simulation

        raw = simulation.run(setup, progress=progress)
    elif backend == "taichi":
        from taichi_launch.kernels import backend as tbackend

        raw = tbackend.run(setup, arch=arch, progress=progress, session=session)
    else:
        raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
    return _results.assemble(raw, setup.members)


def simulate(
    vehicle=DEFAULT_VEHICLE, wind=DEFAULT_WIND, *, backend: str = "numpy", arch: str = "cpu", progress=None, **kwargs
) -> _results.Results:
    """Build a setup (see make_setup) and run it: one trajectory or a few seeds in a few lines."""
    return run(make_setup(vehicle, wind, **kwargs), backend=backend, arch=arch, progress=progress)
