"""``taichi-launch weather``: an ERA5/GFS netCDF or a radiosonde sounding to wind and atmosphere
profiles (taichi_launch.inputs.weather_import)."""

from __future__ import annotations

import argparse
from pathlib import Path

from taichi_launch.cli.common import (
    log,
    number,
    reports_root,
    writable_folder,
)


def _site(text: str):
    """``LAT,LON[,H]`` [deg, deg, m] -> (lat, lon, h or None)."""
    parts = text.split(",")
    try:
        values = [float(x) for x in parts]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not all(v == v for v in values) or not -90.0 <= values[0] <= 90.0:
        raise argparse.ArgumentTypeError(f"expected LAT,LON[,H] (deg, deg, m; latitude in [-90, 90]), found {text!r}")
    return values[0], values[1], (values[2] if len(values) == 3 else None)


def add_weather(sub, common):
    w = sub.add_parser(
        "weather",
        parents=[common],
        help="real winds and air: ERA5/GFS netCDF or a radiosonde sounding to wind and atmosphere CSVs",
        description="Convert a weather file to the wind CSV and atmosphere CSV a campaign names "
        "(docs/formats.md, 'Real weather'): an ERA5 or GFS pressure-level netCDF at --site "
        "(bilinear) and --time (linear in time), or a University of Wyoming TEXT:LIST / IGRA2 "
        "sounding (at its station). --times writes one pair per time (a season) with winds.toml, the "
        "campaign lines that choose among them (dispersions.environment.wind_file). Provenance "
        "(file, sha256, site, time, interpolation) in each file's header.",
    )
    w.add_argument("file", metavar="FILE", help="ERA5/GFS netCDF (.nc), Wyoming TEXT:LIST or IGRA2 sounding text")
    w.add_argument("--site", type=_site, default=None, metavar="LAT,LON[,H]", help="site [deg, deg, m] (netCDF)")
    w.add_argument(
        "--time", default=None, metavar="ISO", help="UTC time, e.g. 2024-06-01T12:00 (default: the only one)"
    )
    w.add_argument(
        "--times",
        default=None,
        metavar="all|START/END[/STEP]",
        help="many times: every time in the file, the file's times in [START, END], or START, START+STEP, ... "
        "(netCDF; STEP as 6h, 1d)",
    )
    w.add_argument(
        "--time-rule",
        choices=["linear", "nearest"],
        default="linear",
        help="netCDF: between file times (default linear)",
    )
    w.add_argument("--frame", choices=["NED", "ENU"], default="NED", help="frame of the wind files (default NED)")
    w.add_argument(
        "--calm-above",
        type=number(float, 0.0, True, " [m] > 0"),
        default=None,
        metavar="H",
        help="add a row of zero wind at H [m] (default: none; above the top the run holds the top wind, counted)",
    )
    w.add_argument(
        "--above",
        choices=["us76", "hold"],
        default="us76",
        help="atmosphere above the data's top: US76 rows to 1,000 km (default) or none (the run holds the top's air)",
    )
    w.add_argument("--no-atmosphere", action="store_true", help="write the wind files only")
    w.add_argument(
        "--superadiabatic",
        choices=["error", "keep", "drop"],
        default="error",
        help="a sounding's superadiabatic layer: an error (default), kept, or its upper temperature left out",
    )
    w.add_argument("--out", default=None, metavar="DIR", help="output folder (default reports/weather/<file stem>)")
    w.add_argument("--force", action="store_true", help="write into a non-empty --out folder")
    w.set_defaults(func=cmd_weather)


def cmd_weather(args) -> int:
    """taichi-launch weather: write the profiles, print one line per file written and a summary."""
    import numpy as np

    from taichi_launch.inputs.weather_import import import_weather

    out = Path(args.out) if args.out else reports_root() / "weather" / Path(args.file).stem
    writable_folder(out, args.force)
    lat, lon, h = args.site if args.site else (None, None, None)
    done = import_weather(
        args.file,
        out,
        frame=args.frame,
        calm_above_m=args.calm_above,
        above=args.above,
        atmosphere=not args.no_atmosphere,
        lat_deg=lat,
        lon_deg=lon,
        site_h_m=h,
        time=args.time,
        times=args.times,
        time_rule=args.time_rule,
        superadiabatic=args.superadiabatic,
    )
    for d in done:
        p = d.profile
        ok = np.all(np.isfinite(p.wind_N), axis=1)
        top = float(np.max(np.linalg.norm(p.wind_N[ok], axis=1))) if ok.any() else float("nan")
        when = "untimed" if np.isnat(d.time) else np.datetime_as_string(d.time, unit="m")
        for key, value in p.provenance.items():  # -v: where each profile came from
            log.debug("%s %s: %s", when, key, value)
        print(
            f"{when}: {d.wind}{'' if d.atmosphere is None else ' ' + str(d.atmosphere)} "
            f"({int(ok.sum())} wind levels {p.altitude_m[0]:.0f}-{p.altitude_m[-1]:.0f} m, max wind {top:.1f} m/s)"
        )
    print(f"{len(done)} profile(s) from {Path(args.file).name} -> {out} (campaign lines: {out / 'winds.toml'})")
    return 0
