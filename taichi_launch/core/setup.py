"""A validated simulation setup: plain data shared by both backends.

The data flow is ``config -> Setup -> backend -> results`` (design.md). A :class:`Setup`
holds everything a backend needs: the vehicle (with its aero table), the wind profile, the
atmosphere table, the launch site, numerics, compile-time options and the per-member
parameters (:class:`Members`). Nothing in here knows which backend will run.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from taichi_launch import constants
from taichi_launch.reference import atmosphere, frames

#: Per-member dispersible scalars (all default to 1.0 except where noted), each an (N,) array.
#: k_sigma: turbulence intensity scale (ch. 6); k_n, k_e, k_d: mean-wind component scales (ch. 6);
#: thrust_scale, isp_scale: propulsion; cx_scale: axial coefficient scale; cn_scale: normal/side force
#: and moment coefficient scale (cy, cz, cl, cm, cn); body_mass_scale: structure body masses;
#: kp_scale, kd_scale: controller gains.
MEMBER_SCALARS = (
    "k_sigma",
    "k_n",
    "k_e",
    "k_d",
    "thrust_scale",
    "isp_scale",
    "cx_scale",
    "cn_scale",
    "body_mass_scale",
    "kp_scale",
    "kd_scale",
)

TURBULENCE_MODELS = ("off", "thesis", "milspec", "vonkarman")
#: Initial-state quantities a campaign may disperse per member (campaign keys; a vector's
#: component j as "<key>.j"): Euler angles [deg], body or inertial rates [deg/s], velocity [m/s].
INITIAL_DISPERSIBLE = (
    "initial.yaw_deg",
    "initial.elevation_deg",
    "initial.roll_deg",
    *(f"initial.rates_deg_s.{j}" for j in range(3)),
    *(f"initial.velocity_mps.{j}" for j in range(3)),
)
ALTITUDE_MODELS = ("spherical", "wgs84")
#: "rk4": the quaternion integrated with r, v, w in every RK4 stage (fourth order, default);
#: "improved" (eqs. 5.7-5.11) and "previous" (5.3-5.4): the thesis's updates after the RK4 step,
#: attitude held during the stages (first order in rotation), kept to reproduce the thesis.
ATTITUDE_SCHEMES = ("rk4", "improved", "previous")
GUIDANCE_MODES = ("pitch_program", "gravity_turn", "off")
#: Frames of the initial velocity, angular rate and position (see Setup).
VELOCITY_FRAMES = ("body", "ned", "ecef", "eci")
RATE_FRAMES = ("body", "inertial")
POSITION_FRAMES = ("site", "ecef", "eci")


@dataclass(frozen=True)
class Members:
    """Per-member parameters: ``seed`` (N,) uint64 turbulence seeds, the MEMBER_SCALARS and
    ``index`` (N,) int64, the members' global numbers (default 0..N-1; a chunk of a campaign
    keeps its members' numbers, so results need no renumbering)."""

    seed: np.ndarray
    k_sigma: np.ndarray
    k_n: np.ndarray
    k_e: np.ndarray
    k_d: np.ndarray
    thrust_scale: np.ndarray
    isp_scale: np.ndarray
    cx_scale: np.ndarray
    cn_scale: np.ndarray
    body_mass_scale: np.ndarray
    kp_scale: np.ndarray
    kd_scale: np.ndarray
    index: np.ndarray = None  # type: ignore[assignment]
    initial: dict = field(default_factory=dict)
    #: issue 15: {runtime constant name: (N,) values} (system.runtime_constants names such as
    #: "thr0.isp", "gnc.kp", "body1.m"; system.dispersible_constants lists those allowed)
    constants: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.index is None:
            object.__setattr__(self, "index", np.arange(self.seed.shape[0], dtype=np.int64))
        for name, v in self.initial.items():
            if name not in INITIAL_DISPERSIBLE or np.shape(v) != self.seed.shape:
                raise ValueError(
                    f"initial-state member values: {name!r} must be one of {INITIAL_DISPERSIBLE} "
                    f"with one value per member"
                )
        for name, v in self.constants.items():
            if not isinstance(name, str) or np.shape(v) != self.seed.shape or not np.all(np.isfinite(v)):
                raise ValueError(f"per-member constant {name!r}: one finite value per member expected")

    @property
    def n(self) -> int:
        return int(self.seed.shape[0])

    @property
    def k_wind(self) -> np.ndarray:
        """(N, 3) wind component scales [k_N, k_E, k_D]."""
        return np.stack([self.k_n, self.k_e, self.k_d], axis=1)

    def take(self, index) -> Members:
        """The members at ``index`` (an int array or slice), as a new Members."""
        fields = {
            f.name: np.atleast_1d(getattr(self, f.name)[index])
            for f in dataclasses.fields(self)
            if f.name not in ("initial", "constants")
        }
        return Members(
            **fields,
            initial={k: np.atleast_1d(v[index]) for k, v in self.initial.items()},
            constants={k: np.atleast_1d(v[index]) for k, v in self.constants.items()},
        )

    def to_dict(self) -> dict[str, np.ndarray]:
        """The member inputs: seed, MEMBER_SCALARS and the dispersed initial-state values (the
        index is the member number, not an input)."""
        skip = ("index", "initial", "constants")
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in skip}
        return out | dict(self.initial) | dict(self.constants)


def make_members(n: int | None = None, seed=None, initial=None, constants=None, **scalars) -> Members:
    """Build Members; unspecified scalars are 1.0, ``seed`` defaults to 0..N-1.

    n: member count (inferred from the longest given array when None).
    seed: int or (N,) integers in [0, 2^64). scalars: any of MEMBER_SCALARS, scalar or (N,).
    initial: {name: (N,)} per-member initial-state values, names of INITIAL_DISPERSIBLE (they
    replace the Setup's value of that quantity for each member).
    constants: {runtime constant name: scalar or (N,)} per-member values of runtime constants
    (issue 15; names of system.dispersible_constants, checked when the System is built).
    """
    unknown = set(scalars) - set(MEMBER_SCALARS)
    if unknown:
        raise ValueError(f"unknown member parameter(s) {sorted(unknown)}; expected {MEMBER_SCALARS}")
    lengths = [np.size(v) for v in scalars.values()] + ([np.size(seed)] if seed is not None else [])
    if n is None:
        n = max(lengths) if lengths else 1
    if n < 1:
        raise ValueError(f"member count must be >= 1, got {n}")
    if seed is None:
        seeds = np.arange(n, dtype=np.uint64)
    else:
        s = np.asarray(seed)
        if np.any(s < 0):
            raise ValueError("seeds must be non-negative integers")
        seeds = np.broadcast_to(s.astype(np.uint64), (n,)).copy()
    values = {}
    for name in MEMBER_SCALARS:
        v = np.broadcast_to(np.asarray(scalars.get(name, 1.0), dtype=np.float64), (n,)).copy()
        if not np.all(np.isfinite(v)):
            raise ValueError(f"member parameter {name} must be finite")
        values[name] = v
    if np.any(values["k_sigma"] < 0):
        raise ValueError("k_sigma must be >= 0")
    consts = {
        k: np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)).copy() for k, v in dict(constants or {}).items()
    }
    return Members(seed=seeds, **values, initial=dict(initial or {}), constants=consts)


@dataclass(frozen=True)
class Options:
    """Compile-time switches (``ti.static`` in the kernel; plain branches in numpy)."""

    turbulence: str = "milspec"
    altitude_model: str = "spherical"
    attitude_scheme: str = "rk4"
    atmosphere_interpolate: bool = True
    guidance: str = "pitch_program"
    aero: bool = True
    thrust: bool = True
    earth_rotation: bool = True
    stop_at_burnout: bool = True
    hold_down: bool = True
    running_loads: bool = True  # issue 28: the running loads where the vehicle file has [stations]

    def __post_init__(self):
        for name, allowed in (
            ("turbulence", TURBULENCE_MODELS),
            ("altitude_model", ALTITUDE_MODELS),
            ("attitude_scheme", ATTITUDE_SCHEMES),
            ("guidance", GUIDANCE_MODES),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"option {name}={getattr(self, name)!r}: expected one of {allowed}")


@dataclass(frozen=True)
class EarthModel:
    """Earth and gravity: rotation rate omega_e [rad/s] (0: a non-rotating Earth), radius [m]
    of the spherical altitude model and the J2 reference, mu [m^3/s^2], J2 [-] (0: point mass)."""

    omega_e: float = constants.OMEGA_E
    radius: float = constants.R_EQ
    mu: float = constants.MU_E
    j2: float = constants.J2

    def __post_init__(self):
        for name, lo in (("radius", 0.0), ("mu", 0.0)):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > lo):
                raise ValueError(f"earth.{name} must be a finite number > 0, got {v}")
        for name in ("omega_e", "j2"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"earth.{name} must be finite, got {getattr(self, name)}")


#: "No end" of the analysis window (a finite sentinel: runtime constants must be finite).
NO_END = 1e300


@dataclass(frozen=True)
class AnalysisWindow:
    """The analysis window of the §6.2 peaks and RMS (issue 10).

    It opens at the first step where every start condition holds - t >= start_time [s],
    q_dyn >= start_q_dyn [Pa], Mach >= start_mach, height above the ground >= start_height [m]
    and >= the site's tower height (tower clearance), and the airspeed gate - and closes for good
    at the first step where t > end_time [s], Mach > end_mach, altitude > end_altitude [m]
    (NO_END: never) or q_dyn < end_q_dyn [Pa] (0: never). A staged vehicle's steps within
    stage_settle [s] after each separation and each upper-stage ignition are not accumulated (the
    transients of the event). A peak at the window's first or last accumulated step is flagged
    ``<q>_on_edge`` in the summary.

    The defaults (start_q_dyn 20 kPa, end_q_dyn 10 kPa) bound the loads to aerodynamically
    established flight: the lift-off transient (angles of the wind over a low airspeed, decaying
    from 90 deg) and the flight above the sensible atmosphere or after an unguided apogee are
    left out (docs/campaigns.md, "The default window"). start_q_dyn = end_q_dyn = 0 is the
    thesis's whole flight (above the airspeed gate).
    """

    start_time: float = 0.0
    start_q_dyn: float = 20_000.0
    start_mach: float = 0.0
    start_height: float = 0.0
    end_time: float = NO_END
    end_mach: float = NO_END
    end_altitude: float = NO_END
    end_q_dyn: float = 10_000.0
    stage_settle: float = 2.0

    def __post_init__(self):
        if self.end_q_dyn > 0.0 and not self.end_q_dyn < self.start_q_dyn:
            raise ValueError(
                f"window end_q_dyn ({self.end_q_dyn:g} Pa) must be below start_q_dyn ({self.start_q_dyn:g} Pa), "
                "or 0 for no q_dyn end: the window would close at the step it opens"
            )


@dataclass(frozen=True)
class EnvelopeBins:
    """The binned envelopes of every member (issue 10): per member, the max and min (signed) of
    every §6.2 quantity over the analysis window's steps in uniform bins of time [0, time_max)
    [s] (None: the duration), altitude [altitude_min, altitude_max) [m] and Mach [0, mach_max).
    Steps outside an axis' range are counted (``env_out``), never folded into an edge bin.
    A None bin count or upper end takes the default of the run's flight kind
    (system.ENVELOPE_DEFAULTS, system.flight_kind): the grid is fixed before the run, the same for
    every chunk and both backends; the report shows it trimmed to the members' reach."""

    time_bins: int | None = None
    time_max: float | None = None
    altitude_bins: int | None = None
    altitude_min: float = 0.0
    altitude_max: float | None = None
    mach_bins: int | None = None
    mach_max: float | None = None

    def __post_init__(self):
        for name in ("time_bins", "altitude_bins", "mach_bins"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, np.integer)) and v >= 1):
                raise ValueError(f"envelope {name} must be an integer >= 1, got {v!r}")
        if self.time_max is not None and not (self.time_max > 0 and np.isfinite(self.time_max)):
            raise ValueError(f"envelope time_max must be > 0 s, got {self.time_max}")
        if not np.isfinite(self.altitude_min) or (
            self.altitude_max is not None
            and not (self.altitude_max > self.altitude_min and np.isfinite(self.altitude_max))
        ):
            raise ValueError(
                f"envelope altitude range must be increasing, got [{self.altitude_min}, {self.altitude_max}]"
            )
        if self.mach_max is not None and not (self.mach_max > 0 and np.isfinite(self.mach_max)):
            raise ValueError(f"envelope mach_max must be > 0, got {self.mach_max}")


@dataclass(frozen=True)
class Site:
    """Launch site and epoch. Angles in radians, height in metres (geodetic or spherical per model)."""

    lat: float
    lon: float
    h: float
    azimuth: float
    epoch: str = "2026-06-01T12:00:00Z"


@dataclass(frozen=True)
class TargetOrbit:
    """The target orbit of closed-loop guidance (issue 27, campaign ``[target]``): perigee and
    apogee altitudes [m] above the equatorial radius (earth.radius, as orbits are quoted) and
    the inclination [rad]; coast_apogee_bias [m]: added to the perigee radius where the solid stages
    aim the two-body apogee of the coast (mission analysis: what the two-body prediction of the
    apogee law leaves out, J2 over the coast above all)."""

    perigee_altitude: float
    apogee_altitude: float
    inclination: float
    coast_apogee_bias: float = 0.0

    def __post_init__(self):
        if not (np.isfinite(self.perigee_altitude) and self.perigee_altitude > 0.0):
            raise ValueError(f"target.perigee_altitude_m must be a finite number > 0, got {self.perigee_altitude}")
        if not (np.isfinite(self.apogee_altitude) and self.apogee_altitude >= self.perigee_altitude):
            raise ValueError(
                f"target.apogee_altitude_m must be >= target.perigee_altitude_m ({self.perigee_altitude}), "
                f"got {self.apogee_altitude}"
            )
        if not np.isfinite(self.coast_apogee_bias):
            raise ValueError(f"target.coast_apogee_bias_m must be a finite number, got {self.coast_apogee_bias}")
        if not (np.isfinite(self.inclination) and 0.0 <= self.inclination <= np.pi):
            raise ValueError(f"target.inclination_deg must be in [0, 180], got {np.degrees(self.inclination)}")


@dataclass(frozen=True)
class Setup:
    """Everything a backend needs for one batch of members.

    vehicle: taichi_launch.inputs.vehicle_toml.Vehicle; wind: WindProfile; atm: AtmosphereTable;
    dt [s]; n_steps: steps to run (duration = n_steps dt); decimation: history every k-th step;
    dt_schedule: the per-phase steps (issue 27 item 4; dicts of system.SCHEDULE_KEYS, each dt_s
    a whole number of dt; () a uniform step dt; n_steps then counts base steps of dt);
    v0 (3,) Earth-relative initial velocity [m/s] in ``v0_frame`` ("body" | "ned");
    elevation [rad] of body x above the horizontal at t = 0; gate_airspeed [m/s]: the §6.2
    peaks and RMS accumulate only over steps whose airspeed is at least this (aerodynamic angles
    are meaningless on the pad; 10 m/s is the turbulence cut-off of §5.2.6; 0 accumulates every
    step); ground_altitude [m]: ground contact below this altitude after lift-off (default: the
    pad, site.h); history_members: member indices whose decimated histories are recorded;
    wind_profiles: several WindProfiles to choose from per member (issue 15; member i flies
    profile ``members.constants["wind.profile"][i]``, 0 without it); () = the one ``wind``,
    which is otherwise ``wind_profiles[0]``. rail_length [m]: the launch rail's travel until the
    last rail button leaves it (issue 26; 0: no rail; per member: ``members.constants
    ["earth.rail_length"]``), along body x at t = 0 (reference.rail). earth_relative: the
    initial velocity v0 and rates w0 relative to the rotating Earth (True) or inertial (False);
    v0_earth_relative / w0_earth_relative: each one apart (None: earth_relative's), e.g. an
    Earth-relative velocity with inertial rates (the flight-test convention); read them through
    ``velocity_earth_relative`` and ``rates_earth_relative``.
    """

    vehicle: object
    wind: object
    atm: object
    site: Site
    options: Options
    members: Members
    dt: float = 1.0 / 60.0
    n_steps: int = 7200
    dt_schedule: tuple = ()
    decimation: int = 6
    v0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    v0_frame: str = "body"
    elevation: float = np.pi / 2
    gate_airspeed: float = 10.0
    ground_altitude: float | None = None
    tower_height: float = 0.0
    rail_length: float = 0.0
    history_members: np.ndarray = field(default_factory=lambda: np.arange(0))
    earth: EarthModel = field(default_factory=EarthModel)
    yaw: float | None = None
    roll: float = 0.0
    q0: np.ndarray | None = None
    w0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    w0_frame: str = "body"
    earth_relative: bool = True
    v0_earth_relative: bool | None = None
    w0_earth_relative: bool | None = None
    r0: np.ndarray | None = None
    r0_frame: str = "site"
    window: AnalysisWindow = field(default_factory=AnalysisWindow)
    envelopes: EnvelopeBins = field(default_factory=EnvelopeBins)
    wind_profiles: tuple = ()
    target: TargetOrbit | None = None

    def __post_init__(self):
        if self.wind_profiles:
            object.__setattr__(self, "wind_profiles", tuple(self.wind_profiles))
            object.__setattr__(self, "wind", self.wind_profiles[0])
        if not (self.dt > 0 and np.isfinite(self.dt)):
            raise ValueError(f"dt must be > 0, got {self.dt}")
        if self.n_steps < 1:
            raise ValueError(f"n_steps must be >= 1, got {self.n_steps}")
        if self.decimation < 1:
            raise ValueError(f"decimation must be >= 1, got {self.decimation}")
        for name, allowed in (("v0_frame", VELOCITY_FRAMES), ("w0_frame", RATE_FRAMES), ("r0_frame", POSITION_FRAMES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if (self.r0 is None) != (self.r0_frame == "site"):
            raise ValueError(
                "give a Cartesian position r0 together with r0_frame 'ecef' or 'eci', or neither (the launch site)"
            )
        if self.q0 is not None:
            q0 = np.asarray(self.q0, dtype=np.float64)
            if (
                q0.shape[-1:] != (4,)
                or not np.all(np.isfinite(q0))
                or np.any(np.abs(np.linalg.norm(q0, axis=-1) - 1.0) > 1e-9)
            ):
                raise ValueError(f"q0 must be unit quaternion(s) [w, x, y, z] (|q| = 1 within 1e-9), got {self.q0}")
        if not (np.isfinite(self.rail_length) and self.rail_length >= 0.0):
            raise ValueError(f"rail_length must be a finite number >= 0 m, got {self.rail_length}")
        hm = np.asarray(self.history_members, dtype=np.int64)
        if hm.size and (hm.min() < 0 or hm.max() >= self.members.n):
            raise ValueError("history_members must index existing members")
        object.__setattr__(self, "history_members", hm)

    @property
    def n(self) -> int:
        return self.members.n

    @property
    def velocity_earth_relative(self) -> bool:
        """Whether v0 is relative to the rotating Earth (v0_earth_relative, else earth_relative)."""
        return bool(self.earth_relative if self.v0_earth_relative is None else self.v0_earth_relative)

    @property
    def rates_earth_relative(self) -> bool:
        """Whether w0 is relative to the rotating Earth (w0_earth_relative, else earth_relative)."""
        return bool(self.earth_relative if self.w0_earth_relative is None else self.w0_earth_relative)

    @property
    def jd(self) -> tuple[float, float]:
        return frames.julian_date(self.site.epoch)

    @property
    def omega_e(self) -> float:
        """Earth rotation rate in use [rad/s] (0 when options.earth_rotation is off)."""
        return self.earth.omega_e if self.options.earth_rotation else 0.0

    def with_members(self, members: Members, history_members=None) -> Setup:
        """The same setup for other members (a chunk of a campaign)."""
        hm = np.arange(0) if history_members is None else history_members
        return dataclasses.replace(self, members=members, history_members=hm)


def default_atmosphere():
    """The US76 table (cached): 1 m to 100 km, 10 m to 1,000 km (atmosphere.build_table)."""
    return atmosphere.build_table()


def differences(a, b, where: str = "setup") -> list[str]:
    """Where two records differ: the dotted paths of the fields (of nested dataclasses, dicts,
    tuples and arrays, compared exactly: same shape, same values, NaN equal to NaN) whose
    values are not equal; [] when ``a`` and ``b`` are the same Setup (or any record).

    Used to check that the same option given as a campaign-file key, a ``--set`` key and an
    API section gives the same Setup (a Setup holds arrays, which ``==`` does not compare)."""
    if a is b:
        return []
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        if type(a) is not type(b):
            return [f"{where}: {type(a).__name__} vs {type(b).__name__}"]
        out = []
        for f in dataclasses.fields(a):
            out += differences(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
        return out
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{where}: keys {sorted(map(str, set(a) ^ set(b)))}"]
        return [d for k in a for d in differences(a[k], b[k], f"{where}[{k!r}]")]
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        if len(a) != len(b):
            return [f"{where}: {len(a)} vs {len(b)} items"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{where}[{i}]")]
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        x, y = np.asarray(a), np.asarray(b)
        same = x.shape == y.shape and (np.array_equal(x, y, equal_nan=x.dtype.kind in "fc" and y.dtype.kind in "fc"))
        return [] if same else [f"{where}: {x!r} vs {y!r}"]
    if isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b):
        return []
    return [] if a == b else [f"{where}: {a!r} vs {b!r}"]
