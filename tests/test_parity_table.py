"""Parity: the Taichi twin ``taichi_launch.kernels.table`` against the numpy reference.

Same floating-point operations in the same order on both sides (fast_math off), so brackets,
flags and interpolated values are compared for equality, on fields of 1, 2 and 3 dimensions
(rows addressed by ``row``), on ndarrays (run-time shape: the looping search) and with
padding that must never be read (NaN).
"""

import numpy as np
import pytest
import taichi as ti

from taichi_launch.kernels import table as kt
from taichi_launch.reference import table as rt

nd = ti.types.ndarray


@ti.kernel
def _probe_bracket(grid: ti.template(), n: nd(), x: nd(), row: nd(), out_i: nd(), out_w: nd()):
    for q in range(x.shape[0]):
        i, i1, w, c = 0, 0, 0.0, 0
        if ti.static(len(grid.shape) == 3):
            i, i1, w, c = kt.bracket(grid, n[q], x[q], ti.Vector([row[q, 0], row[q, 1]]))
        elif ti.static(len(grid.shape) == 2):
            i, i1, w, c = kt.bracket(grid, n[q], x[q], row[q, 0])
        else:
            i, i1, w, c = kt.bracket(grid, n[q], x[q])
        out_i[q, 0], out_i[q, 1], out_i[q, 2] = i, i1, c
        out_w[q] = w


@ti.kernel
def _probe_bracket_hinted(grid: ti.template(), n: nd(), x: nd(), hint: nd(), out_i: nd(), out_w: nd()):
    for q in range(x.shape[0]):
        i, i1, w, c = kt.bracket(grid, n[q], x[q], q % grid.shape[0], hint[q])
        out_i[q, 0], out_i[q, 1], out_i[q, 2] = i, i1, c
        out_w[q] = w


@ti.kernel
def _probe_bracket_ndarray(grid: nd(dtype=ti.f64, ndim=1), x: nd(), out_i: nd(), out_w: nd()):
    for q in range(x.shape[0]):
        i, i1, w, c = kt.bracket(grid, grid.shape[0], x[q])
        out_i[q, 0], out_i[q, 1], out_i[q, 2] = i, i1, c
        out_w[q] = w


@ti.kernel
def _probe_uniform(x0: ti.f64, dx: ti.f64, n: ti.i32, x: nd(), out_i: nd(), out_w: nd()):
    for q in range(x.shape[0]):
        i, i1, w, c = kt.bracket_uniform(x0, dx, n, x[q])
        out_i[q, 0], out_i[q, 1], out_i[q, 2] = i, i1, c
        out_w[q] = w


@ti.kernel
def _probe_lerp_at(tab: ti.template(), vec: ti.template(), i: nd(), i1: nd(), w: nd(), out: nd()):
    for q in range(w.shape[0]):
        out[q, 0] = kt.lerp(kt.at(tab, i[q]), kt.at(tab, i1[q]), w[q])
        v = kt.lerp(kt.at(vec, i[q]), kt.at(vec, i1[q]), w[q])
        for c in ti.static(range(3)):
            out[q, 1 + c] = v[c]


@ti.kernel
def _probe_interp_nd(values: ti.template(), lo: nd(), hi: nd(), w: nd(), out: nd()):
    dims = ti.static(len(values.shape))
    for q in range(out.shape[0]):
        a = ti.Vector([lo[q, d] for d in ti.static(range(dims))], dt=ti.i32)
        b = ti.Vector([hi[q, d] for d in ti.static(range(dims))], dt=ti.i32)
        u = ti.Vector([w[q, d] for d in ti.static(range(dims))], dt=ti.f64)
        out[q] = kt.interp_nd(values, a, b, u)


def _field(arr, dtype=None):
    f = ti.field(dtype or ti.f64, shape=arr.shape)
    f.from_numpy(arr)
    return f


def _grid(rng, n):
    return np.cumsum(rng.uniform(0.1, 3.0, n)) - 2.0


def _queries(rng, g, m=300):
    lo, hi = g[0], g[-1]
    span = max(hi - lo, 1.0)
    return np.concatenate(
        [
            rng.uniform(lo - span, hi + span, m),
            g,
            0.5 * (g[1:] + g[:-1]),
            np.nextafter([lo, hi], [np.inf, -np.inf]),
            np.nextafter([lo, hi], [-np.inf, np.inf]),
            [-1e300, 1e300],
        ]
    )


def _run(probe, *args, size):
    out_i = np.zeros((size, 3), dtype=np.int32)
    out_w = np.zeros(size)
    probe(*args, out_i, out_w)
    return out_i, out_w


def _assert_same(out_i, out_w, want):
    i, i1, w, c = (np.broadcast_to(a, out_w.shape) for a in want)
    np.testing.assert_array_equal(out_i[:, 0], i)
    np.testing.assert_array_equal(out_i[:, 1], i1)
    np.testing.assert_array_equal(out_i[:, 2], c.astype(np.int32))
    np.testing.assert_array_equal(out_w, w)


@pytest.mark.parametrize("n", [1, 2, 3, 17, 64])
def test_bracket_1d_field_and_ndarray(ti_cpu, rng, n):
    g = _grid(rng, n)
    x = _queries(rng, g)
    want = rt.bracket(g, n, x)
    out = _run(_probe_bracket, _field(g), np.full(x.size, n, np.int32), x, np.zeros((x.size, 1), np.int32), size=x.size)
    _assert_same(*out, want)
    _assert_same(*_run(_probe_bracket_ndarray, g, x, size=x.size), want)


def test_bracket_rows_of_2d_and_3d_fields_with_padding(ti_cpu, rng):
    width = 9
    counts = rng.integers(1, width + 1, size=(4, 3))
    grid = np.full((4, 3, width), np.nan)  # padding: never read
    for r, s in np.ndindex(4, 3):
        grid[r, s, : counts[r, s]] = _grid(rng, counts[r, s])
    q = 3000
    row = np.stack([rng.integers(0, 4, q), rng.integers(0, 3, q)], -1).astype(np.int32)
    x = rng.uniform(-6.0, 30.0, q)
    x[:40] = grid[row[:40, 0], row[:40, 1], 0]  # on the first and last points
    x[40:80] = grid[row[40:80, 0], row[40:80, 1], counts[row[40:80, 0], row[40:80, 1]] - 1]
    n = counts[row[:, 0], row[:, 1]].astype(np.int32)
    want = rt.bracket(grid, n, x, (row[:, 0], row[:, 1]))
    _assert_same(*_run(_probe_bracket, _field(grid), n, x, row, size=q), want)
    flat2 = grid.reshape(12, width)
    r2 = (row[:, 0] * 3 + row[:, 1]).astype(np.int32)[:, None]
    want2 = rt.bracket(flat2, n, x, r2[:, 0])
    _assert_same(*_run(_probe_bracket, _field(flat2), n, x, r2, size=q), want2)
    for a, b in zip(want, want2):
        np.testing.assert_array_equal(a, b)


def test_bracket_hint_never_changes_the_result(ti_cpu, rng):
    """A hint is an index tried before the search: right ones (the answer, including n - 2 at
    the last point and beyond), neighbours one off, far-off, negative and beyond the row give
    exactly the bracket without a hint (numpy's, which has none), on rows of 1 to 9 points."""
    width = 9
    counts = np.arange(1, width + 1)
    grid = np.full((width, width), np.nan)  # row r has counts[r] points, then NaN padding
    for r in range(width):
        grid[r, : counts[r]] = _grid(rng, counts[r])
    q = 6000
    row = np.arange(q) % width
    n = counts[row].astype(np.int32)
    x = rng.uniform(-6.0, 30.0, q)
    x[::7] = grid[row[::7], 0]  # on the first point ...
    x[3::7] = grid[row[3::7], n[3::7] - 1]  # ... and on the last
    want = rt.bracket(grid, n, x, row)
    i_true = want[0]
    hints = [i_true, i_true - 1, i_true + 1, rng.integers(-3, width + 3, q), np.full(q, -1), np.full(q, width)]
    for hint in hints:
        _assert_same(*_run(_probe_bracket_hinted, _field(grid), n, x, hint.astype(np.int32), size=q), want)


def test_bracket_nan_query_is_flagged(ti_cpu):
    g = np.array([0.0, 1.0, 2.0])
    out_i, _ = _run(
        _probe_bracket, _field(g), np.full(1, 3, np.int32), np.array([np.nan]), np.zeros((1, 1), np.int32), size=1
    )
    assert out_i[0, 2] == 1 and rt.bracket(g, 3, np.nan)[3]


@pytest.mark.parametrize("n", [1, 2, 5, 100001])
def test_bracket_uniform(ti_cpu, rng, n):
    x0, dx = -12.5, 1.0 if n > 1000 else 0.37
    g = x0 + dx * np.arange(n)
    x = _queries(rng, g[:: max(1, n // 50)] if n > 1 else g)
    x = np.concatenate([x, [x0, x0 + dx * (n - 1)]])
    _assert_same(*_run(_probe_uniform, x0, dx, n, x, size=x.size), rt.bracket_uniform(x0, dx, n, x))


def test_lerp_and_at_scalars_and_vectors(ti_cpu, rng):
    n = 11
    tab = rng.normal(size=n)
    vec = rng.normal(size=(n, 3))
    vec_f = ti.Vector.field(3, ti.f64, shape=n)
    vec_f.from_numpy(vec)
    i = rng.integers(0, n - 1, 500).astype(np.int32)
    w = np.concatenate([rng.uniform(0.0, 1.0, 498), [0.0, 1.0]])
    out = np.zeros((500, 4))
    _probe_lerp_at(_field(tab), vec_f, i, i + 1, w, out)
    np.testing.assert_array_equal(out[:, 0], rt.lerp(rt.at(tab, i), rt.at(tab, i + 1), w))
    np.testing.assert_array_equal(out[:, 1:], rt.lerp(rt.at(vec, i), rt.at(vec, i + 1), w[:, None]))


@pytest.mark.parametrize("shape", [(6,), (4, 5), (3, 4, 2), (2, 3, 2, 4)])
def test_interp_nd(ti_cpu, rng, shape):
    values = rng.normal(size=shape)
    q = 1000
    lo = np.stack([rng.integers(0, max(s - 1, 1), q) for s in shape], -1)
    hi = np.minimum(lo + 1, np.array(shape) - 1)
    w = rng.uniform(0.0, 1.0, (q, len(shape)))
    w[:10] = 0.0
    w[10:20] = 1.0
    out = np.zeros(q)
    _probe_interp_nd(_field(values), lo.astype(np.int32), hi.astype(np.int32), w, out)
    np.testing.assert_array_equal(out, rt.interp_nd(values, lo, hi, w))
