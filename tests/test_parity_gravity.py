"""Parity: Taichi gravity twins vs the numpy reference (rel 1e-12)."""

import numpy as np
import pytest
import taichi as ti

from taichi_launch.constants import J2, MU_E, R_EQ
from taichi_launch.kernels import gravity as kg
from taichi_launch.reference import gravity as ref

vec3 = ti.math.vec3


@ti.kernel
def _probe(
    r_I: ti.types.ndarray(dtype=vec3, ndim=1),
    g: ti.types.ndarray(dtype=vec3, ndim=1),
    U: ti.types.ndarray(dtype=ti.f64, ndim=1),
    mu: ti.f64,
    j2: ti.f64,
    radius: ti.f64,
):
    for i in range(r_I.shape[0]):
        g[i] = kg.gravity_accel(r_I[i], mu, j2, radius)
        U[i] = kg.potential(r_I[i], mu, j2, radius)


@pytest.fixture
def positions(rng):
    n = 2000
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    r = u * (R_EQ + rng.uniform(-30e3, 2000e3, n))[:, None]
    edge = np.array(
        [
            [R_EQ, 0, 0],
            [0, 0, R_EQ],
            [0, 0, -R_EQ],
            [0, R_EQ, 1e-9],
            [4.2164e7, 0, 0],
            [1.0, 2.0, 3.0],
            [-7e6, 7e6, -7e6],
        ]
    )
    return np.concatenate([r, edge])


@pytest.mark.parametrize("earth", [(MU_E, J2, R_EQ), (3.9e14, 0.0, 6371e3), (4.9e12, 2.0e-4, 1737.4e3)])
def test_gravity_parity(ti_cpu, positions, earth):
    n = len(positions)
    g, U = np.zeros((n, 3)), np.zeros(n)
    _probe(positions, g, U, *earth)
    g_ref = ref.gravity_accel(positions, *earth)
    scale = np.linalg.norm(g_ref, axis=1)
    assert np.all(np.linalg.norm(g - g_ref, axis=1) <= 1e-13 * scale)
    np.testing.assert_allclose(U, ref.potential(positions, *earth), rtol=1e-14, atol=0)
