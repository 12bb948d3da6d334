"""Parity: the Taichi running-load pieces (kernels.loads) vs the numpy reference (rel 1e-12),
each mapped over random inputs with a probe kernel. The whole assembly's parity (a flight, every
per-station column): tests/test_running_loads.py."""

import numpy as np
import pytest
import taichi as ti

from taichi_launch.kernels import loads as kl
from taichi_launch.reference import loads as ref
from taichi_launch.reference.mass import TANK_MODELS

f64, vec3, mat3 = ti.f64, ti.math.vec3, ti.math.mat3
nd = ti.types.ndarray


def _close(a, b, rtol=1e-12):
    b = np.asarray(b)
    scale = np.maximum(np.abs(b).reshape(len(b), -1).max(axis=1), 1e-300).reshape((-1,) + (1,) * (b.ndim - 1))
    assert np.all(np.abs(a - b) <= rtol * scale), np.max(np.abs(a - b) / scale)


def _tank_probe(model):
    @ti.kernel
    def probe(inp: nd(dtype=f64, ndim=2), out: nd(dtype=f64, ndim=2)):
        for i in range(inp.shape[0]):
            r = kl.tank_piece(inp[i, 0], inp[i, 1], inp[i, 2], inp[i, 3], inp[i, 4], model, inp[i, 5], inp[i, 6])
            for k in ti.static(range(5)):
                out[i, k] = r[k]

    return probe


@pytest.mark.parametrize("model", range(len(TANK_MODELS)))
def test_tank_piece(ti_cpu, rng, model):
    n = 400
    R, L, c = rng.uniform(0.3, 2.0, n), rng.uniform(0.5, 12.0, n), rng.uniform(5.0, 25.0, n)
    rho = rng.uniform(800.0, 2000.0, n)
    m = rng.uniform(0.0, 1.0, n) * rho * np.pi * R * R * L * (0.6 if model == 2 else 1.0)
    lo = c + rng.uniform(-8.0, 6.0, n)
    hi = lo + rng.uniform(0.1, 3.0, n)
    inp = np.stack([m, c, L, R, rho, lo, hi], axis=1)
    out = np.zeros((n, 5))
    _tank_probe(model)(inp, out)
    want = np.stack(ref.tank_piece(m, c, L, R, rho, model, lo, hi), axis=1)
    _close(out, want)
    assert np.any(want[:, 0] > 0.0) and np.any(want[:, 0] == 0.0)  # both overlapping and outside pieces


@ti.kernel
def _probe_pieces(
    s: nd(dtype=f64, ndim=2),
    v: nd(dtype=vec3, ndim=2),
    J: nd(dtype=mat3, ndim=1),
    f: nd(dtype=vec3, ndim=1),
    c: nd(dtype=vec3, ndim=1),
    F1: nd(dtype=vec3, ndim=1),
    F2: nd(dtype=vec3, ndim=1),
    T: nd(dtype=vec3, ndim=1),
):
    for i in range(s.shape[0]):
        f[i], c[i] = kl.piece_loads(s[i, 0], s[i, 1], J[i], v[i, 0], v[i, 1], v[i, 2], v[i, 3], v[i, 4])
        F1[i], F2[i] = kl.aero_split(v[i, 5], v[i, 6], v[i, 0], s[i, 2], s[i, 3])
        T[i] = kl.transfer(v[i, 5], v[i, 6], s[i, 1])


def test_pieces_split_transfer(ti_cpu, rng):
    n = 400
    s = np.stack([rng.uniform(0, 5e3, n), rng.uniform(0, 30, n), rng.uniform(2, 14, n), rng.uniform(16, 29, n)], axis=1)
    v = rng.normal(size=(n, 7, 3)) * np.array([1.0, 20.0, 9.8, 0.3, 0.5, 1e5, 1e6])[None, :, None]
    A = rng.normal(size=(n, 3, 3)) * 1e3
    J = A @ np.swapaxes(A, 1, 2)
    f, c, F1, F2, T = (np.zeros((n, 3)) for _ in range(5))
    _probe_pieces(s, v, J, f, c, F1, F2, T)
    wf, wc = ref.piece_loads(s[:, 0], s[:, 1], J, *(v[:, k] for k in range(5)))
    _close(f, wf)
    _close(c, wc)
    w1, w2 = ref.aero_split(v[:, 5], v[:, 6], v[:, 0], s[:, 2], s[:, 3])
    _close(F1, w1)
    _close(F2, w2)
    _close(T, ref.transfer(v[:, 5], v[:, 6], s[:, 1]))
