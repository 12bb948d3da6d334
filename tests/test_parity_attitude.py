"""Parity: attitude @ti.funcs against their numpy twins, incl. theta below 1e-12 and zero rate."""

import numpy as np
import taichi as ti

from taichi_launch.kernels import attitude as ka
from taichi_launch.reference import attitude as at
from taichi_launch.reference.quaternion import quat_normalize

V3 = ti.types.ndarray(dtype=ti.math.vec3, ndim=1)
V4 = ti.types.ndarray(dtype=ti.math.vec4, ndim=1)
M3 = ti.types.ndarray(dtype=ti.math.mat3, ndim=1)
S = ti.types.ndarray(dtype=ti.f64, ndim=1)
N = 400


@ti.kernel
def probe(q: V4, q2: V4, w_I: V3, dw_I: V3, dt: S, improved: V4, previous: V4, error: S, omega: M3):
    for i in range(dt.shape[0]):
        improved[i] = ka.attitude_improved(q[i], w_I[i], dw_I[i], dt[i])
        previous[i] = ka.attitude_previous(q[i], w_I[i], dt[i])
        error[i] = ka.attitude_error(q2[i], q[i])
        omega[i] = ka.skew(w_I[i])


def inputs(rng):
    q = quat_normalize(rng.normal(size=(N, 4)))
    w = rng.normal(size=(N, 3)) * 10.0 ** rng.uniform(-3.0, 1.0, size=(N, 1))
    dw = rng.normal(size=(N, 3)) * 10.0 ** rng.uniform(-3.0, 1.0, size=(N, 1))
    dt = 10.0 ** rng.uniform(-3.0, -0.5, size=N)
    dt[:100] = 1.0 / 60.0
    w[:10], dw[:10] = 0.0, 0.0  # zero rate: dq = identity
    w[10:20], dw[10:20] = 1e-14 * rng.normal(size=(10, 3)), 0.0  # theta < 1e-12: eq. 5.10
    w[20:30] = rng.normal(size=(10, 3)) * 5e-11  # theta around the 1e-12 threshold
    dw[20:30] = 0.0
    w[30:40] = rng.normal(size=(10, 3)) * 100.0  # large steps (several rad) for eq. 5.3
    q2 = quat_normalize(q + rng.normal(size=(N, 4)) * 10.0 ** rng.uniform(-6, 0, size=(N, 1)))
    q2[:10] = q[:10]  # zero error
    q2[10:20] = -q[10:20]  # same attitude, other sign
    return q, q2, w, dw, dt


def test_attitude_parity(ti_cpu, rng):
    q, q2, w, dw, dt = inputs(rng)
    theta = np.linalg.norm(w + 0.5 * dw * dt[:, None], axis=1) * dt
    assert np.sum(theta <= at.THETA_SMALL) >= 15 and np.sum(theta > at.THETA_SMALL) >= 300
    out = dict(improved=np.zeros((N, 4)), previous=np.zeros((N, 4)), error=np.zeros(N), omega=np.zeros((N, 3, 3)))
    probe(q, q2, w, dw, dt, out["improved"], out["previous"], out["error"], out["omega"])
    np.testing.assert_allclose(out["improved"], at.attitude_improved(q, w, dw, dt), rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(out["previous"], at.attitude_previous(q, w, dt), rtol=1e-12, atol=1e-13)
    np.testing.assert_array_equal(out["omega"], at.skew(w))
    err_ref = at.attitude_error(q2, q)
    # acos has an infinite slope at 1 (one ulp of q_err,w moves theta by ~eps / theta):
    # compare cos(err / 2), the quantity actually computed, to an ulp, and theta itself where
    # it is well conditioned
    np.testing.assert_allclose(np.cos(out["error"] / 2), np.cos(err_ref / 2), rtol=0, atol=3e-16)
    big = err_ref > 1e-3
    assert big.sum() > 200
    bound = 1e-15 / np.sin(err_ref[big] / 2) + 1e-14 * err_ref[big]
    assert np.all(np.abs(out["error"][big] - err_ref[big]) <= bound)
    # same attitude (q2 = +-q): zero up to the acos resolution, 2 acos(1 - 2 eps) ~ 6e-8 rad
    assert np.all(out["error"][:20] < 1e-7) and np.all(err_ref[:20] < 1e-7)
    np.testing.assert_allclose(out["improved"][:10], q[:10], rtol=0, atol=3e-16)  # dq = 1
