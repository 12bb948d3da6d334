"""Real weather in (issue 30, item 7): the profile that a reanalysis, a forecast or a radiosonde
sounding gives at one site and time, and the project's two files written from it.

Readers (each returns a :class:`WeatherProfile`):

* :mod:`taichi_launch.inputs.reanalysis` -- ERA5 and GFS pressure-level netCDF (xarray);
* :mod:`taichi_launch.inputs.sounding` -- University of Wyoming TEXT:LIST and IGRA2 soundings.

Writers: :func:`write_wind_csv` (the mean-wind CSV of ``inputs.wind_csv``, NED or ENU) and
:func:`write_atmosphere_csv` (the atmosphere CSV of ``inputs.atmosphere_csv``), each with the
profile's provenance as ``# key: value`` lines before the header (the loaders ignore every
metadata key but ``frame``).

Conventions (docs/formats.md, "Real weather"):

* altitude: geometric height above mean sea level [m]. Geopotential Phi [m^2 s^-2] becomes
  geopotential height H = Phi / g0 (g0 = 9.80665 m s^-2, the WMO/ECMWF constant) and then
  geometric height z = r0 H / (r0 - H) with r0 = 6,356,766 m, the US Standard Atmosphere 1976's
  H = r0 z / (r0 + z) inverted (``reference.atmosphere.geometric_height``). The simulation's altitude is
  measured from its reference surface (sphere or WGS-84 ellipsoid); the geoid undulation
  (within +-110 m) is not applied.
* wind: the velocity the air moves WITH (towards), NED [north, east, down] m/s; reanalysis
  u (eastward) and v (northward) give north = v, east = u; a sounding's direction the wind
  blows FROM (meteorological, deg clockwise from north) and speed s give north = -s cos(dir),
  east = -s sin(dir) (:func:`wind_from_direction`). Vertical wind: 0 (not read).
* air: rho = p / (R_d T_v) with R_d = R* / M0 = 287.0531 J kg^-1 K^-1 (US76's gas constant and
  molar mass of dry air) and the virtual temperature T_v = T (1 + (1/eps - 1) q), eps = 0.621977
  (M_water / M_dry air; Wallace & Hobbs 2006 eq. 3.16-3.17), q the specific humidity [kg/kg]
  where the file gives it (else T_v = T, dry air); speed of sound a = sqrt(gamma R_d T_v),
  gamma = 1.4 (:func:`air_density`, :func:`sound_speed`).

The rules at the ends of the data (the project's documented rules; each written into the
provenance):

* wind, below the lowest and above the highest level: no rows are invented. The simulation holds
  the end row's wind and counts each step outside in ``n_wind_clamp`` (docs/models/wind.md,
  "Clamping outside the table"). ``calm_above_m`` adds one row of zero wind at that altitude
  (the doc's "a last row with zero wind at 100 km"): the wind then falls linearly to zero
  between the data's top and that row.
* atmosphere, below the lowest level: the atmosphere file must start at or below 0 m
  (``inputs.atmosphere_csv``), so a profile whose lowest level is above 0 m is extended down to
  0 m through its lowest layer with that layer's lapse rate in geopotential height, hydrostatic
  (US76 eq. 33a/33b form; :func:`extend_down`). Above the highest level: ``above="us76"``
  (default) continues with US76 rows every ``US76_STEP_M`` from the first multiple of the step
  above the top to 1,000 km (the density jump at the join, data/US76 at the top, is in the
  provenance); ``above="hold"`` writes nothing more and the run holds the top's air above it,
  counted in ``n_atm_clamp``.
"""

from __future__ import annotations

import datetime
import hashlib
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from taichi_launch.constants import G0, US76_R0
from taichi_launch.errors import InputError
from taichi_launch.inputs.atmosphere_csv import MAX_TOP_M
from taichi_launch.inputs.wind_csv import FRAME_COLUMNS
from taichi_launch.reference.atmosphere import GAMMA, M0, R_STAR, geometric_height, us76

__all__ = [
    "R_DRY",
    "EPS",
    "US76_STEP_M",
    "ABOVE_RULES",
    "WeatherProfile",
    "geometric_from_geopotential",
    "wind_from_direction",
    "air_density",
    "sound_speed",
    "extend_down",
    "sha256",
    "parse_time",
    "first_not_increasing",
    "saturation_vapour_pressure",
    "specific_humidity_from_rh",
    "write_wind_csv",
    "write_atmosphere_csv",
    "atmosphere_rows",
]

#: Gas constant of dry air [J kg^-1 K^-1]: US76's R* / M0 (8.31432 / 0.0289644).
R_DRY = R_STAR / M0
#: Ratio of the molar masses of water and dry air, 18.01528 / 28.9644 (virtual temperature).
EPS = 18.01528 / 28.9644
#: Altitude step of the US76 rows written above the data's top [m].
US76_STEP_M = 1000.0
#: What the atmosphere file holds above the data's top.
ABOVE_RULES = ("us76", "hold")


@dataclass(frozen=True)
class WeatherProfile:
    """A vertical profile at one site and time, lowest level first.

    altitude_m: (K,) geometric altitude above mean sea level [m], strictly increasing.
    wind_N: (K, 3) wind [north, east, down] [m/s] (the direction the air moves towards); rows
        without a wind (a sounding level with temperature only) are NaN and left out of the
        wind file.
    temperature_K, pressure_Pa: (K,) [K], [Pa]; NaN where the level has none (left out of the
        atmosphere file).
    specific_humidity: (K,) [kg/kg] or None (dry air); NaN rows are taken as dry.
    provenance: ordered ``key -> text`` written as ``# key: value`` lines (source, sha256, site,
        time, variables, interpolation, the rules at the ends).
    """

    altitude_m: np.ndarray
    wind_N: np.ndarray
    temperature_K: np.ndarray
    pressure_Pa: np.ndarray
    specific_humidity: np.ndarray | None = None
    provenance: dict[str, str] = field(default_factory=dict)

    @property
    def density_kg_m3(self) -> np.ndarray:
        """(K,) rho = p / (R_d T_v) [kg m^-3] (:func:`air_density`)."""
        return air_density(self.pressure_Pa, self.temperature_K, self.specific_humidity)

    @property
    def speed_of_sound_mps(self) -> np.ndarray:
        """(K,) a = sqrt(gamma R_d T_v) [m/s] (:func:`sound_speed`)."""
        return sound_speed(self.temperature_K, self.specific_humidity)

    def with_provenance(self, **items: str) -> WeatherProfile:
        """The same profile with these provenance items added (or replaced)."""
        return replace(self, provenance={**self.provenance, **items})


# --------------------------------------------------------------------------- conversions
def geometric_from_geopotential(phi_m2_s2):
    """Geometric altitude z [m] of geopotential Phi [m^2 s^-2]: H = Phi / g0 (g0 = 9.80665),
    then z = r0 H / (r0 - H), r0 = 6,356,766 m (US76's H = r0 z / (r0 + z) inverted). Shape-preserving."""
    return geometric_height(np.asarray(phi_m2_s2, dtype=np.float64) / G0)


def wind_from_direction(direction_deg, speed_mps):
    """(north, east) [m/s] of a wind blowing FROM ``direction_deg`` (meteorological: 0 = from the
    north, 90 = from the east, clockwise) at ``speed_mps``: north = -s cos(dir), east = -s sin(dir).
    Shape-preserving (broadcast)."""
    d = np.radians(np.asarray(direction_deg, dtype=np.float64))
    s = np.asarray(speed_mps, dtype=np.float64)
    return 0.0 - s * np.cos(d), 0.0 - s * np.sin(d)


def _virtual(T, q):
    T = np.asarray(T, dtype=np.float64)
    if q is None:
        return T
    q = np.nan_to_num(np.asarray(q, dtype=np.float64), nan=0.0)  # NaN humidity: dry (documented)
    return T * (1.0 + (1.0 / EPS - 1.0) * q)


def air_density(p_Pa, T_K, q=None):
    """rho = p / (R_d T_v) [kg m^-3], T_v = T (1 + (1/eps - 1) q) (dry air when q is None;
    NaN entries of q count as dry). Shape-preserving."""
    return np.asarray(p_Pa, dtype=np.float64) / (R_DRY * _virtual(T_K, q))


def sound_speed(T_K, q=None):
    """a = sqrt(gamma R_d T_v) [m/s], gamma = 1.4 (as air_density). Shape-preserving."""
    return np.sqrt(GAMMA * R_DRY * _virtual(T_K, q))


def saturation_vapour_pressure(T_K):
    """Saturation vapour pressure [Pa] as the ECMWF IFS defines it for its relative humidity
    (ERA5's ``r``; IFS documentation, Part IV: Physical Processes, the moist physics' saturation
    vapour pressure): Tetens' form
    e = a1 exp(a3 (T - T0) / (T - a4)), a1 = 611.21 Pa, T0 = 273.16 K, over water (a3 = 17.502,
    a4 = 32.19 K) and ice (a3 = 22.587, a4 = -0.7 K), mixed below T0 with the weight
    ((T - Ti) / (T0 - Ti))^2 of water, Ti = 250.16 K (all ice below Ti). Shape-preserving."""
    T = np.asarray(T_K, dtype=np.float64)
    t0, ti = 273.16, 250.16
    water = 611.21 * np.exp(17.502 * (T - t0) / (T - 32.19))
    ice = 611.21 * np.exp(22.587 * (T - t0) / (T + 0.7))
    alpha = np.clip((T - ti) / (t0 - ti), 0.0, 1.0) ** 2  # the phase weight, not a clamp of data
    return alpha * water + (1.0 - alpha) * ice


def specific_humidity_from_rh(rh_percent, T_K, p_Pa):
    """Specific humidity [kg/kg] from relative humidity [%], T [K] and p [Pa]: e = rh/100 e_s(T)
    (:func:`saturation_vapour_pressure`), q = eps e / (p - (1 - eps) e). Shape-preserving."""
    e = np.asarray(rh_percent, dtype=np.float64) / 100.0 * saturation_vapour_pressure(T_K)
    return EPS * e / (np.asarray(p_Pa, dtype=np.float64) - (1.0 - EPS) * e)


def extend_down(z0, z1, T0, T1, p0, z_to=0.0):
    """Temperature [K] and pressure [Pa] at geometric ``z_to`` below the lowest level z0, through
    the lowest layer (z0, z1) with its lapse rate L = (T1 - T0) / (H1 - H0) in geopotential height
    H (US76's layer law): T = T0 + L (H - H0); p = p0 (T0 / T)^(g0 / (R_d L)), or
    p0 exp(-g0 (H - H0) / (R_d T0)) for L = 0 (US76 eqs. 33a, 33b)."""
    H0, H1, H = (US76_R0 * z / (US76_R0 + z) for z in (z0, z1, z_to))
    L = (T1 - T0) / (H1 - H0)
    T = T0 + L * (H - H0)
    if L == 0.0:
        return T, p0 * math.exp(-G0 * (H - H0) / (R_DRY * T0))
    return T, p0 * (T0 / T) ** (G0 / (R_DRY * L))


def first_not_increasing(z) -> int | None:
    """The first index k >= 1 with z[k] <= z[k - 1] (heights that do not strictly increase), or None."""
    bad = np.flatnonzero(np.diff(np.asarray(z, dtype=np.float64)) <= 0.0)
    return int(bad[0]) + 1 if bad.size else None


def parse_time(value) -> np.datetime64:
    """A UTC time as datetime64[ns] from a datetime64, a datetime or an ISO 8601 text
    (``2024-06-01T12:00``, ``2024-06-01 12:00Z``, ``...+02:00`` converted to UTC; no zone: UTC).
    Raises InputError naming the value otherwise."""
    if isinstance(value, np.datetime64):
        return value.astype("datetime64[ns]")
    if isinstance(value, datetime.datetime):
        moment = value
    else:
        text = str(value).strip()
        try:
            moment = datetime.datetime.fromisoformat(text[:-1] + "+00:00" if text.endswith(("Z", "z")) else text)
        except ValueError:
            raise InputError("an ISO 8601 UTC time such as 2024-06-01T12:00", column="time", found=value) from None
    if moment.tzinfo is not None:
        moment = moment.astimezone(datetime.UTC).replace(tzinfo=None)
    return np.datetime64(moment, "ns")


def sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --------------------------------------------------------------------------- writers
def _header(profile: WeatherProfile, title: str, extra: dict[str, str]) -> list[str]:
    lines = [f"# {title}, written by taichi-launch weather (docs/formats.md, 'Real weather')"]
    for k, v in {**profile.provenance, **extra}.items():
        text = " ".join(str(v).split())
        lines.append(f"# {k}: {text}")
    return lines


def _number(x: float) -> str:
    return repr(float(x))  # shortest round-trip text: the file reads back bit for bit


def write_wind_csv(
    profile: WeatherProfile, path: str | Path, frame: str = "NED", calm_above_m: float | None = None
) -> Path:
    """Write the profile's wind as a mean-wind CSV (``inputs.wind_csv``) in ``frame`` ("NED" or
    "ENU"), the levels with a wind only; ``calm_above_m``: one more row of zero wind there (above
    the top). Returns the path. Raises InputError for fewer than one level with a wind or a
    calm_above_m not above the top."""
    frame = frame.upper()
    if frame not in FRAME_COLUMNS:
        raise InputError("a wind frame 'NED' or 'ENU'", column="frame", found=frame)
    ok = np.all(np.isfinite(profile.wind_N), axis=1)
    z, w = profile.altitude_m[ok], profile.wind_N[ok]
    src = profile.provenance.get("source", "the profile")
    if z.size == 0:
        raise InputError("at least one level with a wind", file=src, found="no level with a wind")
    rule = (
        f"none added: below {z[0]:.1f} m and above {z[-1]:.1f} m the run holds the end row's wind and counts "
        "the steps in n_wind_clamp (docs/models/wind.md)"
    )
    if calm_above_m is not None:
        if not calm_above_m > z[-1]:
            raise InputError(
                f"an altitude above the top level ({z[-1]:.1f} m)", column="calm_above_m", found=calm_above_m
            )
        z = np.append(z, float(calm_above_m))
        w = np.vstack([w, np.zeros(3)])
        rule = (
            f"below {z[0]:.1f} m held (n_wind_clamp); one row of zero wind added at {calm_above_m:.1f} m "
            f"(linear from the top level at {z[-2]:.1f} m to it; held above, n_wind_clamp)"
        )
    cols = FRAME_COLUMNS[frame]
    by_name = {"altitude_m": z, "north_mps": w[:, 0], "east_mps": w[:, 1], "down_mps": w[:, 2], "up_mps": 0.0 - w[:, 2]}
    lines = _header(profile, "mean-wind profile", {"wind rows": f"{z.size}", "outside the rows": rule})
    lines += [f"# frame: {frame}", ",".join(cols)]
    lines += [",".join(_number(by_name[c][i]) for c in cols) for i in range(z.size)]
    path = Path(path)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def atmosphere_rows(profile: WeatherProfile, above: str = "us76") -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """The atmosphere file's rows (altitude [m], density [kg m^-3], speed of sound [m/s]) and the
    provenance of the rules at the ends: the levels with T and p, extended down to 0 m
    (:func:`extend_down`) when the lowest is above 0 m, levels above 1,000 km dropped, and US76
    above the top (``above="us76"``) or nothing (``"hold"``). Raises InputError for fewer than two
    levels with T and p, or an unknown rule."""
    if above not in ABOVE_RULES:
        raise InputError(f"one of {ABOVE_RULES}", column="above", found=above)
    src = profile.provenance.get("source", "the profile")
    ok = np.isfinite(profile.temperature_K) & np.isfinite(profile.pressure_Pa)
    ok &= profile.altitude_m <= MAX_TOP_M
    z, T, p = profile.altitude_m[ok], profile.temperature_K[ok], profile.pressure_Pa[ok]
    q = None if profile.specific_humidity is None else profile.specific_humidity[ok]
    if z.size < 2:
        raise InputError("at least two levels with temperature and pressure", file=src, found=f"{z.size}")
    rho, a = air_density(p, T, q), sound_speed(T, q)
    notes = {}
    if z[0] > 0.0:
        T_s, p_s = extend_down(z[0], z[1], T[0], T[1], p[0])
        q_s = None if q is None else q[:1]
        notes["atmosphere below the lowest level"] = (
            f"extended from {z[0]:.1f} m down to 0 m with the lowest layer's lapse rate, hydrostatic "
            f"(T = {T_s:.3f} K, p = {p_s:.2f} Pa at 0 m)"
        )
        z = np.concatenate([[0.0], z])
        rho = np.concatenate([air_density(p_s, T_s, q_s).ravel(), rho])
        a = np.concatenate([sound_speed(T_s, q_s).ravel(), a])
    else:
        notes["atmosphere below the lowest level"] = f"none needed (the lowest level, {z[0]:.1f} m, is at or below 0 m)"
    if above == "us76" and z[-1] < MAX_TOP_M:
        h = np.arange(math.floor(z[-1] / US76_STEP_M) + 1, MAX_TOP_M / US76_STEP_M + 1) * US76_STEP_M
        _, _, rho_u, a_u = us76(h)
        _, _, rho_top, _ = us76(z[-1])
        notes["atmosphere above the top"] = (
            f"US76 every {US76_STEP_M:.0f} m from {h[0]:.0f} m to {h[-1]:.0f} m (the data's top {z[-1]:.1f} m; "
            f"density there data/US76 = {rho[-1] / float(rho_top):.4f})"
        )
        z, rho, a = np.concatenate([z, h]), np.concatenate([rho, rho_u]), np.concatenate([a, a_u])
    else:
        notes["atmosphere above the top"] = (
            f"none added: above {z[-1]:.1f} m the run holds the top's air and counts the steps in n_atm_clamp"
        )
    return z, rho, a, notes


def write_atmosphere_csv(profile: WeatherProfile, path: str | Path, above: str = "us76") -> Path:
    """Write the profile's air as an atmosphere CSV (``inputs.atmosphere_csv``: altitude_m,
    density_kg_m3, speed_of_sound_mps) with the rows of :func:`atmosphere_rows`. Returns the path."""
    z, rho, a, notes = atmosphere_rows(profile, above)
    humid = "virtual temperature from the specific humidity" if profile.specific_humidity is not None else "dry air"
    extra = {"air": f"rho = p / (R_d T_v), a = sqrt(1.4 R_d T_v), R_d = {R_DRY:.4f} J/kg/K, {humid}", **notes}
    lines = _header(profile, "atmosphere profile", extra)
    lines.append("altitude_m,density_kg_m3,speed_of_sound_mps")
    lines += [f"{_number(z[i])},{_number(rho[i])},{_number(a[i])}" for i in range(z.size)]
    path = Path(path)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
