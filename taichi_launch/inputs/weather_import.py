"""``taichi-launch weather``: a weather file (ERA5/GFS netCDF, Wyoming or IGRA2 sounding) to the
wind and atmosphere CSV files a campaign names, one pair per time (issue 30, item 7).

For each time it writes ``wind_<time>.csv`` (``inputs.wind_csv``) and ``atmosphere_<time>.csv``
(``inputs.atmosphere_csv``), each with its provenance in ``# key: value`` lines; then
``profiles.csv`` (one row per time: the files, levels, top, strongest wind) and ``winds.toml``,
the campaign lines that fly them, paths relative to the output folder:

* one time: ``[environment] wind_file = ...`` and ``atmosphere_file = ...``;
* several (a season): ``[dispersions] environment.wind_file = { dist = "discrete", values = [...] }``
  (each member flies one of the times, equal shares; ``dist = "list"`` with ``members`` = the
  count flies each once, in order). The atmosphere is one per campaign: the lines name the first
  time's file, commented out.

"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_launch.errors import InputError
from taichi_launch.inputs import reanalysis, sounding
from taichi_launch.inputs.files import check_file
from taichi_launch.inputs.weather import ABOVE_RULES, WeatherProfile, parse_time, write_atmosphere_csv, write_wind_csv

log = logging.getLogger("taichi_launch")

__all__ = ["KINDS", "Imported", "file_kind", "parse_times", "profiles", "import_weather"]

#: What a weather file is: a netCDF of pressure levels or a sounding text.
KINDS = ("netcdf", "wyoming", "igra2")
_UNITS = {"s": 1, "min": 60, "m": 60, "h": 3600, "d": 86400}


@dataclass(frozen=True)
class Imported:
    """One time's written files: time (datetime64[ns] or NaT), wind and atmosphere paths, profile."""

    time: np.datetime64
    wind: Path
    atmosphere: Path | None
    profile: WeatherProfile


def file_kind(path: str | Path) -> str:
    """ "netcdf" (the file starts with netCDF-3's ``CDF`` or HDF5's signature, netCDF-4), else the
    sounding format (``sounding.sounding_format``)."""
    path = check_file(path, "an existing weather file (netCDF, Wyoming or IGRA2 sounding)")
    with open(path, "rb") as fh:
        head = fh.read(8)
    if head[:3] == b"CDF" or head == b"\x89HDF\r\n\x1a\n":
        return "netcdf"
    return sounding.sounding_format(path)


def parse_times(spec: str | None):
    """A ``--times`` text: ``None`` / ``"one"`` -> ("one", None); ``"all"`` -> ("all", None);
    ``"START/END"`` -> ("within", (start, end)) (the file's own times in [start, end]);
    ``"START/END/STEP"`` -> ("range", (start, end, step)) with STEP a number and s/min/h/d
    (``6h``): times start, start + step, ... <= end. Raises InputError naming the text."""
    if spec is None or spec == "one":
        return "one", None
    if spec == "all":
        return "all", None
    parts = spec.split("/")
    if len(parts) not in (2, 3):
        raise InputError(
            "'all', START/END or START/END/STEP (e.g. 2024-06-01/2024-06-30/1d)", column="--times", found=spec
        )
    start, end = parse_time(parts[0]), parse_time(parts[1])
    if end < start:
        raise InputError("an END not before START", column="--times", found=spec)
    if len(parts) == 2:
        return "within", (start, end)
    m = re.fullmatch(r"\s*(\d+(?:\.\d*)?)\s*(s|min|m|h|d)\s*", parts[2])
    if not m or float(m.group(1)) <= 0:
        raise InputError("a STEP such as 30min, 6h or 1d (> 0)", column="--times", found=parts[2])
    step = np.timedelta64(int(round(float(m.group(1)) * _UNITS[m.group(2)] * 1e9)), "ns")
    return "range", (start, end, step)


def _stamp(t: np.datetime64) -> str:
    if np.isnat(t):
        return "untimed"
    text = np.datetime_as_string(t, unit="s").replace("-", "").replace(":", "")
    return text[:-2] + "Z" if text.endswith("00") else text + "Z"


def profiles(
    path: str | Path,
    *,
    lat_deg: float | None = None,
    lon_deg: float | None = None,
    site_h_m: float | None = None,
    time=None,
    times: str | None = None,
    time_rule: str = "linear",
    superadiabatic: str = "error",
) -> list[tuple[np.datetime64, WeatherProfile]]:
    """Host-only. The (time, profile) pairs a weather file gives for ``time`` (one) or ``times``
    (:func:`parse_times`); a netCDF needs the site (lat_deg, lon_deg), a sounding is at its
    station. Raises InputError naming the file or option."""
    kind = file_kind(path)
    mode, arg = parse_times(times)
    if time is not None and mode != "one":
        raise InputError("either --time or --times, not both", column="--times", found=times)
    if kind == "netcdf":
        if lat_deg is None or lon_deg is None:
            raise InputError("a site LAT,LON for a netCDF file", file=path, column="--site", found="none")
        pl = reanalysis.open_pressure_levels(path, lat_deg, lon_deg)
        if mode == "one":
            wanted = [None if time is None else parse_time(time)]
        elif mode == "all":
            wanted = list(pl.times)
        elif mode == "within":
            wanted = [t for t in pl.times if arg[0] <= t <= arg[1]]
        else:
            wanted = list(np.arange(arg[0], arg[1] + np.timedelta64(1, "ns"), arg[2]))
        if not wanted:
            raise InputError(f"file times within {times}", file=path, column="--times", found="none")
        out = []
        for t in wanted:
            prof = reanalysis.read_reanalysis(pl, lat_deg, lon_deg, t, time_rule, site_h_m)
            out.append((pl.times[0] if t is None else t, prof))
        return out
    if lat_deg is not None or lon_deg is not None:
        log.warning("--site is not used for a sounding: %s is at its station (named in the files)", Path(path).name)
    every = sounding.read_soundings(path, kind)
    if mode == "one":
        prof = sounding.read_sounding(path, time, kind, superadiabatic)
        return [(parse_time(time) if time is not None else every[0].time, prof)]
    if mode == "range":
        raise InputError("'all' or START/END for a sounding file (it is not interpolated in time)", column="--times")
    idx = [i for i, s in enumerate(every) if mode == "all" or (not np.isnat(s.time) and arg[0] <= s.time <= arg[1])]
    if not idx:
        raise InputError(f"soundings within {times}", file=path, column="--times", found="none")
    return [(every[i].time, sounding.read_sounding(path, None, kind, superadiabatic, index=i)) for i in idx]


def import_weather(
    path: str | Path,
    out_dir: str | Path,
    *,
    frame: str = "NED",
    calm_above_m: float | None = None,
    above: str = "us76",
    atmosphere: bool = True,
    **kwargs,
) -> list[Imported]:
    """Host-only. Write the wind (and atmosphere) CSV of every time of :func:`profiles` (its
    keywords) into ``out_dir`` (created), with ``profiles.csv`` and ``winds.toml`` (module
    docstring). frame: "NED" or "ENU"; calm_above_m: a zero-wind row there
    (``weather.write_wind_csv``); above: one of ABOVE_RULES (``weather.atmosphere_rows``);
    atmosphere: False writes no atmosphere files."""
    if above not in ABOVE_RULES:
        raise InputError(f"one of {ABOVE_RULES}", column="--above", found=above)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    pairs = profiles(path, **kwargs)
    stamps = [_stamp(t) for t, _ in pairs]
    if len(set(stamps)) != len(stamps):
        stamps = [f"{s}_{i}" for i, s in enumerate(stamps)]
    done = []
    for (t, prof), stamp in zip(pairs, stamps):
        w = write_wind_csv(prof, out_dir / f"wind_{stamp}.csv", frame, calm_above_m)
        a = write_atmosphere_csv(prof, out_dir / f"atmosphere_{stamp}.csv", above) if atmosphere else None
        done.append(Imported(time=t, wind=w, atmosphere=a, profile=prof))
    _write_index(done, out_dir)
    _write_toml(done, out_dir, Path(path))
    return done


def _write_index(done: list[Imported], out_dir: Path) -> None:
    rows = ["time,wind_file,atmosphere_file,levels,bottom_m,top_m,max_wind_mps,max_wind_altitude_m"]
    for d in done:
        p = d.profile
        ok = np.all(np.isfinite(p.wind_N), axis=1)
        speed = np.linalg.norm(p.wind_N[ok], axis=1)
        k = int(np.argmax(speed)) if speed.size else 0
        rows.append(
            ",".join(
                [
                    "" if np.isnat(d.time) else np.datetime_as_string(d.time, unit="s"),
                    d.wind.name,
                    "" if d.atmosphere is None else d.atmosphere.name,
                    str(p.altitude_m.size),
                    f"{p.altitude_m[0]:.1f}",
                    f"{p.altitude_m[-1]:.1f}",
                    f"{speed[k]:.3f}" if speed.size else "",
                    f"{p.altitude_m[ok][k]:.1f}" if speed.size else "",
                ]
            )
        )
    (out_dir / "profiles.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")


def _write_toml(done: list[Imported], out_dir: Path, source: Path) -> None:
    prov = done[0].profile.provenance
    lines = [
        f"# {len(done)} profile(s) written by taichi-launch weather from {source.name}",
        f"# sha256 of {source.name}: {prov.get('sha256', '?')}",
        f"# site: {prov.get('site', '?')}",
        "# Paths are relative to this folder: a campaign file saved here can take these lines as they are",
        "# (elsewhere, make them relative to the campaign file or absolute).",
    ]
    atm = done[0].atmosphere
    if len(done) == 1:
        lines += ["[environment]", f'wind_file = "{done[0].wind.name}"']
        lines += [] if atm is None else [f'atmosphere_file = "{atm.name}"']
    else:
        values = ", ".join(f'"{d.wind.name}"' for d in done)
        lines += [
            '# each member flies one of the times (equal shares); dist = "list" with campaign.members =',
            f"# {len(done)} flies each time once, in order. A campaign has one atmosphere: pick a time's file.",
        ]
        lines += [] if atm is None else ["[environment]", f'# atmosphere_file = "{atm.name}"']
        lines += ["", "[dispersions]", f'environment.wind_file = {{ dist = "discrete", values = [{values}] }}']
    (out_dir / "winds.toml").write_text("\n".join(lines) + "\n", encoding="utf-8")
