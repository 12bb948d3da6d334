"""Parity: every @ti.func of kernels/frames.py against its numpy twin (rel 1e-9 or better)."""

import numpy as np
import pytest
import taichi as ti

from taichi_launch.constants import R_EQ
from taichi_launch.kernels import frames as kf
from taichi_launch.reference import frames as nf

ARR1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
ARR2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
ARR3 = ti.types.ndarray(dtype=ti.f64, ndim=3)


@ti.func
def _vec(a: ti.template(), i):
    return ti.math.vec3(a[i, 0], a[i, 1], a[i, 2])


@ti.func
def _put_mat(out: ti.template(), i, m):
    for j, k in ti.static(ti.ndrange(3, 3)):
        out[i, j, k] = m[j, k]


@ti.kernel
def _probe_era(jd_int: ARR1, jd_frac: ARR1, t: ARR1, out: ARR1):
    for i in range(out.shape[0]):
        out[i] = kf.earth_rotation_angle(jd_int[i], jd_frac[i], t[i])


@ti.kernel
def _probe_r_theta(theta: ARR1, out: ARR3):
    for i in range(theta.shape[0]):
        _put_mat(out, i, kf.r_theta(theta[i]))


@ti.kernel
def _probe_corotation(r_I: ARR2, out: ARR2):
    for i in range(r_I.shape[0]):
        v = kf.corotation_velocity(_vec(r_I, i))
        for j in ti.static(range(3)):
            out[i, j] = v[j]


@ti.kernel
def _probe_corotation_omega(r_I: ARR2, omega_e: ARR1, out: ARR2):
    for i in range(r_I.shape[0]):
        v = kf.corotation_velocity(_vec(r_I, i), omega_e[i])
        for j in ti.static(range(3)):
            out[i, j] = v[j]


@ti.kernel
def _probe_ned_spherical(r_E: ARR2, out: ARR3):
    for i in range(r_E.shape[0]):
        _put_mat(out, i, kf.ned_to_ecef_spherical(_vec(r_E, i)))


@ti.kernel
def _probe_ned_wgs84(lat: ARR1, lon: ARR1, out: ARR3):
    for i in range(lat.shape[0]):
        _put_mat(out, i, kf.ned_to_ecef_wgs84(lat[i], lon[i]))


@ti.kernel
def _probe_geodetic(r_E: ARR2, out: ARR2):
    for i in range(r_E.shape[0]):
        lat, lon, h = kf.geodetic_from_ecef(_vec(r_E, i))
        out[i, 0] = lat
        out[i, 1] = lon
        out[i, 2] = h


@ti.kernel
def _probe_ecef(lat: ARR1, lon: ARR1, h: ARR1, out: ARR2):
    for i in range(lat.shape[0]):
        r = kf.ecef_from_geodetic(lat[i], lon[i], h[i])
        for j in ti.static(range(3)):
            out[i, j] = r[j]


@ti.kernel
def _probe_altitude(r_E: ARR2, model: ti.template(), h: ARR1, out: ARR3):
    for i in range(r_E.shape[0]):
        hi, R_NE = kf.altitude_ned(_vec(r_E, i), model, R_EQ)
        h[i] = hi
        _put_mat(out, i, R_NE)


def _positions(rng, n=400):
    """Random ECEF points from -10 km to 1000 km, plus the poles, the equator and near-axis points."""
    lat = np.arcsin(rng.uniform(-1.0, 1.0, n))
    lon = rng.uniform(-np.pi, np.pi, n)
    h = rng.uniform(-1e4, 1e6, n)
    r = nf.ecef_from_geodetic(lat, lon, h)
    edge = np.array(
        [
            [0.0, 0.0, 6.4e6],
            [0.0, 0.0, -6.4e6],
            [-0.0, 0.0, 6.4e6],
            [R_EQ, 0.0, 0.0],
            [0.0, -R_EQ, 0.0],
            [-R_EQ, 0.0, 0.0],
            [1e-3, 1e-3, 6.36e6],
            [-1e-9, 0.0, -6.36e6],
            [7e6, 0.0, 0.0],
        ]
    )
    return np.concatenate([r, edge])


def test_earth_rotation_angle(ti_cpu, rng):
    n = 500
    jd_int = np.floor(rng.uniform(2447893.0, 2473459.0, n))
    jd_frac = rng.uniform(0.0, 1.0, n)
    t = rng.uniform(0.0, 2e4, n)
    t[:5] = 0.0
    out = np.zeros(n)
    _probe_era(jd_int, jd_frac, t, out)
    np.testing.assert_allclose(out, nf.earth_rotation_angle(jd_int, jd_frac, t), rtol=1e-12, atol=1e-12)


def test_r_theta(ti_cpu, rng):
    theta = np.concatenate([rng.uniform(0.0, 2 * np.pi, 300), [0.0, np.pi / 2, np.pi]])
    out = np.zeros((theta.size, 3, 3))
    _probe_r_theta(theta, out)
    np.testing.assert_allclose(out, nf.r_theta(theta), rtol=1e-14, atol=1e-15)


def test_corotation_velocity(ti_cpu, rng):
    r = _positions(rng)
    out = np.zeros_like(r)
    _probe_corotation(r, out)
    np.testing.assert_array_equal(out, nf.corotation_velocity(r))
    omega_e = rng.choice([0.0, 7.2921159e-5, -1e-3], r.shape[0])
    _probe_corotation_omega(r, omega_e, out)
    np.testing.assert_array_equal(out, nf.corotation_velocity(r, omega_e))


def test_ned_to_ecef_spherical(ti_cpu, rng):
    r = _positions(rng)
    out = np.zeros((r.shape[0], 3, 3))
    _probe_ned_spherical(r, out)
    np.testing.assert_allclose(out, nf.ned_to_ecef_spherical(r), rtol=1e-12, atol=1e-14)


def test_ned_to_ecef_wgs84(ti_cpu, rng):
    lat = np.concatenate([np.arcsin(rng.uniform(-1.0, 1.0, 300)), [np.pi / 2, -np.pi / 2, 0.0]])
    lon = np.concatenate([rng.uniform(-np.pi, np.pi, 300), [0.0, 0.0, np.pi]])
    out = np.zeros((lat.size, 3, 3))
    _probe_ned_wgs84(lat, lon, out)
    np.testing.assert_allclose(out, nf.ned_to_ecef_wgs84(lat, lon), rtol=1e-12, atol=1e-14)


def test_geodetic_from_ecef(ti_cpu, rng):
    r = _positions(rng)
    out = np.zeros_like(r)
    _probe_geodetic(r, out)
    lat, lon, h = nf.geodetic_from_ecef(r)
    np.testing.assert_allclose(out[:, 0], lat, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(out[:, 1], lon, rtol=1e-13, atol=1e-15)
    # heights near 0 m are differences of ~6.4e6 m terms: compare to 1e-12 of |r|
    np.testing.assert_allclose(out[:, 2], h, rtol=1e-12, atol=1e-12 * R_EQ)


def test_ecef_from_geodetic(ti_cpu, rng):
    n = 400
    lat = np.arcsin(rng.uniform(-1.0, 1.0, n))
    lat[:2] = [np.pi / 2, -np.pi / 2]
    lon = rng.uniform(-np.pi, np.pi, n)
    h = rng.uniform(-1e4, 1e6, n)
    out = np.zeros((n, 3))
    _probe_ecef(lat, lon, h, out)
    np.testing.assert_allclose(out, nf.ecef_from_geodetic(lat, lon, h), rtol=1e-13, atol=1e-13 * R_EQ)


@pytest.mark.parametrize("model", ["spherical", "wgs84"])
def test_altitude_ned(ti_cpu, rng, model):
    r = _positions(rng)
    h = np.zeros(r.shape[0])
    out = np.zeros((r.shape[0], 3, 3))
    _probe_altitude(r, model, h, out)
    h_np, R_np = nf.altitude_ned(r, model)
    np.testing.assert_allclose(h, h_np, rtol=1e-12, atol=1e-12 * R_EQ)
    np.testing.assert_allclose(out, R_np, rtol=1e-12, atol=1e-14)


@ti.kernel
def _probe_rotation_advance(c: ARR1, s: ARR1, h: ARR1, out: ARR2):
    for i in range(c.shape[0]):
        v = kf.rotation_advance(c[i], s[i], ti.cos(h[i]), ti.sin(h[i]))
        m = kf.r_theta_cs(v[0], v[1])
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = v[0], v[1], m[0, 1], m[1, 0]


def test_rotation_advance_and_r_theta_cs(ti_cpu, rng):
    """Angle addition vs cos/sin of theta + h (truth: numpy's libm), r_theta_cs vs r_theta,
    and the kernel twin vs numpy."""
    theta = rng.uniform(-7.0, 7.0, 500)
    h = rng.uniform(-1e-3, 1e-3, 500)  # Earth rotation over a step is ~1e-6 rad; wider here
    c, s = nf.rotation_advance(np.cos(theta), np.sin(theta), np.cos(h), np.sin(h))
    # theta + h itself rounds to half an ulp of theta (4.4e-16 at |theta| ~ 7)
    np.testing.assert_allclose(c, np.cos(theta + h), rtol=0, atol=1.2e-15)
    np.testing.assert_allclose(s, np.sin(theta + h), rtol=0, atol=1.2e-15)
    np.testing.assert_array_equal(nf.r_theta_cs(np.cos(theta), np.sin(theta)), nf.r_theta(theta))
    out = np.zeros((500, 4))
    _probe_rotation_advance(np.cos(theta), np.sin(theta), h, out)
    np.testing.assert_allclose(out[:, 0], c, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out[:, 1], s, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out[:, 2], out[:, 1])  # r_theta_cs puts sin at [0, 1] ...
    np.testing.assert_array_equal(out[:, 3], -out[:, 1])  # ... and -sin at [1, 0]
