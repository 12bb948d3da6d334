"""Mean wind: a tabulated NED profile interpolated in altitude, then rotated to the body frame.

Thesis §5.2.5 "Mean Wind Velocity" (Table 5.4, eqs. 5.30-5.32). The wind table is shared by
all members: ``alt_tab`` (K,) geometric altitude in m, strictly increasing, and ``wind_tab``
(K, 3) wind velocity in m/s in local North-East-Down components [north, east, down]
(files in ENU are mapped to NED by :func:`taichi_launch.inputs.wind_csv.load_wind_csv`).

Interpolation rule (identical in the Taichi twin ``taichi_launch.kernels.wind``; it is
:func:`taichi_launch.reference.table.bracket` then :func:`~taichi_launch.reference.table.lerp`):

* segment ``i``: the largest index in [0, K-2] with ``alt_tab[i] <= h`` (0 below the table);
* ``h_c = min(max(h, alt_tab[0]), alt_tab[-1])`` (clamped altitude),
  ``t = (h_c - alt_tab[i]) / (alt_tab[i+1] - alt_tab[i])``;
* ``wind = ((1 - t) * wind_tab[i] + t * wind_tab[i+1]) * k_wind``, exact at the table rows;
* ``flag`` is true where h lies outside [alt_tab[0], alt_tab[-1]] (or is NaN): the wind there
  is the end row's, held constant;
* a one-row table is a constant wind at every altitude and never flags.
"""

from __future__ import annotations

import numpy as np

from taichi_launch.reference import table
from taichi_launch.reference.quaternion import matvec, rotate_i2b

__all__ = ["wind_ned", "wind_ned_profiles", "wind_to_body"]


def _check_table(alt_tab: np.ndarray, wind_tab: np.ndarray) -> None:
    if alt_tab.ndim != 1 or alt_tab.size < 1:
        raise ValueError(f"alt_tab: expected a 1-D array of at least one altitude, found shape {alt_tab.shape}")
    if wind_tab.shape != (alt_tab.size, 3):
        raise ValueError(f"wind_tab: expected shape ({alt_tab.size}, 3) to match alt_tab, found {wind_tab.shape}")
    rising = alt_tab[1:] > alt_tab[:-1]
    if not rising.all():
        i = int(np.argmin(rising)) + 1
        raise ValueError(
            f"alt_tab: expected strictly increasing altitudes, found "
            f"alt_tab[{i}] = {alt_tab[i]!r} after {alt_tab[i - 1]!r}"
        )


def wind_ned(alt_tab, wind_tab, h, k_wind):
    """Mean wind in NED components at altitude h, by linear interpolation of the table.

    alt_tab: (K,) geometric altitude of the table rows, m, strictly increasing, K >= 1.
    wind_tab: (K, 3) wind at those rows, m/s, NED components [north, east, down].
    h: (N,) geometric altitude of each member, m (a scalar broadcasts).
    k_wind: (N, 3) scale factors [k_N, k_E, k_D] applied to the interpolated components
        (the wind-scaling factors of thesis §6.3; (3,) broadcasts to all members).
    Returns wind_N (N, 3) in m/s (NED components, thesis §5.2.5, the v_wind,NED of eq. 5.30)
    and flag (N,) bool: True where h is outside [alt_tab[0], alt_tab[-1]] and the wind was
    held at the end row's value (never for a one-row table, which is a constant wind).
    Raises ValueError for a table of the wrong shape or with non-increasing altitudes.
    """
    alt_tab = np.asarray(alt_tab, dtype=np.float64)
    wind_tab = np.asarray(wind_tab, dtype=np.float64)
    _check_table(alt_tab, wind_tab)
    h = np.asarray(h, dtype=np.float64)
    k_wind = np.asarray(k_wind, dtype=np.float64)
    i, i1, t, flag = table.bracket(alt_tab, alt_tab.size, h)
    wind = table.lerp(wind_tab[i], wind_tab[i1], t[..., None]) * k_wind
    return wind, np.broadcast_to(flag, wind.shape[:-1]).copy()


def wind_ned_profiles(alt_tabs, wind_tabs, n_rows, profile, h, k_wind):
    """Mean wind in NED components at altitude h in each member's own profile (issue 15).

    alt_tabs: (P, L) altitudes of P profiles, m, row p strictly increasing in its first
        n_rows[p] points (the rest, padding, is never read); wind_tabs: (P, L, 3) their NED
        winds, m/s; n_rows: (P,) int >= 1, the rows of each profile; profile: (N,) int in
        [0, P), each member's profile; h: (N,) altitude, m; k_wind: (N, 3) or (3,) scales.
    Returns wind_N (N, 3) m/s and flag (N,) bool, exactly as :func:`wind_ned` on the member's
    profile alone (the same bracket on the row's first n_rows[p] points and the same lerp,
    so the same bits; the module docstring's rule).
    """
    alt_tabs = np.asarray(alt_tabs, dtype=np.float64)
    wind_tabs = np.asarray(wind_tabs, dtype=np.float64)
    p = np.asarray(profile, dtype=np.int64)
    n = np.asarray(n_rows, dtype=np.int64)[p]
    h = np.asarray(h, dtype=np.float64)
    i, i1, t, flag = table.bracket(alt_tabs, n, h, row=p)
    wind = table.lerp(wind_tabs[p, i], wind_tabs[p, i1], t[..., None]) * np.asarray(k_wind, dtype=np.float64)
    return wind, np.broadcast_to(flag, wind.shape[:-1]).copy()


def wind_to_body(wind_N, R_NE, R_EI, q):
    """Mean wind in body components, eqs. 5.30-5.32.

    wind_N: (N, 3) wind in NED components, m/s (from :func:`wind_ned`).
    R_NE: (N, 3, 3) NED -> ECEF rotation [n e d] of eq. 5.26 (x_E = R_NE x_N), from
        ``frames.altitude_ned``.
    R_EI: (N, 3, 3) or (3, 3) ECEF -> ECI rotation (x_I = R_EI x_E), i.e. r_theta(theta)^T of
        eq. 5.31, computed by the caller.
    q: (N, 4) attitude quaternion [w, x, y, z], body -> inertial (R(q) of eq. 5.1).
    Returns wind_B (N, 3), m/s: wind_E = R_NE wind_N (5.30), wind_I = R_EI wind_E (5.31),
    wind_B = R(q)^T wind_I (5.32, with the matrix direction of design.md).
    """
    wind_E = matvec(np.asarray(R_NE, dtype=np.float64), np.asarray(wind_N, dtype=np.float64))
    wind_I = matvec(np.asarray(R_EI, dtype=np.float64), wind_E)
    return rotate_i2b(q, wind_I)
