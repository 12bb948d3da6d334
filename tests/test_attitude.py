"""Truth tests of the attitude schemes (eqs. 5.3-5.11) and the error metric (5.5-5.6):
scipy's Rotation (exact rotation vectors, relative-rotation magnitudes), closed forms, and
the constant-torque case of §5.1.6 (Table 5.2)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taichi_launch.reference.attitude import THETA_SMALL, attitude_error, attitude_improved, attitude_previous, skew
from taichi_launch.reference.dynamics import rigid_body_derivatives
from taichi_launch.reference.integrator import rk4_combine


def to_scipy(q):
    return Rotation.from_quat(np.roll(q, -1, axis=-1))


def from_scipy(rot):
    q = np.roll(rot.as_quat(), 1, axis=-1)
    return q * np.where(q[..., :1] < 0.0, -1.0, 1.0)


def scipy_error(q_ref, q):
    """Angle of the relative rotation, scipy's own (atan2-based) magnitude."""
    return (to_scipy(q_ref).inv() * to_scipy(q)).magnitude()


@pytest.fixture
def attitudes(rng):
    return from_scipy(Rotation.random(300, random_state=rng.integers(2**31)))


def test_improved_step_is_the_exact_rotation_of_the_midpoint_rate(attitudes, rng):
    """q_next = exp(w_mid dt) (x) q: rotation vector w_mid dt in INERTIAL axes (left product)."""
    n = len(attitudes)
    w = rng.normal(size=(n, 3)) * 2.0
    dw = rng.normal(size=(n, 3))
    dt = 0.05
    got = attitude_improved(attitudes, w, dw, dt)
    want = from_scipy(Rotation.from_rotvec((w + 0.5 * dw * dt) * dt) * to_scipy(attitudes))
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-15)


def test_improved_small_angle_branch(attitudes, rng):
    """theta <= 1e-12 rad uses dq = [1, w dt / 2] (5.10): still the exact rotation to rounding."""
    n = len(attitudes)
    w = rng.normal(size=(n, 3)) * 1e-12
    dt = 0.1
    assert np.all(np.linalg.norm(w, axis=1) * dt < 10 * THETA_SMALL)
    got = attitude_improved(attitudes, w, np.zeros((n, 3)), dt)
    want = from_scipy(Rotation.from_rotvec(w * dt) * to_scipy(attitudes))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    np.testing.assert_allclose(attitude_improved(attitudes, 0 * w, 0 * w, dt), attitudes, atol=3e-16)


def test_previous_step_closed_form_about_z():
    """Eq. 5.3 about z with phi = w dt: A = [[1 - phi^2/2, -phi], [phi, 1 - phi^2/2]] (times R);
    A is not orthogonal, so Shepperd's rows of K = 4 q q^T disagree: the trace row (chosen
    while 4 - phi^2 >= phi^2) is proportional to [4 - phi^2, 0, 0, 2 phi], a rotation of
    2 atan2(2 phi, 4 - phi^2); beyond phi = sqrt(2) the z row [2 phi, 0, 0, phi^2] is chosen,
    a rotation of 2 atan2(phi, 2). Neither is phi."""
    phi = np.array([1e-3, 0.05, 0.3, 1.0, 1.4, 1.45, 1.9, 3.0])
    dt = 1.0 / 60.0
    w = np.zeros((len(phi), 3))
    w[:, 2] = phi / dt
    q = attitude_previous(np.tile([1.0, 0.0, 0.0, 0.0], (len(phi), 1)), w, dt)
    angle = np.where(phi**2 > 4.0 - phi**2, 2.0 * np.arctan2(phi, 2.0), 2.0 * np.arctan2(2.0 * phi, 4.0 - phi**2))
    np.testing.assert_allclose(
        q, np.stack([np.cos(angle / 2), 0 * phi, 0 * phi, np.sin(angle / 2)], axis=-1), rtol=0, atol=1e-15
    )


def test_previous_step_local_error_is_third_order(attitudes, rng):
    n = len(attitudes)
    w = rng.normal(size=(n, 3))
    errs = []
    for dt in (0.02, 0.01):
        exact = from_scipy(Rotation.from_rotvec(w * dt) * to_scipy(attitudes))
        errs.append(scipy_error(exact, attitude_previous(attitudes, w, dt)).max())
    assert 7.0 < errs[0] / errs[1] < 9.0, errs


def test_skew_is_the_cross_product_matrix(rng):
    w, x = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", skew(w), x), np.cross(w, x), atol=1e-15)


def test_attitude_error_matches_scipy_magnitude(attitudes, rng):
    n = len(attitudes)
    axis = rng.normal(size=(n, 3))
    angle = np.concatenate([10.0 ** rng.uniform(-5.0, 0.0, size=n - 50), rng.uniform(1.0, 3.1, 50)])
    rotvec = axis / np.linalg.norm(axis, axis=1, keepdims=True) * angle[:, None]
    q = from_scipy(Rotation.from_rotvec(rotvec) * to_scipy(attitudes))
    q[::2] *= -1.0  # the double cover must not matter
    err = attitude_error(attitudes, q)
    # acos near 1 resolves only ~3e-8 rad: absolute tolerance
    np.testing.assert_allclose(err, scipy_error(attitudes, q), rtol=1e-9, atol=5e-8)
    np.testing.assert_allclose(err, np.linalg.norm(rotvec, axis=1), rtol=1e-9, atol=5e-8)
    assert np.all((err >= 0.0) & (err <= np.pi))
    assert np.all(attitude_error(attitudes, attitudes) < 1e-7)


@pytest.mark.parametrize("fn", ["improved", "previous"])
@pytest.mark.parametrize("dt", [0.0, -1.0 / 60.0, np.nan])
def test_bad_dt_raises(fn, dt):
    q, w = np.array([[1.0, 0.0, 0.0, 0.0]]), np.zeros((1, 3))
    with pytest.raises(ValueError, match="'dt'"):
        attitude_improved(q, w, w, dt) if fn == "improved" else attitude_previous(q, w, dt)


# --- §5.1.6: constant torque about body z from rest, identity start (Table 5.2) ---
MASS, LENGTH = 1000.0, 2.0  # kg, m (eq. 5.12)
INERTIA = MASS * LENGTH**2 / 6.0  # 666.67 kg m^2
TORQUE = 1000.0  # N m: a 1 kN force at 1 m from the centre of mass
DT = 1.0 / 60.0


def constant_torque_run():
    """Members 0 (improved) and 1 (previous); RK4 on w_I with rigid_body_derivatives, attitude
    once per step from w_I and dw_I at the start of the step. Returns {t: (q, q_ref)}."""
    I_B = np.eye(3) * INERTIA
    M_I = np.array([[0.0, 0.0, TORQUE]] * 2)
    zero, m = np.zeros((2, 3)), np.full(2, MASS)
    q, w = np.array([[1.0, 0.0, 0.0, 0.0]] * 2), np.zeros((2, 3))
    out = {}
    for k in range(1, 7201):

        def dw(x):
            return rigid_body_derivatives(zero, M_I, m, I_B, q, x)[1]

        k1 = dw(w)
        k2 = dw(w + 0.5 * DT * k1)
        k3 = dw(w + 0.5 * DT * k2)
        k4 = dw(w + DT * k3)
        q = np.concatenate([attitude_improved(q[:1], w[:1], k1[:1], DT), attitude_previous(q[1:], w[1:], DT)])
        w = rk4_combine(w, k1, k2, k3, k4, DT)
        assert np.all(np.abs(np.linalg.norm(q, axis=1) - 1.0) < 1e-15) and np.all(q[:, 0] >= 0)
        if k in (180, 7200):
            theta = 0.5 * (TORQUE / INERTIA) * (k * DT) ** 2  # eq. 5.13
            q_ref = np.array([np.cos(theta / 2), 0.0, 0.0, np.sin(theta / 2)])  # eq. 5.14
            out[round(k * DT)] = (q, np.tile(q_ref, (2, 1)))
    return out


@pytest.fixture(scope="module")
def table_5_2():
    return constant_torque_run()


def test_constant_torque_improved_meets_table_5_2(table_5_2):
    """Improved scheme: thesis 0.012 deg at 3 s and < 1 deg at 120 s; reached: below the
    acos resolution (0 deg by eq. 5.6; scipy 6e-13 deg at 3 s, 4.5e-8 deg at 120 s)."""
    for t, bound in ((3, 0.012), (120, 1.0)):
        q, q_ref = table_5_2[t]
        e56 = np.degrees(attitude_error(q_ref[:1], q[:1]))[0]
        e_scipy = np.degrees(scipy_error(q_ref[:1], q[:1]))[0]
        assert e56 <= bound and e_scipy <= bound, (t, e56, e_scipy)
        assert abs(e56 - e_scipy) < np.degrees(5e-8)
    assert np.degrees(scipy_error(*[x[:1] for x in table_5_2[120]]))[0] < 1e-6


def test_constant_torque_previous_scheme_errors(table_5_2):
    """Previous scheme: at 3 s the error is the half-step rate lag alpha t dt / 2 (2.15 deg)
    less the eq. 5.3 truncation gain; reached 1.97 deg (thesis 2.33). At 120 s the steps turn
    by up to 3 rad and the scheme has diverged (thesis 114 deg, here 158.7 deg); the value
    depends on rounding (Shepperd's branch choice on a non-orthogonal matrix), so only
    "far off" is asserted."""
    q, q_ref = table_5_2[3]
    e3 = np.degrees(attitude_error(q_ref[1:], q[1:]))[0]
    assert abs(e3 - np.degrees(scipy_error(q_ref[1:], q[1:]))[0]) < 1e-6
    lag = np.degrees(0.5 * (TORQUE / INERTIA) * 3.0 * DT)
    assert 0.85 * lag < e3 < lag, (e3, lag)
    q, q_ref = table_5_2[120]
    e120 = np.degrees(attitude_error(q_ref[1:], q[1:]))[0]
    assert abs(e120 - np.degrees(scipy_error(q_ref[1:], q[1:]))[0]) < 1e-6
    assert e120 > 10.0
