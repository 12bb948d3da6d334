"""Truth tests of the table primitives (taichi_launch.reference.table).

References nobody here wrote: numpy.searchsorted, numpy.interp, scipy.interpolate.interp1d and
scipy.interpolate.RegularGridInterpolator, and grid points / edges worked out by hand.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator, interp1d

from taichi_launch.reference.table import RowSearch, at, bracket, bracket_uniform, interp_nd, lerp


def _grid(rng, n):
    return np.cumsum(rng.uniform(0.1, 3.0, n)) - 2.0


def _queries(rng, g):
    lo, hi = g[0], g[-1]
    span = max(hi - lo, 1.0)
    return np.concatenate(
        [
            rng.uniform(lo, hi, 500),
            g,
            0.5 * (g[1:] + g[:-1]),
            np.nextafter([lo, hi], [np.inf, -np.inf]),
            np.nextafter([lo, hi], [-np.inf, np.inf]),
            rng.uniform(lo - span, lo, 20),
            rng.uniform(hi, hi + span, 20),
            [-1e300, 1e300],
        ]
    )


@pytest.mark.parametrize("n", [2, 3, 8, 33])
def test_bracket_vs_searchsorted_and_interp(rng, n):
    g = _grid(rng, n)
    y = rng.normal(size=n)
    x = _queries(rng, g)
    i, i1, w, clamped = bracket(g, n, x)
    xc = np.clip(x, g[0], g[-1])
    np.testing.assert_array_equal(i, np.clip(np.searchsorted(g, xc, side="right") - 1, 0, n - 2))
    np.testing.assert_array_equal(i1, i + 1)
    assert np.all((g[i] <= xc) & (xc <= g[i1])) and np.all((w >= 0.0) & (w <= 1.0))
    np.testing.assert_array_equal(clamped, (x < g[0]) | (x > g[-1]))
    got = lerp(y[i], y[i1], w)
    np.testing.assert_allclose(got, np.interp(x, g, y), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(
        got, interp1d(g, y, bounds_error=False, fill_value=(y[0], y[-1]))(x), rtol=1e-13, atol=1e-15
    )


def test_bracket_on_grid_points_is_exact(rng):
    g = _grid(rng, 9)
    y = rng.normal(size=9)
    i, i1, w, clamped = bracket(g, 9, g)
    # point k is the lower end of segment k (weight 0), the last point the top of segment n-2
    np.testing.assert_array_equal(i, [0, 1, 2, 3, 4, 5, 6, 7, 7])
    np.testing.assert_array_equal(w, [0, 0, 0, 0, 0, 0, 0, 0, 1])
    assert not clamped.any()
    np.testing.assert_array_equal(lerp(y[i], y[i1], w), y)  # exact at the rows


def test_bracket_two_points_by_hand():
    g = np.array([10.0, 20.0])
    i, i1, w, clamped = bracket(g, 2, np.array([5.0, 10.0, 12.5, 20.0, 25.0]))
    np.testing.assert_array_equal(i, 0)
    np.testing.assert_array_equal(i1, 1)
    np.testing.assert_array_equal(w, [0.0, 0.0, 0.25, 1.0, 1.0])
    np.testing.assert_array_equal(clamped, [True, False, False, False, True])


def test_bracket_one_point_is_constant_and_never_clamped():
    i, i1, w, clamped = bracket(np.array([3.0]), 1, np.array([-1e9, 3.0, 1e9, np.nan]))
    np.testing.assert_array_equal(i, 0)
    np.testing.assert_array_equal(i1, 0)
    np.testing.assert_array_equal(w, 0.0)
    assert not clamped.any()


def test_bracket_nan_is_flagged_and_propagates():
    g = np.array([0.0, 1.0, 2.0])
    i, i1, w, clamped = bracket(g, 3, np.array([np.nan, 0.5]))
    assert i[0] == 1 and i1[0] == 2 and np.isnan(w[0]) and clamped[0]
    assert np.isnan(lerp(1.0, 2.0, w[0])) and not clamped[1]


def test_repeated_queries_and_shapes(rng):
    g = _grid(rng, 12)
    x = np.repeat(rng.uniform(g[0] - 1, g[-1] + 1, 7), 50).reshape(7, 5, 10)
    i, i1, w, clamped = bracket(g, 12, x)
    assert i.shape == i1.shape == w.shape == clamped.shape == x.shape
    # the same query gives the same bracket wherever it appears
    for out in (i, w, clamped):
        flat = out.reshape(7, 50)
        assert (flat == flat[:, :1]).all()
    i0, _, w0, _ = bracket(g, 12, 1.25)  # a scalar query
    assert np.shape(w0) == () and i0 == np.searchsorted(g, 1.25, side="right") - 1


def test_bracket_rows_with_padding_and_counts(rng):
    # three rows of a (3, 6) grid with 6, 4 and 2 valid points; padding is NaN and never read
    counts = np.array([6, 4, 2])
    grid = np.full((3, 6), np.nan)
    for r, k in enumerate(counts):
        grid[r, :k] = _grid(rng, k)
    row = rng.integers(0, 3, 400)
    x = rng.uniform(-4.0, 14.0, 400)
    i, i1, w, clamped = bracket(grid, counts[row], x, row)
    for q in range(400):
        g = grid[row[q], : counts[row[q]]]
        j, j1, wq, cq = bracket(g, g.size, x[q])
        assert (i[q], i1[q], clamped[q]) == (j, j1, cq) and w[q] == wq
    # a 3-D grid addressed by a (row, level) pair equals the row pulled out by hand
    grid3 = np.sort(rng.uniform(size=(2, 3, 5)), axis=-1)
    r0, r1 = np.array([0, 1, 1]), np.array([2, 0, 1])
    got = bracket(grid3, 5, np.array([0.5, 0.2, 0.9]), (r0, r1))
    for q in range(3):
        want = bracket(grid3[r0[q], r1[q]], 5, [0.5, 0.2, 0.9][q])
        assert all(np.asarray(a)[q] == b for a, b in zip(got, want))
    with pytest.raises(ValueError, match="row: expected 2 indices"):
        bracket(grid3, 5, 0.5, 1)


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # inf - inf in the row with infinite ends
def test_row_search_is_the_bracket_of_each_row(rng):
    """RowSearch (one complex-key searchsorted for all rows) against numpy.searchsorted on each
    row pulled out by hand, and bit for bit against bracket: rows of 7, 0, 5, 1, 2 and 3 points
    (0 counts as 1) with NaN or finite padding, a row with infinite end points, queries on,
    between and beyond the grid points, NaN."""
    counts = np.array([7, 0, 5, 1, 2, 3, 0])  # a row of padding only between others (its NaN is no key)
    grid = np.full((7, 7), np.nan)
    for r, k in enumerate(counts):
        grid[r, :k] = _grid(rng, k)
    grid[5, [0, 2]] = -np.inf, np.inf  # infinite end points (1j * inf would be nan + inf j)
    grid[6] = 1.0  # finite padding of a row of 0 points
    search = RowSearch(grid, counts)
    row = np.concatenate([rng.integers(0, 7, 800), np.repeat(np.arange(7), 7)])
    x = np.concatenate([rng.uniform(-6.0, 20.0, 800), grid.ravel()])
    x[::97] = np.nan
    got = search.bracket(row, x)
    want = bracket(grid, np.maximum(counts, 1)[row], x, row)
    for a, b in zip(got, want):
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    i, i1, w, clamped = got
    for q in range(x.size):
        k = max(counts[row[q]], 1)
        g = grid[row[q], :k]
        if k == 1:  # a constant: never clamped, weight 0
            assert (i[q], i1[q], w[q], clamped[q]) == (0, 0, 0.0, False)
            continue
        if np.isnan(x[q]):
            assert i[q] == k - 2 and np.isnan(w[q]) and clamped[q]
            continue
        xc = min(max(x[q], g[0]), g[-1])
        assert i[q] == min(np.searchsorted(g, xc, side="right") - 1, k - 2) and i1[q] == i[q] + 1
        assert clamped[q] == (not g[0] <= x[q] <= g[-1])
        assert np.array_equal(w[q], (xc - g[i[q]]) / (g[i1[q]] - g[i[q]]), equal_nan=True)
    # broadcasting rows against queries, as the aero lookup does ((N, 6) rows, (N, 1) queries)
    rows3 = np.array([0, 2, 5])
    two = search.bracket(rows3, x[:10, None])
    assert two[0].shape == (10, 3)
    for a, b in zip(two, bracket(grid, np.maximum(counts, 1)[rows3], x[:10, None], rows3)):
        assert np.array_equal(a, b, equal_nan=True)
    with pytest.raises(ValueError, match="expected n of shape"):
        RowSearch(grid, counts[:3])


@pytest.mark.parametrize("n", [2, 3, 101])
def test_bracket_uniform_vs_sorted_grid_and_interp(rng, n):
    x0, dx = -3.0, 0.25
    g = x0 + dx * np.arange(n)
    y = rng.normal(size=n)
    x = _queries(rng, g)
    i, i1, w, clamped = bracket_uniform(x0, dx, n, x)
    j, j1, wj, cj = bracket(g, n, x)
    np.testing.assert_array_equal(i, j)
    np.testing.assert_array_equal(i1, j1)
    np.testing.assert_array_equal(clamped, cj)
    np.testing.assert_allclose(w, wj, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lerp(y[i], y[i1], w), np.interp(x, g, y), rtol=1e-12, atol=1e-14)


def test_bracket_uniform_by_hand():
    i, i1, w, clamped = bracket_uniform(0.0, 1.0, 5, np.array([-1.0, 0.0, 2.5, 4.0, 9.0, np.nan]))
    np.testing.assert_array_equal(i, [0, 0, 2, 3, 3, 3])
    np.testing.assert_array_equal(i1, [1, 1, 3, 4, 4, 4])
    np.testing.assert_array_equal(w[:5], [0.0, 0.0, 0.5, 1.0, 1.0])
    assert np.isnan(w[5])
    np.testing.assert_array_equal(clamped, [True, False, False, False, True, True])
    i, i1, w, clamped = bracket_uniform(7.0, 2.0, 1, np.array([-5.0, 7.0, 50.0]))
    assert (i == 0).all() and (i1 == 0).all() and (w == 0).all() and not clamped.any()


def test_lerp_ends_and_components():
    y0, y1 = np.array([1.0, -2.0, 0.1]), np.array([3.0, 5.0, 0.7])
    np.testing.assert_array_equal(lerp(y0, y1, 0.0), y0)
    np.testing.assert_array_equal(lerp(y0, y1, 1.0), y1)
    np.testing.assert_allclose(lerp(y0, y1, 0.25), [1.5, -0.25, 0.25], rtol=1e-15)
    w = np.array([0.0, 0.5])
    np.testing.assert_allclose(
        lerp(np.ones((2, 3)), 3.0 * np.ones((2, 3)), w[:, None]), [[1, 1, 1], [2, 2, 2]], rtol=1e-15
    )


def test_at_reads_rows():
    tab = np.arange(24.0).reshape(2, 3, 4)
    np.testing.assert_array_equal(at(tab[0, 0], np.array([0, 3])), [0.0, 3.0])
    np.testing.assert_array_equal(
        at(tab, np.array([1, 2]), (np.array([0, 1]), np.array([2, 0]))), [tab[0, 2, 1], tab[1, 0, 2]]
    )
    np.testing.assert_array_equal(at(tab[0], np.array([3]), np.array([1])), [tab[0, 1, 3]])
    vec = np.arange(12.0).reshape(4, 3)
    np.testing.assert_array_equal(at(vec, np.array([2])), vec[[2]])


@pytest.mark.parametrize("shape", [(5,), (2, 3), (4, 7), (3, 2, 5), (2, 2, 2, 3)])
def test_interp_nd_vs_regular_grid_interpolator(rng, shape):
    axes = [_grid(rng, n) for n in shape]
    values = rng.normal(size=shape)
    q = 2000
    x = np.stack(
        [np.concatenate([rng.uniform(a[0] - 1.0, a[-1] + 1.0, q - a.size), a]) for a in axes], axis=-1
    )  # inside, outside, on the nodes
    lo, hi, w, clamped = (
        np.stack(parts, axis=-1) for parts in zip(*(bracket(a, a.size, x[:, d]) for d, a in enumerate(axes)))
    )
    got = interp_nd(values, lo, hi, w)
    xc = np.stack([np.clip(x[:, d], a[0], a[-1]) for d, a in enumerate(axes)], axis=-1)
    want = RegularGridInterpolator(axes, values)(xc)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13)
    np.testing.assert_array_equal(clamped.any(axis=-1), np.any(x != xc, axis=-1))


def test_interp_nd_order_is_the_aero_order(rng):
    # D = 2: last dimension first, then the first - bit for bit
    v = rng.normal(size=(3, 4))
    lo, hi, w = np.array([1, 2]), np.array([2, 3]), np.array([0.3, 0.7])
    want = lerp(lerp(v[1, 2], v[1, 3], 0.7), lerp(v[2, 2], v[2, 3], 0.7), 0.3)
    assert interp_nd(v, lo, hi, w) == want
    # at grid nodes it returns the node value exactly
    assert interp_nd(v, np.array([2, 0]), np.array([2, 1]), np.array([0.0, 0.0])) == v[2, 0]
    with pytest.raises(ValueError, match=r"interp_nd: expected lo, hi, w of shape \(\.\.\., 2\)"):
        interp_nd(v, np.array([1]), np.array([2]), np.array([0.5]))
