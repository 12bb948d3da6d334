"""Radiosonde soundings as text (issue 30, item 7): the University of Wyoming TEXT:LIST page and
IGRA2's sounding-data format, to a :class:`~taichi_launch.inputs.weather.WeatherProfile`.

University of Wyoming, TEXT:LIST (weather.uwyo.edu, saved as the page or its text)::

    <H2>72520 PIT Pittsburgh Observations at 12Z 01 Jan 2020</H2>
    <PRE>
    -----------------------------------------------------------------------------
       PRES   HGHT   TEMP   DWPT   RELH   MIXR   DRCT   SKNT   THTA   THTE   THTV
        hPa     m      C      C      %    g/kg    deg   knot     K      K      K
    -----------------------------------------------------------------------------
     1000.0    119
      978.0    360    3.2   -0.8     75   3.67    230     10  278.2  288.6  278.9
    ...
    </PRE><H3>Station information and sounding indices</H3><PRE>
                             Station identifier: PIT
                           Observation time: 200101/1200
                           Station latitude: 40.53
                          Station longitude: -80.21
                          Station elevation: 360.0
    ...

Columns are fixed-width fields right-aligned under their names (7 characters on the site);
a blank field is missing. Used: PRES [hPa], HGHT [m, geopotential metres as a TEMP report gives
them], TEMP [deg C], MIXR [g/kg] (q = w / (1 + w)), DRCT [deg, the direction the wind blows
FROM], SKNT [knots, 1 kt = 1852/3600 m/s]. A file may hold several soundings (one per
``Observation time``).

IGRA2 (NCEI, igra2-data-format.txt): a header record per sounding
(``#ID YEAR MONTH DAY HOUR RELTIME NUMLEV ... LAT LON``, LAT/LON in 1e-4 deg) and NUMLEV data
records with PRESS [Pa] (columns 10-15), GPH [gpm] (17-21), TEMP [0.1 deg C] (23-27), DPDP
[0.1 deg C] (35-39), WDIR [deg] (41-45), WSPD [0.1 m/s] (47-51); -9999 missing, -8888 removed by
the archive's checks. The humidity comes from the dew point Td = T - DPDP through Bolton's (1980,
eq. 10) vapour pressure e = 6.112 exp(17.67 Td / (Td + 243.5)) hPa, q = eps e / (p - (1 - eps) e).

Rules (both formats; each counted in the provenance):

* a level without a height is left out; a level below the station's elevation (Wyoming's
  mandatory levels under the ground carry a height only) is left out;
* a level without temperature and pressure gives no atmosphere row; a level without direction
  or speed gives no wind row;
* heights that do not strictly increase, a direction outside [0, 360] deg or a negative speed:
  an InputError naming the file and line;
* a superadiabatic layer (potential temperature theta = T (1000 hPa / p)^(R_d/c_p),
  R_d/c_p = 2/7, falling by more than ``SUPERADIABATIC_K`` between two levels with temperature):
  ``superadiabatic="error"`` (default) an InputError naming the file and line; ``"keep"`` kept
  and counted; ``"drop"`` the upper level's temperature left out (counted).
"""

from __future__ import annotations

import datetime
import html
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_launch.errors import InputError
from taichi_launch.inputs.csvtable import _parse_cell, read_lines  # the one cell parser (its errors)
from taichi_launch.inputs.files import check_file
from taichi_launch.inputs.weather import (
    EPS,
    WeatherProfile,
    first_not_increasing,
    parse_time,
    sha256,
    wind_from_direction,
)
from taichi_launch.reference.atmosphere import geometric_height

__all__ = [
    "KNOT",
    "SUPERADIABATIC_K",
    "SUPERADIABATIC_RULES",
    "FORMATS",
    "Sounding",
    "read_soundings",
    "read_sounding",
    "sounding_format",
]

#: One knot [m/s] (the international nautical mile, 1852 m, per hour).
KNOT = 1852.0 / 3600.0
#: The fall of potential temperature [K] between two levels above which a layer is superadiabatic.
SUPERADIABATIC_K = 1.0
SUPERADIABATIC_RULES = ("error", "keep", "drop")
FORMATS = ("wyoming", "igra2")
_KAPPA = 2.0 / 7.0  # R_d / c_p of a diatomic ideal gas
_WYOMING_COLS = ("PRES", "HGHT", "TEMP", "DWPT", "RELH", "MIXR", "DRCT", "SKNT")


@dataclass(frozen=True)
class Sounding:
    """One sounding's levels as read (NaN = missing), in file order.

    p_Pa, gph_m (geopotential height [gpm]), T_K, q (specific humidity [kg/kg]), drct_deg
    (from), speed_mps: (L,) arrays; lines: (L,) 1-based file line of each level.
    time: datetime64[ns] (NaT if the file gives none); station: identifier text;
    lat_deg, lon_deg, elevation_m: the station (NaN if not given); fmt: "wyoming" or "igra2".
    """

    p_Pa: np.ndarray
    gph_m: np.ndarray
    T_K: np.ndarray
    q: np.ndarray
    drct_deg: np.ndarray
    speed_mps: np.ndarray
    lines: np.ndarray
    time: np.datetime64
    station: str
    lat_deg: float
    lon_deg: float
    elevation_m: float
    fmt: str


def sounding_format(path: str | Path) -> str:
    """ "wyoming" or "igra2" from a file's text (IGRA2: a first non-empty line starting with '#'
    followed by an 11-character identifier; Wyoming: a 'PRES' + 'HGHT' header line). Raises
    InputError naming the file otherwise."""
    lines = read_lines(check_file(path, "an existing sounding file"))
    first = next((ln for ln in lines if ln.strip()), "")
    if re.match(r"^#\S{11} \d{4} ", first):
        return "igra2"
    if any("PRES" in ln and "HGHT" in ln for ln in lines):
        return "wyoming"
    raise InputError(
        "a University of Wyoming TEXT:LIST sounding (a 'PRES HGHT TEMP ...' header) or an IGRA2 sounding file "
        "('#ID YEAR MONTH DAY HOUR ...' header records)",
        file=path,
        row=1,
    )


# --------------------------------------------------------------------------- Wyoming
def _wyoming_fields(header: str) -> dict[str, tuple[int, int]]:
    """Column name -> (start, end) character slice: each field ends where its name ends."""
    out, start = {}, 0
    for m in re.finditer(r"\S+", header):
        out[m.group()] = (start, m.end())
        start = m.end()
    return out


def _cell(text: str, sl: tuple[int, int], path, lineno: int, name: str) -> float:
    """The number in a fixed-width field; a blank field is missing (NaN)."""
    return _parse_cell(text[sl[0] : sl[1]], path, lineno, name, True)


_META = {
    "station identifier": "station",
    "station number": "number",
    "observation time": "time",
    "station latitude": "lat",
    "station longitude": "lon",
    "station elevation": "elev",
}


def _wyoming_time(text: str, path, lineno: int) -> np.datetime64:
    try:
        return np.datetime64(datetime.datetime.strptime(text.strip(), "%y%m%d/%H%M"), "ns")
    except ValueError:
        raise InputError(
            "an observation time YYMMDD/HHMM", file=path, row=lineno, column="Observation time", found=text
        ) from None


def _read_wyoming(path: Path) -> list[Sounding]:
    lines = [html.unescape(re.sub(r"<[^>]*>", "", ln.rstrip("\r\n"))) for ln in read_lines(path)]
    heads = [i for i, ln in enumerate(lines) if "PRES" in ln and "HGHT" in ln]
    out = []
    for b, h in enumerate(heads):
        end = heads[b + 1] if b + 1 < len(heads) else len(lines)
        fields = _wyoming_fields(lines[h])
        missing = [c for c in ("PRES", "HGHT", "TEMP", "DRCT", "SKNT") if c not in fields]
        if missing:
            raise InputError(
                f"the TEXT:LIST columns {list(_WYOMING_COLS)}", file=path, row=h + 1, column=missing[0], found="missing"
            )
        rows: dict[str, list[float]] = {c: [] for c in _WYOMING_COLS}
        where: list[int] = []
        meta: dict[str, tuple[str, int]] = {}
        seen_dash = started = done = False
        for i in range(h + 1, end):
            text = lines[i]
            key, sep, val = text.partition(":")
            if sep and key.strip().lower() in _META:
                meta[_META[key.strip().lower()]] = (val.strip(), i + 1)
                continue
            if not seen_dash:  # the units line, then the dashes over the data
                seen_dash = bool(text.strip()) and set(text.strip()) == {"-"}
                continue
            if done:
                continue
            if not sep and re.match(r"^\s*-?\d", text):
                for c in _WYOMING_COLS:
                    rows[c].append(_cell(text, fields[c], path, i + 1, c) if c in fields else math.nan)
                where.append(i + 1)
                started = True
            elif started:
                done = True  # the table ended (a blank line, the station block, dashes)
        if not where:
            raise InputError("at least one data row under the header", file=path, row=h + 1, found="no rows")
        a = {c: np.asarray(v, dtype=np.float64) for c, v in rows.items()}
        w = a["MIXR"] / 1000.0
        t = meta.get("time")
        out.append(
            Sounding(
                p_Pa=a["PRES"] * 100.0,
                gph_m=a["HGHT"],
                T_K=a["TEMP"] + 273.15,
                q=w / (1.0 + w),
                drct_deg=a["DRCT"],
                speed_mps=a["SKNT"] * KNOT,
                lines=np.asarray(where),
                time=np.datetime64("NaT", "ns") if t is None else _wyoming_time(t[0], path, t[1]),
                station=" ".join(v[0] for k, v in sorted(meta.items()) if k in ("number", "station")),
                lat_deg=_meta_float(meta, "lat", path),
                lon_deg=_meta_float(meta, "lon", path),
                elevation_m=_meta_float(meta, "elev", path),
                fmt="wyoming",
            )
        )
    return out


def _meta_float(meta, key, path) -> float:
    if key not in meta:
        return math.nan
    text, lineno = meta[key]
    try:
        return float(text)
    except ValueError:
        raise InputError("a number", file=path, row=lineno, column=key, found=text) from None


# --------------------------------------------------------------------------- IGRA2
_IGRA_FIELDS = {
    "PRESS": (9, 15),
    "GPH": (16, 21),
    "TEMP": (22, 27),
    "DPDP": (34, 39),
    "WDIR": (40, 45),
    "WSPD": (46, 51),
}


def _igra_int(text: str, sl, path, lineno: int, name: str) -> float:
    cell = text[sl[0] : sl[1]].strip()
    try:
        v = int(cell)
    except ValueError:
        raise InputError("an integer (IGRA2 fixed columns)", file=path, row=lineno, column=name, found=cell) from None
    return math.nan if v in (-9999, -8888) else float(v)


def _bolton_q(T_K, dpd_K, p_Pa):
    """Specific humidity [kg/kg] from T, the dew-point depression and p (Bolton 1980, eq. 10)."""
    Td = T_K - dpd_K - 273.15
    e = 611.2 * np.exp(17.67 * Td / (Td + 243.5))
    return EPS * e / (p_Pa - (1.0 - EPS) * e)


def _read_igra2(path: Path) -> list[Sounding]:
    lines = read_lines(path)
    out = []
    i = 0
    while i < len(lines):
        head = lines[i].rstrip("\r\n")
        if not head.strip():
            i += 1
            continue
        if not head.startswith("#"):
            raise InputError("an IGRA2 header record starting with '#'", file=path, row=i + 1, found=head[:20])
        try:
            year, month, day, hour = int(head[13:17]), int(head[18:20]), int(head[21:23]), int(head[24:26])
            n = int(head[32:36])
            lat, lon = int(head[55:62]) / 1e4, int(head[63:71]) / 1e4
        except ValueError:
            raise InputError(
                "an IGRA2 header record (ID YEAR MONTH DAY HOUR RELTIME NUMLEV P_SRC NP_SRC LAT LON)",
                file=path,
                row=i + 1,
                found=head.strip(),
            ) from None
        if i + 1 + n > len(lines):
            raise InputError(
                f"{n} data records after the header (NUMLEV)", file=path, row=i + 1, found=len(lines) - i - 1
            )
        rec: dict[str, list[float]] = {k: [] for k in _IGRA_FIELDS}
        for k in range(i + 1, i + 1 + n):
            text = lines[k].rstrip("\r\n")
            if text.startswith("#"):
                raise InputError(f"{n} data records after the header (NUMLEV)", file=path, row=k + 1, found="a header")
            for name, sl in _IGRA_FIELDS.items():
                rec[name].append(_igra_int(text, sl, path, k + 1, name))
        a = {k: np.asarray(v, dtype=np.float64) for k, v in rec.items()}
        T = a["TEMP"] / 10.0 + 273.15
        when = (
            np.datetime64("NaT", "ns") if hour == 99 else np.datetime64(datetime.datetime(year, month, day, hour), "ns")
        )
        out.append(
            Sounding(
                p_Pa=a["PRESS"],
                gph_m=a["GPH"],
                T_K=T,
                q=_bolton_q(T, a["DPDP"] / 10.0, a["PRESS"]),
                drct_deg=a["WDIR"],
                speed_mps=a["WSPD"] / 10.0,
                lines=np.arange(i + 2, i + 2 + n),
                time=when,
                station=head[1:12].strip(),
                lat_deg=lat,
                lon_deg=lon,
                elevation_m=math.nan,
                fmt="igra2",
            )
        )
        i += 1 + n
    if not out:
        raise InputError("at least one sounding", file=path, found="no header record")
    return out


# --------------------------------------------------------------------------- to a profile
def read_soundings(path: str | Path, fmt: str | None = None) -> list[Sounding]:
    """Host-only. Every sounding of a Wyoming TEXT:LIST or IGRA2 file, in file order (fmt: one of
    FORMATS, or None to tell from the text). Raises InputError naming the file and line."""
    path = check_file(path, "an existing sounding file")
    fmt = sounding_format(path) if fmt is None else fmt
    if fmt not in FORMATS:
        raise InputError(f"a sounding format of {FORMATS}", column="format", found=fmt)
    return _read_wyoming(path) if fmt == "wyoming" else _read_igra2(path)


def _theta(T, p):
    return T * (1e5 / p) ** _KAPPA


def read_sounding(
    path: str | Path, time=None, fmt: str | None = None, superadiabatic: str = "error", index: int | None = None
) -> WeatherProfile:
    """Host-only. The profile of one sounding of a Wyoming TEXT:LIST or IGRA2 file (module
    docstring for the rules).

    time: the sounding's time (ISO text or datetime64), None for a file of one sounding;
    index: or the sounding's 0-based position in the file; superadiabatic: one of
    SUPERADIABATIC_RULES. Returns the levels in increasing altitude (geometric above MSL).
    Raises InputError naming the file (and line) for the problems of the module docstring, a time
    the file does not hold, or fewer than one level with a height.
    """
    if superadiabatic not in SUPERADIABATIC_RULES:
        raise InputError(f"one of {SUPERADIABATIC_RULES}", column="superadiabatic", found=superadiabatic)
    path = Path(path)
    all_ = read_soundings(path, fmt)
    if index is not None:
        if not 0 <= index < len(all_):
            raise InputError(f"a sounding index in 0..{len(all_) - 1}", file=path, column="index", found=index)
        s = all_[index]
    elif time is None:
        if len(all_) != 1:
            raise InputError(
                f"a time (the file holds {len(all_)} soundings: {', '.join(str(x.time) for x in all_[:4])}...)",
                file=path,
                column="time",
            )
        s = all_[0]
    else:
        when = parse_time(time)
        hits = [x for x in all_ if x.time == when]
        if not hits:
            raise InputError(
                f"the time of a sounding in the file ({', '.join(str(x.time) for x in all_[:6])})",
                file=path,
                column="time",
                found=str(when),
            )
        s = hits[0]
    return _profile(path, s, superadiabatic)


def _profile(path: Path, s: Sounding, superadiabatic: str) -> WeatherProfile:
    keep = np.isfinite(s.gph_m)
    no_height = int(np.sum(~keep))
    below = keep & (s.gph_m < s.elevation_m)  # NaN elevation: nothing below
    keep &= ~below
    if not np.any(keep):
        raise InputError("at least one level with a height above the station", file=path, found="none")
    idx = np.flatnonzero(keep)
    gph, ln = s.gph_m[idx], s.lines[idx]
    k = first_not_increasing(gph)
    if k is not None:
        raise InputError(
            f"heights strictly increasing level by level (previous level: {gph[k - 1]:g} m, line {ln[k - 1]})",
            file=path,
            row=int(ln[k]),
            column="height",
            found=float(gph[k]),
        )
    d, spd = s.drct_deg[idx], s.speed_mps[idx]
    for arr, ok, what, name in (
        (d, (d >= 0.0) & (d <= 360.0), "a wind direction in [0, 360] deg", "direction"),
        (spd, spd >= 0.0, "a wind speed >= 0", "speed"),
    ):
        wrong = np.flatnonzero(np.isfinite(arr) & ~ok)
        if wrong.size:
            raise InputError(what, file=path, row=int(ln[wrong[0]]), column=name, found=float(arr[wrong[0]]))
    T, p = s.T_K[idx].copy(), s.p_Pa[idx]
    has_air = np.isfinite(T) & np.isfinite(p)
    T[~has_air] = math.nan
    n_super, dropped = 0, 0
    prev: int | None = None
    for k in (int(j) for j in np.flatnonzero(has_air)):
        if prev is not None and _theta(T[k], p[k]) < _theta(T[prev], p[prev]) - SUPERADIABATIC_K:
            fall = _theta(T[prev], p[prev]) - _theta(T[k], p[k])
            if superadiabatic == "error":
                raise InputError(
                    f"no superadiabatic layer (potential temperature falling by at most {SUPERADIABATIC_K:g} K from "
                    f"line {ln[prev]}; superadiabatic='keep' or 'drop' to accept or leave out such a level)",
                    file=path,
                    row=int(ln[k]),
                    column="temperature",
                    found=f"a fall of {fall:.2f} K",
                )
            n_super += 1
            if superadiabatic == "drop":
                T[k] = math.nan
                dropped += 1
                continue
        prev = k
    north, east = wind_from_direction(d, spd)
    wind = np.stack([north, east, np.zeros(idx.size)], axis=1)
    wind[~(np.isfinite(d) & np.isfinite(spd))] = math.nan
    z = geometric_height(gph)
    when = "not given" if np.isnat(s.time) else f"{np.datetime_as_string(s.time, unit='s')} UTC"
    name = {"wyoming": "University of Wyoming TEXT:LIST", "igra2": "IGRA2"}[s.fmt]
    prov = {
        "source": f"{path.name} ({name} sounding)",
        "sha256": sha256(path),
        "site": f"station {s.station or '?'}, lat {s.lat_deg:.6g} deg, lon {s.lon_deg:.6g} deg"
        + ("" if math.isnan(s.elevation_m) else f", elevation {s.elevation_m:.6g} m"),
        "time": when,
        "altitude": "geopotential height (gpm) to geometric above MSL, z = r0 H / (r0 - H), r0 = 6356766 m (US76)",
        "wind": "from direction and speed: north = -s cos(dir), east = -s sin(dir), down = 0",
        "levels": (
            f"{idx.size} with a height ({int(np.sum(np.all(np.isfinite(wind), axis=1)))} with a wind, "
            f"{int(np.sum(np.isfinite(T)))} with temperature and pressure); left out: {no_height} without a height, "
            f"{int(np.sum(below))} below the station"
        ),
        "superadiabatic layers": f"{n_super} ({superadiabatic}"
        + (f", {dropped} temperatures left out)" if dropped else ")"),
    }
    q = s.q[idx].copy()
    q[~np.isfinite(T)] = math.nan
    return WeatherProfile(
        altitude_m=z, wind_N=wind, temperature_K=T, pressure_Pa=p, specific_humidity=q, provenance=prov
    )
