"""Loader of vehicle description files (TOML; thesis §4.4–4.5 and §5.3.3 reference quantities).

The format is documented key by key in ``docs/formats.md``. Summary: ``[vehicle]`` (name,
reference length and radius, aero moment reference point, aero table path), ``[[body]]``
rigid structure bodies, ``[[tank]]`` propellant tanks (axis along body x; propellant model ``thesis`` solid
cylinder, ``liquid`` draining column or ``grain`` port-burning grain),
``[[thruster]]`` thrusters fed by a tank (constant thrust or a thrust-time curve),
``[tvc]`` gimbal limits, ``[guidance]`` attitude command, ``[control]`` PD gains;
``[[stage]]`` the stages and their separation events (issue 14: each body, tank and thruster
names its ``stage``, default 1; a body may carry a ``jettison`` event).
Body frame: x along the longitudinal axis towards the nose, origin at the base plane.

The file is read with the standard library's ``tomllib`` (no code runs). Every key is
checked: a missing, unknown, mistyped or out-of-range key raises
:class:`taichi_launch.errors.InputError` naming the file and the key path (array entries
are counted from 0, e.g. ``thruster[1].isp_s``); a TOML syntax error names its line.
Files give degrees; the dataclasses hold SI units and radians.
"""

from __future__ import annotations

import logging
import math
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_launch.errors import InputError
from taichi_launch.inputs.aero_csv import (
    CONVENTIONS,
    AeroTable,
    NdTable,
    empty_aero_table,
    load_aero_csv,
    load_aero_nd_csv,
)
from taichi_launch.inputs.stations import AeroPart, Stations, load_stations
from taichi_launch.reference.staging import EVENT_KINDS, EVENT_VALUE_KEYS, late_time_separation

__all__ = [
    "GUIDANCE_MODES",
    "TANK_MODELS",
    "EVENT_KINDS",
    "Event",
    "Stage",
    "Body",
    "Tank",
    "Thruster",
    "Tvc",
    "Guidance",
    "Control",
    "AeroContribution",
    "AeroPart",
    "Stations",
    "Vehicle",
    "load_vehicle",
]

GUIDANCE_MODES = ("pitch_program", "gravity_turn", "off")
#: The propellant models of ``[[tank]]`` ``model`` (reference.mass.TANK_MODELS); the file may
#: also write "solid_cylinder" for "thesis".
TANK_MODELS = ("thesis", "liquid", "grain")
_TANK_ALIASES = {"solid_cylinder": "thesis"}
#: The TVC actuator models (issue 28): the ideal gimbal (the command) or a second-order actuator.
ACTUATOR_MODELS = ("ideal", "second_order")
#: The angle the load relief feeds back (issue 28, reference.guidance.load_relief): the whole
#: angle of attack (body x to the air-relative velocity) or the wind's part of it (the
#: Earth-relative velocity to the air-relative one).
LOAD_RELIEF_ANGLES = ("total", "wind")
_SECTIONS = ("vehicle", "aero", "body", "tank", "thruster", "tvc", "guidance", "control", "stage", "stations")
#: The kinds of separation / jettison events (``at``) and the key of each one's value
#: (reference.staging's, in the order of the kernel's codes); a jettison cannot be at "burnout".
_EVENT_KEYS = dict(zip(EVENT_KINDS, EVENT_VALUE_KEYS))
_REQUIRED = object()
log = logging.getLogger("taichi_launch.inputs")


def _frozen(a) -> np.ndarray:
    """A read-only float64 copy (shared tables: nobody edits them in place)."""
    out = np.array(a, dtype=np.float64)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class Event:
    """A separation or jettison event (issue 14): at in EVENT_KINDS; value its threshold, the
    time [s] ("time"), altitude [m] ("altitude_above") or dynamic pressure [Pa]
    ("q_dyn_below"); 0.0 for "burnout"."""

    at: str
    value: float = 0.0


@dataclass(frozen=True)
class Stage:
    """Stage k (1-based, the k-th ``[[stage]]``): its separation event (None for the last
    stage, which never separates) and the coast ignition_delay_s [s] between the previous
    stage's separation and this stage's ignition (0 for stage 1, which ignites at t = 0).

    Its own aerodynamic configuration (stages 2..S; the one that flies while it is the
    current stage), each item None where the stage inherits the previous stage's: the sparse
    aero table (aero_path, aero), l_ref_m [m], radius_ref_m [m] (A_ref = pi R^2) and the
    moment reference point mrp_B (3,) [m]. Stage 1 flies the [vehicle] configuration."""

    name: str
    separation: Event | None
    ignition_delay_s: float
    track_after_separation: bool = False
    drag_area_m2: float = 0.0
    aero_path: str | None = None
    aero: AeroTable | None = None
    l_ref_m: float | None = None
    radius_ref_m: float | None = None
    mrp_B: np.ndarray | None = None

    @property
    def own_aero(self) -> bool:
        """Whether the stage gives any key of its own aerodynamic configuration."""
        return any(x is not None for x in (self.aero_path, self.l_ref_m, self.radius_ref_m, self.mrp_B))


@dataclass(frozen=True)
class Body:
    """A rigid structure body (eq. 4.10-4.12): mass_kg [kg]; com_B (3,) [m] its centre of
    mass in body axes (p_i of eq. 4.10); inertia_B (3, 3) [kg m^2] about its own centre;
    stage (1-based): it leaves the vehicle at that stage's separation; jettison: an Event
    that drops it earlier (a fairing), or None."""

    name: str
    mass_kg: float
    com_B: np.ndarray
    inertia_B: np.ndarray
    stage: int = 1
    jettison: Event | None = None


@dataclass(frozen=True)
class Tank:
    """A propellant tank, a cylinder with its axis along body x (eq. 4.14-4.15): mass0_kg [kg]
    propellant at lift-off; radius_m, length_m [m]; center_B (3,) [m] the tank's centre.

    model (TANK_MODELS): "thesis", a uniform solid cylinder filling the tank whose mass depletes
    (centre and size fixed); "liquid", a liquid column at the aft end of the tank; "grain", a
    grain of outer radius radius_m burning outward from a central port. density_kg_m3
    [kg m^-3]: the propellant's (liquid: given; grain: given, or from the port radius at
    lift-off); for "thesis" the mean density mass0 / (pi R^2 L). roll_inertia: whether a
    liquid's own I_xx is counted (it turns with the tank in roll); always True otherwise."""

    name: str
    mass0_kg: float
    radius_m: float
    length_m: float
    center_B: np.ndarray
    model: str = "thesis"
    density_kg_m3: float | None = None
    roll_inertia: bool = True
    stage: int = 1

    @property
    def density(self) -> float:
        """The density [kg m^-3] the propellant model uses (docstring above)."""
        if self.density_kg_m3 is not None:
            return self.density_kg_m3
        return self.mass0_kg / (math.pi * self.radius_m**2 * self.length_m)

    @property
    def port_radius0_m(self) -> float:
        """A grain's port radius at lift-off [m], r0 = sqrt(R^2 - m0 / (rho pi L)); 0 otherwise."""
        if self.model != "grain":
            return 0.0
        return math.sqrt(max(self.radius_m**2 - self.mass0_kg / (self.density * math.pi * self.length_m), 0.0))


@dataclass(frozen=True)
class Thruster:
    """A thruster (eq. 4.16-4.17) along body +x at zero gimbal, fed by tanks[tank_index].

    position_B (3,) [m] gimbal / application point; isp_s [s]; thrust-time table
    curve_t_s (K,) [s] (strictly increasing, first 0) and curve_thrust_n (K,) [N], linear:
    K = 1 is a constant thrust (burns until the tank is empty); for K >= 2 the thrust is 0
    after the last time. stage: its stage (1-based; that of its tank); the curve's time is
    counted from the stage's ignition."""

    name: str
    tank_index: int
    position_B: np.ndarray
    isp_s: float
    curve_t_s: np.ndarray
    curve_thrust_n: np.ndarray
    stage: int = 1


@dataclass(frozen=True)
class Tvc:
    """Gimbal limits: max_angle_rad [rad] about each gimbal axis, max_rate_rad_s [rad/s] (the
    command's limits). Issue 28: the actuator between command and gimbal, ``actuator`` in
    ACTUATOR_MODELS ("ideal": the gimbal is the command, as before; "second_order": natural
    frequency actuator_wn_rad_s [rad/s], damping actuator_zeta [-], position and rate limits
    actuator_max_angle_rad [rad], actuator_max_rate_rad_s [rad/s], by default the command's;
    reference.actuator)."""

    max_angle_rad: float
    max_rate_rad_s: float
    actuator: str = "ideal"
    actuator_wn_rad_s: float = 0.0
    actuator_zeta: float = 0.0
    actuator_max_angle_rad: float = 0.0
    actuator_max_rate_rad_s: float = 0.0


@dataclass(frozen=True)
class Guidance:
    """Attitude command: mode in GUIDANCE_MODES; pitch program pitch_t_s (P,) [s],
    pitch_rad (P,) [rad] elevation of body x above the local horizontal in the launch plane
    (linear, held after the last point); gravity_turn_start_s [s] or None. Issue 27:
    closed_loop_stage, the first stage flown closed loop to the campaign's target orbit (its
    ignition on; 0: none; reference.guidance), freeze_time_s [s] (the last stage's insertion law)
    and apogee_freeze_time_s [s] (the solid stages' apogee law), the burn time left below which
    the closed-loop solution is held."""

    mode: str
    pitch_t_s: np.ndarray
    pitch_rad: np.ndarray
    gravity_turn_start_s: float | None
    closed_loop_stage: int = 0
    freeze_time_s: float = 30.0
    apogee_freeze_time_s: float = 8.0


@dataclass(frozen=True)
class Control:
    """PD gains: kp [rad of gimbal per rad of attitude error], kd [rad per rad/s of rate];
    period_s [s]: the controller's sample period (issue 27: guidance and TVC sampled every
    period_s, the command held between samples), None: once per time step. Issue 28:
    load_relief_k_alpha [rad of gimbal per rad of air-relative angle] the load-relief gain
    (reference.guidance.load_relief), None: no load relief; load_relief_q_pa [Pa] the dynamic
    pressure from which its gain is full, load_relief_q_on_pa [Pa] < it the one below which it
    is 0 (the gain ramps in linearly with q_dyn between them);
    load_relief_angle in LOAD_RELIEF_ANGLES, the angle fed back."""

    kp: float
    kd: float
    period_s: float | None = None
    load_relief_k_alpha: float | None = None
    load_relief_q_pa: float = 20000.0
    load_relief_q_on_pa: float = 0.0
    load_relief_angle: str = "total"


@dataclass(frozen=True)
class AeroContribution:
    """One additive aerodynamic contribution ``[[aero]]`` (issue 13): an N-dimensional table
    in its coefficient convention (table.convention) with its own reference area a_ref_m2
    [m^2], length l_ref_m [m] and moment reference point mrp_B (3,) [m]; local_flow: its
    coefficients are looked up at the airflow of its reference point (a fin: the body rates
    then give its damping); scale [-] on every coefficient, coefficient_scale {coef: [-]},
    mach_bands (B-1,) increasing Mach edges and band_scale {coef: (B,) factors}. All scale
    factors are runtime constants ``aero.<name>.*`` (reference.aero.build_model). stages
    (issue 14): the 1-based stages during which it acts, () for every stage (compile-time)."""

    name: str
    table: NdTable
    a_ref_m2: float
    l_ref_m: float
    mrp_B: np.ndarray
    local_flow: bool
    scale: float
    coefficient_scale: dict
    mach_bands: tuple
    band_scale: dict
    stages: tuple[int, ...] = ()


@dataclass(frozen=True)
class Vehicle:
    """A loaded vehicle: reference quantities (l_ref_m, radius_ref_m, a_ref_m2 = pi R^2,
    eq. 5.55), the aero moment reference point mrp_B (3,) [m], the aero table (the thesis's
    sparse format; all undefined, and aero_path None, when the vehicle gives none), the additive
    N-dimensional contributions (issue 13), and the bodies, tanks, thrusters, TVC limits,
    guidance and control gains."""

    name: str
    path: str
    l_ref_m: float
    radius_ref_m: float
    a_ref_m2: float
    mrp_B: np.ndarray
    aero_path: str | None
    aero: AeroTable
    bodies: tuple[Body, ...]
    tanks: tuple[Tank, ...]
    thrusters: tuple[Thruster, ...]
    tvc: Tvc
    guidance: Guidance
    control: Control
    aero_contributions: tuple[AeroContribution, ...] = ()
    stages: tuple[Stage, ...] = (Stage(name="stage1", separation=None, ignition_delay_s=0.0),)
    stations: Stations | None = None  # issue 28: the station model of the running loads

    @property
    def n_stages(self) -> int:
        """S, the number of stages (1: a vehicle without ``[[stage]]``)."""
        return len(self.stages)

    @property
    def aero_files(self) -> tuple[str, ...]:
        """Every aero data file the vehicle read: the sparse table (if any), then each
        contribution's N-dimensional table (what a campaign fingerprint must hash)."""
        head = () if self.aero_path is None else (self.aero_path,)
        staged = tuple(s.aero_path for s in self.stages if s.aero_path is not None)  # issue 14
        return head + tuple(c.table.path for c in self.aero_contributions) + staged

    @property
    def has_aero(self) -> bool:
        """Whether the vehicle carries aerodynamic data: a sparse table (its own or a stage's)
        or N-dimensional contributions (a vehicle without any can only fly with aero off)."""
        return bool(self.aero_path or self.aero_contributions or any(s.aero_path for s in self.stages))

    @property
    def propellant_left_kg(self) -> dict[str, float]:
        """{tank name: propellant left [kg] when the thrust curves of its thrusters end}: the
        tank's mass0_kg minus the sum of each feeding thruster's curve impulse / (g0 Isp) (the
        integral of the linear curve, eq. 4.17), floored at 0, for every tank whose thrusters
        all have a thrust-time curve (a constant thrust burns its tank empty: not listed)."""
        from taichi_launch.constants import G0

        out = {}
        for i, tank in enumerate(self.tanks):
            feed = [k for k in self.thrusters if k.tank_index == i]
            if not feed or any(k.curve_t_s.size < 2 for k in feed):
                continue
            burned = math.fsum(
                float(np.sum(0.5 * (k.curve_thrust_n[1:] + k.curve_thrust_n[:-1]) * np.diff(k.curve_t_s)))
                / (G0 * k.isp_s)
                for k in feed
            )
            out[tank.name] = max(tank.mass0_kg - burned, 0.0)
        return out

    @property
    def liftoff_mass_kg(self) -> float:
        """Total mass at t = 0 [kg]: structure bodies plus full tanks (eq. 4.11)."""
        return math.fsum(b.mass_kg for b in self.bodies) + math.fsum(t.mass0_kg for t in self.tanks)


class _Table:
    """One TOML table being read: its key path, the file, and the keys read so far."""

    def __init__(self, data, key: str, file: Path, what: str = "a table"):
        if not isinstance(data, dict):
            raise InputError(what, file=file, column=key, found=_show(data))
        self.data, self.key, self.file = data, key, file
        self.seen: set[str] = set()

    def path(self, name: str) -> str:
        return f"{self.key}.{name}" if self.key else name

    def error(self, name: str, expected: str, found=None) -> InputError:
        return InputError(expected, file=self.file, column=self.path(name), found=found)

    def raw(self, name: str, expected: str, default=_REQUIRED):
        self.seen.add(name)
        if name in self.data:
            return self.data[name]
        if default is _REQUIRED:
            raise self.error(name, f"{expected} (required key)", found="missing")
        return default

    def number(self, name: str, unit: str, default=_REQUIRED, low=None, strict=True, high=None) -> float:
        """A finite number within (low, high) (``strict``) or [low, high]; ints accepted."""
        lo = "" if low is None else (f" > {low}" if strict else f" >= {low}")
        hi = "" if high is None else f"{' and' if lo else ''} < {high}"
        expected = f"a number{lo}{hi}{' [' + unit + ']' if unit else ''}"
        value = self.raw(name, expected, default)
        x = _as_number(value)
        if x is None and isinstance(value, (int, float)) and not isinstance(value, bool):
            expected += f" (finite, of magnitude <= {VALUE_MAX:g})"
        bad = x is None or (low is not None and (x <= low if strict else x < low)) or (high is not None and x >= high)
        if bad:
            raise self.error(name, expected, found=_show(value))
        assert x is not None
        return x

    def string(self, name: str, expected: str, default=_REQUIRED, choices=None) -> str:
        value = self.raw(name, expected, default)
        if not isinstance(value, str) or not value.strip() or (choices and value not in choices):
            raise self.error(name, expected, found=_show(value))
        return value

    def vector(self, name: str, unit: str, default=_REQUIRED) -> np.ndarray:
        expected = f"a list of 3 finite numbers [x, y, z] [{unit}], body axes"
        value = self.raw(name, expected, default)
        x = _number_list(value, 3)
        if x is None:
            raise self.error(name, expected, found=_show(value))
        return _frozen(x)

    def table_rows(self, name: str, expected: str, min_rows: int, default=_REQUIRED):
        """A list of [t, y] pairs -> (t (K,), y (K,)); t strictly increasing from 0."""
        value = self.raw(name, expected, default)
        if not isinstance(value, list) or len(value) < min_rows:
            raise self.error(name, expected, found=_show(value))
        rows = []
        for i, row in enumerate(value):
            pair = _number_list(row, 2)
            if pair is None:
                raise self.error(f"{name}[{i}]", f"a pair of finite numbers ({expected})", found=_show(row))
            rows.append(pair)
        t = np.array([r[0] for r in rows])
        if t[0] != 0.0:
            raise self.error(f"{name}[0]", "a first time of 0 s", found=_show(value[0]))
        for i in range(1, len(t)):
            if not t[i] > t[i - 1]:
                raise self.error(
                    f"{name}[{i}]",
                    f"a time strictly greater than the previous row's ({float(t[i - 1])!r} s)",
                    found=_show(value[i]),
                )
        return t, np.array([r[1] for r in rows])

    def tables(self, name: str) -> list[_Table]:
        """The entries of an array of tables ``[[name]]`` (none: an empty list)."""
        value = self.raw(name, f"an array of tables [[{name}]]", [])
        if not isinstance(value, list):
            raise self.error(
                name, f"an array of tables [[{name}]] (write [[{name}]], not [{name}])", found=_show(value)
            )
        return [_Table(v, f"{self.path(name)}[{i}]", self.file, f"a table [[{name}]]") for i, v in enumerate(value)]

    def table(self, name: str) -> _Table | None:
        value = self.raw(name, f"a table [{name}]", None)
        if value is None:
            return None
        return _Table(value, self.path(name), self.file, f"a table [{name}] (write [{name}], not [[{name}]])")

    def close(self) -> None:
        """Reject the keys nobody read (unknown keys)."""
        unknown = [k for k in self.data if k not in self.seen]
        if unknown:
            raise self.error(unknown[0], f"one of the keys {sorted(self.seen)}", found="unknown key")


#: The largest magnitude of a number in a vehicle file (masses, inertias, thrusts, lengths are all
#: far below it): a larger one overflows float64 in the masses and inertias computed from it.
VALUE_MAX = 1e15


def _as_number(value) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        x = float(value)
    except OverflowError:
        return None
    return x if math.isfinite(x) and abs(x) <= VALUE_MAX else None


def _number_list(value, n: int) -> list[float] | None:
    if not isinstance(value, list) or len(value) != n:
        return None
    out = [_as_number(v) for v in value]
    return None if any(v is None for v in out) else [float(v) for v in out if v is not None]


def _show(value):
    """How a found value is quoted in a message: a number as is, else its text and type."""
    if _as_number(value) is not None:
        return value
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


def load_vehicle(path: str | Path) -> Vehicle:
    """Host-only. Read, validate and convert a vehicle TOML file (format: docs/formats.md).

    path: the TOML file; the aero table path inside it is relative to the file's folder.
    Returns a :class:`Vehicle` (SI units, radians, read-only float64 arrays) with the aero
    table loaded by :func:`taichi_launch.inputs.aero_csv.load_aero_csv`.
    Raises InputError naming the file and the key path for a missing file, a TOML syntax
    error (with its line), a missing or unknown key, a wrong type, a mass, length, radius,
    Isp or limit that must be > 0 and is not, a vector that is not 3 finite numbers, an
    inertia that is not a physical inertia tensor, an unknown tank name, a thrust or pitch
    table whose times do not start at 0 and strictly increase, a key that the chosen
    guidance mode does not use, a missing aero table file, and for a tank an unknown propellant
    ``model``, a key its model does not use, a liquid without ``density_kg_m3``, a grain without
    exactly one of ``density_kg_m3`` and ``port_radius_m``, a port radius >= the grain's outer
    radius, or propellant that does not fit in its tank (m0 > rho pi R^2 L).
    """
    from taichi_launch import resources

    file = resources.shipped_path(path) or Path(path)  # also shipped:vehicles/<file>
    top = _Table(_parse(file), "", file)
    for key in top.data:
        if key not in _SECTIONS:
            raise top.error(key, f"one of the sections {list(_SECTIONS)}", found="unknown key")
    v = top.table("vehicle")
    if v is None:
        raise top.error("vehicle", "a table [vehicle] (required section)", found="missing")
    name = v.string("name", "a non-empty name", default=file.stem)
    l_ref = v.number("reference_length_m", "m", low=0.0)
    radius = v.number("reference_radius_m", "m", low=0.0)
    mrp = v.vector("moment_reference_point_m", "m")
    has_nd = "aero" in top.data
    # optional: a vehicle flown with aero off needs no table (api.make_setup asks for one with aero on)
    aero_path = _aero_path(v, file) if "aero_table" in v.data else None
    v.close()
    n_stages = max(len(top.tables("stage")), 1)  # checked in full by _stages
    contributions = _aero_contributions(top, file, l_ref, math.pi * radius * radius, mrp, n_stages)
    bodies = tuple(_body(t, i) for i, t in enumerate(top.tables("body")))
    tanks = tuple(_tank(t, i) for i, t in enumerate(top.tables("tank")))
    thrusters = tuple(_thruster(t, i, tanks) for i, t in enumerate(top.tables("thruster")))
    if not bodies and not tanks:
        raise top.error("body", "at least one [[body]] or [[tank]] (the vehicle needs a mass)", found="none")
    # tanks and thrusters are optional: a vehicle without them is an unpowered body
    for kind, items in (("body", bodies), ("tank", tanks), ("thruster", thrusters)):
        _unique_names(top, kind, items)
    stages = _stages(top, bodies, tanks, thrusters, has_nd)
    _unique_names(top, "stage", stages)  # a stage's name is its campaign path (vehicle.stages.<name>.*)
    guidance = _guidance(top.table("guidance"), top)
    active = guidance.mode != "off"
    tvc = _tvc(top.table("tvc"), top, active)
    control = _control(top.table("control"), top, active)
    aero = load_aero_csv(aero_path) if aero_path is not None else empty_aero_table()
    stations = None
    if "stations" in top.data:  # issue 28 (inputs/stations.py: the model and its checks)
        stations = load_stations(top.table("stations"), bodies, tanks, thrusters, stages, aero, l_ref, mrp)
    vehicle = Vehicle(
        name=name,
        path=str(file),
        l_ref_m=l_ref,
        radius_ref_m=radius,
        a_ref_m2=math.pi * radius * radius,
        mrp_B=mrp,
        aero_path=None if aero_path is None else str(aero_path),
        aero=aero,
        aero_contributions=contributions,
        bodies=bodies,
        tanks=tanks,
        thrusters=thrusters,
        tvc=tvc,
        guidance=guidance,
        control=control,
        stages=stages,
        stations=stations,
    )
    log.debug(
        "vehicle %s (%s): %d stage(s), %d bodies, %d tanks, %d thrusters, lift-off mass %.1f kg, aero %s",
        name, file, len(stages), len(bodies), len(tanks), len(thrusters), vehicle.liftoff_mass_kg,
        aero_path or ("N-dimensional contributions" if contributions else "none"),
    )  # fmt: skip
    for tank, left in vehicle.propellant_left_kg.items():
        if left > max(1e-6 * vehicle.tanks[[k.name for k in tanks].index(tank)].mass0_kg, 1e-3):
            i = [k.name for k in tanks].index(tank)
            log.warning(
                "%s: tank %r keeps %.1f kg of its %.1f kg of propellant when its thrust curves end "
                "(curve impulse / (g0 Isp) burns %.1f kg): the rest is carried to the end of the flight",
                file,
                tank,
                left,
                tanks[i].mass0_kg,
                tanks[i].mass0_kg - left,
            )
    return vehicle


def _parse(file: Path) -> dict:
    from taichi_launch.inputs import files

    why = files.file_problem(file)
    if why is not None:
        raise InputError("an existing vehicle TOML file", file=file, found=why)
    try:
        text = file.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError("UTF-8 text", file=file, found=str(err)) from None
    except OSError as err:
        raise InputError("a readable vehicle TOML file", file=file, found=err.strerror or str(err)) from None
    files._scan(text, file)  # nesting depth and digit counts, before tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        m = re.search(r"line (\d+)", str(err))
        raise InputError("valid TOML syntax", file=file, row=int(m.group(1)) if m else None, found=str(err)) from None


_NAME = re.compile(r"[a-z][a-z0-9_]*\Z")


def _aero_contributions(
    top: _Table, file: Path, l_ref: float, a_ref: float, mrp, n_stages: int = 1
) -> tuple[AeroContribution, ...]:
    """The ``[[aero]]`` contributions (docs/formats.md, "Aerodynamic contributions"); n_stages:
    S, the number of [[stage]] entries (1 without them), the range of ``stages``."""
    out: list[AeroContribution] = []
    for t in top.tables("aero"):
        name = t.string("name", "a name of lower-case letters, digits and '_' (a runtime-constant path)")
        if not _NAME.match(name):
            raise t.error("name", "a name of lower-case letters, digits and '_', starting with a letter", found=name)
        if name in [c.name for c in out]:
            raise t.error("name", f"a name not used by another [[aero]] ({name!r} is)", found=name)
        axes = t.string("axes", f"one of {sorted(CONVENTIONS)}", default="body", choices=tuple(CONVENTIONS))
        rel = t.string("table", "the path of an N-dimensional aero table CSV, relative to this file")
        p = Path(rel)
        p = Path(os.path.normpath(p if p.is_absolute() else file.parent / p))
        if not p.is_file():
            raise t.error("table", "an existing aero table CSV file (path relative to the vehicle file)", found=str(p))
        table = load_aero_nd_csv(p, axes)
        if "reference_radius_m" in t.data and "reference_area_m2" in t.data:
            raise t.error("reference_area_m2", "one of 'reference_radius_m' and 'reference_area_m2'", found="both")
        area = a_ref
        if "reference_radius_m" in t.data:
            area = math.pi * t.number("reference_radius_m", "m", low=0.0) ** 2
        elif "reference_area_m2" in t.data:
            area = t.number("reference_area_m2", "m^2", low=0.0)
        length = t.number("reference_length_m", "m", default=l_ref, low=0.0)
        point = t.vector("moment_reference_point_m", "m", default=list(mrp))
        local = t.raw("local_flow", "true or false", False)
        if not isinstance(local, bool):
            raise t.error("local_flow", "true or false", found=_show(local))
        scale = t.number("scale", "-", default=1.0, low=0.0, strict=False)
        coef_scale = _scale_table(t, "coefficient_scale", table.coefficients, None)
        edges = t.raw("mach_bands", "a list of strictly increasing Mach numbers > 0 (band edges)", [])
        ok = isinstance(edges, list) and all(_as_number(e) is not None for e in edges)
        if ok:
            e = [float(x) for x in edges]
            ok = all(x > 0 for x in e) and all(b > a for a, b in zip(e, e[1:]))
        if not ok:
            raise t.error(
                "mach_bands", "a list of strictly increasing Mach numbers > 0 (band edges)", found=_show(edges)
            )
        bands = tuple(float(x) for x in edges)
        band_scale = _scale_table(t, "band_scale", table.coefficients, len(bands) + 1)
        if band_scale and not bands:
            raise t.error("band_scale", "'mach_bands' (band edges) with 'band_scale'", found="no mach_bands")
        stages = _contribution_stages(t, n_stages)
        t.close()
        out.append(
            AeroContribution(
                name=name,
                table=table,
                a_ref_m2=area,
                l_ref_m=length,
                mrp_B=point,
                local_flow=local,
                scale=scale,
                coefficient_scale=coef_scale,
                mach_bands=bands,
                band_scale=band_scale,
                stages=stages,
            )
        )
    return tuple(out)


def _contribution_stages(t: _Table, n_stages: int) -> tuple[int, ...]:
    """An [[aero]] contribution's ``stages`` (issue 14): a non-empty list of distinct stage
    numbers 1..S; () where the key is absent (every stage)."""
    expected = f"a non-empty list of distinct stage numbers 1..{n_stages} (integers; the k-th [[stage]])"
    value = t.raw("stages", expected, None)
    if value is None:
        return ()
    ok = isinstance(value, list) and len(value) > 0
    ok = ok and all(isinstance(k, int) and not isinstance(k, bool) and 1 <= k <= n_stages for k in value)
    if not ok or len(set(value)) != len(value):
        raise t.error("stages", expected, found=_show(value))
    return tuple(sorted(int(k) for k in value))


def _scale_table(t: _Table, key: str, coefficients, n_bands) -> dict:
    """{coef: factor} (n_bands None) or {coef: (n_bands,) factors}, factors >= 0, coefficient
    names those of the contribution's table."""
    value = t.raw(key, "an inline table {coefficient = factor}", {})
    if not isinstance(value, dict):
        raise t.error(key, "an inline table {coefficient = factor}", found=_show(value))
    out: dict[str, float | tuple[float, ...]] = {}
    for name, f in value.items():
        if name not in coefficients:
            raise t.error(
                f"{key}.{name}", f"a coefficient of the contribution's table, one of {list(coefficients)}", found=name
            )
        if n_bands is None:
            x = _as_number(f)
            if x is None or x < 0:
                raise t.error(f"{key}.{name}", "a number >= 0 [-]", found=_show(f))
            out[name] = x
        else:
            xs = _number_list(f, n_bands)
            if xs is None or any(x < 0 for x in xs):
                raise t.error(
                    f"{key}.{name}", f"a list of {n_bands} numbers >= 0, one per Mach band [-]", found=_show(f)
                )
            out[name] = tuple(xs)
    return out


def _aero_path(v: _Table, file: Path) -> Path:
    """The ``aero_table`` of [vehicle] or a [[stage]]: an existing file, relative to the vehicle file."""
    rel = v.string("aero_table", "the path of the aero table CSV, relative to this file")
    from taichi_launch import resources

    shipped = resources.shipped_path(rel)  # shipped:aero/<file>
    p = Path(rel) if shipped is None else shipped
    p = Path(os.path.normpath(p if p.is_absolute() else file.parent / p))
    from taichi_launch.inputs import files

    why = files.file_problem(p)
    if why is not None:
        raise v.error(
            "aero_table",
            f"an existing aero table CSV file (path relative to the vehicle file); it is {why}",
            found=str(p),
        )
    return p


def _inertia(t: _Table) -> np.ndarray:
    """[Ixx, Iyy, Izz] or a symmetric 3x3 list; a physical tensor (>= 0, triangle rule)."""
    expected = (
        "an inertia [kg m^2]: [Ixx, Iyy, Izz] or a symmetric 3x3 list of lists, "
        "positive semi-definite with each principal moment <= the sum of the others"
    )
    value = t.raw("inertia_kgm2", expected, [0.0, 0.0, 0.0])
    diag = _number_list(value, 3)
    rows = [_number_list(r, 3) for r in value] if isinstance(value, list) else [None]
    if diag is not None:
        inertia = np.diag(diag)
    elif len(rows) == 3 and all(r is not None for r in rows):
        inertia = np.array(rows)
    else:
        raise t.error("inertia_kgm2", expected, found=_show(value))
    scale = max(float(np.max(np.abs(inertia))), 1e-300)
    if np.max(np.abs(inertia - inertia.T)) > 1e-9 * scale:
        raise t.error("inertia_kgm2", expected + " (this one is not symmetric)", found=_show(value))
    p = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    tol = 1e-9 * scale
    if p[0] < -tol or p[2] > p[0] + p[1] + tol:
        raise t.error("inertia_kgm2", expected, found=f"principal moments {p.tolist()}")
    return _frozen(inertia)


def _body(t: _Table, i: int) -> Body:
    body = Body(
        name=t.string("name", "a non-empty name", default=f"body[{i}]"),
        mass_kg=t.number("mass_kg", "kg", low=0.0),
        com_B=t.vector("com_m", "m"),
        inertia_B=_inertia(t),
        stage=_stage_number(t),
        jettison=_event(t, "jettison", EVENT_KINDS[1:]) if "jettison" in t.data else None,
    )
    t.seen.add("jettison")
    t.close()
    return body


def _stage_number(t: _Table) -> int:
    """The item's ``stage`` (an integer >= 1; default 1). Checked against [[stage]] later."""
    value = t.raw("stage", "a stage number, an integer >= 1", 1)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise t.error("stage", "a stage number, an integer >= 1 (the k-th [[stage]])", found=_show(value))
    return int(value)


def _event(t: _Table, key: str, kinds: tuple) -> Event:
    """An event inline table ``{ at = kind, <value key> = x }`` (EVENT_KINDS, _EVENT_KEYS)."""
    value = t.raw(key, f"an inline table {{ at = one of {list(kinds)}, ... }}")
    e = _Table(value, t.path(key), t.file, f"an inline table {{ at = one of {list(kinds)}, ... }}")
    at = e.string("at", f"one of {list(kinds)}", choices=kinds)
    spec = _EVENT_KEYS[at]
    x = 0.0
    if spec is not None:
        low, strict = (0.0, False) if at == "time" else (None if at == "altitude_above" else 0.0, True)
        x = e.number(spec[0], spec[1], low=low, strict=strict)
    e.close()
    return Event(at=at, value=x)


#: The keys of a stage's own aerodynamic configuration (issue 14; the [vehicle] keys' meaning).
STAGE_AERO_KEYS = ("aero_table", "reference_length_m", "reference_radius_m", "moment_reference_point_m")


def _stages(top: _Table, bodies, tanks, thrusters, has_nd: bool = False) -> tuple[Stage, ...]:
    """The ``[[stage]]`` entries (none: one stage), checked against the items' ``stage``: every
    stage has mass, every item names a declared stage, a thruster's stage is its tank's, the
    last stage has no separation, stage 1 no ignition delay, a stage separating at burnout has
    a thruster, and the separation times (and ignitions after them) are in order. A stage's own
    aero keys (STAGE_AERO_KEYS): not on stage 1, not with [[aero]] contributions (has_nd)."""
    tables = top.tables("stage")
    n = max(len(tables), 1)
    for kind, items in (("body", bodies), ("tank", tanks), ("thruster", thrusters)):
        for i, item in enumerate(items):
            if item.stage > n:
                declared = f"{len(tables)} [[stage]]" if tables else "no [[stage]] (one stage)"
                raise top.error(
                    f"{kind}[{i}].stage", f"a declared stage 1..{n} (this file has {declared})", found=item.stage
                )
    for i, th in enumerate(thrusters):
        if th.stage != tanks[th.tank_index].stage:
            raise top.error(
                f"thruster[{i}].stage",
                f"the stage of its tank {tanks[th.tank_index].name!r} ({tanks[th.tank_index].stage})",
                found=th.stage,
            )
    out: list[Stage] = []
    kinds: list[int] = []  # the separations so far, for staging.late_time_separation
    values: list[list[float]] = []
    delays: list[list[float]] = []
    for k in range(1, n + 1):
        t = tables[k - 1] if tables else _Table({}, "stage[0]", top.file)
        name = t.string("name", "a non-empty name", default=f"stage{k}")
        if not any(b.stage == k for b in bodies) and not any(tk.stage == k for tk in tanks):
            raise top.error(
                f"stage[{k - 1}]",
                f"a stage with mass: at least one [[body]] or [[tank]] with stage = {k}",
                found="none",
            )
        delay = 0.0
        if "ignition_delay_s" in t.data:
            if k == 1:
                raise t.error("ignition_delay_s", "no ignition delay on stage 1 (it ignites at t = 0)", found="given")
            delay = t.number("ignition_delay_s", "s", low=0.0, strict=False)
        delays.append([delay])
        sep = None
        if "separation" in t.data:
            if k == n:
                raise t.error("separation", "no separation on the last stage (it flies to the end)", found="given")
            sep = _event(t, "separation", EVENT_KINDS)
        elif k < n:
            sep = Event(at="burnout")
        if sep is not None and sep.at == "burnout" and not any(th.stage == k for th in thrusters):
            raise t.error("separation", f"a [[thruster]] with stage = {k} to burn out (or another 'at')", found="none")
        if sep is not None:
            kinds.append(EVENT_KINDS.index(sep.at))
            values.append([sep.value])
            bad = late_time_separation(kinds, values, delays)
            if bad is not None:
                raise t.error(
                    "separation.t_s",
                    f"a time > {float(bad[2][0])!r} s (after the previous separation and this stage's ignition delay)",
                    found=sep.value,
                )
        track = t.raw("track_after_separation", "true or false", False)
        if not isinstance(track, bool):
            raise t.error("track_after_separation", "true or false", found=_show(track))
        if track and k == n:
            raise t.error("track_after_separation", "a stage that separates (not the last one)", found="true")
        cda = 0.0
        if track:
            if "drag_area_m2" not in t.data:
                raise t.error("drag_area_m2", "the C_D A [m^2] of the tracked stage (>= 0)", found="missing")
            cda = t.number("drag_area_m2", "m^2", low=0.0, strict=False)
        elif "drag_area_m2" in t.data:
            raise t.error("drag_area_m2", "only with track_after_separation = true", found="given")
        own = _stage_aero(t, k, has_nd)
        t.close()
        out.append(
            Stage(
                name=name,
                separation=sep,
                ignition_delay_s=delay,
                track_after_separation=track,
                drag_area_m2=cda,
                **own,
            )
        )
    return tuple(out)


def _stage_aero(t: _Table, k: int, has_nd: bool) -> dict:
    """The aero keys of stage k's own configuration (STAGE_AERO_KEYS; {} where it gives none):
    aero_path and aero (the sparse table, loaded), l_ref_m, radius_ref_m (> 0), mrp_B (3,)."""
    given = [key for key in STAGE_AERO_KEYS if key in t.data]
    if not given:
        return {}
    if k == 1:
        raise t.error(given[0], "no aero keys on stage 1 (it flies the [vehicle] configuration)", found="given")
    if has_nd:
        raise t.error(
            given[0],
            "no per-stage aero keys with [[aero]] contributions (those select their stages with the [[aero]] key "
            "'stages'; per-stage keys are for the sparse aero_table)",
            found="given",
        )
    out: dict = {}
    if "aero_table" in t.data:
        p = _aero_path(t, t.file)
        out["aero_path"], out["aero"] = str(p), load_aero_csv(p)
    if "reference_length_m" in t.data:
        out["l_ref_m"] = t.number("reference_length_m", "m", low=0.0)
    if "reference_radius_m" in t.data:
        out["radius_ref_m"] = t.number("reference_radius_m", "m", low=0.0)
    if "moment_reference_point_m" in t.data:
        out["mrp_B"] = t.vector("moment_reference_point_m", "m")
    return out


#: The keys of a tank's propellant model, and the models that use each.
_TANK_MODEL_KEYS = {
    "density_kg_m3": ("liquid", "grain"),
    "port_radius_m": ("grain",),
    "roll_inertia": ("liquid",),
}


def _tank(t: _Table, i: int) -> Tank:
    name = t.string("name", "a non-empty name", default=f"tank[{i}]")
    m0 = t.number("propellant_mass_kg", "kg", low=0.0)
    radius = t.number("radius_m", "m", low=0.0)
    length = t.number("length_m", "m", low=0.0)
    center = t.vector("center_m", "m")
    stage = _stage_number(t)
    names = TANK_MODELS + tuple(_TANK_ALIASES)
    model = t.string("model", f"one of {list(names)} (the propellant model)", default="thesis", choices=names)
    model = _TANK_ALIASES.get(model, model)
    for key, used_by in _TANK_MODEL_KEYS.items():
        if key in t.data and model not in used_by:
            raise t.error(
                key,
                f"no '{key}' with model = {model!r} (used only by model {' or '.join(repr(m) for m in used_by)})",
                found=_show(t.data[key]),
            )
    full = math.pi * radius * radius * length  # the tank's volume [m^3]
    density = None
    roll = True
    if model == "liquid":
        density = _density(t, m0, full, "the liquid must fit in the tank")
        roll = t.raw("roll_inertia", "true or false", False)
        if not isinstance(roll, bool):
            raise t.error("roll_inertia", "true or false", found=_show(roll))
    elif model == "grain":
        if ("density_kg_m3" in t.data) == ("port_radius_m" in t.data):
            raise t.error(
                "density_kg_m3",
                "exactly one of 'density_kg_m3' (the propellant's density [kg/m^3]) or "
                "'port_radius_m' (the grain's port radius at lift-off [m]) with model = 'grain'",
                found="both keys" if "port_radius_m" in t.data else "missing",
            )
        if "port_radius_m" in t.data:
            port = t.number("port_radius_m", "m", low=0.0, strict=False)
            if port >= radius:
                raise t.error(
                    "port_radius_m", f"a port radius < radius_m = {radius!r} m (the grain's outer radius)", found=port
                )
            density = m0 / (math.pi * (radius * radius - port * port) * length)
        else:
            density = _density(t, m0, full, "the grain must fit in its case: port radius >= 0")
    t.close()
    return Tank(
        name=name,
        mass0_kg=m0,
        radius_m=radius,
        length_m=length,
        center_B=center,
        model=model,
        density_kg_m3=density,
        roll_inertia=roll,
        stage=stage,
    )


def _density(t: _Table, m0: float, volume: float, why: str) -> float:
    """A tank's ``density_kg_m3`` [kg m^-3], > 0 and enough for m0 [kg] to fit in volume [m^3]."""
    density = t.number("density_kg_m3", "kg/m^3", low=0.0)
    if m0 > density * volume * (1.0 + 1e-12):
        need = f"a density >= propellant_mass_kg / (pi R^2 L) = {m0 / volume:.6g} kg/m^3"
        raise t.error("density_kg_m3", f"{need} ({why})", found=density)
    return density


def _thruster(t: _Table, i: int, tanks: tuple[Tank, ...]) -> Thruster:
    name = t.string("name", "a non-empty name", default=f"thruster[{i}]")
    names = [k.name for k in tanks]
    default = names[0] if len(names) == 1 else _REQUIRED
    tank = t.string("tank", f"the name of a [[tank]], one of {names}", default=default)
    if tank not in names:
        raise t.error("tank", f"the name of a [[tank]], one of {names}", found=tank)
    position = t.vector("position_m", "m")
    isp = t.number("isp_s", "s", low=0.0)
    stage = _stage_number(t)
    has_const, has_curve = "thrust_n" in t.data, "thrust_curve" in t.data
    if has_const == has_curve:
        raise t.error(
            "thrust_curve" if has_const else "thrust_n",
            "exactly one of 'thrust_n' (constant thrust [N]) or 'thrust_curve' ([[t_s, thrust_n], ...])",
            found="both keys" if has_const else "neither key",
        )
    if has_const:
        ts, thrust = np.zeros(1), np.array([t.number("thrust_n", "N", low=0.0)])
    else:
        expected = "a list of at least 2 [t_s, thrust_n] rows"
        ts, thrust = t.table_rows("thrust_curve", expected, 2)
        bad = np.nonzero(thrust < 0.0)[0]
        if bad.size:
            raise t.error(f"thrust_curve[{bad[0]}]", "a thrust >= 0 N", found=float(thrust[bad[0]]))
        if not np.any(thrust > 0.0):
            raise t.error("thrust_curve", "some thrust > 0 N", found="all zero")
    t.close()
    return Thruster(
        name=name,
        tank_index=names.index(tank),
        position_B=position,
        isp_s=isp,
        curve_t_s=_frozen(ts),
        curve_thrust_n=_frozen(thrust),
        stage=stage,
    )


def _unique_names(top: _Table, kind: str, items) -> None:
    seen: dict[str, int] = {}
    for i, item in enumerate(items):
        if item.name in seen:
            raise top.error(f"{kind}[{i}].name", f"a name not used by {kind}[{seen[item.name]}]", found=item.name)
        seen[item.name] = i


def _guidance(g: _Table | None, top: _Table) -> Guidance:
    vertical = (_frozen([0.0]), _frozen([0.5 * math.pi]))
    if g is None:
        return Guidance(mode="off", pitch_t_s=vertical[0], pitch_rad=vertical[1], gravity_turn_start_s=None)
    mode = g.string("mode", f"one of {list(GUIDANCE_MODES)}", choices=GUIDANCE_MODES)
    for key, used_by in (
        ("pitch_program", ("pitch_program", "gravity_turn")),
        ("gravity_turn_start_s", ("gravity_turn",)),
    ):
        if key in g.data and mode not in used_by:
            raise g.error(
                key,
                f"no '{key}' with mode = {mode!r} (used only by mode {' or '.join(repr(m) for m in used_by)})",
                found=_show(g.data[key]),
            )
    pitch_t, pitch_rad = vertical
    if mode != "off":
        expected = "a list of at least 1 [t_s, pitch_deg] rows, pitch_deg in [-90, 90]"
        default = [[0.0, 90.0]] if mode == "gravity_turn" else _REQUIRED
        pitch_t, pitch_deg = g.table_rows("pitch_program", expected, 1, default)
        bad = np.nonzero(np.abs(pitch_deg) > 90.0)[0]
        if bad.size:
            raise g.error(
                f"pitch_program[{bad[0]}]",
                "a pitch in [-90, 90] deg (elevation above the local horizontal)",
                found=float(pitch_deg[bad[0]]),
            )
        pitch_t, pitch_rad = _frozen(pitch_t), _frozen(np.deg2rad(pitch_deg))
    start = None
    if mode == "gravity_turn":
        start = g.number("gravity_turn_start_s", "s", low=0.0, strict=False)
    closed, freeze, freeze_a = 0, 30.0, 8.0
    if mode == "off":
        for key in ("closed_loop_stage", "freeze_time_s", "apogee_freeze_time_s"):
            if key in g.data:
                raise g.error(key, f"no '{key}' with mode = 'off'", found=_show(g.data[key]))
    else:
        closed = g.raw("closed_loop_stage", "an integer >= 1 (the first stage flown closed loop)", 0)
        if not isinstance(closed, int) or isinstance(closed, bool) or closed < 0:
            expected = "an integer >= 1 (the first stage flown closed loop)"
            raise g.error("closed_loop_stage", expected, found=_show(closed))
        freeze = g.number("freeze_time_s", "s", default=30.0, low=0.0)
        freeze_a = g.number("apogee_freeze_time_s", "s", default=8.0, low=0.0)
    g.close()
    return Guidance(
        mode=mode,
        pitch_t_s=pitch_t,
        pitch_rad=pitch_rad,
        gravity_turn_start_s=start,
        closed_loop_stage=int(closed),
        freeze_time_s=float(freeze),
        apogee_freeze_time_s=float(freeze_a),
    )


def _tvc(t: _Table | None, top: _Table, active: bool) -> Tvc:
    if t is None:
        if active:
            raise top.error("tvc", "a table [tvc] (required unless guidance.mode = 'off')", found="missing")
        return Tvc(max_angle_rad=0.0, max_rate_rad_s=0.0)
    max_angle = t.number("max_angle_deg", "deg", low=0.0, high=90.0)
    max_rate = t.number("max_rate_deg_s", "deg/s", low=0.0)
    model = t.string("actuator", f"one of {list(ACTUATOR_MODELS)}", "ideal", ACTUATOR_MODELS)
    act = {}
    if model == "second_order":  # issue 28: reference.actuator
        act = dict(
            actuator_wn_rad_s=t.number("actuator_wn_rad_s", "rad/s", low=0.0),
            actuator_zeta=t.number("actuator_zeta", "-", low=0.0, strict=False),
            actuator_max_angle_rad=math.radians(
                t.number("actuator_max_angle_deg", "deg", max_angle, low=0.0, high=90.0)
            ),
            actuator_max_rate_rad_s=math.radians(t.number("actuator_max_rate_deg_s", "deg/s", max_rate, low=0.0)),
        )
    tvc = Tvc(max_angle_rad=math.radians(max_angle), max_rate_rad_s=math.radians(max_rate), actuator=model, **act)
    t.close()
    return tvc


def _control(t: _Table | None, top: _Table, active: bool) -> Control:
    if t is None:
        if active:
            raise top.error("control", "a table [control] (required unless guidance.mode = 'off')", found="missing")
        return Control(kp=0.0, kd=0.0)
    period = t.number("period_s", "s", low=0.0) if "period_s" in t.data else None
    control = Control(
        kp=t.number("kp", "rad/rad", low=0.0, strict=False),
        kd=t.number("kd", "rad/(rad/s) = s", low=0.0, strict=False),
        period_s=None if period is None else float(period),
        load_relief_k_alpha=(
            t.number("load_relief_k_alpha", "rad/rad", low=0.0, strict=False)
            if "load_relief_k_alpha" in t.data
            else None
        ),
        load_relief_q_pa=t.number("load_relief_q_pa", "Pa", 20000.0, low=0.0),
        load_relief_q_on_pa=t.number("load_relief_q_on_pa", "Pa", 0.0, low=0.0, strict=False),
        load_relief_angle=t.string(
            "load_relief_angle", f"one of {list(LOAD_RELIEF_ANGLES)}", "total", LOAD_RELIEF_ANGLES
        ),
    )
    if control.load_relief_q_on_pa >= control.load_relief_q_pa:
        raise t.error(
            "load_relief_q_on_pa", f"a dynamic pressure below load_relief_q_pa ({control.load_relief_q_pa!r} Pa)",
            found=control.load_relief_q_on_pa,
        )  # fmt: skip
    t.close()
    return control
