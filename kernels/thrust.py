"""Taichi twin of :mod:`taichi_launch.reference.thrust` (one member, eq. 4.16–4.17).

Thrust-time tables are f64 fields (or ndarrays) passed as ``ti.template()``: either 1-D
(one thruster, ``t_tab[row]``) or 2-D, one padded table per thruster (``t_tab[thruster, row]``),
with the number of valid rows ``n_rows`` (>= 1) and the ``thruster`` index as extra trailing
arguments of ``thrust_magnitude`` (``thruster`` is ignored for 1-D tables; rows at and beyond
``n_rows`` are never read, so any padding is harmless). Validate each table on the host with
:func:`taichi_launch.reference.thrust.check_thrust_table` before copying it into a field.
"""

import taichi as ti

from taichi_launch.constants import G0
from taichi_launch.kernels import polymath, table


@ti.func
def thrust_magnitude(
    t: ti.f64, t_tab: ti.template(), thrust_tab: ti.template(), tank_empty: ti.i32, t_piece: ti.f64, n_rows: ti.i32,
    thruster: ti.i32,
) -> ti.f64:  # fmt: skip
    """Thrust [N] at time t [s] from the first n_rows rows of the table of ``thruster``: the
    piece of the table that holds t_piece [s] (table.bracket on row ``thruster``; pass t_piece
    = t for the plain lookup), its line evaluated at t (table.lerp), 0 where t_piece is outside
    the table (one row: constant), its end values beyond its span, 0 when tank_empty == 1
    (twin of reference thrust_magnitude)."""
    i, i1, w, outside = table.bracket(t_tab, n_rows, t_piece, thruster)
    if n_rows > 1:
        t0 = table.at(t_tab, i, thruster)
        w = ti.min(ti.max((t - t0) / (table.at(t_tab, i1, thruster) - t0), 0.0), 1.0)
    thrust = table.lerp(table.at(thrust_tab, i, thruster), table.at(thrust_tab, i1, thruster), w)
    if outside != 0 or tank_empty != 0:
        thrust = 0.0
    return thrust


@ti.func
def thrust_direction(gimbal_pitch: ti.f64, gimbal_yaw: ti.f64) -> ti.math.vec3:
    """Unit thrust direction in body axes: [cos dp cos dy, -sin dy, sin dp cos dy]."""
    cy = polymath.cos(gimbal_yaw)
    return ti.math.vec3(polymath.cos(gimbal_pitch) * cy, -polymath.sin(gimbal_yaw), polymath.sin(gimbal_pitch) * cy)


@ti.func
def mass_flow(T: ti.f64, isp: ti.f64) -> ti.f64:
    """Mass flow -T / (g0 Isp) [kg s^-1] (eq. 4.17)."""
    return -T / (G0 * isp)


@ti.func
def thrust_loads(T: ti.f64, d_B: ti.math.vec3, r_T_B: ti.math.vec3, r_cm_B: ti.math.vec3):
    """(F_B, M_B): T d_B (eq. 4.16) and (r_T_B - r_cm_B) x F_B about the centre of mass."""
    F_B = T * d_B
    return F_B, (r_T_B - r_cm_B).cross(F_B)
