"""Truth tests of taichi_launch.reference.frames against astropy/ERFA, published values and geometry."""

from __future__ import annotations

from datetime import date, timedelta

import astropy.units as u
import erfa
import numpy as np
import pytest
from astropy.coordinates import EarthLocation
from astropy.time import Time, TimeDelta

from taichi_launch.constants import OMEGA_E, R_EQ, WGS84_F
from taichi_launch.reference import frames as nf

#: WGS-84 semi-minor axis, published (NIMA TR8350.2, Table 3.1) [m].
B_WGS84_PUBLISHED = 6356752.3142


def assert_rotation(R, tol=1e-14):
    """Every matrix of a stack is orthonormal and right-handed (det = +1)."""
    R = np.asarray(R)
    eye = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, eye, atol=tol)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=tol)


def wrap(angle):
    """Angle difference wrapped to (-pi, pi]."""
    return np.angle(np.exp(1j * angle))


def astropy_ecef(lat, lon, h):
    loc = EarthLocation.from_geodetic(lon * u.rad, lat * u.rad, h * u.m, ellipsoid="WGS84")
    return np.stack([loc.x.to_value(u.m), loc.y.to_value(u.m), loc.z.to_value(u.m)], axis=-1)


def random_geodetic(rng, n, h_lo=-1e4, h_hi=1e6):
    lat = np.arcsin(rng.uniform(-1.0, 1.0, n))
    lat[: n // 10] = np.sign(rng.uniform(-1, 1, n // 10)) * (np.pi / 2 - rng.uniform(0, 1e-4, n // 10))
    return lat, rng.uniform(-np.pi, np.pi, n), rng.uniform(h_lo, h_hi, n)


# ---------------------------------------------------------------- julian_date


@pytest.mark.parametrize(
    "iso, jd",
    [
        ("2000-01-01T12:00:00Z", 2451545.0),  # J2000.0 (as a UTC instant)
        ("1858-11-17T00:00:00Z", 2400000.5),  # MJD 0
        ("1582-10-15T00:00:00+00:00", 2299160.5),  # first Gregorian day
        ("2000-01-01T00:00:00Z", 2451544.5),
    ],
)
def test_julian_date_published(iso, jd):
    jd_int, jd_frac = nf.julian_date(iso)
    assert jd_int == np.floor(jd_int) and 0.0 <= jd_frac < 1.0
    assert jd_int + jd_frac == jd


@pytest.mark.filterwarnings("ignore::erfa.ErfaWarning")  # years past the leap-second table
def test_julian_date_vs_astropy(rng):
    days = rng.integers(0, (date(2060, 12, 31) - date(1990, 1, 1)).days, 300)
    for k, day in enumerate(days):
        d = date(1990, 1, 1) + timedelta(days=int(day))
        if (d.month, d.day) in ((6, 30), (12, 31)):
            continue  # possible leap-second days: astropy's UTC JD stretches them
        us = int(rng.integers(0, 86_400_000_000)) if k % 3 else 43_200_000_000
        hh, rem = divmod(us, 3_600_000_000)
        mm, rem = divmod(rem, 60_000_000)
        ss, frac = divmod(rem, 1_000_000)
        iso = f"{d.isoformat()}T{hh:02d}:{mm:02d}:{ss:02d}.{frac:06d}"
        jd_int, jd_frac = nf.julian_date(iso + "Z")
        ref = Time(iso, format="isot", scale="utc")
        assert jd_int == np.floor(jd_int) and 0.0 <= jd_frac < 1.0
        assert abs((jd_int - ref.jd1) + (jd_frac - ref.jd2)) < 1e-12, iso


def test_julian_date_offsets():
    assert nf.julian_date("2026-03-01T16:30:00.25+02:00") == nf.julian_date("2026-03-01T14:30:00.25Z")
    # an offset that moves the instant across midnight and across noon
    assert nf.julian_date("2026-03-01T21:00:00-05:00") == nf.julian_date("2026-03-02T02:00:00Z")
    assert nf.julian_date("2026-03-02T01:00:00+13:00") == nf.julian_date("2026-03-01T12:00:00Z")
    jd_int, jd_frac = nf.julian_date("2026-03-01T12:00:00Z")
    assert jd_frac == 0.0 and jd_int == Time("2026-03-01T12:00:00", scale="utc").jd


@pytest.mark.parametrize(
    "bad",
    [
        "2026-03-01T12:00:00",
        "2026-03-01",
        "garbage",
        "",
        "2026-13-01T00:00:00Z",
        "2026-02-30T00:00:00Z",
        "2016-12-31T23:59:60Z",
        2460000.5,
        None,
    ],
)
def test_julian_date_rejects(bad):
    with pytest.raises(ValueError, match="epoch"):
        nf.julian_date(bad)


# ---------------------------------------------------------------- Earth rotation angle


@pytest.mark.filterwarnings("ignore::erfa.ErfaWarning")
def test_earth_rotation_angle_vs_astropy(rng):
    n = 400
    jd = rng.uniform(Time("1990-01-01").jd, Time("2060-12-31").jd, n)
    jd_int = np.floor(jd)
    jd_frac = jd - jd_int
    t = np.concatenate([np.zeros(100), rng.uniform(0.0, 6 * 3600.0, n - 100)])
    ref = Time(jd_int, jd_frac, format="jd", scale="ut1") + TimeDelta(t, format="sec")
    era_ref = ref.earth_rotation_angle("tio").to_value(u.rad)  # ERFA era00
    theta = nf.earth_rotation_angle(jd_int, jd_frac, t)
    assert theta.shape == (n,)
    assert np.all((theta >= 0.0) & (theta < 2 * np.pi))
    assert np.max(np.abs(wrap(theta - era_ref))) < 1e-12  # brief: 1e-9; reached ~6e-14
    # scalar t broadcast over members
    theta_s = nf.earth_rotation_angle(jd_int, jd_frac, 3600.0)
    era_s = (
        (Time(jd_int, jd_frac, format="jd", scale="ut1") + TimeDelta(3600.0, format="sec"))
        .earth_rotation_angle("tio")
        .to_value(u.rad)
    )
    assert np.max(np.abs(wrap(theta_s - era_s))) < 1e-12


def test_earth_rotation_angle_at_j2000():
    # published ERA at J2000.0 UT1: 2 pi * 0.7790572732640 (IERS Conventions 2010, eq. 5.15)
    assert nf.earth_rotation_angle(2451545.0, 0.0, 0.0) == pytest.approx(2 * np.pi * 0.7790572732640, abs=1e-14)


# ---------------------------------------------------------------- R_theta and co-rotation


def test_r_theta_vs_erfa(rng):
    theta = rng.uniform(0.0, 2 * np.pi, 50)
    R = nf.r_theta(theta)
    assert R.shape == (50, 3, 3)
    assert_rotation(R)
    for th, Rk in zip(theta, R):
        # ERFA's celestial-to-terrestrial matrix without polar motion and CIO motion
        np.testing.assert_allclose(Rk, erfa.c2tcio(np.eye(3), th, np.eye(3)), atol=1e-15)


def test_r_theta_earth_fixed_point(rng):
    """A point fixed at (lat, lon) has right ascension lon + theta: R_theta maps it back to lon."""
    n = 100
    lat, lon, theta = rng.uniform(-1.5, 1.5, n), rng.uniform(-np.pi, np.pi, n), rng.uniform(0, 6.3, n)
    ra = lon + theta
    r_I = np.stack([np.cos(lat) * np.cos(ra), np.cos(lat) * np.sin(ra), np.sin(lat)], axis=-1)
    r_E = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=-1)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", nf.r_theta(theta), r_I), r_E, atol=1e-15)
    # eq. 5.18 as printed is the transpose: it would put the point at lon + 2 theta
    c, s = np.cos(theta), np.sin(theta)
    printed = np.stack([c, -s, 0 * c, s, c, 0 * c, 0 * c, 0 * c, 0 * c + 1], -1).reshape(n, 3, 3)
    np.testing.assert_allclose(np.swapaxes(printed, 1, 2), nf.r_theta(theta), atol=1e-15)
    got = np.einsum("nij,nj->ni", printed, r_I)
    assert np.max(np.abs(wrap(np.arctan2(got[:, 1], got[:, 0]) - (lon + 2 * theta)))) < 1e-12


def test_corotation_velocity(rng):
    r_I = rng.uniform(-7e6, 7e6, (200, 3))
    v = nf.corotation_velocity(r_I)
    np.testing.assert_allclose(v, np.cross([0.0, 0.0, OMEGA_E], r_I), rtol=1e-15, atol=1e-12)
    # the kinematic consequence of R_theta(t): d/dt (R_theta^T r_E) for an Earth-fixed point,
    # by central differences of astropy's ERA; OMEGA_E = 7.292115e-5 differs from the ERA rate
    # 2 pi 1.00273781191135448 / 86400 = 7.2921159e-5 rad/s by 1.2e-7 relative
    r_E = rng.uniform(-7e6, 7e6, (20, 3))
    t0 = Time(2460000.0, 0.25, format="jd", scale="ut1")
    dt = 1.0
    th = [(t0 + TimeDelta(s, format="sec")).earth_rotation_angle("tio").to_value(u.rad) for s in (-dt, 0.0, dt)]
    r_I_of = [np.einsum("ji,nj->ni", erfa.c2tcio(np.eye(3), a, np.eye(3)), r_E) for a in th]
    fd = (r_I_of[2] - r_I_of[0]) / (2 * dt)
    np.testing.assert_allclose(nf.corotation_velocity(r_I_of[1]), fd, rtol=2e-7, atol=1e-6)


# ---------------------------------------------------------------- NED frames


def test_ned_spherical_is_thesis_construction(rng):
    r_E = rng.uniform(-7e6, 7e6, (300, 3))
    R = nf.ned_to_ecef_spherical(r_E)
    assert_rotation(R)
    up = r_E / np.linalg.norm(r_E, axis=-1, keepdims=True)  # 5.21
    k_x_u = np.cross([0.0, 0.0, 1.0], up)
    e = k_x_u / np.linalg.norm(k_x_u, axis=-1, keepdims=True)  # 5.22
    n = np.cross(up, e)  # 5.23
    np.testing.assert_allclose(R, np.stack([n, e, -up], axis=-1), atol=1e-14)  # 5.24, 5.26


def test_ned_spherical_poles():
    R = nf.ned_to_ecef_spherical(np.array([[0.0, 0.0, 6.4e6], [0.0, 0.0, -6.4e6], [-0.0, 0.0, 6.4e6], [0.0, 0.0, 0.0]]))
    assert np.all(np.isfinite(R))
    assert_rotation(R)
    np.testing.assert_allclose(R[0], [[-1, 0, 0], [0, 1, 0], [0, 0, -1]], atol=1e-15)  # n=-x, d=-z
    np.testing.assert_allclose(R[1], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], atol=1e-15)  # n=+x, d=+z
    np.testing.assert_allclose(R[2], R[0], atol=0)  # -0.0 alike
    # the pole frame is the limit along the Greenwich meridian
    eps = 1e-9
    near = nf.ned_to_ecef_spherical(np.array([[6.4e6 * eps, 0.0, 6.4e6], [6.4e6 * eps, 0.0, -6.4e6]]))
    np.testing.assert_allclose(near, R[:2], atol=1e-8)


def test_ned_wgs84_is_geodetic_normal(rng):
    lat, lon, _ = random_geodetic(rng, 200, 0.0, 0.0)
    R = nf.ned_to_ecef_wgs84(lat, lon)
    assert_rotation(R)
    b = R_EQ * (1 - WGS84_F)
    p = astropy_ecef(lat, lon, np.zeros_like(lat))
    grad = p / np.array([R_EQ**2, R_EQ**2, b**2])  # outward surface normal
    np.testing.assert_allclose(-R[:, :, 2], grad / np.linalg.norm(grad, axis=-1, keepdims=True), atol=1e-12)
    # north and east: directions of increasing latitude and longitude on the ellipsoid (astropy)
    d = 1e-7
    dn = astropy_ecef(lat + d, lon, 0 * lat) - astropy_ecef(lat - d, lon, 0 * lat)
    de = astropy_ecef(lat, lon + d, 0 * lat) - astropy_ecef(lat, lon - d, 0 * lat)
    np.testing.assert_allclose(R[:, :, 0], dn / np.linalg.norm(dn, axis=-1, keepdims=True), atol=1e-6)
    ok = np.cos(lat) > 1e-3
    np.testing.assert_allclose(R[ok, :, 1], (de / np.linalg.norm(de, axis=-1, keepdims=True))[ok], atol=1e-6)


# ---------------------------------------------------------------- geodetic conversions


def test_geodetic_vs_astropy(rng):
    lat0, lon0, h0 = random_geodetic(rng, 2000)
    r_E = astropy_ecef(lat0, lon0, h0)
    lat, lon, h = nf.geodetic_from_ecef(r_E)
    ref = EarthLocation.from_geocentric(r_E[:, 0], r_E[:, 1], r_E[:, 2], unit=u.m).to_geodetic("WGS84")
    # ERFA gc2gd is itself good to ~5e-13 rad in latitude (3 um)
    assert np.max(np.abs(lat - ref.lat.to_value(u.rad))) < 1e-12
    assert np.max(np.abs(wrap(lon - ref.lon.to_value(u.rad)))) < 1e-14
    assert np.max(np.abs(h - ref.height.to_value(u.m))) < 1e-6
    # and against the geodetic coordinates astropy's points were made from
    assert np.max(np.abs(lat - lat0)) < 1e-14
    assert np.max(np.abs(h - h0)) < 1e-6
    np.testing.assert_allclose(nf.ecef_from_geodetic(lat0, lon0, h0), r_E, rtol=0, atol=1e-6)


def test_geodetic_round_trips(rng):
    lat0, lon0, h0 = random_geodetic(rng, 5000)
    r = nf.ecef_from_geodetic(lat0, lon0, h0)
    lat, lon, h = nf.geodetic_from_ecef(r)
    assert np.max(np.abs(h - h0)) < 1e-6
    assert np.max(np.abs(lat - lat0)) * R_EQ < 1e-6
    np.testing.assert_allclose(nf.ecef_from_geodetic(lat, lon, h), r, rtol=0, atol=1e-6)
    # ECEF -> geodetic -> ECEF for points drawn in ECEF (radius 6.35e6 .. 7.4e6 m)
    dirs = rng.normal(size=(3000, 3))
    dirs[:300, :2] *= 1e-7  # near the poles
    r2 = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True) * rng.uniform(6.35e6, 7.4e6, (3000, 1))
    back = nf.ecef_from_geodetic(*nf.geodetic_from_ecef(r2))
    np.testing.assert_allclose(back, r2, rtol=0, atol=1e-6)


def test_geodetic_known_points():
    b = R_EQ * (1 - WGS84_F)
    assert b == pytest.approx(B_WGS84_PUBLISHED, abs=1e-4)
    pts = np.array([[R_EQ, 0, 0], [0, R_EQ, 0], [-R_EQ - 1e3, 0, 0], [0, 0, b], [0, 0, -b - 500.0]])
    lat, lon, h = nf.geodetic_from_ecef(pts)
    np.testing.assert_allclose(lat, [0, 0, 0, np.pi / 2, -np.pi / 2], atol=1e-15)
    np.testing.assert_allclose(lon, [0, np.pi / 2, np.pi, 0, 0], atol=1e-15)
    np.testing.assert_allclose(h, [0, 0, 1e3, 0, 500.0], atol=1e-8)
    np.testing.assert_allclose(nf.ecef_from_geodetic(lat, lon, h), pts, atol=1e-8)


# published pad coordinates (degrees): Kourou ELA, Plesetsk, Esrange
SITES = {"kourou": (5.236, -52.775, -176.6), "plesetsk": (62.9, 40.6, -16917.3), "esrange": (67.9, 21.1, -18335.9)}


@pytest.mark.parametrize("site", sorted(SITES))
def test_pad_altitude_models(site):
    lat_d, lon_d, h_sph_expected = SITES[site]
    lat, lon = np.radians([lat_d]), np.radians([lon_d])
    r_E = astropy_ecef(lat, lon, np.zeros(1))
    h_w, R_w = nf.altitude_ned(r_E, "wgs84")
    h_s, R_s = nf.altitude_ned(r_E, "spherical")
    assert_rotation(R_w)
    assert_rotation(R_s)
    assert abs(h_w[0]) < 1e-6
    # the spherical altitude of a pad on the ellipsoid: |r| - R_EQ ~ -a f sin^2(lat)
    # (first order in f), i.e. -0.18 km at Kourou, -16.9 km at Plesetsk, -18.3 km at Esrange
    assert h_s[0] == pytest.approx(np.linalg.norm(r_E) - R_EQ, abs=1e-8)
    assert h_s[0] == pytest.approx(-R_EQ * WGS84_F * np.sin(lat[0]) ** 2, abs=0.002 * 21384)
    assert h_s[0] == pytest.approx(h_sph_expected, abs=0.1)
    np.testing.assert_allclose(R_w, nf.ned_to_ecef_wgs84(lat, lon), atol=1e-15)
    # the radial and geodetic "down" differ by the angle between geocentric and geodetic latitude
    lat_c = np.arctan2(r_E[0, 2], np.hypot(r_E[0, 0], r_E[0, 1]))
    cos_angle = np.dot(R_w[0, :, 2], R_s[0, :, 2])
    assert np.arccos(min(cos_angle, 1.0)) == pytest.approx(abs(lat[0] - lat_c), abs=1e-9)


def test_altitude_ned_models_vs_astropy(rng):
    lat0, lon0, h0 = random_geodetic(rng, 500)
    r_E = astropy_ecef(lat0, lon0, h0)
    h, R = nf.altitude_ned(r_E, "wgs84")
    ref = EarthLocation.from_geocentric(r_E[:, 0], r_E[:, 1], r_E[:, 2], unit=u.m).to_geodetic("WGS84")
    np.testing.assert_allclose(h, ref.height.to_value(u.m), atol=1e-6)
    np.testing.assert_allclose(R, nf.ned_to_ecef_wgs84(ref.lat.to_value(u.rad), ref.lon.to_value(u.rad)), atol=1e-11)
    h_s, R_s = nf.altitude_ned(r_E, "spherical")
    np.testing.assert_allclose(h_s, np.linalg.norm(r_E, axis=-1) - R_EQ, rtol=0, atol=1e-8)
    assert_rotation(R_s)
    with pytest.raises(ValueError, match="altitude model"):
        nf.altitude_ned(r_E, "flat")
