"""Truth tests of the gravity model (eq. 5.61–5.65) against outside references.

References: the numerical gradient of the potential 5.61 (g = -grad U), the J2 field written
independently in spherical components, the closed-form equatorial and polar values, and the
published WGS-84 normal gravity (NIMA TR8350.2, 3rd ed., Table 3.4).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taichi_launch.constants import J2, MU_E, R_EQ
from taichi_launch.reference.gravity import gravity_accel, potential

#: WGS-84 semi-minor axis b [m] (NIMA TR8350.2, Table 3.3).
B_WGS84 = 6356752.3142


@pytest.fixture
def positions(rng):
    """Random ECI positions between the polar radius and 2000 km above the equatorial one."""
    u = rng.normal(size=(300, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u * rng.uniform(B_WGS84, R_EQ + 2000e3, 300)[:, None]


def _num_grad(f, r, h=50.0):
    """Central-difference gradient of a scalar field f: (N, 3) -> (N,), step h [m]."""
    grad = np.empty_like(r)
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        grad[:, k] = (f(r + e) - f(r - e)) / (2.0 * h)
    return grad


def _rel(a, b):
    return np.linalg.norm(a - b, axis=-1) / np.linalg.norm(b, axis=-1)


def test_acceleration_is_minus_gradient_of_potential(positions):
    g_num = -_num_grad(potential, positions)
    assert _rel(gravity_accel(positions), g_num).max() < 1e-7


def test_j2_part_is_minus_gradient_of_j2_potential(positions):
    """The J2 term alone (1e-3 of g) against the gradient of U + mu/r."""

    def u_j2(r):
        return potential(r) + MU_E / np.linalg.norm(r, axis=1)

    r = np.linalg.norm(positions, axis=1, keepdims=True)
    g_j2 = gravity_accel(positions) + MU_E * positions / r**3
    assert _rel(g_j2, -_num_grad(u_j2, positions)).max() < 1e-6


def test_spherical_components(positions):
    """g_r = -mu/r^2 [1 - 3/2 J2 (R/r)^2 (3 sin^2 phi - 1)], g_phi = -3 mu J2 R^2 sin cos / r^4
    (e.g. Vallado, Fundamentals of Astrodynamics, the J2 field in spherical form)."""
    x, y, z = positions.T
    r = np.linalg.norm(positions, axis=1)
    phi, lam = np.arcsin(z / r), np.arctan2(y, x)
    g_r = -MU_E / r**2 * (1.0 - 1.5 * J2 * (R_EQ / r) ** 2 * (3.0 * np.sin(phi) ** 2 - 1.0))
    g_phi = -3.0 * MU_E * J2 * R_EQ**2 * np.sin(phi) * np.cos(phi) / r**4
    e_r = positions / r[:, None]
    e_phi = np.stack([-np.sin(phi) * np.cos(lam), -np.sin(phi) * np.sin(lam), np.cos(phi)], 1)
    want = g_r[:, None] * e_r + g_phi[:, None] * e_phi
    assert _rel(gravity_accel(positions), want).max() < 1e-13


def test_equatorial_and_polar_closed_form():
    """On the equator g = mu/a^2 (1 + 3/2 J2); at the poles g = mu/b^2 (1 - 3 J2 a^2/b^2)."""
    a, b = R_EQ, B_WGS84
    g = gravity_accel(np.array([[a, 0, 0], [0, -a, 0], [0, 0, b], [0, 0, -b]]))
    g_eq, g_pole = MU_E / a**2 * (1 + 1.5 * J2), MU_E / b**2 * (1 - 3 * J2 * a**2 / b**2)
    want = np.array([[-g_eq, 0, 0], [0, g_eq, 0], [0, 0, -g_pole], [0, 0, g_pole]])
    np.testing.assert_allclose(g, want, rtol=1e-14, atol=1e-14)
    # J2 strengthens the pull on the equator and weakens it at the poles at the same r
    # (the thesis's §5.4.3 sentence says the reverse).
    g_same_r = np.linalg.norm(gravity_accel(np.array([[a, 0, 0], [0, 0, a]])), axis=1)
    assert g_same_r[0] > MU_E / a**2 > g_same_r[1]


def test_published_wgs84_normal_gravity():
    """WGS-84 normal gravity gamma_e = 9.7803253359, gamma_p = 9.8321849378 m/s^2 include the
    centrifugal term; gravitation only is gamma_e + omega^2 a on the equator and gamma_p at
    the pole. The J2-only field omits J4 and higher (about 1e-5 of g)."""
    omega, a = 7.292115e-5, R_EQ
    g = np.linalg.norm(gravity_accel(np.array([[a, 0, 0], [0, 0, B_WGS84]])), axis=1)
    np.testing.assert_allclose(g, [9.7803253359 + omega**2 * a, 9.8321849378], rtol=2e-5)


def test_symmetry(positions, rng):
    """Axisymmetric about z and symmetric about the equatorial plane."""
    g = gravity_accel(positions)
    rot = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi, (len(positions), 1)))
    assert _rel(gravity_accel(rot.apply(positions)), rot.apply(g)).max() < 1e-14
    np.testing.assert_allclose(potential(rot.apply(positions)), potential(positions), rtol=1e-15)
    mirror = np.array([1.0, 1.0, -1.0])
    np.testing.assert_array_equal(gravity_accel(positions * mirror), g * mirror)
    np.testing.assert_array_equal(potential(positions * mirror), potential(positions))
