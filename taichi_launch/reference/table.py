"""Table lookup primitives shared by every tabulated model (issue 8, "declare the data once").

A lookup in a 1-D table is two steps: a **bracket** finds the two grid points around the
query and the weight of the upper one, then a **lerp** mixes the two table values. Every
model's table search is built from these, on both sides (the Taichi twin is
:mod:`taichi_launch.kernels.table`, same names and arguments):

* :func:`bracket` - a sorted grid of n points (binary search): wind profile, thrust curve,
  pitch program, the Mach and angle grids of the aero tables;
* :class:`RowSearch` - the same bracket in a fixed stack of row grids, prepared once and
  searched with one call for every query (numpy only: the aero table's rows, issue 30);
* :func:`bracket_uniform` - a uniform grid x0 + k dx (index by arithmetic): the atmosphere;
* :func:`lerp` - (1 - w) y0 + w y1, exact at both ends (w = 0 gives y0, w = 1 gives y1);
* :func:`interp_nd` - multilinear interpolation in a dense D-dimensional table from one
  bracket per dimension (an N-D table is a product of 1-D brackets);
* :func:`at` - point k of a table row (the Taichi twin reads rows of 2-D / 3-D fields, which
  cannot be sliced; here it is plain indexing).

Bracket contract (both brackets, both twins). For a grid g[0] < g[1] < ... < g[n-1], n >= 1,
and a query x, with xc = min(max(x, g[0]), g[n-1]) (the clamped query):

* n >= 2: i in [0, n-2] is the largest index with g[i] <= xc, i1 = i + 1, and
  w = (xc - g[i]) / (g[i1] - g[i]) in [0, 1] is the weight of g[i1] (for the uniform grid
  u = (xc - x0) / dx, i = min(floor(u), n - 2), w = u - i);
* n == 1: i = i1 = 0 and w = 0 (a one-point table is a constant);
* clamped is True where x lies outside [g[0], g[n-1]] or is NaN, for n >= 2; never for n = 1.
  The callers decide what a clamp means (held end value and a flag, or zero thrust): no
  lookup clamps silently.
* numpy: a NaN x gives i = n - 2 (numpy orders NaN last), w = NaN, so lerp returns NaN.

Shapes: N-like leading shapes ``(...)`` broadcast; grids and tables are float64, indices
int64; units are those of the caller's grid and values.
"""

from __future__ import annotations

import numpy as np

__all__ = ["bracket", "RowSearch", "bracket_uniform", "lerp", "interp_nd", "at", "next_point"]


_ARANGE = np.arange(1024)  # bracket's point numbers 0 .. L-1 of a row, for L <= 1024


def _row_index(shape, row):
    """Flat row number of the (multi-)index ``row`` into the leading axes ``shape``."""
    if not isinstance(row, tuple):
        if len(shape) == 1:  # one row axis (the common case): the row itself
            return np.asarray(row, dtype=np.int64)
        row = (row,)
    if len(row) != len(shape):
        raise ValueError(f"row: expected {len(shape)} indices for grid rows of shape {shape}, found {len(row)}")
    r = np.asarray(row[0], dtype=np.int64)
    for size, idx in zip(shape[1:], row[1:]):
        r = r * size + np.asarray(idx, dtype=np.int64)
    return r


def at(tab, k, row=None):
    """Point k of a table row: tab[k] (row None), tab[(*row, k)] otherwise.

    tab: (L,) or (L, C) (C components per point, e.g. a wind vector) with row None, or
    (R_1, ..., R_m, L) with row an int array (m = 1) or a tuple of m int arrays, broadcasting
    with k; k: (...) int. Returns (...) (or (..., C)) values of tab's dtype.
    """
    tab = np.asarray(tab)
    if row is None:
        return tab[k]
    return tab.reshape(-1, tab.shape[-1])[_row_index(tab.shape[:-1], row), k]


def bracket(grid, n, x, row=None):
    """Clamped linear bracket of x in a sorted grid (the module's bracket contract).

    grid: (L,) one grid for every query, or (R_1, ..., R_m, L) rows of grids, each sorted
        strictly increasing in its first n points (the rest, padding, is never read);
    n: int or (...) int >= 1, the number of points of each query's grid (<= L);
    x: (...) query in the grid's unit;
    row: None for a 1-D grid; else the row of each query, an int array (m = 1) or a tuple of
        m int arrays, broadcasting with x (the Taichi twin reads the same row of a field).
    Returns i (...) int64 in [0, max(n - 2, 0)], i1 (...) int64 = min(i + 1, n - 1),
    w (...) float64 in [0, 1] the weight of grid point i1 (NaN for a NaN x), and
    clamped (...) bool: x outside [grid[0], grid[n-1]] or NaN, n >= 2.
    Search: np.searchsorted for one grid (or one row for every query) and one n (the common
    case), else a count of the grid points at or below the query in its row; for a sorted grid
    both give the Taichi twin's binary search by bits exactly (the largest such index; a NaN
    query ends at n - 1).
    """
    grid = np.asarray(grid, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    n = np.asarray(n, dtype=np.int64)
    width = grid.shape[-1]
    if row is not None and n.ndim == 0 and grid.ndim == 2 and not isinstance(row, tuple) and np.ndim(row) == 0:
        grid, row = grid[int(row)], None  # one row for every query: its 1-D search (the same answer by the contract)
    if row is None and n.ndim == 0:
        m = int(n)
        g = grid[:m]
        if m == 1:  # a constant: i = i1 = 0, w = 0, never clamped
            zero = np.zeros(np.shape(x), dtype=np.int64)
            return zero, zero.copy(), np.zeros(np.shape(x)), np.zeros(np.shape(x), dtype=bool)
        x0, x1 = g[0], g[-1]
        clamped = ~((x >= x0) & (x <= x1))
        xc = np.minimum(np.maximum(x, x0), x1)
        # xc in [g[0], g[m-1]] or NaN: searchsorted - 1 is in [0, m - 1] (NaN sorts last: m - 1)
        i = np.minimum(np.searchsorted(g, xc, side="right") - 1, m - 2)
        i1 = i + 1
        lo = g[i]
        return i, i1, (xc - lo) / (g[i1] - lo), clamped
    else:
        flat = grid.ravel()
        at0 = np.zeros((), dtype=np.int64) if row is None else _row_index(grid.shape[:-1], row) * width
        x0 = flat[at0]
        x1 = flat[at0 + n - 1]
        xc = np.minimum(np.maximum(x, x0), x1)
        k = _ARANGE[:width] if width <= _ARANGE.size else np.arange(width)
        points = flat[at0[..., None] + k]  # (..., L): each query's row
        at_or_below = (k < n[..., None]) & (points <= xc[..., None])
        pos = np.where(np.isnan(xc), n - 1, at_or_below.sum(axis=-1) - 1)
    return _row_bracket(flat, at0, n, pos, x, xc, x0, x1)


def _row_bracket(flat, at0, n, pos, x, xc, x0, x1):
    """The bracket (i, i1, w, clamped) from pos, the index of the last of a row's points at or
    below the clamped query xc (n - 1 for a NaN): the row's points are flat[at0 .. at0 + n - 1],
    x0 and x1 its first and last, x the query. Shared by :func:`bracket`'s row path and
    :class:`RowSearch`."""
    i = np.maximum(np.minimum(pos, n - 2), 0)
    i1 = np.minimum(i + 1, n - 1)
    lo = flat[at0 + i]
    multi = n > 1
    w = np.where(multi, (xc - lo) / np.where(multi, flat[at0 + i1] - lo, 1.0), 0.0)
    clamped = multi & ~((x >= x0) & (x <= x1))
    return i, i1, w, clamped


class RowSearch:
    """Host-only. :func:`bracket` in a fixed stack of row grids, prepared once (issue 30).

    grid: (R, L) rows, each sorted strictly increasing in its first n[r] points (the padding
    is never read); n: (R,) int, points of each row (0 counts as 1: a constant).
    ``bracket(row, x)`` gives what ``bracket(grid, n[row], x, row)`` gives (the module's
    contract, bit for bit) for rows (...) int and queries x (...), broadcasting, with one
    ``np.searchsorted`` for every query instead of comparing each query with its whole row:
    numpy orders complex numbers by their real part, then their imaginary part, so the keys
    r + 1j g[r, k] of all rows' points form one sorted array, in which the query r + 1j x lands
    after the points of row r at or below x. Costs about a third of :func:`bracket`'s row path
    for the aero table's 12 rows a query (six coefficients, two Mach levels).
    """

    def __init__(self, grid, n):
        grid = np.asarray(grid, dtype=np.float64)
        rows = grid.reshape(-1, grid.shape[-1])
        self.n = np.maximum(np.asarray(n, dtype=np.int64).reshape(-1), 1)
        if self.n.shape != (rows.shape[0],):
            raise ValueError(f"RowSearch: expected n of shape ({rows.shape[0]},), found {np.shape(n)}")
        self.start = np.concatenate([[0], np.cumsum(self.n)[:-1]]).astype(np.int64)
        # a row of 0 points (counted as 1) has only padding: 0.0 for it, as a NaN key would
        # break the keys' order (its one point is never read: w = 0, never clamped)
        self.points = np.concatenate([g[:k] if k > 1 or np.isfinite(g[0]) else [0.0] for g, k in zip(rows, self.n)])
        self.keys = _complex(np.repeat(np.arange(rows.shape[0]), self.n), self.points)
        self.first, self.last = self.points[self.start], self.points[self.start + self.n - 1]

    def bracket(self, row, x):
        """(i, i1, w, clamped) of :func:`bracket` for the queries x in the rows ``row``."""
        row = np.asarray(row, dtype=np.int64)
        x = np.asarray(x, dtype=np.float64)
        n, at0, x0, x1 = self.n[row], self.start[row], self.first[row], self.last[row]
        xc = np.minimum(np.maximum(x, x0), x1)
        nan = np.isnan(xc)
        pos = np.searchsorted(self.keys, _complex(row, np.where(nan, x0, xc)), side="right") - at0 - 1
        return _row_bracket(self.points, at0, n, np.where(nan, n - 1, pos), x, xc, x0, x1)


def _complex(real, imag):
    """real + 1j imag, broadcast, with each part exactly as given (``1j * inf`` would be
    nan + inf j: a grid point at +-inf would break RowSearch's key order)."""
    real, imag = np.broadcast_arrays(real, imag)
    out = np.empty(real.shape, dtype=np.complex128)
    out.real, out.imag = real, imag
    return out


def next_point(grid, n, x, row=None):
    """The smallest of the first n grid points strictly above x, +inf where none is (issue 27:
    the next breakpoint of a piecewise-linear table, where a time step is split).

    grid, n, row: as :func:`bracket` (a grid of one point has no breakpoint: +inf); x: (...)
    query in the grid's unit. Returns (...) float64: grid[0] for x < grid[0], grid[i1] for
    grid[0] <= x < grid[n-1] (bracket's i1: the first point above x), +inf for x >= grid[n-1]
    or a NaN x.
    """
    x = np.asarray(x, dtype=np.float64)
    n = np.asarray(n, dtype=np.int64)
    _, i1, _, _ = bracket(grid, n, x, row)
    first = at(np.asarray(grid, dtype=np.float64), np.zeros_like(i1), row)
    last = at(np.asarray(grid, dtype=np.float64), n - 1 + np.zeros_like(i1), row)
    nxt = at(np.asarray(grid, dtype=np.float64), i1, row)
    return np.where((n > 1) & (x < first), first, np.where((n > 1) & (x < last), nxt, np.inf))


def bracket_uniform(x0, dx, n, x):
    """Clamped linear bracket of x in the uniform grid x0 + k dx, k = 0 .. n-1 (no search).

    x0: first point; dx: step > 0; n: int >= 1 points; x: (...) query (same unit as x0).
    u = (min(max(x, x0), x0 + dx (n - 1)) - x0) / dx; i = max(min(floor(u), n - 2), 0),
    i1 = min(i + 1, n - 1), w = u - i (0 for n = 1; NaN for a NaN x, with i = n - 2).
    Returns i, i1 (...) int64, w (...) float64, clamped (...) bool (x outside
    [x0, x0 + dx (n - 1)] or NaN, n >= 2). Thesis §5.2.3 (the 1 m atmosphere table).
    """
    x = np.asarray(x, dtype=np.float64)
    x_last = x0 + dx * (n - 1)
    u = (np.minimum(np.maximum(x, x0), x_last) - x0) / dx
    i = np.maximum(np.fmin(np.floor(u), n - 2), 0).astype(np.int64)  # fmin: NaN -> n - 2
    i1 = np.minimum(i + 1, n - 1)
    multi = n > 1
    w = u - i if multi else np.zeros_like(u)
    clamped = ~((x >= x0) & (x <= x_last)) & multi
    return i, i1, w, clamped


def lerp(y0, y1, w):
    """Linear mix (1 - w) y0 + w y1 of two table values, exact at w = 0 and w = 1.

    y0, y1: (...) or (..., C) values at the bracket's points i and i1; w: (...) weight of y1
    (a trailing component axis of y0/y1 needs w[..., None]). Returns the broadcast shape.
    """
    return (1.0 - w) * y0 + w * y1


def interp_nd(values, lo, hi, w, comp=0):
    """Multilinear interpolation in a dense D-dimensional table from D 1-D brackets.

    values: (n_1, ..., n_D) table on a regular (rectilinear) grid, or (n_1, ..., n_D, C) with
    ``comp=1``: C components per grid point (the coefficients of one aero table, issue 13),
    interpolated with the same weights; lo, hi: (..., D) int, the bracket points i and i1 of
    each dimension (from :func:`bracket` or :func:`bracket_uniform` on that dimension's grid);
    w: (..., D) the weights of hi; comp: 0 or 1, trailing component axes of ``values``.
    The 2^D corners are mixed with :func:`lerp` along the LAST dimension first, then outward
    (so for D = 2 it is lerp(lerp(v[i, j], v[i, j1], w_2), lerp(v[i1, j], v[i1, j1], w_2), w_1),
    the order of the aero lookup). Returns (...) (or (..., C)).
    """
    values = np.asarray(values, dtype=np.float64)
    lo, hi = np.asarray(lo), np.asarray(hi)
    w = np.asarray(w, dtype=np.float64)
    dims = values.ndim - comp
    if lo.shape[-1:] != (dims,) or hi.shape != lo.shape or w.shape[-1:] != (dims,):
        raise ValueError(
            f"interp_nd: expected lo, hi, w of shape (..., {dims}) for a "
            f"{dims}-D table, found {lo.shape}, {hi.shape}, {w.shape}"
        )
    corners = [
        values[tuple(hi[..., d] if (c >> (dims - 1 - d)) & 1 else lo[..., d] for d in range(dims))]
        for c in range(1 << dims)
    ]
    for d in reversed(range(dims)):
        wd = w[..., d, None] if comp else w[..., d]  # weights broadcast over the components
        corners = [lerp(corners[2 * c], corners[2 * c + 1], wd) for c in range(len(corners) // 2)]
    return corners[0]
