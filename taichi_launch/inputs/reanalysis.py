"""ERA5 and GFS pressure-level netCDF files at a site and time (issue 30, item 7), through xarray
(the ``netcdf`` extra: ``pip install 'taichi-launch[netcdf]'``).

What is read (docs/formats.md, "Real weather"), one naming recognised per quantity:

==================  =====================================================================
quantity            variable names (first found)
==================  =====================================================================
eastward wind u     ``u`` (ERA5, cfgrib GFS), ``UGRD``, ``ugrdprs`` (NOMADS OPeNDAP GFS) [m/s]
northward wind v    ``v``, ``VGRD``, ``vgrdprs`` [m/s]
temperature         ``t``, ``TMP``, ``tmpprs`` [K]
height              ``z`` geopotential [m^2 s^-2] (ERA5); or geopotential height [gpm]
                    ``gh`` (cfgrib GFS), ``HGT``, ``hgtprs``
specific humidity   optional: ``q``, ``SPFH``, ``spfhprs`` [kg/kg] (rho with T_v); without it
                    the relative humidity ``r``, ``RH``, ``rhprs`` [%] gives it
                    (``weather.specific_humidity_from_rh``, ECMWF's mixed-phase saturation)
pressure level      ``pressure_level`` (new CDS), ``level`` (old CDS), ``isobaricInhPa``
                    (cfgrib), ``lev`` (NOMADS), ``plev``, ``isobaric``; hPa unless the
                    coordinate's ``units`` say Pa (``plev`` without units: Pa, CF's habit)
latitude            ``latitude``, ``lat`` [deg north], either order (ERA5: descending)
longitude           ``longitude``, ``lon`` [deg east], 0..360 or -180..180
time                ``valid_time`` (new CDS; cfgrib's valid time), else ``time``; a scalar
                    time is one time
==================  =====================================================================

Every other dimension must have size 1 (an ensemble ``number`` or ERA5's ``expver`` of size > 1
is an error: select one first).

Interpolation, both exact for fields linear in each coordinate:

* site: bilinear in latitude and longitude on the grid cell that holds the site (the longitude
  taken modulo 360; a global grid wraps between its last and first longitude); a site outside a
  regional grid is an error;
* time: ``"linear"`` between the two file times that bracket it (exact at a file time), or
  ``"nearest"`` (the nearest file time; halfway: the earlier); outside the file's times an error.

Each level's geopotential becomes a geometric altitude (``weather.geometric_from_geopotential``;
a height in gpm is H directly); the pressure of a level is the level itself. A level where u, v,
T or the height is missing (NaN, e.g. a fill value) at a corner of the cell is left out and
counted in the provenance; a missing humidity counts as dry air.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_launch.errors import InputError
from taichi_launch.inputs.files import check_file
from taichi_launch.inputs.weather import (
    WeatherProfile,
    first_not_increasing,
    geometric_from_geopotential,
    parse_time,
    sha256,
    specific_humidity_from_rh,
)
from taichi_launch.reference.atmosphere import geometric_height

__all__ = ["NAMES", "LEVEL_NAMES", "TIME_RULES", "open_pressure_levels", "PressureLevels", "read_reanalysis"]

#: quantity -> (variable names, kind): ``kind`` "phi" geopotential, "gpm" geopotential height.
NAMES: dict[str, tuple[tuple[str, str], ...]] = {
    "u": (("u", ""), ("UGRD", ""), ("ugrdprs", "")),
    "v": (("v", ""), ("VGRD", ""), ("vgrdprs", "")),
    "t": (("t", ""), ("TMP", ""), ("tmpprs", "")),
    "height": (("z", "phi"), ("gh", "gpm"), ("HGT", "gpm"), ("hgtprs", "gpm")),
    "q": (("q", ""), ("SPFH", ""), ("spfhprs", "")),
    "r": (("r", ""), ("RH", ""), ("rhprs", "")),
}
LEVEL_NAMES = ("pressure_level", "level", "isobaricInhPa", "lev", "plev", "isobaric")
LAT_NAMES = ("latitude", "lat")
LON_NAMES = ("longitude", "lon")
TIME_NAMES = ("valid_time", "time")
TIME_RULES = ("linear", "nearest")
_HPA_UNITS = ("hpa", "millibars", "millibar", "mbar", "mb", "hectopascal", "hectopascals")
_PA_UNITS = ("pa", "pascal", "pascals")


def _xarray():
    try:
        import xarray as xr
    except ImportError:  # pragma: no cover - the netcdf extra is in the test extra
        raise InputError(
            "the 'netcdf' extra for reading netCDF weather files (pip install 'taichi-launch[netcdf]')",
            found="xarray is not installed",
        ) from None
    return xr


@dataclass(frozen=True)
class PressureLevels:
    """The columns of a pressure-level file at one site, every time (only the four grid columns
    around the site are read from the file: a season of a global file fits in memory).

    fields: quantity -> (T, K) float64 array (time, level) interpolated bilinearly to the site,
        the quantities u, v, t, height (and q when present); NaN where a corner is missing.
    site: (lat_deg, lon_deg) as asked; cell: the provenance text of the cell and its weights.
    height_kind: "phi" (geopotential, m^2 s^-2) or "gpm" (geopotential height, m).
    pressure_Pa: (K,) level pressures [Pa]; lat_deg (J,), lon_deg (I,) the file's grid;
    times: (T,) datetime64[ns] valid times.
    names: quantity -> the file's variable name; coords: role -> the file's coordinate name.
    path: the file; kind: "ERA5" or "GFS" (from the variable names); sha256: of the file.
    """

    fields: dict[str, np.ndarray]
    site: tuple[float, float]
    cell: str
    height_kind: str
    pressure_Pa: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    times: np.ndarray
    names: dict[str, str]
    coords: dict[str, str]
    path: Path
    kind: str
    sha256: str


def _first(ds, names, what, path, required=True):
    for n in names:
        if n in ds.variables:
            return n
    if required:
        raise InputError(f"a {what} named one of {list(names)}", file=path, found=sorted(map(str, ds.variables)))
    return None


def _datetimes(values: np.ndarray, path: Path, name: str) -> np.ndarray:
    """datetime64[ns] of decoded times (cftime objects, as xarray gives for calendars numpy lacks,
    through their ISO text)."""
    if np.issubdtype(values.dtype, np.datetime64):
        return values.astype("datetime64[ns]")
    try:
        return np.array([np.datetime64(v.isoformat(), "ns") for v in values])
    except (AttributeError, ValueError, TypeError):
        raise InputError("times xarray decodes to dates (CF units 'hours since ...')", file=path, column=name) from None


def _level_pa(ds, name: str, path: Path) -> np.ndarray:
    values = np.asarray(ds[name].values, dtype=np.float64).ravel()
    units = str(ds[name].attrs.get("units", "")).strip().lower()
    if units in _HPA_UNITS:
        return values * 100.0
    if units in _PA_UNITS or (not units and name == "plev"):
        return values.copy()
    if not units:
        return values * 100.0  # the named coordinates of ERA5, cfgrib and NOMADS are hPa
    raise InputError(f"pressure-level units hPa or Pa on '{name}'", file=path, column=name, found=units)


def open_pressure_levels(path: str | Path, lat_deg: float, lon_deg: float) -> PressureLevels:
    """Host-only. Read the columns of an ERA5 or GFS pressure-level netCDF file at a site
    [deg] (module docstring), every time, bilinear in latitude and longitude.

    Raises InputError naming the file for: a file that is not netCDF, a missing variable or
    coordinate, a variable without the level/latitude/longitude dimensions, an extra dimension of
    size > 1, pressure units other than hPa/Pa, a grid or time axis that is not 1-D, and a site
    outside the grid.
    """
    path = check_file(path, "an existing netCDF file (ERA5 or GFS pressure levels)")
    xr = _xarray()
    with warnings.catch_warnings():  # NOMADS' "days since 1-1-1": xarray pads the year and says so
        warnings.simplefilter("ignore", xr.SerializationWarning)
        return _read_columns(xr, path, lat_deg, lon_deg)


def _read_columns(xr, path: Path, lat_deg: float, lon_deg: float) -> PressureLevels:
    """open_pressure_levels' work (its warnings filtered by it)."""
    try:
        ds = xr.open_dataset(path)
    except Exception as exc:  # noqa: BLE001 - any reader failure is a bad file, said in one line
        raise InputError(f"a netCDF file xarray can read ({type(exc).__name__}: {exc})", file=path) from None
    with ds:
        names = {q: _first(ds, [n for n, _ in NAMES[q]], f"{q} variable", path, q not in "qr") for q in NAMES}
        if names["q"] is not None:
            names["r"] = None  # the specific humidity when both are given
        kinds = {n: k for n, k in NAMES["height"]}
        coords = {
            "level": _first(ds, LEVEL_NAMES, "pressure-level coordinate", path),
            "lat": _first(ds, LAT_NAMES, "latitude coordinate", path),
            "lon": _first(ds, LON_NAMES, "longitude coordinate", path),
        }
        t_name = _first(ds, TIME_NAMES, "time coordinate", path, required=False)
        lat = np.asarray(ds[coords["lat"]].values, dtype=np.float64).ravel()
        lon = np.asarray(ds[coords["lon"]].values, dtype=np.float64).ravel()
        j0, j1, wj = _bracket(lat, float(lat_deg), "site latitude", path, "lat_deg")
        i0, i1, wi = _lon_bracket(lon, float(lon_deg), path, "lon_deg")
        # the cell as one block read per variable (a chunked, compressed file inflates each chunk once):
        # the two latitudes are neighbours in the file; the longitudes too unless the grid wraps
        js, is_ = sorted({j0, j1}), sorted({i0, i1})
        lat_sel = slice(js[0], js[-1] + 1)
        lon_sel = slice(is_[0], is_[-1] + 1) if is_[-1] - is_[0] <= 1 else is_
        corners = [(j0, i0, (1.0 - wj) * (1.0 - wi)), (j0, i1, (1.0 - wj) * wi), (j1, i0, wj * (1.0 - wi))]
        corners.append((j1, i1, wj * wi))
        fields = {}
        t_dim = None
        for q, name in names.items():
            if name is None:
                continue
            da = ds[name]
            dims = list(da.dims)
            role_dims = {}
            for role in ("level", "lat", "lon"):
                cdims = ds[coords[role]].dims
                if len(cdims) != 1 or cdims[0] not in dims:
                    raise InputError(
                        f"'{name}' over the 1-D coordinate '{coords[role]}'", file=path, column=name, found=dims
                    )
                role_dims[role] = cdims[0]
            rest = [d for d in dims if d not in role_dims.values()]
            tdims = [d for d in rest if t_name is not None and d in ds[t_name].dims]
            if len(tdims) > 1:
                raise InputError("one time dimension", file=path, column=name, found=tdims)
            for d in rest:
                if d not in tdims and da.sizes[d] != 1:
                    raise InputError(
                        f"dimensions (time, level, latitude, longitude) only; select one '{d}' first",
                        file=path,
                        column=name,
                        found=f"'{d}' of size {da.sizes[d]}",
                    )
            da = da.squeeze([d for d in rest if d not in tdims])
            if tdims:
                t_dim = tdims[0]
            order = ([t_dim] if tdims else []) + [role_dims["level"], role_dims["lat"], role_dims["lon"]]
            block = da.isel({role_dims["lat"]: lat_sel, role_dims["lon"]: lon_sel}).transpose(*order)
            values = np.asarray(block.values, dtype=np.float64)  # (T, K, 1|2, 1|2): only the cell is read
            arr = 0.0
            for j, i, w in corners:
                arr = arr + w * values[..., js.index(j), is_.index(i)]
            fields[q] = np.asarray(arr) if tdims else np.asarray(arr)[None]
        sizes = {q: a.shape[0] for q, a in fields.items()}
        if len(set(sizes.values())) != 1:
            raise InputError("the same times in every variable", file=path, found=sizes)
        if t_name is None:
            raise InputError(f"a time coordinate named one of {list(TIME_NAMES)}", file=path, found="none")
        tv = ds[t_name]
        times = _datetimes(np.asarray(tv.values).ravel(), path, t_name)
        if t_dim is None and times.size != 1:
            raise InputError("a scalar time or a time dimension of the variables", file=path, column=t_name)
        coords["time"] = t_name
        levels = _level_pa(ds, coords["level"], path)
    cell = (
        f"bilinear in lat/lon: lat {lat[j0]:g}/{lat[j1]:g} x {1 - wj:.6g}/{wj:.6g}, "
        f"lon {lon[i0]:g}/{lon[i1]:g} x {1 - wi:.6g}/{wi:.6g}"
    )
    kind = "ERA5" if names["height"] == "z" else "GFS"
    return PressureLevels(
        fields=fields,
        site=(float(lat_deg), float(lon_deg)),
        cell=cell,
        height_kind=kinds[names["height"]],
        pressure_Pa=levels,
        lat_deg=lat,
        lon_deg=lon,
        times=times,
        names={q: n for q, n in names.items() if n is not None},
        coords=coords,
        path=Path(path),
        kind=kind,
        sha256=sha256(path),
    )


# --------------------------------------------------------------------------- interpolation weights
def _bracket(grid: np.ndarray, x: float, what: str, path: Path, column: str):
    """(i0, i1, w1) on an increasing or decreasing 1-D grid: x = (1 - w1) grid[i0] + w1 grid[i1]."""
    order = np.argsort(grid, kind="stable")
    g = grid[order]
    if g.size == 1:
        if x != g[0]:
            raise InputError(f"a {what} at the file's only value {float(g[0])!r}", file=path, column=column, found=x)
        return int(order[0]), int(order[0]), 0.0
    if not g[0] <= x <= g[-1]:
        raise InputError(
            f"a {what} within the file's [{float(g[0])!r}, {float(g[-1])!r}]", file=path, column=column, found=x
        )
    j = min(int(np.searchsorted(g, x, side="right")) - 1, g.size - 2)
    w = (x - g[j]) / (g[j + 1] - g[j])
    return int(order[j]), int(order[j + 1]), float(w)


def _lon_bracket(lon: np.ndarray, x: float, path: Path, column: str):
    """As _bracket for longitudes: x taken modulo 360 into the grid's range; a global grid (its
    spacing closes the circle) wraps between its last and first longitude."""
    order = np.argsort(lon, kind="stable")
    g = lon[order]
    lo = g[0]
    xm = lo + (x - lo) % 360.0
    if g.size == 1 or xm <= g[-1]:
        return _bracket(lon, float(xm), "site longitude", path, column)
    step = np.diff(g)
    gap = lo + 360.0 - g[-1]
    if g.size >= 2 and gap > 0 and np.isclose(gap, np.median(step), rtol=1e-6, atol=1e-9):
        return int(order[-1]), int(order[0]), float((xm - g[-1]) / gap)
    raise InputError(
        f"a site longitude within the file's [{float(g[0])!r}, {float(g[-1])!r}] deg (modulo 360)",
        file=path,
        column=column,
        found=x,
    )


def _time_weights(times: np.ndarray, when: np.datetime64, rule: str, path: Path, column: str):
    """[(index, weight), ...] of the file times that give ``when`` by ``rule``."""
    if rule not in TIME_RULES:
        raise InputError(f"a time rule of {TIME_RULES}", column="time_rule", found=rule)
    ns = times.astype("datetime64[ns]").astype(np.int64)
    base = int(ns.min())  # from the first time: float64 holds the nanoseconds exactly (< 104 days apart)
    t = (ns - base).astype(np.float64)
    x = float(int(np.asarray(when, dtype="datetime64[ns]").astype(np.int64)) - base)
    shown = [str(times.min()), str(times.max())]
    if not t.min() <= x <= t.max():
        raise InputError(f"a time within the file's [{shown[0]}, {shown[1]}]", file=path, column=column, found=when)
    i0, i1, w = _bracket(t, x, "time", path, column)
    if rule == "nearest":
        return [(i1 if w > 0.5 else i0, 1.0)]
    return [(i0, 1.0 - w), (i1, w)] if w > 0.0 and i1 != i0 else [(i0, 1.0)]


def _at_time(f: np.ndarray, tw) -> np.ndarray:
    """(K,) a (T, K) column at the time: the sum over the time weights."""
    out = np.zeros(f.shape[1])
    for ti, wt in tw:
        out = out + wt * f[ti]
    return out


def read_reanalysis(
    source: str | Path | PressureLevels,
    lat_deg: float,
    lon_deg: float,
    time=None,
    time_rule: str = "linear",
    site_h_m: float | None = None,
) -> WeatherProfile:
    """Host-only. The profile of an ERA5/GFS pressure-level file at a site and time.

    source: the file, or what :func:`open_pressure_levels` read from it at this site (to read
    many times from one reading).
    lat_deg, lon_deg: the site [deg]; time: a datetime64 / ISO text (None: the file's only time);
    time_rule: "linear" or "nearest"; site_h_m: the site's height [m] (provenance only: the
    levels below it are counted).
    Returns the levels from the highest pressure up (geometric altitude increasing). Raises
    InputError naming the file for a site or time outside the file, altitudes that do not
    increase with falling pressure, or fewer than two complete levels.
    """
    pl = source if isinstance(source, PressureLevels) else open_pressure_levels(source, lat_deg, lon_deg)
    path = pl.path
    if pl.site != (float(lat_deg), float(lon_deg)):
        raise ValueError(f"the columns were read at {pl.site}, not at ({lat_deg}, {lon_deg})")
    if time is None:
        if pl.times.size != 1:
            raise InputError(
                f"a time (the file has {pl.times.size}: {pl.times[0]} .. {pl.times[-1]})", file=path, column="time"
            )
        when = pl.times[0]
    else:
        when = parse_time(time)
    tw = _time_weights(pl.times, when, time_rule, path, "time")
    at = {q: _at_time(f, tw) for q, f in pl.fields.items()}
    height = at["height"]
    z = geometric_from_geopotential(height) if pl.height_kind == "phi" else geometric_height(height)
    order = np.argsort(-pl.pressure_Pa, kind="stable")  # highest pressure (lowest level) first
    complete = np.all([np.isfinite(at[q]) for q in ("u", "v", "t", "height")], axis=0)
    dropped = [f"{pl.pressure_Pa[k] / 100.0:g} hPa" for k in order if not complete[k]]
    order = order[complete[order]]
    if order.size < 2:
        raise InputError("at least two levels with u, v, t and height at the site", file=path, found=order.size)
    z, p = z[order], pl.pressure_Pa[order]
    k = first_not_increasing(z)
    if k is not None:
        raise InputError(
            f"heights increasing as the pressure falls (at {p[k - 1] / 100.0:g} hPa: {z[k - 1]:.2f} m)",
            file=path,
            column=pl.names["height"],
            found=f"{z[k]:.2f} m at {p[k] / 100.0:g} hPa",
        )
    wind = np.stack([at["v"][order], at["u"][order], np.zeros(order.size)], axis=1)
    if "q" in at:
        q = at["q"][order]
    elif "r" in at:
        q = specific_humidity_from_rh(at["r"][order], at["t"][order], pl.pressure_Pa[order])
    else:
        q = None
    times = ", ".join(f"{np.datetime_as_string(pl.times[i], unit='s')} x {w:.6g}" for i, w in tw)
    prov = {
        "source": f"{pl.path.name} ({pl.kind} pressure levels, netCDF)",
        "sha256": pl.sha256,
        "site": f"lat {float(lat_deg):.6g} deg, lon {float(lon_deg):.6g} deg"
        + ("" if site_h_m is None else f", h {float(site_h_m):.6g} m"),
        "time": f"{np.datetime_as_string(when, unit='s')} UTC ({time_rule} in time: {times})",
        "variables": ", ".join(f"{q}={n}" for q, n in pl.names.items()) + f", level={pl.coords['level']}",
        "interpolation": pl.cell,
        "altitude": (
            ("geopotential z / g0" if pl.height_kind == "phi" else "geopotential height (gpm)")
            + " to geometric above MSL, z = r0 H / (r0 - H), r0 = 6356766 m (US76)"
        ),
        "wind": "north = v, east = u (the direction the air moves), down = 0",
        "levels": (
            f"{order.size} ({p[0] / 100.0:g} hPa at {z[0]:.1f} m to {p[-1] / 100.0:g} hPa at {z[-1]:.1f} m)"
            + (f"; left out, incomplete at the site: {', '.join(dropped)}" if dropped else "")
        ),
    }
    if site_h_m is not None:
        prov["levels below the site"] = f"{int(np.sum(z < site_h_m))} (the model's values below its ground)"
    return WeatherProfile(
        altitude_m=z,
        wind_N=wind,
        temperature_K=at["t"][order],
        pressure_Pa=p,
        specific_humidity=q,
        provenance=prov,
    )
