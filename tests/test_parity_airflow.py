"""Parity: kernels/airflow.py relative_airflow against its numpy twin (rel 1e-9 or better)."""

import numpy as np
import taichi as ti

from taichi_launch.constants import OMEGA_E
from taichi_launch.kernels import airflow as ka
from taichi_launch.reference import airflow as na
from taichi_launch.reference.quaternion import quat_normalize

ARR1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
ARR2 = ti.types.ndarray(dtype=ti.f64, ndim=2)


@ti.kernel
def _probe_relative_airflow(v_I: ARR2, r_I: ARR2, wind_B: ARR2, gust_B: ARR2, q: ARR2, omega_e: ARR1, out: ARR2):
    for i in range(out.shape[0]):
        v = ka.relative_airflow(
            ti.math.vec3(v_I[i, 0], v_I[i, 1], v_I[i, 2]),
            ti.math.vec3(r_I[i, 0], r_I[i, 1], r_I[i, 2]),
            ti.math.vec3(wind_B[i, 0], wind_B[i, 1], wind_B[i, 2]),
            ti.math.vec3(gust_B[i, 0], gust_B[i, 1], gust_B[i, 2]),
            ti.math.vec4(q[i, 0], q[i, 1], q[i, 2], q[i, 3]),
            omega_e[i],
        )
        for j in ti.static(range(3)):
            out[i, j] = v[j]


@ti.kernel
def _probe_relative_airflow_default(v_I: ARR2, r_I: ARR2, q: ARR2, out: ARR2):
    for i in range(out.shape[0]):
        zero = ti.math.vec3(0.0)
        v = ka.relative_airflow(
            ti.math.vec3(v_I[i, 0], v_I[i, 1], v_I[i, 2]),
            ti.math.vec3(r_I[i, 0], r_I[i, 1], r_I[i, 2]),
            zero,
            zero,
            ti.math.vec4(q[i, 0], q[i, 1], q[i, 2], q[i, 3]),
        )
        for j in ti.static(range(3)):
            out[i, j] = v[j]


def _inputs(rng, n=500):
    r_I = rng.normal(size=(n, 3)) * 4e6
    v_I = rng.normal(size=(n, 3)) * 800.0
    wind_B = rng.normal(size=(n, 3)) * 20.0
    gust_B = rng.normal(size=(n, 3)) * 3.0
    q = quat_normalize(rng.normal(size=(n, 4)))
    q[0] = [1.0, 0.0, 0.0, 0.0]
    v_I[1] = [0.0, 0.0, 0.0]
    return v_I, r_I, wind_B, gust_B, q


def test_relative_airflow(ti_cpu, rng):
    v_I, r_I, wind_B, gust_B, q = _inputs(rng)
    omega_e = np.where(rng.uniform(size=len(q)) < 0.2, 0.0, OMEGA_E)
    out = np.zeros_like(v_I)
    _probe_relative_airflow(v_I, r_I, wind_B, gust_B, q, omega_e, out)
    ref = na.relative_airflow(v_I, r_I, wind_B, gust_B, q, omega_e)
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-9)


def test_relative_airflow_default_omega(ti_cpu, rng):
    v_I, r_I, _, _, q = _inputs(rng)
    out = np.zeros_like(v_I)
    _probe_relative_airflow_default(v_I, r_I, q, out)
    ref = na.relative_airflow(v_I, r_I, np.zeros(3), np.zeros(3), q)
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-9)
