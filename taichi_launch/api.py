"""The Python API: build a Setup from the campaign file's sections, run it on a backend.

Examples
--------
>>> from taichi_launch import api
>>> res = api.simulate(simulation={"duration_s": 30.0}, seed=1, turbulence="thesis")  # doctest: +SKIP
>>> res.summary[["alpha_max", "q_dyn_max", "status"]]  # doctest: +SKIP
>>> for member, h in res.history.groupby("member"):  # doctest: +SKIP
...     h.plot(x="t", y="q_dyn")
"""

from __future__ import annotations

import inspect
import logging

import numpy as np

from taichi_launch import resources as _resources
from taichi_launch import results as _results
from taichi_launch.constants import G0
from taichi_launch.core import options as _options
from taichi_launch.core.setup import (
    MEMBER_SCALARS,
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
from taichi_launch.errors import InputError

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
    """A WindProfile from a path (or ``shipped:wind/<file>``, resources.shipped_path), None or
    ``"none"`` (calm), or an existing WindProfile."""
    from taichi_launch.inputs.wind_csv import WindProfile, load_wind_csv

    if wind is None or (isinstance(wind, str) and wind.strip().lower() == "none"):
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


_SCALARS = set(MEMBER_SCALARS)


def make_setup(
    vehicle=DEFAULT_VEHICLE, wind=DEFAULT_WIND, *, members: Members | None = None, seed=None, n_members=None, **keywords
) -> Setup:
    """Build a validated Setup from the campaign file's sections or their flat keywords.

    The options are the campaign file's (docs/options.md, generated from the one schema in
    ``taichi_launch.core.options``): a section is a keyword named after it, given as a dict of the
    file's keys or as an [Section][taichi_launch.core.options.Section] record, so that ``[site] lat_deg = 10``,
    ``--set site.lat_deg=10`` and ``make_setup(site={"lat_deg": 10})`` are the same option. Every
    option with a flat keyword (the table's ``make_setup`` column: ``lat_deg``, ``duration``,
    ``turbulence``, ...) may be given as that keyword instead; an option given both ways, an
    unknown section or key is a ValueError naming it and the nearest valid name. Units: SI, angles
    in degrees where the key says ``_deg`` (radians inside the Setup).

    Parameters
    ----------
    vehicle : str, Path, Vehicle or dict
        The vehicle TOML file (``shipped:vehicles/<file>`` for a shipped one) or a loaded
        ``inputs.vehicle_toml.Vehicle``; a dict or Section is the ``[vehicle]`` section
        (``file``, ``guidance``). Default: the reference launcher.
    wind : str, Path, WindProfile, list or None
        The mean-wind CSV (``"none"`` or None: calm), a loaded WindProfile, or a list of them
        that each member chooses among (member i flies profile
        ``members.constants["wind.profile"][i]``). Default: data/wind/moderate_ned.csv.
    members : Members, optional
        The per-member parameters; default: built from ``seed``, ``n_members`` and the member
        scalars (``k_sigma``, ``thrust_scale``, ... of ``setup.MEMBER_SCALARS``) given here.
    seed : int or (N,) ints, optional
        The members' turbulence seeds (default 0..N-1; ``turbulence={"seed": s}`` gives all
        members the one seed s, as the campaign key does).
    n_members : int, optional
        Member count (default: the length of the given per-member arrays, else 1).
    **keywords
        The sections ``vehicle``, ``environment``, ``earth``, ``turbulence``, ``site``,
        ``initial``, ``simulation``, ``window``, ``envelopes``, ``target``, ``outputs``
        (``options.SETUP_SECTIONS``), the flat keywords of the options and the
        member scalars (``turbulence="off"`` is the flat keyword of ``turbulence.model``,
        ``turbulence={...}`` the section). Per-member options (``initial`` velocity, attitude, rates, position)
        take one value per member along a leading axis.

    Returns
    -------
    Setup
        The validated input of both backends (``duration`` rounded to whole steps of ``dt``).

    Notes
    -----
    ``hold_down``: a member at rest on its ground (within 1 m of ``ground_m``, at zero
    Earth-relative velocity and rates) is held there until its thrust exceeds its weight; a body
    at rest above its ground (``h_m=9144, ground_m=0``: a drop test) falls. Without ``ground_m``
    the ground is the site: a vehicle at rest there that cannot lift off is warned of (logger
    ``taichi_launch.core.setup``). With aero off the vehicle needs no aerodynamic table.
    ``history_members``: a count (the first N members) or member indices (default: the first 16).

    Examples
    --------
    >>> from taichi_launch import api
    >>> s = api.make_setup(site={"lat_deg": 10.0}, simulation={"duration_s": 1.0}, n_members=2)
    >>> s.n, s.n_steps, round(float(s.site.lat), 6)
    (2, 60, 0.174533)
    """
    # a section is its dict or Section; turbulence="off" is the flat keyword of turbulence.model
    sections = {
        name: keywords.pop(name)
        for name in _options.SETUP_SECTIONS
        if isinstance(keywords.get(name), dict | _options.Section)
    }
    if isinstance(vehicle, dict | _options.Section):  # the [vehicle] section given as the vehicle
        sections["vehicle"], vehicle = vehicle, DEFAULT_VEHICLE
    scalars = {k: keywords.pop(k) for k in list(keywords) if k in _SCALARS}
    if vehicle is not DEFAULT_VEHICLE:
        keywords["vehicle"] = vehicle
    if wind is not DEFAULT_WIND:
        keywords["wind"] = wind
    kw = _options.api_keywords(sections, keywords, MEMBER_SCALARS)
    vehicle, wind = kw.pop("vehicle", DEFAULT_VEHICLE), kw.pop("wind", DEFAULT_WIND)
    tseed = kw.pop("turbulence_seed", "per_member")
    if tseed != "per_member":
        if members is not None or seed is not None:
            raise ValueError("make_setup: turbulence.seed: give it or members / seed, not both")
        seed = tseed
    hm = kw.get("history_members")
    if isinstance(hm, int | np.integer):  # a count, as the campaign key: the first hm members
        n = members.n if members is not None else make_members(n_members, seed=seed, **scalars).n
        kw["history_members"] = np.arange(min(int(hm), n))
    return _make_setup(vehicle, wind, members=members, seed=seed, n_members=n_members, **kw, **scalars)


def _signature() -> inspect.Signature:
    """make_setup's signature as help() shows it: the sections and every flat keyword with its
    schema default (generated from options.OPTIONS), then the member scalars."""
    P = inspect.Parameter
    params = [P("vehicle", P.POSITIONAL_OR_KEYWORD, default=DEFAULT_VEHICLE)]
    params.append(P("wind", P.POSITIONAL_OR_KEYWORD, default=DEFAULT_WIND))
    params += [P(k, P.KEYWORD_ONLY, default=None) for k in ("members", "seed", "n_members")]
    flat = [o for o in _options.OPTIONS if o.kw and o.kw not in ("vehicle", "wind")]
    names = {o.kw for o in flat} | {"vehicle"}  # turbulence: the model's flat keyword or the section
    params += [P(name, P.KEYWORD_ONLY, default=None) for name in _options.SETUP_SECTIONS if name not in names]
    params += [P(str(o.kw), P.KEYWORD_ONLY, default=o.default) for o in flat]
    params.append(P("member_scalars", P.VAR_KEYWORD))
    return inspect.Signature(params, return_annotation=Setup)


make_setup.__signature__ = _signature()  # type: ignore[attr-defined]


def _make_setup(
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
    running_loads: bool = True,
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
    """make_setup with every option as its flat keyword (defaults: the schema's)."""
    if isinstance(atmosphere_file, str) and atmosphere_file.strip().lower() == "none":
        atmosphere_file = None  # the campaign key's "none": the default US76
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
        running_loads=running_loads,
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
    """Run a Setup on a backend: the same inputs give the same outputs on both (parity 1e-9).

    Parameters
    ----------
    setup : Setup
        The validated input (:func:`make_setup`).
    backend : {"numpy", "taichi"}
        The numpy reference (``taichi_launch.reference.simulation``) or the Taichi kernel.
    arch : str
        The Taichi architecture ("cpu", "cuda", ...); ignored by numpy.
    progress : callable, optional
        Called with the simulated time [s] as the run advances (``campaign.RunProgress``).
    session : taichi_launch.kernels.backend.Session, optional
        Keeps the compiled kernel between calls (campaign chunks); ignored by numpy.

    Returns
    -------
    Results
        ``summary`` (one row per member), ``history`` (one row per member and sample),
        ``envelopes`` and ``raw``; every column with its unit and frame: docs/columns.md.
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
    """Build a Setup and run it: one trajectory or a few seeds in a few lines.

    Parameters
    ----------
    vehicle, wind
        As :func:`make_setup`'s.
    backend, arch, progress
        As :func:`run`'s.
    **kwargs
        :func:`make_setup`'s sections, flat keywords and member parameters.

    Returns
    -------
    Results
        As :func:`run`'s.
    """
    return run(make_setup(vehicle, wind, **kwargs), backend=backend, arch=arch, progress=progress)
