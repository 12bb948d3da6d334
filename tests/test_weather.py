"""Real weather in (issue 30, item 7): ERA5/GFS pressure-level netCDF and radiosonde soundings to
the project's wind and atmosphere files, with provenance.

Truth, none of it computed by the code under test:

* synthetic files written here in the real conventions (ERA5 old and new CDS naming, cfgrib GFS,
  NOMADS OPeNDAP GFS) holding fields linear in latitude, longitude and time (bilinear and linear
  interpolation reproduce them exactly) and a geopotential from the closed-form hypsometric
  integral of a temperature linear in ln p (dPhi = -R_d T d ln p);
* the geopotential-to-geometric conversion against the formula written here and against the
  ``ussa1976`` package's ``to_altitude``; air from US76 (``ussa1976.compute``) written as
  pressure levels and read back;
* the knots/direction conversion against hand values; a Wyoming and an IGRA2 sounding written here;
* the round trip: the written files read by the project's loaders, a campaign choosing among
  them, and a flight on the numpy backend whose recorded wind and density are the analytic ones.
"""

import math

import numpy as np
import pytest
import ussa1976
import xarray as xr

from taichi_launch import api, cli
from taichi_launch.errors import InputError
from taichi_launch.inputs import reanalysis, sounding, weather
from taichi_launch.inputs.atmosphere_csv import load_atmosphere_csv
from taichi_launch.inputs.weather_import import import_weather, parse_times
from taichi_launch.inputs.wind_csv import load_wind_csv

G0 = 9.80665
R_D = 8.31432 / 28.9644e-3
R0 = 6356766.0  # US76's Earth radius for geopotential height
ERA5_LEVELS = np.array(
    [1, 2, 3, 5, 7, 10, 20, 30, 50, 70, 100, 125, 150, 175, 200, 225, 250, 300, 350, 400, 450, 500, 550, 600, 650]
    + [700, 750, 775, 800, 825, 850, 875, 900, 925, 950, 975, 1000],
    dtype=np.float64,
)
T0 = np.datetime64("2024-06-01T00:00", "ns")


# --------------------------------------------------------------------------- analytic fields
def _hours(t):
    return (np.asarray(t, dtype="datetime64[ns]") - T0) / np.timedelta64(1, "h")


def u_true(p_hPa, lat, lon, hours):
    return 5.0 + 0.3 * lat - 0.2 * lon + 0.01 * (1000.0 - p_hPa) + 0.25 * hours


def v_true(p_hPa, lat, lon, hours):
    return -3.0 + 0.1 * lat + 0.05 * lon - 0.004 * (1000.0 - p_hPa) - 0.1 * hours


def t_true(p_hPa, lat, lon, hours):
    """T linear in ln p (and in lat, lon, time): 180 K at 1 hPa to ~250 K at 1000 hPa."""
    return 180.0 + 0.1 * lat + 0.02 * lon + 0.05 * hours + 10.0 * np.log(p_hPa)


def phi_true(p_hPa, lat, lon, hours):
    """Geopotential [m^2 s^-2]: Phi(1000 hPa) = g0 (100 + 2 lat) plus the exact hypsometric
    integral of t_true: Phi = Phi_1000 - R_d [a x + 5 x^2] ... with x = ln(p / 1000 hPa)."""
    a = 180.0 + 0.1 * lat + 0.02 * lon + 0.05 * hours
    x1, x = np.log(1000.0), np.log(p_hPa)
    integral = a * (x - x1) + 5.0 * (x**2 - x1**2)  # int_{ln 1000}^{ln p} (a + 10 s) ds
    return G0 * (100.0 + 2.0 * lat) - R_D * integral


def q_true(p_hPa, lat, lon, hours):
    return 1e-3 * (1.0 + 0.01 * lat) * (p_hPa / 1000.0) + 1e-5 * hours


def _grid_fields(levels, lat, lon, times, lon_for_field=None):
    P, T, J, I = np.meshgrid(
        levels, _hours(times), lat, lon if lon_for_field is None else lon_for_field, indexing="ij"
    )  # (K, T, J, I)
    out = {}
    for name, f in (("u", u_true), ("v", v_true), ("t", t_true), ("z", phi_true), ("q", q_true)):
        out[name] = np.moveaxis(f(P, J, I, T), 0, 1)  # (T, K, J, I)
    return out


def write_era5(path, naming="new", lat=None, lon=None, times=None, levels=ERA5_LEVELS, humidity=True):
    """An ERA5 pressure-level file as the CDS writes it: latitude descending; new CDS
    (valid_time, pressure_level, number/expver scalars) or old (time, level)."""
    lat = np.arange(10.0, -0.5, -0.5) if lat is None else lat
    lon = np.arange(300.0, 306.0, 0.5) if lon is None else lon
    times = T0 + np.arange(4) * np.timedelta64(6, "h") if times is None else times
    f = _grid_fields(levels, lat, lon, times, np.where(lon > 180.0, lon - 360.0, lon))
    tname, lname = ("valid_time", "pressure_level") if naming == "new" else ("time", "level")
    dims = (tname, lname, "latitude", "longitude")
    units = {"u": "m s**-1", "v": "m s**-1", "t": "K", "z": "m**2 s**-2", "q": "kg kg**-1"}
    ds = xr.Dataset(
        {k: (dims, f[k], {"units": units[k]}) for k in ("u", "v", "t", "z", "q") if humidity or k != "q"},
        coords={
            tname: times,
            lname: (lname, levels, {"units": "hPa" if naming == "new" else "millibars"}),
            "latitude": ("latitude", lat, {"units": "degrees_north"}),
            "longitude": ("longitude", lon, {"units": "degrees_east"}),
        },
    )
    if naming == "new":
        ds = ds.assign_coords(number=0, expver="0001")
    ds.to_netcdf(path)
    return path


def _site_lon(lon):
    """The analytic fields use longitudes in -180..180."""
    return lon - 360.0 if lon > 180.0 else lon


# --------------------------------------------------------------------------- conversions
def test_geopotential_to_geometric_against_the_formula_and_ussa1976():
    phi = np.array([0.0, 9806.65, 98066.5, 490332.5, 980665.0])
    H = phi / G0
    expected = 6356766.0 * H / (6356766.0 - H)
    np.testing.assert_allclose(weather.geometric_from_geopotential(phi), expected, rtol=1e-15)
    np.testing.assert_allclose(weather.geometric_from_geopotential(phi), ussa1976.core.to_altitude(H), rtol=1e-14)
    # 47 km of geopotential height is 47,350.09 m geometric (the US76 layer base, 47.35 km)
    assert weather.geometric_from_geopotential(47000.0 * G0) == pytest.approx(47350.092, abs=1e-3)


def test_direction_and_knots_by_hand():
    # from the north at 10 kt: the air moves south
    n, e = weather.wind_from_direction(0.0, 10.0 * sounding.KNOT)
    assert (n, e) == pytest.approx((-5.144444444444, 0.0), abs=1e-9)
    # from the west (270 deg) at 20 m/s: a westerly, blowing towards the east
    n, e = weather.wind_from_direction(270.0, 20.0)
    assert n == pytest.approx(0.0, abs=1e-12) and e == pytest.approx(20.0, rel=1e-15)
    # from the south-east (135 deg) at sqrt(2): towards the north-west, north +1, east -1
    n, e = weather.wind_from_direction(135.0, math.sqrt(2.0))
    assert (n, e) == pytest.approx((1.0, -1.0), rel=1e-14)
    assert sounding.KNOT == 0.5144444444444445


def test_density_and_sound_speed_dry_and_moist():
    assert weather.R_DRY == pytest.approx(287.0531, abs=1e-4)
    assert float(weather.air_density(101325.0, 288.15)) == pytest.approx(1.225, rel=1e-4)  # US76 sea level
    assert float(weather.sound_speed(288.15)) == pytest.approx(340.294, rel=1e-5)
    q = 0.01  # T_v = T (1 + 0.6078 q): moist air is lighter
    tv = 300.0 * (1.0 + (28.9644 / 18.01528 - 1.0) * q)
    assert float(weather.air_density(1e5, 300.0, q)) == pytest.approx(1e5 / (R_D * tv), rel=1e-15)


def test_extension_down_is_hydrostatic_with_the_lowest_lapse_rate():
    # US76's first layer: from 1 km down to 0 m with L = -6.5 K/km gives 288.15 K and 101325 Pa
    T1, p1, _, _ = (float(x) for x in weather.us76(1000.0))
    T2, _, _, _ = (float(x) for x in weather.us76(2000.0))
    T, p = weather.extend_down(1000.0, 2000.0, T1, T2, p1)
    assert T == pytest.approx(288.15, rel=1e-12) and p == pytest.approx(101325.0, rel=1e-9)


# --------------------------------------------------------------------------- ERA5
@pytest.mark.parametrize("naming", ["new", "old"])
def test_era5_at_site_and_time_equals_the_analytic_fields(tmp_path, naming):
    f = write_era5(tmp_path / f"era5_{naming}.nc", naming)
    lat, lon, when = 4.37, -57.83, T0 + np.timedelta64(8 * 3600 + 1234, "s")  # 302.17 deg east
    prof = reanalysis.read_reanalysis(f, lat, lon, when)
    hours = float(_hours(when))
    p = ERA5_LEVELS[::-1]  # lowest level (1000 hPa) first
    np.testing.assert_allclose(prof.pressure_Pa, p * 100.0, rtol=0)
    np.testing.assert_allclose(prof.wind_N[:, 0], v_true(p, lat, lon, hours), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(prof.wind_N[:, 1], u_true(p, lat, lon, hours), rtol=1e-12, atol=1e-12)
    assert np.all(prof.wind_N[:, 2] == 0.0)
    np.testing.assert_allclose(prof.temperature_K, t_true(p, lat, lon, hours), rtol=1e-12)
    H = phi_true(p, lat, lon, hours) / G0
    np.testing.assert_allclose(prof.altitude_m, 6356766.0 * H / (6356766.0 - H), rtol=1e-12)
    np.testing.assert_allclose(prof.specific_humidity, q_true(p, lat, lon, hours), rtol=1e-10)
    tv = t_true(p, lat, lon, hours) * (1.0 + (28.9644 / 18.01528 - 1.0) * q_true(p, lat, lon, hours))
    np.testing.assert_allclose(prof.density_kg_m3, p * 100.0 / (R_D * tv), rtol=1e-12)
    np.testing.assert_allclose(prof.speed_of_sound_mps, np.sqrt(1.4 * R_D * tv), rtol=1e-12)
    assert prof.altitude_m[-1] > 40e3 and prof.altitude_m[0] == pytest.approx(
        6356766.0 * (100 + 2 * lat) / (6356766.0 - 100 - 2 * lat), rel=1e-12
    )
    pv = prof.provenance
    assert pv["source"].startswith(f.name) and "ERA5" in pv["source"]
    assert pv["sha256"] == weather.sha256(f) and len(pv["sha256"]) == 64
    assert "2024-06-01T08:20:34" in pv["time"] and "lat 4.37" in pv["site"]


def test_era5_at_a_file_time_and_nearest_rule(tmp_path):
    f = write_era5(tmp_path / "e.nc")
    p = ERA5_LEVELS[::-1]
    at = reanalysis.read_reanalysis(f, 2.0, 301.0, "2024-06-01T12:00Z")  # a grid node and a file time
    np.testing.assert_array_equal(at.wind_N[:, 1], u_true(p, 2.0, -59.0, 12.0))  # exact: weights 1 and 0
    near = reanalysis.read_reanalysis(f, 2.0, 301.0, "2024-06-01T14:59", time_rule="nearest")
    np.testing.assert_array_equal(near.wind_N[:, 1], at.wind_N[:, 1])
    half = reanalysis.read_reanalysis(f, 2.0, 301.0, "2024-06-01T15:00", time_rule="nearest")  # halfway: earlier
    np.testing.assert_array_equal(half.wind_N[:, 1], at.wind_N[:, 1])
    later = reanalysis.read_reanalysis(f, 2.0, 301.0, "2024-06-01T15:01", time_rule="nearest")
    np.testing.assert_array_equal(later.wind_N[:, 1], u_true(p, 2.0, -59.0, 18.0))


def test_a_global_grid_wraps_in_longitude(tmp_path):
    lon = np.arange(0.0, 360.0, 10.0)
    f = write_era5(tmp_path / "g.nc", lat=np.array([30.0, 0.0, -30.0]), lon=lon, levels=np.array([1000.0, 500.0]))
    with xr.open_dataset(f) as opened:
        ds = opened.load()
    for site_lon in (-3.0, 357.0):
        prof = reanalysis.read_reanalysis(f, 0.0, site_lon, T0)
        at350 = ds["u"].sel(longitude=350.0, latitude=0.0).isel(valid_time=0).values
        at0 = ds["u"].sel(longitude=0.0, latitude=0.0).isel(valid_time=0).values  # 1000, 500 hPa: lowest first
        np.testing.assert_allclose(prof.wind_N[:, 1], 0.3 * at350 + 0.7 * at0, rtol=1e-14)  # 357 = 350 + 0.7 x 10
    # a -180..180 grid takes a 0..360 site longitude
    g2 = write_era5(tmp_path / "g2.nc", lon=np.arange(-60.0, -54.0, 0.5))
    a = reanalysis.read_reanalysis(g2, 3.0, 302.25, T0).wind_N
    np.testing.assert_allclose(a[:, 1], u_true(ERA5_LEVELS[::-1], 3.0, -57.75, 0.0), rtol=1e-12)


def test_ussa1976_air_as_pressure_levels_comes_back(tmp_path):
    """US76 (the ussa1976 package) at 30 geometric altitudes written as an ERA5 file (levels at
    its pressures, z its geopotential): altitude, density and speed of sound come back."""
    z = np.linspace(500.0, 48e3, 30)
    ds = ussa1976.compute(z=z, variables=["t", "p", "rho", "cs"])
    levels = ds["p"].values / 100.0
    H = ussa1976.core.to_geopotential_height(z)
    shape = (1, z.size, 2, 2)
    fields = {
        "u": np.zeros(shape),
        "v": np.zeros(shape),
        "t": np.broadcast_to(ds["t"].values[None, :, None, None], shape),
        "z": np.broadcast_to((H * G0)[None, :, None, None], shape),
    }
    dims = ("valid_time", "pressure_level", "latitude", "longitude")
    xr.Dataset(
        {k: (dims, v) for k, v in fields.items()},
        coords={"valid_time": [T0], "pressure_level": levels, "latitude": [1.0, 0.0], "longitude": [0.0, 1.0]},
    ).to_netcdf(tmp_path / "us76.nc")
    prof = reanalysis.read_reanalysis(tmp_path / "us76.nc", 0.5, 0.5, None)
    np.testing.assert_allclose(prof.altitude_m, z, rtol=1e-12)
    # ussa1976's M0 is 28.964425e-3 (summed from its composition), the standard's 28.9644e-3: 9e-7
    np.testing.assert_allclose(prof.density_kg_m3, ds["rho"].values, rtol=2e-6)
    np.testing.assert_allclose(prof.speed_of_sound_mps, ds["cs"].values, rtol=1e-6)
    # written and loaded: the project's table at the rows equals the profile, US76 above the top
    path = weather.write_atmosphere_csv(prof, tmp_path / "atm.csv")
    tab = load_atmosphere_csv(path)
    np.testing.assert_allclose(tab.rho[np.round(z).astype(int)], prof.density_kg_m3, rtol=2e-4)  # z rounded to 1 m
    _, _, rho80, a80 = weather.us76(80e3)
    assert tab.rho[80_000] == pytest.approx(float(rho80), rel=1e-12) and tab.h_max == 1_000_000.0
    text = path.read_text()
    assert "# atmosphere below the lowest level: extended from 500.0 m down to 0 m" in text
    # the extension below 500 m follows US76's lapse rate: sea level 1.225 kg/m^3
    assert tab.rho[0] == pytest.approx(1.225, rel=2e-4)


# --------------------------------------------------------------------------- GFS
def test_gfs_cfgrib_and_nomads_names(tmp_path):
    lat, lon = np.array([0.0, 2.5, 5.0]), np.array([300.0, 302.5, 305.0])
    levels = np.array([1000.0, 850.0, 500.0, 250.0, 100.0, 10.0])
    when = T0 + np.timedelta64(3, "h")
    f = _grid_fields(levels, lat, lon, np.array([when]), lon - 360.0)
    gh = f["z"] / G0  # geopotential height, gpm
    dims3 = ("isobaricInhPa", "latitude", "longitude")
    xr.Dataset(
        {"u": (dims3, f["u"][0]), "v": (dims3, f["v"][0]), "t": (dims3, f["t"][0]), "gh": (dims3, gh[0])},
        coords={
            "isobaricInhPa": ("isobaricInhPa", levels, {"units": "hPa"}),
            "latitude": lat,
            "longitude": lon,
            "time": T0,
            "step": np.timedelta64(3, "h"),
            "valid_time": when,
        },
    ).to_netcdf(tmp_path / "gfs_cfgrib.nc")
    site = (1.3, -57.9)
    p = levels
    a = reanalysis.read_reanalysis(tmp_path / "gfs_cfgrib.nc", *site)  # its only (valid) time
    np.testing.assert_allclose(a.wind_N[:, 1], u_true(p, *site, 3.0), rtol=1e-12)
    H = phi_true(p, *site, 3.0) / G0
    np.testing.assert_allclose(a.altitude_m, 6356766.0 * H / (6356766.0 - H), rtol=1e-12)
    assert "GFS" in a.provenance["source"] and "height=gh" in a.provenance["variables"]
    # NOMADS OPeNDAP: lat ascending, lev in millibars, fill values where spfh stops (100 hPa and up)
    spfh = f["q"].copy()
    spfh[:, levels <= 100.0] = 9.999e20
    dims = ("time", "lev", "lat", "lon")
    ds = xr.Dataset(
        {
            "ugrdprs": (dims, f["u"]),
            "vgrdprs": (dims, f["v"]),
            "tmpprs": (dims, f["t"]),
            "hgtprs": (dims, gh),
            "spfhprs": (dims, spfh, {"missing_value": 9.999e20}),
        },
        coords={"time": [when], "lev": ("lev", levels, {"units": "millibar"}), "lat": lat, "lon": lon},
    )
    ds["time"].encoding["units"] = "days since 1-1-1 00:00:0.0"  # as NOMADS writes it
    ds["spfhprs"].encoding["_FillValue"] = 9.999e20
    with pytest.warns(xr.SerializationWarning, match="Ambiguous reference date"):  # xarray writing it
        ds.to_netcdf(tmp_path / "gfs_nomads.nc")
    b = reanalysis.read_reanalysis(tmp_path / "gfs_nomads.nc", *site, when)
    np.testing.assert_allclose(b.wind_N, a.wind_N, rtol=1e-12)
    assert np.isnan(b.specific_humidity[-2:]).all() and np.isfinite(b.specific_humidity[:-2]).all()
    np.testing.assert_allclose(b.density_kg_m3[-2:], p[-2:] * 100.0 / (R_D * b.temperature_K[-2:]), rtol=1e-12)


# --------------------------------------------------------------------------- errors
def test_reanalysis_errors_name_the_file_and_what_was_expected(tmp_path):
    f = write_era5(tmp_path / "e.nc")
    cases = [
        (dict(lat_deg=20.0, lon_deg=302.0, time=T0), "site latitude within the file's [0.0, 10.0]"),
        (dict(lat_deg=2.0, lon_deg=10.0, time=T0), "site longitude within the file's [300.0, 305.5]"),
        (dict(lat_deg=2.0, lon_deg=302.0, time="2024-06-02T00:00"), "a time within the file's"),
        (dict(lat_deg=2.0, lon_deg=302.0, time=None), "a time (the file has 4"),
        (dict(lat_deg=2.0, lon_deg=302.0, time="noon"), "an ISO 8601 UTC time"),
    ]
    for kw, text in cases:
        with pytest.raises(InputError) as err:
            reanalysis.read_reanalysis(f, **kw)
        assert text in str(err.value) and "\n" not in str(err.value)
    with xr.open_dataset(f) as opened:
        ds = opened.load()
    ds.drop_vars("t").to_netcdf(tmp_path / "no_t.nc")
    with pytest.raises(InputError, match=r"no_t\.nc.*a t variable named one of \['t', 'TMP', 'tmpprs'\]"):
        reanalysis.read_reanalysis(tmp_path / "no_t.nc", 2.0, 302.0, T0)
    ens = xr.concat([ds.drop_vars(["number"]), ds.drop_vars(["number"])], dim="number")
    ens.to_netcdf(tmp_path / "ens.nc")
    with pytest.raises(InputError, match=r"select one 'number' first.*size 2"):
        reanalysis.read_reanalysis(tmp_path / "ens.nc", 2.0, 302.0, T0)
    bad = ds.copy()
    bad["z"] = bad["z"].where(bad["pressure_level"] != 500.0, 0.0)
    bad.to_netcdf(tmp_path / "bad_z.nc")
    with pytest.raises(InputError, match=r"heights increasing as the pressure falls.*at 500 hPa"):
        reanalysis.read_reanalysis(tmp_path / "bad_z.nc", 2.0, 302.0, T0)
    (tmp_path / "text.nc").write_text("not netcdf")
    with pytest.raises(InputError, match=r"text\.nc.*a netCDF file xarray can read"):
        reanalysis.open_pressure_levels(tmp_path / "text.nc", 0.0, 0.0)
    with pytest.raises(InputError, match="no such file"):
        reanalysis.open_pressure_levels(tmp_path / "missing.nc", 0.0, 0.0)


# --------------------------------------------------------------------------- soundings
WYOMING = """<HTML>
<TITLE>University of Wyoming - Radiosonde Data</TITLE>
<BODY BGCOLOR="white">
<H2>81405 SOCA Rochambeau Observations at 12Z 01 Jun 2024</H2>
<PRE>
-----------------------------------------------------------------------------
   PRES   HGHT   TEMP   DWPT   RELH   MIXR   DRCT   SKNT   THTA   THTE   THTV
    hPa     m      C      C      %    g/kg    deg   knot     K      K      K
-----------------------------------------------------------------------------
 1013.0      4
 1011.0      9   24.2   23.0     93  17.86    90     10  297.4  349.1  300.6
 1000.0    108   24.6   21.6     83  16.62    95     12  298.6  347.1  301.6
  925.0    791   20.8   17.8     83  14.05   100     15  301.5  342.7  304.1
  850.0   1519   17.0   13.0     77  11.21   110     20  304.9  338.5  307.0
  700.0   3162    8.6    0.6     57   5.80                  313.0  331.3  314.1
  500.0   5890   -6.1  -20.1     32   1.12   180     25  326.2  330.1  326.4
  250.0  10950  -37.9  -48.9     30   0.15   270     40  350.6  351.2  350.6
  100.0  16650  -80.1  -88.1     26   0.01   250     15  375.5  375.5  375.5
</PRE><H3>Station information and sounding indices</H3><PRE>
                         Station identifier: SOCA
                             Station number: 81405
                           Observation time: 240601/1200
                           Station latitude: 4.83
                          Station longitude: -52.36
                          Station elevation: 9.0
                            Showalter index: 1.53
        1000 hPa to 500 hPa thickness: 5782.00
</PRE>
</BODY></HTML>
"""


def test_wyoming_sounding_to_ned_by_hand(tmp_path):
    f = tmp_path / "soca.html"
    f.write_text(WYOMING)
    assert sounding.sounding_format(f) == "wyoming"
    prof = sounding.read_sounding(f)
    # 1013 hPa at 4 m is below the station (9 m): left out; 7 levels remain
    gph = np.array([9.0, 108.0, 791.0, 1519.0, 3162.0, 5890.0, 10950.0, 16650.0])
    np.testing.assert_allclose(prof.altitude_m, 6356766.0 * gph / (6356766.0 - gph), rtol=1e-15)
    kt = 1852.0 / 3600.0
    # 90 deg (from the east) at 10 kt: towards the west
    assert prof.wind_N[0] == pytest.approx([0.0, -10 * kt, 0.0], abs=1e-12)
    # 180 deg at 25 kt: a southerly, towards the north
    assert prof.wind_N[5] == pytest.approx([25 * kt, 0.0, 0.0], abs=1e-12)
    # 270 deg at 40 kt: towards the east
    assert prof.wind_N[6] == pytest.approx([0.0, 40 * kt, 0.0], abs=1e-12)
    assert np.isnan(prof.wind_N[4]).all()  # 700 hPa: no wind reported
    assert prof.temperature_K[2] == pytest.approx(293.95) and prof.pressure_Pa[2] == 92500.0
    w = 14.05e-3
    assert prof.specific_humidity[2] == pytest.approx(w / (1 + w), rel=1e-15)
    assert "81405 SOCA" in prof.provenance["site"] and prof.provenance["time"] == "2024-06-01T12:00:00 UTC"
    assert "1 below the station" in prof.provenance["levels"]
    wind = load_wind_csv(weather.write_wind_csv(prof, tmp_path / "w.csv"))
    assert wind.altitude_m.size == 7  # the level without wind left out
    np.testing.assert_array_equal(wind.wind_N[-1], prof.wind_N[-1])


def test_sounding_errors_and_rules(tmp_path):
    f = tmp_path / "s.txt"
    lines = WYOMING.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("  925.0"))
    swap = list(lines)
    swap[i] = swap[i].replace("    791", "     50")  # height below the previous level
    f.write_text("\n".join(swap))
    with pytest.raises(InputError) as err:
        sounding.read_sounding(f)
    assert err.value.row == i + 1 and "strictly increasing" in str(err.value) and "s.txt" in str(err.value)
    hot = list(lines)
    hot[i] = hot[i].replace("   20.8", "   30.8")  # theta +10 K then falls at 850 hPa: superadiabatic
    f.write_text("\n".join(hot))
    with pytest.raises(InputError) as err:
        sounding.read_sounding(f)
    assert err.value.row == i + 2 and "superadiabatic" in str(err.value)
    kept = sounding.read_sounding(f, superadiabatic="keep")
    assert kept.provenance["superadiabatic layers"].startswith("1 (keep")
    dropped = sounding.read_sounding(f, superadiabatic="drop")
    assert np.isnan(dropped.temperature_K[3]) and np.isfinite(kept.temperature_K[3])
    bad = list(lines)
    bad[i] = bad[i].replace("   100     15", "   400     15")
    f.write_text("\n".join(bad))
    with pytest.raises(InputError, match=r"a wind direction in \[0, 360\] deg") as err:
        sounding.read_sounding(f)
    assert err.value.row == i + 1
    junk = list(lines)
    junk[i] = junk[i].replace("   20.8", "   2x.8")
    f.write_text("\n".join(junk))
    with pytest.raises(InputError, match="expected a number") as err:
        sounding.read_sounding(f)
    assert err.value.row == i + 1 and err.value.column == "TEMP"
    f.write_text("hello\n")
    with pytest.raises(InputError, match="University of Wyoming TEXT:LIST"):
        sounding.read_sounding(f)
    f.write_text(WYOMING)
    with pytest.raises(InputError, match="the time of a sounding in the file"):
        sounding.read_sounding(f, time="2024-06-02T00:00")


def _igra_level(t1, t2, p, gph, temp, dpdp, wdir, wspd):
    return f"{t1}{t2} {-9999:5d} {p:6d} {gph:5d} {temp:5d} {-9999:5d} {dpdp:5d} {wdir:5d} {wspd:5d}"


def test_igra2_sounding(tmp_path):
    levels = [
        _igra_level(2, 1, 101100, 9, 242, 12, 90, 51),
        _igra_level(1, 0, 100000, 108, 246, 30, 95, 62),
        _igra_level(1, 0, 85000, 1519, 170, 40, 110, 103),
        _igra_level(1, 0, 70000, 3162, 86, 80, -9999, -9999),
        _igra_level(1, 0, 50000, 5890, -61, 140, 180, 129),
    ]
    head = f"#BRM00081405 2024 06 01 12 1115 {len(levels):4d} ncdc-gts ncdc-gts   48300 -523600"
    f = tmp_path / "BRM00081405-data.txt"
    f.write_text(
        "\n".join([head, *levels, head.replace(" 12 1115", " 00 2315").replace("06 01", "06 02"), *levels]) + "\n"
    )
    assert sounding.sounding_format(f) == "igra2"
    all_ = sounding.read_soundings(f)
    assert len(all_) == 2 and all_[0].lat_deg == 4.83 and all_[0].lon_deg == -52.36
    prof = sounding.read_sounding(f, time="2024-06-01T12:00")
    np.testing.assert_allclose(prof.pressure_Pa, [101100, 100000, 85000, 70000, 50000])
    assert prof.temperature_K[2] == pytest.approx(290.15)
    assert prof.wind_N[2] == pytest.approx(
        [-10.3 * math.cos(math.radians(110)), -10.3 * math.sin(math.radians(110)), 0]
    )
    # Bolton's vapour pressure at the dew point 13 C: 14.98 hPa; q at 850 hPa
    e = 6.112 * math.exp(17.67 * 13.0 / (13.0 + 243.5))
    assert prof.specific_humidity[2] == pytest.approx(0.621977 * e / (850.0 - 0.378023 * e), rel=1e-5)
    assert np.isnan(prof.wind_N[3]).all()
    f.write_text(head + "\n" + levels[0] + "\n")
    with pytest.raises(InputError, match=r"5 data records after the header") as err:
        sounding.read_soundings(f)
    assert err.value.row == 1


# --------------------------------------------------------------------------- files, campaign, CLI
def test_written_files_read_back_with_their_provenance(tmp_path):
    f = write_era5(tmp_path / "e.nc")
    prof = reanalysis.read_reanalysis(f, 4.37, -57.83, "2024-06-01T06:00")
    for frame in ("NED", "ENU"):
        w = load_wind_csv(weather.write_wind_csv(prof, tmp_path / f"w_{frame}.csv", frame))
        np.testing.assert_array_equal(w.altitude_m, prof.altitude_m)  # repr: bit for bit
        np.testing.assert_array_equal(w.wind_N, prof.wind_N)
        assert w.frame_in == frame
    text = (tmp_path / "w_NED.csv").read_text()
    assert f"# sha256: {weather.sha256(f)}" in text and "n_wind_clamp" in text
    calm = load_wind_csv(weather.write_wind_csv(prof, tmp_path / "calm.csv", calm_above_m=100e3))
    assert calm.altitude_m[-1] == 100e3 and np.all(calm.wind_N[-1] == 0.0)
    with pytest.raises(InputError, match="above the top level"):
        weather.write_wind_csv(prof, tmp_path / "x.csv", calm_above_m=1000.0)
    hold = load_atmosphere_csv(weather.write_atmosphere_csv(prof, tmp_path / "a.csv", above="hold"))
    assert hold.h_max == math.floor(prof.altitude_m[-1])


def test_parse_times():
    assert parse_times("all") == ("all", None)
    mode, (a, b, step) = parse_times("2024-06-01T00/2024-06-02T00/6h")
    assert mode == "range" and step == np.timedelta64(6 * 3600 * 10**9, "ns") and b - a == np.timedelta64(1, "D")
    for bad in ("2024-06-02/2024-06-01", "2024-06-01/2024-06-02/0h", "2024-06-01/2024-06-02/6x", "x"):
        with pytest.raises(InputError, match="--times"):
            parse_times(bad)


def test_a_season_of_winds_flies_in_a_campaign(tmp_path):
    """Four times of a synthetic ERA5 file become four wind profiles; a campaign chooses among them
    with the written lines; a member flown on numpy records the analytic wind and density."""
    levels = np.append(ERA5_LEVELS, 1050.0)  # a level under the sea (as ERA5's 1000 hPa in a high)
    f = write_era5(tmp_path / "e.nc", humidity=False, levels=levels)
    out = tmp_path / "winds"
    lat = 5.24
    done = import_weather(f, out, lat_deg=lat, lon_deg=-57.77, times="all")
    assert [d.wind.name for d in done] == [f"wind_20240601T{h:02d}00Z.csv" for h in (0, 6, 12, 18)]
    index = (out / "profiles.csv").read_text().splitlines()
    assert len(index) == 5 and index[1].startswith("2024-06-01T00:00:00,wind_20240601T0000Z.csv")
    snippet = (out / "winds.toml").read_text()
    campaign = out / "season.toml"
    campaign.write_text(
        '[campaign]\nname = "season"\nkind = "montecarlo"\nmembers = 8\nseed = 3\n'
        '[vehicle]\nfile = "shipped:vehicles/reference_launcher.toml"\n'
        "[simulation]\nduration_s = 1.0\n" + snippet.replace("[environment]\n", "[environment]\n", 1)
    )
    from taichi_launch.batch.config import load_campaign

    c = load_campaign(campaign)
    assert len(c.winds) == 4
    for d, w in zip(done, c.winds):
        np.testing.assert_array_equal(w.wind_N, d.profile.wind_N)
    assert set(np.unique(c.members().constants["wind.profile"])) <= {0.0, 1.0, 2.0, 3.0}
    # fly the 12:00 profile with its atmosphere on numpy, 4 s from the pad (through the rows at
    # about -250 m and 110 m)
    d = done[2]
    res = api.simulate(
        wind=d.wind,
        atmosphere_file=d.atmosphere,
        n_members=1,
        duration=4.0,
        turbulence="off",
        history_members=[0],
        lat_deg=lat,
        lon_deg=-57.77,
    )
    h = res.history
    hours = 12.0
    alt = h["altitude"].to_numpy()
    assert alt.max() > alt.min() + 50.0  # it flew
    z = d.profile.altitude_m
    p = np.sort(levels)[::-1]
    assert z[0] < 0.0 <= alt.min() and alt.max() < z[1]
    expected_n = np.interp(alt, z, v_true(p, lat, -57.77, hours))
    expected_e = np.interp(alt, z, u_true(p, lat, -57.77, hours))
    np.testing.assert_allclose(h["wind_n"].to_numpy(), expected_n, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(h["wind_e"].to_numpy(), expected_e, rtol=1e-9, atol=1e-9)
    # the air: log-linear between the levels (the lowest is below 0 m: nothing extended)
    rho_levels = p * 100.0 / (R_D * t_true(p, lat, -57.77, hours))
    expected_rho = np.exp(np.interp(alt, z, np.log(rho_levels)))
    np.testing.assert_allclose(h["rho"].to_numpy(), expected_rho, rtol=1e-6)  # the 1 m resampling
    assert "none needed" in d.atmosphere.read_text()
    assert res.summary.iloc[0]["n_atm_clamp"] == 0


def test_cli_weather_one_time_and_errors(tmp_path, capsys):
    f = write_era5(tmp_path / "e.nc")
    out = tmp_path / "w"
    rc = cli.main(["weather", str(f), "--site", "4.37,-57.83,12", "--time", "2024-06-01T09:00", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and "1 profile(s) from e.nc" in text and "max wind" in text
    wind = load_wind_csv(out / "wind_20240601T0900Z.csv")
    np.testing.assert_allclose(wind.wind_N[:, 1], u_true(ERA5_LEVELS[::-1], 4.37, -57.83, 9.0), rtol=1e-12)
    assert 'wind_file = "wind_20240601T0900Z.csv"' in (out / "winds.toml").read_text()
    assert "h 12 m" in (out / "wind_20240601T0900Z.csv").read_text()
    for argv, needle in [
        (["weather", str(f), "--time", "2024-06-01T09:00"], "a site LAT,LON for a netCDF file"),
        (["weather", str(f), "--site", "4.37,-57.83", "--time", "2025-01-01"], "a time within the file's"),
        (["weather", str(tmp_path / "none.nc"), "--site", "1,2"], "no such file"),
        (["weather", str(f), "--site", "1,2", "--times", "all", "--out", str(out)], "--force"),
    ]:
        rc = cli.main(argv)
        err = capsys.readouterr().err.strip()
        assert rc == 2 and needle in err and len(err.splitlines()) == 1, err
    with pytest.raises(SystemExit):
        cli.main(["weather", str(f), "--site", "95,0"])
    assert "expected LAT,LON[,H]" in capsys.readouterr().err


def test_times_between_file_times_and_soundings_by_time(tmp_path):
    f = write_era5(tmp_path / "e.nc")
    done = import_weather(f, tmp_path / "r", lat_deg=3.3, lon_deg=301.7, times="2024-06-01T00/2024-06-01T18/9h")
    assert [d.wind.name for d in done] == [
        "wind_20240601T0000Z.csv",
        "wind_20240601T0900Z.csv",
        "wind_20240601T1800Z.csv",
    ]
    w = load_wind_csv(done[1].wind)  # 09:00, between the file's 06:00 and 12:00
    np.testing.assert_allclose(w.wind_N[:, 0], v_true(ERA5_LEVELS[::-1], 3.3, -58.3, 9.0), rtol=1e-12, atol=1e-13)
    assert "toml" not in done[0].wind.name and 'dist = "discrete"' in (tmp_path / "r" / "winds.toml").read_text()
    within = import_weather(f, tmp_path / "s", lat_deg=3.3, lon_deg=301.7, times="2024-06-01T05/2024-06-01T13")
    assert [d.time for d in within] == [T0 + np.timedelta64(6, "h"), T0 + np.timedelta64(12, "h")]
    s = tmp_path / "soca.txt"
    s.write_text(WYOMING + WYOMING.replace("240601/1200", "240602/0000"))
    both = import_weather(s, tmp_path / "t", times="all")
    assert [d.wind.name for d in both] == ["wind_20240601T1200Z.csv", "wind_20240602T0000Z.csv"]
    assert load_atmosphere_csv(both[1].atmosphere).rho[0] > 1.1  # 0-9 m extended down, humid tropical air
    with pytest.raises(InputError, match="not interpolated in time"):
        import_weather(s, tmp_path / "u", times="2024-06-01/2024-06-03/6h")


def test_cli_weather_options_and_a_sounding(tmp_path, capsys):
    f = write_era5(tmp_path / "e.nc")
    out = tmp_path / "enu"
    argv = ["weather", str(f), "--site", "4,-58", "--times", "all", "--frame", "ENU", "--calm-above", "100000"]
    rc = cli.main([*argv, "--no-atmosphere", "--out", str(out), "-q"])
    assert rc == 0 and "4 profile(s)" in capsys.readouterr().out
    assert sorted(p.name for p in out.glob("atmosphere_*")) == []
    w = load_wind_csv(out / "wind_20240601T1800Z.csv")
    assert w.frame_in == "ENU" and w.altitude_m[-1] == 100e3 and np.all(w.wind_N[-1] == 0.0)
    np.testing.assert_allclose(w.wind_N[:-1, 1], u_true(ERA5_LEVELS[::-1], 4.0, -58.0, 18.0), rtol=1e-12)
    assert "# outside the rows: below" in (out / "wind_20240601T1800Z.csv").read_text()
    s = tmp_path / "soca.html"
    s.write_text(WYOMING)
    rc = cli.main(["weather", str(s), "--above", "hold", "--out", str(tmp_path / "soca")])
    assert rc == 0 and "7 wind levels" in capsys.readouterr().out
    atm = load_atmosphere_csv(tmp_path / "soca" / "atmosphere_20240601T1200Z.csv")
    assert atm.h_max == math.floor(6356766.0 * 16650.0 / (6356766.0 - 16650.0))  # held above the top


@pytest.mark.slow
def test_a_season_flies_the_same_on_both_backends(tmp_path, ti_cpu):
    """The four imported profiles flown one per member (dist = "list"), with the 06:00 atmosphere:
    the Taichi kernel matches the numpy reference (1e-9, the project's parity rule)."""
    from taichi_launch.batch.config import load_campaign
    from taichi_launch.kernels.backend import Session

    out = tmp_path / "season"
    import_weather(write_era5(tmp_path / "e.nc"), out, lat_deg=5.24, lon_deg=-57.77, times="all")
    snippet = (out / "winds.toml").read_text().replace('dist = "discrete"', 'dist = "list"')
    snippet = snippet.replace(
        '# atmosphere_file = "atmosphere_20240601T0000Z.csv"', 'atmosphere_file = "atmosphere_20240601T0600Z.csv"'
    )
    (out / "c.toml").write_text(
        '[campaign]\nname = "season"\nkind = "montecarlo"\nmembers = 4\nseed = 5\n'
        '[vehicle]\nfile = "shipped:vehicles/reference_launcher.toml"\n'
        '[turbulence]\nmodel = "off"\n[simulation]\nduration_s = 3.0\n' + snippet
    )
    c = load_campaign(out / "c.toml")
    np.testing.assert_array_equal(c.members().constants["wind.profile"], [0.0, 1.0, 2.0, 3.0])
    setup = c.chunk_setup(slice(0, 4))
    ref = api.run(setup, backend="numpy").summary
    ker = api.run(setup, backend="taichi", session=Session("cpu")).summary
    cols = [k for k in ref.select_dtypes("number").columns if k in ker.columns]
    a, b = ref[cols].to_numpy(dtype=float), ker[cols].to_numpy(dtype=float)
    scale = np.maximum(np.abs(a), 1e-6)
    assert np.nanmax(np.abs(a - b) / scale) < 1e-9
    assert len(np.unique(ref["altitude_end"].round(6))) == 4  # four winds, four flights


def test_relative_humidity_gives_the_specific_humidity(tmp_path):
    # saturation over water at 20 C and over ice at -30 C: 2339 Pa and 38.0 Pa (WMO-No. 8 / Murphy
    # & Koop 2005, QJRMS 131, eqs. 10 and 7: 2338.8 and 37.98 Pa); at 273.16 K both are 611.21 Pa
    es = weather.saturation_vapour_pressure(np.array([293.15, 243.15, 273.16]))
    # Tetens' fit: 1.3e-3 low at 20 C, within 3e-3 over ice at -30 C
    assert es[0] == pytest.approx(2338.8, rel=2e-3) and es[1] == pytest.approx(37.98, rel=3e-3)
    assert es[2] == pytest.approx(611.21, rel=1e-15)
    f = write_era5(tmp_path / "q.nc", humidity=False)
    with xr.open_dataset(f) as opened:
        ds = opened.load()
    ds["r"] = xr.full_like(ds["t"], 50.0)
    ds.to_netcdf(tmp_path / "r.nc")
    prof = reanalysis.read_reanalysis(tmp_path / "r.nc", 2.0, 302.0, T0)
    e = 0.5 * weather.saturation_vapour_pressure(prof.temperature_K)
    np.testing.assert_allclose(prof.specific_humidity, weather.EPS * e / (prof.pressure_Pa - (1 - weather.EPS) * e))
    assert prof.specific_humidity[0] > 1e-4 and "r=r" in prof.provenance["variables"]
    with_q = reanalysis.read_reanalysis(write_era5(tmp_path / "both.nc"), 2.0, 302.0, T0)
    assert "r=" not in with_q.provenance["variables"]  # q preferred (the file has no r here)


def test_a_site_given_for_a_sounding_is_said_unused(tmp_path, caplog):
    s = tmp_path / "soca.html"
    s.write_text(WYOMING)
    with caplog.at_level("WARNING", logger="taichi_launch"):
        (d,) = import_weather(s, tmp_path / "o", lat_deg=1.0, lon_deg=2.0)
    assert "--site is not used for a sounding" in caplog.text and "lat 4.83" in d.profile.provenance["site"]


def test_a_level_missing_at_a_corner_is_left_out_and_named(tmp_path):
    f = write_era5(tmp_path / "e.nc")
    with xr.open_dataset(f) as opened:
        ds = opened.load()
    u = ds["u"].values.copy()
    k500 = int(np.flatnonzero(ds["pressure_level"].values == 500.0)[0])
    j = int(np.flatnonzero(ds["latitude"].values == 2.0)[0])
    i = int(np.flatnonzero(ds["longitude"].values == 302.5)[0])
    u[:, k500, j, i] = np.nan  # a fill value at one corner of the site's cell
    ds["u"] = (ds["u"].dims, u)
    ds.to_netcdf(tmp_path / "gap.nc")
    prof = reanalysis.read_reanalysis(tmp_path / "gap.nc", 2.2, 302.3, T0)
    assert prof.pressure_Pa.size == ERA5_LEVELS.size - 1 and 50000.0 not in prof.pressure_Pa
    assert "left out, incomplete at the site: 500 hPa" in prof.provenance["levels"]
    p = np.sort(ERA5_LEVELS[ERA5_LEVELS != 500.0])[::-1]
    np.testing.assert_allclose(prof.wind_N[:, 1], u_true(p, 2.2, -57.7, 0.0), rtol=1e-12)
    far = reanalysis.read_reanalysis(tmp_path / "gap.nc", 4.2, 304.3, T0)  # a cell without the gap
    assert far.pressure_Pa.size == ERA5_LEVELS.size
