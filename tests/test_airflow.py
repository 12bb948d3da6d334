"""Truth tests of taichi_launch.reference.airflow: the chain rebuilt with other tools.

The reconstructions below use scipy.spatial.transform.Rotation (attitude, Euler angles,
the Earth rotation), astropy (ERA, the WGS-84 site) and explicit trigonometry / the thesis's
cross-product NED construction; none of them calls the code under test.
"""

from __future__ import annotations

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import EarthLocation
from astropy.time import Time
from scipy.spatial.transform import Rotation

from taichi_launch.constants import OMEGA_E, R_EQ
from taichi_launch.reference import airflow as na

W_E = np.array([0.0, 0.0, OMEGA_E])


def scipy_rotation(q):
    return Rotation.from_quat(q, scalar_first=True)


def random_quat(rng, n):
    return Rotation.random(n, random_state=rng).as_quat(scalar_first=True)


def test_relative_airflow_vs_scipy(rng):
    n = 1000
    r_I = rng.normal(size=(n, 3)) * 4e6
    v_I = rng.normal(size=(n, 3)) * 800.0
    wind_B = rng.normal(size=(n, 3)) * 20.0
    gust_B = rng.normal(size=(n, 3)) * 3.0
    q = random_quat(rng, n)
    got = na.relative_airflow(v_I, r_I, wind_B, gust_B, q)
    ref = scipy_rotation(q).inv().apply(v_I - np.cross(W_E, r_I)) - wind_B - gust_B
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-9)
    # Earth rotation off
    got0 = na.relative_airflow(v_I, r_I, wind_B, gust_B, q, 0.0)
    ref0 = scipy_rotation(q).inv().apply(v_I) - wind_B - gust_B
    np.testing.assert_allclose(got0, ref0, rtol=1e-12, atol=1e-9)


# ---------------------------------------------------------------- launch conditions


def era_astropy(jd_int, jd_frac):
    return Time(jd_int, jd_frac, format="jd", scale="ut1").earth_rotation_angle("tio").to_value(u.rad)


def reconstruct(lat, lon, h, az, el, v0, v0_frame, jd_int, jd_frac, model):
    """The launch state rebuilt with astropy, scipy and the thesis's NED construction."""
    if model == "wgs84":
        loc = EarthLocation.from_geodetic(lon * u.rad, lat * u.rad, h * u.m, ellipsoid="WGS84")
        r_E = np.stack([loc.x.to_value(u.m), loc.y.to_value(u.m), loc.z.to_value(u.m)], -1)
        up = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1)
        east = np.stack([-np.sin(lon), np.cos(lon), np.zeros_like(lon)], -1)
        north = np.cross(up, east)
    else:
        r_E = (R_EQ + h)[:, None] * np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1)
        up = r_E / np.linalg.norm(r_E, axis=-1, keepdims=True)  # eq. 5.21
        k_x_u = np.cross([0.0, 0.0, 1.0], up)
        east = k_x_u / np.linalg.norm(k_x_u, axis=-1, keepdims=True)  # eq. 5.22
        north = np.cross(up, east)  # eq. 5.23
    R_NE = np.stack([north, east, -up], axis=-1)
    earth = Rotation.from_rotvec(np.stack([0 * lat, 0 * lat, era_astropy(jd_int, jd_frac)], -1))
    body_in_ned = Rotation.from_euler("ZYX", np.stack([az, el, 0 * az], -1))
    r_I = earth.apply(r_E)
    R_IB = earth.as_matrix() @ R_NE @ body_in_ned.as_matrix()
    v_N = body_in_ned.apply(v0) if v0_frame == "body" else v0
    v_I = earth.apply(np.einsum("nij,nj->ni", R_NE, v_N)) + np.cross(W_E, r_I)
    return r_I, v_I, R_IB, up


def random_launch(rng, n):
    lat = rng.uniform(-1.45, 1.45, n)
    lon = rng.uniform(-np.pi, np.pi, n)
    h = rng.uniform(-100.0, 3000.0, n)
    az = rng.uniform(-np.pi, 2 * np.pi, n)
    el = rng.uniform(-0.2, np.pi / 2, n)
    el[:5] = np.pi / 2
    v0 = rng.normal(size=(n, 3)) * 30.0
    jd_int = np.floor(rng.uniform(2447893.0, 2473459.0, n))
    jd_frac = rng.uniform(0.0, 1.0, n)
    return lat, lon, h, az, el, v0, jd_int, jd_frac


@pytest.mark.parametrize("model", ["wgs84", "spherical"])
@pytest.mark.parametrize("v0_frame", ["body", "ned"])
def test_launch_state_vs_reconstruction(rng, model, v0_frame):
    lat, lon, h, az, el, v0, jd_int, jd_frac = random_launch(rng, 300)
    r_I, v_I, q, w_I = na.launch_state(lat, lon, h, az, el, v0, v0_frame, jd_int, jd_frac, model)
    r_ref, v_ref, R_ref, _ = reconstruct(lat, lon, h, az, el, v0, v0_frame, jd_int, jd_frac, model)
    assert r_I.shape == v_I.shape == w_I.shape == (300, 3) and q.shape == (300, 4)
    np.testing.assert_allclose(r_I, r_ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(v_I, v_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(scipy_rotation(q).as_matrix(), R_ref, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15)
    assert np.all(q[:, 0] >= 0.0)
    np.testing.assert_array_equal(w_I, np.broadcast_to(W_E, (300, 3)))


@pytest.mark.parametrize("model", ["wgs84", "spherical"])
def test_launch_attitude_vertical(rng, model):
    """Elevation 90 deg: body x along the local up, body z horizontal towards the azimuth."""
    n = 50
    lat, lon, h, az, _, _, jd_int, jd_frac = random_launch(rng, n)
    el = np.full(n, np.pi / 2)
    _, _, q, _ = na.launch_state(lat, lon, h, az, el, np.zeros(3), "body", jd_int, jd_frac, model)
    _, _, _, up_E = reconstruct(lat, lon, h, az, el, np.zeros((n, 3)), "body", jd_int, jd_frac, model)
    earth = Rotation.from_rotvec(np.stack([0 * lat, 0 * lat, era_astropy(jd_int, jd_frac)], -1))
    rot = scipy_rotation(q)
    np.testing.assert_allclose(rot.apply([1.0, 0.0, 0.0]), earth.apply(up_E), atol=1e-12)
    # body z towards the azimuth: north cos(az) + east sin(az), horizontal
    east_E = np.stack([-np.sin(lon), np.cos(lon), 0 * lon], -1)
    north_I = earth.apply(np.cross(up_E, east_E))
    east_I = earth.apply(east_E)
    z_I = rot.apply([0.0, 0.0, 1.0])
    np.testing.assert_allclose(z_I, np.cos(az)[:, None] * north_I + np.sin(az)[:, None] * east_I, atol=1e-12)


def test_launch_spherical_pad_altitude(rng):
    lat, lon, h, az, el, v0, jd_int, jd_frac = random_launch(rng, 100)
    r_I, *_ = na.launch_state(lat, lon, h, az, el, v0, "body", jd_int, jd_frac, "spherical")
    np.testing.assert_allclose(np.linalg.norm(r_I, axis=-1) - R_EQ, h, rtol=0, atol=1e-8)
    assert np.allclose(np.arcsin(r_I[:, 2] / np.linalg.norm(r_I, axis=-1)), lat, atol=1e-12)


@pytest.mark.parametrize("model", ["wgs84", "spherical"])
def test_at_rest_on_pad(rng, model):
    """A vehicle at rest on the pad feels only the wind: v_rel_B = -wind_B - gust_B."""
    n = 200
    lat, lon, h, az, el, _, jd_int, jd_frac = random_launch(rng, n)
    r_I, v_I, q, _ = na.launch_state(lat, lon, h, az, el, np.zeros(3), "body", jd_int, jd_frac, model)
    wind_B = rng.normal(size=(n, 3)) * 10.0
    gust_B = rng.normal(size=(n, 3))
    v_rel = na.relative_airflow(v_I, r_I, wind_B, gust_B, q)
    np.testing.assert_allclose(v_rel, -wind_B - gust_B, rtol=0, atol=1e-10)
    # and an Earth-relative velocity along body x is seen as airflow along body x
    v0 = np.array([50.0, 0.0, 0.0])
    r_I, v_I, q, _ = na.launch_state(lat, lon, h, az, el, v0, "body", jd_int, jd_frac, model)
    v_rel = na.relative_airflow(v_I, r_I, np.zeros(3), np.zeros(3), q)
    np.testing.assert_allclose(v_rel, np.broadcast_to(v0, (n, 3)), rtol=0, atol=1e-10)


def test_launch_state_broadcast_and_earth_rotation_off():
    lat, lon = np.radians(5.236), np.radians(-52.775)
    r_I, v_I, q, w_I = na.launch_state(
        lat, lon, 0.0, np.radians(90.0), np.radians(90.0), [0.0, 0.0, 0.0], "body", 2461101.0, 0.25, "wgs84", 0.0
    )
    assert r_I.shape == (1, 3) and q.shape == (1, 4)
    np.testing.assert_array_equal(v_I, 0.0)
    np.testing.assert_array_equal(w_I, 0.0)
    # Kourou's pad moves at ~463 m/s eastwards with Earth rotation on
    _, v_I, _, _ = na.launch_state(lat, lon, 0.0, 0.0, 0.0, [0.0, 0.0, 0.0], "ned", 2461101.0, 0.25, "wgs84")
    assert np.linalg.norm(v_I) == pytest.approx(OMEGA_E * 6378137.0 * np.cos(lat), rel=1e-4)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(model="flat"), "model"),
        (dict(v0_frame="eci"), "v0_frame"),
        (dict(lat=np.nan), "lat"),
        (dict(lat=2.0), "lat"),
        (dict(elevation=1.7), "elevation"),
        (dict(v0=[1.0, 2.0]), "v0"),
        (dict(h=-7e6, model="spherical"), "h"),
    ],
)
def test_launch_state_rejects(kwargs, match):
    args = dict(
        lat=0.1,
        lon=0.2,
        h=0.0,
        azimuth=0.0,
        elevation=1.0,
        v0=[0.0, 0.0, 0.0],
        v0_frame="body",
        jd_int=2461101.0,
        jd_frac=0.0,
        model="wgs84",
    )
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        na.launch_state(**args)
