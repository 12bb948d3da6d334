"""Parity: Taichi pad twins vs the numpy reference (Earth-fixed step, release, flight clock,
tower drift) at random states."""

import numpy as np
import taichi as ti

from taichi_launch.constants import OMEGA_E
from taichi_launch.kernels import pad as kp
from taichi_launch.reference import pad as ref

vec3, vec4 = ti.math.vec3, ti.math.vec4


@ti.kernel
def _probe(
    r: ti.types.ndarray(dtype=vec3, ndim=1),
    v: ti.types.ndarray(dtype=vec3, ndim=1),
    w: ti.types.ndarray(dtype=vec3, ndim=1),
    q: ti.types.ndarray(dtype=vec4, ndim=1),
    thrust: ti.types.ndarray(dtype=ti.f64, ndim=1),
    mass: ti.types.ndarray(dtype=ti.f64, ndim=1),
    held: ti.types.ndarray(dtype=ti.i32, ndim=1),
    t_lo: ti.types.ndarray(dtype=ti.f64, ndim=1),
    out_r: ti.types.ndarray(dtype=vec3, ndim=1),
    out_v: ti.types.ndarray(dtype=vec3, ndim=1),
    out_w: ti.types.ndarray(dtype=vec3, ndim=1),
    out_q: ti.types.ndarray(dtype=vec4, ndim=1),
    rel: ti.types.ndarray(dtype=ti.i32, ndim=1),
    clock: ti.types.ndarray(dtype=ti.f64, ndim=1),
    drift: ti.types.ndarray(dtype=ti.f64, ndim=1),
    omega: ti.f64,
    dt: ti.f64,
    t: ti.f64,
):
    for i in range(r.shape[0]):
        out_r[i], out_v[i], out_w[i], out_q[i] = kp.earth_fixed_step(r[i], v[i], w[i], q[i], omega, dt)
        rel[i] = kp.released(thrust[i], mass[i], vec3(0.0, 0.0, -9.8) + 0.01 * v[i])
        clock[i] = kp.flight_time(t, held[i], t_lo[i])
        up = r[i] / r[i].norm()
        drift[i] = kp.horizontal_drift(r[i] + v[i], r[i], up)


def test_pad_parity(ti_cpu, rng):
    n = 500
    r = rng.normal(size=(n, 3)) * 6.4e6
    v = rng.normal(size=(n, 3)) * 30.0
    w = rng.normal(size=(n, 3)) * 1e-3
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    thrust = rng.uniform(0.5e6, 2e6, n)
    mass = rng.uniform(0.5e5, 2e5, n)
    held = rng.integers(0, 2, n).astype(np.int32)
    t_lo = np.where(rng.random(n) < 0.5, np.nan, rng.uniform(0.0, 5.0, n))
    outs = [np.zeros((n, 3)) for _ in range(3)] + [np.zeros((n, 4))]
    rel, clock, drift = np.zeros(n, np.int32), np.zeros(n), np.zeros(n)
    dt, t = 1.0 / 60.0, 7.5
    _probe(r, v, w, q, thrust, mass, held, t_lo, *outs, rel, clock, drift, OMEGA_E, dt, t)
    for got, want in zip(outs, ref.earth_fixed_step(r, v, w, q, OMEGA_E, dt)):
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-14 * np.abs(want).max())
    g = np.array([0.0, 0.0, -9.8]) + 0.01 * v
    np.testing.assert_array_equal(rel.astype(bool), ref.released(thrust, mass, g))
    np.testing.assert_array_equal(clock, ref.flight_time(t, held, t_lo))
    up = r / np.linalg.norm(r, axis=1, keepdims=True)
    np.testing.assert_allclose(drift, ref.horizontal_drift(r + v, r, up), rtol=1e-9)
