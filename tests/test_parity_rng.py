"""Parity: the Taichi twins in taichi_launch.kernels.rng vs the numpy reference.

Integers bit for bit; uniforms bit for bit; normals to rel 1e-15 (the only difference left
is numpy's SIMD log against the C library's, about 1 ulp).
"""

import numpy as np
import pytest
import taichi as ti
from test_rng import kat_vectors  # tests/ is on sys.path (pytest rootdir-less import)

from taichi_launch.kernels import rng as krng
from taichi_launch.reference import rng as rrng


@ti.kernel
def _probe_philox(ctr: ti.types.ndarray(), key: ti.types.ndarray(), out: ti.types.ndarray()):
    for i in range(ctr.shape[0]):
        c = krng.u32x4(ctr[i, 0], ctr[i, 1], ctr[i, 2], ctr[i, 3])
        r = krng.philox4x32_10(c, krng.u32x2(key[i, 0], key[i, 1]))
        for j in ti.static(range(4)):
            out[i, j] = r[j]


@ti.kernel
def _probe_uniforms_box_muller(
    x: ti.types.ndarray(), u_out: ti.types.ndarray(), u_in: ti.types.ndarray(), z_out: ti.types.ndarray()
):
    for i in range(x.shape[0]):
        u = krng.uniforms(krng.u32x4(x[i, 0], x[i, 1], x[i, 2], x[i, 3]))
        z = krng.box_muller(ti.math.vec4(u_in[i, 0], u_in[i, 1], u_in[i, 2], u_in[i, 3]))
        for j in ti.static(range(4)):
            u_out[i, j] = u[j]
            z_out[i, j] = z[j]


@ti.kernel
def _probe_normals(seed: ti.types.ndarray(), k: ti.types.ndarray(), out: ti.types.ndarray()):
    for i in range(seed.shape[0]):
        z = krng.turbulence_normals(seed[i], k[i])
        for j in ti.static(range(3)):
            out[i, j] = z[j]


EDGE32 = np.array([0, 1, 2**31 - 1, 2**31, 2**32 - 2, 2**32 - 1], dtype=np.uint32)


def test_philox_bit_identical(ti_cpu):
    ctr_kat, key_kat, expected = kat_vectors()
    rng = np.random.default_rng(1)
    n = 20000
    ctr = rng.integers(0, 2**32, size=(n, 4), dtype=np.uint32)
    key = rng.integers(0, 2**32, size=(n, 2), dtype=np.uint32)
    m = EDGE32.size
    ctr[:m] = EDGE32[:, None]
    ctr[m : 2 * m] = np.stack([EDGE32, EDGE32[::-1], EDGE32[::-1], EDGE32], axis=-1)
    key[:m] = EDGE32[:, None]
    key[m : 2 * m] = np.stack([EDGE32, EDGE32[::-1]], axis=-1)
    ctr = np.vstack([ctr_kat, ctr])
    key = np.vstack([key_kat, key])
    out = np.zeros_like(ctr)
    _probe_philox(ctr, key, out)
    np.testing.assert_array_equal(out[:3], expected)  # the Random123 KAT on Taichi too
    np.testing.assert_array_equal(out, rrng.philox4x32_10(ctr, key))


def test_uniforms_and_box_muller(ti_cpu):
    rng = np.random.default_rng(2)
    x = rng.integers(0, 2**32, size=(20000, 4), dtype=np.uint32)
    x[: EDGE32.size] = EDGE32[:, None]
    u_in = rrng.uniforms(x)
    u_out = np.zeros_like(u_in)
    z_out = np.zeros_like(u_in)
    _probe_uniforms_box_muller(x, u_out, u_in, z_out)
    np.testing.assert_array_equal(u_out, u_in)
    np.testing.assert_allclose(z_out, rrng.box_muller(u_in), rtol=1e-15, atol=0.0)


@pytest.mark.parametrize("k_max", [10, 2**31 - 1])
def test_turbulence_normals(ti_cpu, k_max):
    rng = np.random.default_rng(3)
    n = 20000
    seed = rng.integers(0, 2**64, size=n, dtype=np.uint64)
    seed[:6] = [0, 1, 2**32 - 1, 2**32, 2**63, 2**64 - 1]
    k = rng.integers(0, k_max, size=n, dtype=np.int32, endpoint=True)
    k[:2] = [0, k_max]
    out = np.zeros((n, 3))
    _probe_normals(seed, k, out)
    np.testing.assert_allclose(out, rrng.turbulence_normals(seed, k), rtol=1e-15, atol=0.0)
