"""Taichi twin of :mod:`taichi_launch.reference.wind` (one member per call).

Table layout (shared by all members, built once on the host from a
:class:`taichi_launch.inputs.wind_csv.WindProfile`)::

    alt_tab  = ti.field(ti.f64, shape=K)              # altitude_m, strictly increasing
    wind_tab = ti.Vector.field(3, ti.f64, shape=K)    # wind_N rows [north, east, down], m/s
    alt_tab.from_numpy(profile.altitude_m); wind_tab.from_numpy(profile.wind_N)

The table size K is a compile-time constant of the kernel that uses the fields: the
segment is found by :func:`taichi_launch.kernels.table.bracket` (a binary search with a
fixed number of halvings, ceil(log2(K - 1)), unrolled), and a one-row table is a constant
wind. Same interpolation rule as the numpy reference (see its module docstring).
"""

import taichi as ti

from taichi_launch.kernels import table
from taichi_launch.kernels.quaternion import rotate_i2b


@ti.func
def wind_ned(alt_tab: ti.template(), wind_tab: ti.template(), h: ti.f64, k_wind: ti.math.vec3):
    """Mean wind (NED components, m/s) at altitude h (m), scaled by k_wind; and a flag.

    alt_tab: f64 field (K,); wind_tab: vec3 field (K,) of NED rows; h: geometric altitude, m;
    k_wind: vec3 [k_N, k_E, k_D]. Returns (wind_N vec3, flag ti.i32): flag = 1 where h is
    outside [alt_tab[0], alt_tab[K-1]] and the end row's wind was used (0 for K = 1).
    Thesis §5.2.5 (the v_wind,NED of eq. 5.30).
    """
    i, i1, t, flag = table.bracket(alt_tab, alt_tab.shape[0], h)
    return table.lerp(wind_tab[i], wind_tab[i1], t) * k_wind, flag


@ti.func
def wind_ned_profiles(
    alt_tabs: ti.template(), wind_tabs: ti.template(), n_rows: ti.template(), profile, h: ti.f64, k_wind: ti.math.vec3
):
    """Mean wind (NED, m/s) at altitude h (m) in profile ``profile`` of a stacked table, and a
    flag (issue 15: a per-member choice among several profiles).

    alt_tabs: f64 field (P, L), row p strictly increasing in its first n_rows[p] points;
    wind_tabs: vec3 field (P, L); n_rows: i32 field (P,); profile: i32 in [0, P).
    The same bracket (table.bracket on the row) and lerp as :func:`wind_ned` on that profile
    alone: the halvings of the longest row change nothing on a shorter one.
    """
    i, i1, t, flag = table.bracket(alt_tabs, n_rows[profile], h, profile)
    return table.lerp(wind_tabs[profile, i], wind_tabs[profile, i1], t) * k_wind, flag


@ti.func
def wind_to_body(wind_N: ti.math.vec3, R_NE: ti.math.mat3, R_EI: ti.math.mat3, q: ti.math.vec4) -> ti.math.vec3:
    """Mean wind in body components, m/s: R(q)^T R_EI R_NE wind_N (eqs. 5.30-5.32).

    R_NE: NED -> ECEF (eq. 5.26); R_EI: ECEF -> ECI, r_theta(theta)^T (eq. 5.31);
    q: attitude [w, x, y, z], body -> inertial (eq. 5.1).
    """
    wind_E = R_NE @ wind_N
    wind_I = R_EI @ wind_E
    return rotate_i2b(q, wind_I)
