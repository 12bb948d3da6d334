"""Parity: rigid_body_derivatives @ti.func against its numpy twin."""

import numpy as np
import taichi as ti

from taichi_launch.kernels import dynamics as kd
from taichi_launch.reference import dynamics as dy
from taichi_launch.reference.quaternion import quat_normalize

V3 = ti.types.ndarray(dtype=ti.math.vec3, ndim=1)
V4 = ti.types.ndarray(dtype=ti.math.vec4, ndim=1)
M3 = ti.types.ndarray(dtype=ti.math.mat3, ndim=1)
S = ti.types.ndarray(dtype=ti.f64, ndim=1)


@ti.kernel
def probe(F_I: V3, M_I: V3, m: S, I_B: M3, q: V4, w_I: V3, a_I: V3, dw_I: V3):
    for i in range(m.shape[0]):
        a_I[i], dw_I[i] = kd.rigid_body_derivatives(F_I[i], M_I[i], m[i], I_B[i], q[i], w_I[i])


def random_inertia(rng, n):
    """Symmetric positive definite tensors, principal moments 1e2..1e6 kg m^2, random axes."""
    a = rng.normal(size=(n, 3, 3))
    Q, _ = np.linalg.qr(a)
    d = 10.0 ** rng.uniform(2.0, 6.0, size=(n, 3))
    return np.einsum("nij,nj,nkj->nik", Q, d, Q)


def test_rigid_body_derivatives_parity(ti_cpu, rng):
    n = 300
    F = rng.normal(size=(n, 3)) * 1e6
    M = rng.normal(size=(n, 3)) * 1e4
    M[:10] = 0.0  # torque-free members
    m = 10.0 ** rng.uniform(2.0, 5.0, size=n)
    I_B = random_inertia(rng, n)
    I_B[:20] = np.diag([1.0, 2.0, 3.0]) * 1e3  # diagonal tensors
    q = quat_normalize(rng.normal(size=(n, 4)))
    w = rng.normal(size=(n, 3)) * 0.5
    w[5:15] = 0.0  # at rest (5:10 also torque-free)
    a, dw = np.zeros((n, 3)), np.zeros((n, 3))
    probe(F, M, m, I_B, q, w, a, dw)
    a_ref, dw_ref = dy.rigid_body_derivatives(F, M, m, I_B, q, w)
    np.testing.assert_allclose(a, a_ref, rtol=1e-14, atol=0)
    scale = np.linalg.norm(dw_ref, axis=1)
    err = np.linalg.norm(dw - dw_ref, axis=1)
    assert np.all(err <= 1e-12 * scale), (err / scale).max()
    np.testing.assert_array_equal(dw[:10][np.all(w[:10] == 0.0, axis=1)], 0.0)


@ti.kernel
def probe_loads(Fa: V3, Ma: V3, Ft: V3, m: S, r_cm: V3, r_mrp: V3, F_n: S, M_mrp: V3, M_n: S, n_B: V3, n_lat: S):
    for i in range(m.shape[0]):
        F_n[i], M_mrp[i], M_n[i], n_B[i], n_lat[i] = kd.load_indicators(Fa[i], Ma[i], Ft[i], m[i], r_cm[i], r_mrp[i])


def test_load_indicators_parity_and_truth(ti_cpu, rng):
    """The loads of a loads review: kernel = numpy, and both against an independent computation
    (np.cross for the moment transfer, the 3-4-5 triangle, g0 from scipy.constants)."""
    from scipy.constants import g as g0

    n = 200
    Fa = rng.normal(size=(n, 3)) * 1e5
    Ma = rng.normal(size=(n, 3)) * 1e5
    Ft = rng.normal(size=(n, 3)) * 1e6
    m = 10.0 ** rng.uniform(2.0, 5.0, size=n)
    r_cm = rng.normal(size=(n, 3)) * 5.0
    r_mrp = rng.normal(size=(n, 3)) * 5.0
    Fa[0] = (1e4, 3e3, 4e3)  # F_n = 5 kN exactly
    ref = dy.load_indicators(Fa, Ma, Ft, m, r_cm, r_mrp)
    got = [np.zeros(n), np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3)), np.zeros(n)]
    probe_loads(Fa, Ma, Ft, m, r_cm, r_mrp, *got)
    for a, b in zip(got, ref):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-9)
    F_n, M_mrp, M_n, n_B, n_lat = ref
    assert F_n[0] == 5e3
    np.testing.assert_allclose(F_n, np.hypot(Fa[:, 1], Fa[:, 2]), rtol=1e-15)
    # the moment about the MRP: the same force system, so M_mrp = M_cm - (r_mrp - r_cm) x F
    np.testing.assert_allclose(M_mrp, Ma - np.cross(r_mrp - r_cm, Fa), rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(M_n, np.hypot(M_mrp[:, 1], M_mrp[:, 2]), rtol=1e-15)
    np.testing.assert_allclose(n_B * m[:, None] * g0, Fa + Ft, rtol=1e-14)
    np.testing.assert_allclose(n_lat, np.hypot(n_B[:, 1], n_B[:, 2]), rtol=1e-15)
