"""Thruster: thrust-time table, gimbal direction, mass flow, loads (thesis §4.5, eq. 4.16–4.17).

Thrust [N], times [s], angles [rad], specific impulse [s], body axes [m]. The thruster burns
along its thrust-time table: linear interpolation between rows, thrust 0 before the first and
after the last row (not yet ignited / end of burn); a one-row table is a constant thrust at
all times. An empty tank (``tank_empty``) stops the thruster. Nominal direction: body +x.
The Taichi twin is :mod:`taichi_launch.kernels.thrust` (same names, one member).
"""

from __future__ import annotations

import numpy as np

from taichi_launch.constants import G0
from taichi_launch.reference import table
from taichi_launch.reference.dynamics import cross
from taichi_launch.reference.mass import _require, _require_nonnegative
from taichi_launch.reference.quaternion import stack_last

__all__ = ["check_thrust_table", "thrust_magnitude", "thrust_direction", "mass_flow", "thrust_loads"]


def check_thrust_table(t_tab: np.ndarray, thrust_tab: np.ndarray):
    """Host-only. Validate a thrust-time table; return it as two float64 arrays (n,).

    t_tab: (n,) times [s], finite, strictly increasing; thrust_tab: (n,) thrust [N], finite,
    >= 0; n >= 1. Raises ValueError naming the argument and the first bad row.
    """
    t_tab, thrust_tab = (np.asarray(a, dtype=np.float64) for a in (t_tab, thrust_tab))
    if t_tab.ndim != 1 or t_tab.shape != thrust_tab.shape or t_tab.size == 0:
        raise ValueError(
            "thrust table: expected 't_tab' and 'thrust_tab' of the same shape "
            f"(n,), n >= 1, found {t_tab.shape} and {thrust_tab.shape}"
        )
    _require("thrust table", "t_tab", t_tab, np.isfinite(t_tab), "finite times")
    bad = np.flatnonzero(np.diff(t_tab) <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ValueError(
            f"thrust table: argument 't_tab' expected times strictly increasing "
            f"row by row, found {float(t_tab[i])!r} after {float(t_tab[i - 1])!r} "
            f"at index ({i},)"
        )
    _require_nonnegative("thrust table", "thrust_tab", thrust_tab)
    return t_tab, thrust_tab


def thrust_magnitude(
    t: np.ndarray, t_tab: np.ndarray, thrust_tab: np.ndarray, tank_empty: np.ndarray, t_piece=None
) -> np.ndarray:
    """Thrust amplitude T at time t from a thrust-time table.

    t: (N,) time since lift-off [s]; t_tab, thrust_tab: (n,) table shared by all members,
    n >= 1; tank_empty: (N,) bool; t_piece: None, or (N,) [s] a time inside the table piece
    to use (issue 27: an RK4 segment lies in one piece of the curve, found from a time just
    after the segment's start, and every stage of the segment reads that piece's line, its
    ends included, so that a node at a segment's end is met from inside the segment).
    Returns T: (N,) [N]: linear interpolation for t_tab[0] <= t <= t_tab[-1] (
    :func:`table.bracket`, :func:`table.lerp`), 0 outside, where the bracket is clamped (not
    yet ignited / burnt out; unless n == 1: constant thrust_tab[0]), 0 where tank_empty; with
    t_piece, the piece and "outside" from t_piece, the line of that piece evaluated at t within
    the piece's span (its end values beyond it: a segment's stage times leave the piece only by
    rounding, never by more than a few ulp).
    The table is NOT validated here (this runs at every derivative evaluation): check it
    once on the host with :func:`check_thrust_table` (the vehicle loader does).
    """
    t_tab = np.asarray(t_tab, dtype=np.float64)
    thrust_tab = np.asarray(thrust_tab, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    i, i1, w, outside = table.bracket(t_tab, t_tab.size, t if t_piece is None else t_piece)
    if t_piece is not None and t_tab.size > 1:  # the piece's line at t (its ends included)
        w = np.clip((t - t_tab[i]) / (t_tab[i1] - t_tab[i]), 0.0, 1.0)
    thrust = np.where(outside, 0.0, table.lerp(thrust_tab[i], thrust_tab[i1], w))
    return np.where(np.asarray(tank_empty, dtype=bool), 0.0, thrust)


def thrust_direction(gimbal_pitch: np.ndarray, gimbal_yaw: np.ndarray) -> np.ndarray:
    """Unit thrust direction in body axes for the gimbal angles [rad].

    gimbal_pitch, gimbal_yaw: (N,). Returns d_B: (N, 3) =
    [cos(dp) cos(dy), -sin(dy), sin(dp) cos(dy)] (nominal +x). For a thruster aft of the
    centre of mass a positive pitch gimbal gives a positive moment about body +y, a positive
    yaw gimbal a positive moment about body +z.
    """
    dp = np.asarray(gimbal_pitch, dtype=np.float64)
    dy = np.asarray(gimbal_yaw, dtype=np.float64)
    cy = np.cos(dy)
    return stack_last(np.cos(dp) * cy, -np.sin(dy), np.sin(dp) * cy)


def mass_flow(T: np.ndarray, isp: np.ndarray) -> np.ndarray:
    """Propellant mass flow mdot = -T / (g0 Isp) (eq. 4.17) [kg s^-1], <= 0 for T >= 0.

    T: (N,) thrust [N], >= 0; isp: (N,) or scalar specific impulse [s], > 0.
    Raises ValueError for a negative T or an isp <= 0.
    """
    T, isp = (np.asarray(a, dtype=np.float64) for a in (T, isp))
    _require_nonnegative("mass_flow", "T", T)
    _require("mass_flow", "isp", isp, np.isfinite(isp) & (isp > 0.0), "finite values > 0")
    return -T / (G0 * isp)


def thrust_loads(T: np.ndarray, d_B: np.ndarray, r_T_B: np.ndarray, r_cm_B: np.ndarray):
    """Thrust force and its moment about the current centre of mass, body axes.

    T: (N,) [N]; d_B: (N, 3) unit direction; r_T_B: (N, 3) or (3,) application point [m];
    r_cm_B: (N, 3) centre of mass [m]. Returns F_B = T d_B (eq. 4.16), (N, 3) [N], and
    M_B = (r_T_B - r_cm_B) x F_B, (N, 3) [N m].
    """
    T, d_B, r_T_B, r_cm_B = (np.asarray(a, dtype=np.float64) for a in (T, d_B, r_T_B, r_cm_B))
    F_B = T[..., None] * d_B
    return F_B, cross(r_T_B - r_cm_B, F_B)
