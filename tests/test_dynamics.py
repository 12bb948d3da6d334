"""Truth tests of the rigid-body equations (eqs. 4.2-4.3) and of their integration with RK4
and the improved attitude scheme, against body-axes Euler equations, scipy's Rotation and
scipy's solve_ivp."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from taichi_launch.reference.attitude import attitude_improved
from taichi_launch.reference.dynamics import inverse3, rigid_body_derivatives
from taichi_launch.reference.integrator import rk4_combine

I_TF = np.diag([1.0, 2.0, 3.0]) * 1e3  # kg m^2, asymmetric body of the torque-free tests


def scipy_rot(q):
    return Rotation.from_quat(np.roll(q, -1, axis=-1))


def random_inertia(rng, n, decades=4.0):
    """SPD tensors, principal moments 1e2 .. 1e2 * 10**decades kg m^2, random principal axes."""
    Q = Rotation.random(n, random_state=rng.integers(2**31)).as_matrix()
    d = 10.0 ** rng.uniform(2.0, 2.0 + decades, size=(n, 3))
    return np.einsum("nij,nj,nkj->nik", Q, d, Q)


def random_state(rng, n):
    rot = Rotation.random(n, random_state=rng.integers(2**31))
    q = np.roll(rot.as_quat(), 1, axis=-1)
    return rot, q, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 1e3


def test_translational_acceleration_is_force_over_mass():
    a, _ = rigid_body_derivatives(
        [[0.0, 3e4, -2e4]], np.zeros((1, 3)), [2000.0], np.eye(3), [[1.0, 0.0, 0.0, 0.0]], np.zeros((1, 3))
    )
    np.testing.assert_allclose(a, [[0.0, 15.0, -10.0]], rtol=1e-15)


def test_rotational_acceleration_matches_body_axes_euler_equations(rng):
    """dw_I = R dw_B with Euler's equations I_B dw_B = M_B - w_B x I_B w_B (d(R w_B)/dt = R dw_B
    because dR/dt w_B = w_I x w_I = 0), solved with numpy's LAPACK, R from scipy."""
    n = 200
    rot, q, w_I, M_I = random_state(rng, n)
    I_B = random_inertia(rng, n)
    _, dw_I = rigid_body_derivatives(np.zeros((n, 3)), M_I, np.ones(n), I_B, q, w_I)
    w_B, M_B = rot.apply(w_I, inverse=True), rot.apply(M_I, inverse=True)
    rhs = M_B - np.cross(w_B, np.einsum("nij,nj->ni", I_B, w_B))
    dw_B = np.linalg.solve(I_B, rhs[..., None])[..., 0]
    np.testing.assert_allclose(dw_I, rot.apply(dw_B), rtol=1e-9, atol=1e-12 * np.abs(dw_B).max())


def test_rate_of_inertial_angular_momentum_is_the_moment(rng):
    """Euler's law d(I_I w_I)/dt = M_I, by a central difference in time: the attitude moves
    with exp(w_I h) (scipy) and the rate with dw_I."""
    n = 50
    rot, q, w_I, M_I = random_state(rng, n)
    I_B = random_inertia(rng, n, decades=1.0)
    _, dw_I = rigid_body_derivatives(np.zeros((n, 3)), M_I, np.ones(n), I_B, q, w_I)

    def momentum(h):
        R = (Rotation.from_rotvec(w_I * h) * rot).as_matrix()
        I_I = R @ I_B @ np.swapaxes(R, -1, -2)
        return np.einsum("nij,nj->ni", I_I, w_I + dw_I * h)

    h = 1e-5
    dH = (momentum(h) - momentum(-h)) / (2 * h)
    scale = np.linalg.norm(I_B, axis=(1, 2)) * np.linalg.norm(w_I, axis=1) ** 2
    assert np.all(np.linalg.norm(dH - M_I, axis=1) < 1e-6 * (scale + np.linalg.norm(M_I, axis=1)))


def test_inverse3_matches_lapack(rng):
    """Cofactor inverse: relative error about 1e-17 cond^2 (6e-12 at cond 1e3)."""
    A = random_inertia(rng, 500, decades=3.0)
    got, want = inverse3(A), np.linalg.inv(A)
    rel = np.linalg.norm(got - want, axis=(1, 2)) / np.linalg.norm(want, axis=(1, 2))
    assert np.all(rel < 1e-10), rel.max()
    D = np.diag([1e4, 1e7, 1e7])  # a slender launcher's diagonal tensor
    np.testing.assert_allclose(inverse3(D), np.diag(1.0 / np.diag(D)), rtol=1e-15, atol=0)


@pytest.mark.parametrize("m", [0.0, -5.0])
def test_non_positive_mass_raises(m):
    with pytest.raises(ValueError, match="'m'"):
        rigid_body_derivatives(
            np.zeros((1, 3)), np.zeros((1, 3)), [m], np.eye(3), [[1.0, 0.0, 0.0, 0.0]], np.zeros((1, 3))
        )


# --- torque-free asymmetric body: rigid_body_derivatives + rk4_combine + attitude_improved ---


def propagate(q, w_I, dt, steps, predict_stage_attitude):
    """Torque-free rotation: RK4 on w_I, attitude_improved on q once per step.

    predict_stage_attitude=False holds q during the stages (shared/design.md step order);
    True evaluates stages 2-4 with q predicted by attitude_improved(q, w, k1, c dt).
    Returns q, w_I and the extreme |q| and q_w seen over the steps.
    """
    n = len(q)
    zero, one = np.zeros((n, 3)), np.ones(n)

    def dw(q_stage, w):
        return rigid_body_derivatives(zero, zero, one, I_TF, q_stage, w)[1]

    norm_dev, qw_min = 0.0, 1.0
    for _ in range(steps):
        k1 = dw(q, w_I)
        q_next = attitude_improved(q, w_I, k1, dt)
        q_half = attitude_improved(q, w_I, k1, 0.5 * dt) if predict_stage_attitude else q
        k2 = dw(q_half, w_I + 0.5 * dt * k1)
        k3 = dw(q_half, w_I + 0.5 * dt * k2)
        k4 = dw(q_next if predict_stage_attitude else q, w_I + dt * k3)
        w_I = rk4_combine(w_I, k1, k2, k3, k4, dt)
        q = q_next
        norm_dev = max(norm_dev, np.abs(np.linalg.norm(q, axis=1) - 1.0).max())
        qw_min = min(qw_min, q[:, 0].min())
    return q, w_I, norm_dev, qw_min


def euler_body(w0_B, t_end):
    """Body-axes Euler equations of the torque-free body, scipy DOP853 at rtol 1e-12."""
    d = np.diag(I_TF)
    return np.stack(
        [
            solve_ivp(
                lambda t, w: np.cross(-w, d * w) / d, (0.0, t_end), w0, method="DOP853", rtol=1e-12, atol=1e-14
            ).y[:, -1]
            for w0 in w0_B
        ]
    )


def momentum_energy(q, w_I):
    R = scipy_rot(q).as_matrix()
    H = np.einsum("nij,nj->ni", R @ I_TF @ np.swapaxes(R, -1, -2), w_I)
    return H, 0.5 * np.einsum("ni,ni->n", w_I, H)


@pytest.fixture
def torque_free_start(rng):
    """Four members, |w| = 0.5 rad/s in random directions (far faster than a launcher turns)."""
    rot = Rotation.random(4, random_state=rng.integers(2**31))
    w0_B = rng.normal(size=(4, 3))
    w0_B *= 0.5 / np.linalg.norm(w0_B, axis=1, keepdims=True)
    return np.roll(rot.as_quat(), 1, axis=-1), rot.apply(w0_B), w0_B


def test_torque_free_60s_conserves_momentum_energy_and_matches_euler(torque_free_start):
    q0, w0_I, w0_B = torque_free_start
    dt, steps = 1.0 / 60.0, 3600
    q, w, norm_dev, qw_min = propagate(q0, w0_I, dt, steps, predict_stage_attitude=True)
    H0, E0 = momentum_energy(q0, w0_I)
    H, E = momentum_energy(q, w)
    # reached (seeded run): |dH|/|H| <= 2.9e-5, |dE|/E <= 2.0e-6, w_B within 2.0e-4 of |w0|
    assert np.all(np.linalg.norm(H - H0, axis=1) / np.linalg.norm(H0, axis=1) < 1e-4)
    assert np.all(np.abs(E - E0) / E0 < 1e-5)
    w_B = scipy_rot(q).apply(w, inverse=True)
    rel = np.linalg.norm(w_B - euler_body(w0_B, dt * steps), axis=1) / np.linalg.norm(w0_B, axis=1)
    assert np.all(rel < 5e-4), rel
    assert norm_dev < 1e-15 and qw_min >= 0.0


def test_torque_free_convergence_order(torque_free_start):
    """Against solve_ivp over 5 s: second order with stage attitudes predicted, only first
    order when q is held during the RK4 stages (the inertial-frame I_I is then stale)."""
    q0, w0_I, w0_B = torque_free_start
    ref = euler_body(w0_B, 5.0)
    for predict, low, high in ((True, 3.5, 4.5), (False, 1.8, 2.2)):
        errs = []
        for dt in (1.0 / 60.0, 1.0 / 120.0):
            q, w, _, _ = propagate(q0, w0_I, dt, int(round(5.0 / dt)), predict)
            errs.append(np.linalg.norm(scipy_rot(q).apply(w, inverse=True) - ref, axis=1).max())
        assert low < errs[0] / errs[1] < high, (predict, errs[0] / errs[1])
