"""Parity: rk4_combine @ti.func against its numpy twin (scalars and vec3)."""

import numpy as np
import taichi as ti

from taichi_launch.kernels import integrator as ki
from taichi_launch.reference import integrator as ig

V3 = ti.types.ndarray(dtype=ti.math.vec3, ndim=1)
S = ti.types.ndarray(dtype=ti.f64, ndim=1)


@ti.kernel
def probe_vec(x: V3, k1: V3, k2: V3, k3: V3, k4: V3, dt: S, out: V3):
    for i in range(dt.shape[0]):
        out[i] = ki.rk4_combine(x[i], k1[i], k2[i], k3[i], k4[i], dt[i])


@ti.kernel
def probe_scalar(x: S, k1: S, k2: S, k3: S, k4: S, dt: S, out: S):
    for i in range(dt.shape[0]):
        out[i] = ki.rk4_combine(x[i], k1[i], k2[i], k3[i], k4[i], dt[i])


def test_rk4_combine_parity_vec3(ti_cpu, rng):
    n = 500
    x, k1, k2, k3, k4 = (rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-3, 6, size=(n, 1)) for _ in range(5))
    dt = 10.0 ** rng.uniform(-4.0, 0.0, size=n)
    out = np.zeros((n, 3))
    probe_vec(x, k1, k2, k3, k4, dt, out)
    want = ig.rk4_combine(x, k1, k2, k3, k4, dt)
    np.testing.assert_allclose(out, want, rtol=1e-14, atol=1e-14 * np.abs(want).max())


def test_rk4_combine_parity_scalar(ti_cpu, rng):
    n = 500
    x, k1, k2, k3, k4 = (rng.normal(size=n) for _ in range(5))
    dt = np.full(n, 1.0 / 60.0)
    out = np.zeros(n)
    probe_scalar(x, k1, k2, k3, k4, dt, out)
    np.testing.assert_allclose(out, ig.rk4_combine(x, k1, k2, k3, k4, 1.0 / 60.0), rtol=1e-14, atol=1e-15)
