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

from taichi_launch.reference.quaternion import matvec, quat_to_dcm, stack_last

__all__ = ["rigid_body_derivatives"]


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
