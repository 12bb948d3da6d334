"""Rigid-body equations of motion in inertial components (thesis §4.2.3, eqs. 4.2-4.3).

Translational: ``m dv/dt = F_ext`` (4.2); gravity is NOT included here, the caller adds the
gravitational acceleration g_I to ``a_I``. Rotational: ``dw/dt = I^-1 (M_ext - w x (I w))``
(4.3) with every quantity in inertial components and the inertia tensor rotated from body
axes with the current attitude, ``I_I = R(q) I_B R(q)^T`` (R of eq. 5.1, body -> inertial).

Shapes: scalars (N,), vectors (N, 3), matrices (N, 3, 3), quaternions (N, 4); broadcasting
allowed (a shared I_B of shape (3, 3), a single mass...).
"""

from __future__ import annotations

import numpy as np

from taichi_launch.constants import G0
from taichi_launch.reference.quaternion import matvec, quat_to_dcm, stack_last

__all__ = ["rigid_body_derivatives", "load_indicators"]


_I = np.arange(3)
_COL, _ROW = _I[None, :], _I[:, None]


def inverse3(A):
    """Inverse of (N, 3, 3) matrices by cofactors, the formula of Taichi's ``Matrix.inverse``.

    adj[j, i] = A[i+1, j+1] A[i+2, j+2] - A[i+2, j+1] A[i+1, j+2] (indices mod 3),
    det = A00 adj00 + A10 adj01 + A20 adj02. Written out so that the numpy and Taichi twins
    round alike; A must be non-singular.
    """
    A = np.asarray(A, dtype=np.float64)
    i1, i2, j1, j2 = (_COL + 1) % 3, (_COL + 2) % 3, (_ROW + 1) % 3, (_ROW + 2) % 3
    adj = A[..., i1, j1] * A[..., i2, j2] - A[..., i2, j1] * A[..., i1, j2]
    det = A[..., 0, 0] * adj[..., 0, 0] + A[..., 1, 0] * adj[..., 0, 1] + A[..., 2, 0] * adj[..., 0, 2]
    return (1.0 / det)[..., None, None] * adj


def cross(a, b):
    """a x b for (N, 3) arrays (np.cross's arithmetic, without its overhead on small stacks)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return stack_last(a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def rigid_body_derivatives(F_I, M_I, m, I_B, q, w_I):
    """Linear and angular accelerations of a rigid body, inertial components (eqs. 4.2-4.3).

    F_I: (N, 3) resultant external force without gravity, N, inertial components.
    M_I: (N, 3) resultant external moment about the centre of mass, N m, inertial components.
    m: (N,) mass, kg, > 0 (ValueError otherwise).
    I_B: (N, 3, 3) inertia tensor about the centre of mass, body axes, kg m^2 (symmetric,
    positive definite).
    q: (N, 4) unit attitude quaternion [w, x, y, z] (body w.r.t. inertial).
    w_I: (N, 3) angular velocity, rad/s, inertial components.

    Returns ``(a_I, dw_I)``: a_I = F_I / m (N, 3) in m/s^2 (eq. 4.2, add gravity outside);
    dw_I = I_I^-1 (M_I - w_I x (I_I w_I)) (N, 3) in rad/s^2 (eq. 4.3), with
    I_I = R I_B R^T; I_I^-1 is applied as R I_B^-1 R^T (the same matrix).
    """
    m = np.asarray(m, dtype=np.float64)
    if (m <= 0.0).any():
        raise ValueError(f"rigid_body_derivatives: argument 'm' must be > 0 kg, found min {m.min()!r}")
    F_I = np.asarray(F_I, dtype=np.float64)
    M_I = np.asarray(M_I, dtype=np.float64)
    I_B = np.asarray(I_B, dtype=np.float64)
    w_I = np.asarray(w_I, dtype=np.float64)
    R = quat_to_dcm(q)
    Rt = np.swapaxes(R, -1, -2)
    I_I = R @ I_B @ Rt
    rhs_B = matvec(Rt, M_I - cross(w_I, matvec(I_I, w_I)))
    return F_I / m[..., None], matvec(R, matvec(inverse3(I_B), rhs_B))


def load_indicators(F_aero_B, M_aero_B, F_T_B, m, r_cm_B, r_mrp_B):
    """The loads of a loads review from one evaluation, body axes (issue 26).

    F_aero_B, M_aero_B: (N, 3) [N, N m], the aerodynamic force and its moment about the centre of
    mass (aero.aero_loads); F_T_B: (N, 3) [N], the thrust force; m: (N,) [kg]; r_cm_B: (N, 3)
    [m], the centre of mass; r_mrp_B: (N, 3) or (3,) [m], the vehicle's moment reference point.
    Returns F_n (N,) [N], the resultant normal force sqrt(F_y^2 + F_z^2); M_mrp_B (N, 3) [N m],
    the aerodynamic moment about the moment reference point, M_cm + (r_cm - r_mrp) x F_aero;
    M_n (N,) [N m], its resultant sqrt(M_y^2 + M_z^2) (pitch and yaw); n_B (N, 3) [g], the load
    factors, the non-gravitational specific force (F_aero + F_T) / (m g0) (G0 = 9.80665 m/s^2;
    n_x > 0 pushes the vehicle forward); n_lat (N,) [g], the lateral load factor
    sqrt(n_y^2 + n_z^2).
    """
    F_aero_B = np.asarray(F_aero_B, dtype=np.float64)
    F_n = np.sqrt(F_aero_B[..., 1] ** 2 + F_aero_B[..., 2] ** 2)
    arm = np.asarray(r_cm_B, dtype=np.float64) - np.asarray(r_mrp_B, dtype=np.float64)
    M_mrp_B = np.asarray(M_aero_B, dtype=np.float64) + cross(arm, F_aero_B)
    M_n = np.sqrt(M_mrp_B[..., 1] ** 2 + M_mrp_B[..., 2] ** 2)
    n_B = (F_aero_B + np.asarray(F_T_B, dtype=np.float64)) / (np.asarray(m, dtype=np.float64)[..., None] * G0)
    n_lat = np.sqrt(n_B[..., 1] ** 2 + n_B[..., 2] ** 2)
    return F_n, M_mrp_B, M_n, n_B, n_lat
