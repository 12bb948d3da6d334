"""Attitude propagation and attitude error (thesis §5.1.4-5.1.5, eqs. 5.3-5.11).

The attitude quaternion q (body w.r.t. inertial, [w, x, y, z]). By default ("rk4") it is
part of the RK4 state: ``quaternion_rate`` gives dq/dt in every stage and the simulation
normalises q once per step (fourth order in rotation). The thesis's two schemes advance it
once per step after the RK4 update of [r, v, w], from the angular velocity w_I and angular
acceleration dw_I (inertial components, eq. 4.3) at the start of the step, with the attitude
held during the stages (first order in rotation; docs/models/attitude.md):

* ``attitude_improved`` (5.7-5.11): midpoint rate, exact axis-angle increment, composed on
  the LEFT (``dq (x) q``) because w is in inertial components;
* ``attitude_previous`` (5.3-5.4): the initial framework's truncated matrix exponential,
  kept to reproduce Table 5.2.

``attitude_error`` is the angular distance of eqs. 5.5-5.6.
"""

from __future__ import annotations

import numpy as np

from taichi_launch.reference.integrator import check_dt
from taichi_launch.reference.quaternion import dcm_to_quat, quat_conj, quat_mul, quat_normalize, quat_to_dcm

__all__ = ["THETA_SMALL", "quaternion_rate", "attitude_improved", "attitude_previous", "attitude_error", "skew"]

THETA_SMALL = 1e-12
"""rad: below this step rotation angle the first-order increment (5.10) is used."""


def quaternion_rate(q, w_I):
    """Quaternion kinematics dq/dt = 1/2 [0, w_I] (x) q [1/s] (left composition: w_I in inertial
    components, design.md "One time step"); integrated with r, v, w in every RK4 stage by the
    default attitude scheme "rk4".

    q: (N, 4) quaternion (need not be exactly unit inside an RK4 step); w_I: (N, 3) rad/s.
    Returns (N, 4).
    """
    w_I = np.asarray(w_I, dtype=np.float64)
    wq = np.concatenate([np.zeros(w_I.shape[:-1] + (1,)), w_I], axis=-1)
    return 0.5 * quat_mul(wq, q)


def _column(dt):
    """dt scalar or (N,) -> broadcastable against (N, 3)."""
    return dt[..., None] if dt.ndim else dt


def attitude_improved(q, w_I, dw_I, dt):
    """Quaternion after one step, midpoint-rate axis-angle scheme (eqs. 5.7-5.11).

    q: (N, 4) unit quaternion at t_k; w_I: (N, 3) angular velocity at t_k, rad/s, inertial;
    dw_I: (N, 3) angular acceleration at t_k, rad/s^2, inertial; dt: scalar or (N,), s, > 0.

    w_mid = w_I + dw_I dt / 2 (5.7), theta = |w_mid| dt (5.8); for theta > 1e-12 rad
    dq = [cos(theta/2), u sin(theta/2)], u = w_mid / |w_mid| (5.9), else
    dq = [1, w_mid dt / 2] (5.10); q_{k+1} = normalise(dq (x) q) with q_w >= 0 (5.11).
    Returns (N, 4).
    """
    dt = check_dt(dt)
    h = _column(dt)
    w_mid = np.asarray(w_I, dtype=np.float64) + 0.5 * np.asarray(dw_I, dtype=np.float64) * h
    n = np.sqrt(w_mid[..., 0] * w_mid[..., 0] + w_mid[..., 1] * w_mid[..., 1] + w_mid[..., 2] * w_mid[..., 2])
    theta = n * dt
    big = theta > THETA_SMALL
    half = 0.5 * theta
    s = np.sin(half) / np.where(big, n, 1.0)
    dq = np.empty(big.shape + (4,))
    dq[..., 0] = np.where(big, np.cos(half), 1.0)
    dq[..., 1:] = np.where(big[..., None], w_mid * s[..., None], 0.5 * w_mid * h)
    return quat_normalize(quat_mul(dq, q))


def skew(w):
    """Antisymmetric matrix Omega of eq. 5.4, ``Omega x = w x x``. w: (N, 3). Returns (N, 3, 3)."""
    w = np.asarray(w, dtype=np.float64)
    z = np.zeros_like(w[..., 0])
    return np.stack([z, -w[..., 2], w[..., 1], w[..., 2], z, -w[..., 0], -w[..., 1], w[..., 0], z], axis=-1).reshape(
        w.shape[:-1] + (3, 3)
    )


def attitude_previous(q, w_I, dt):
    """Quaternion after one step, the initial framework's matrix scheme (eqs. 5.3-5.4).

    q: (N, 4) unit quaternion at t_k; w_I: (N, 3) angular velocity at t_k, rad/s, inertial;
    dt: scalar or (N,), s, > 0.
    R_{k+1} = (I_3 + Omega dt + Omega^2 dt^2 / 2) R(q_k) (5.3), Omega = [w_I x] (5.4);
    the (not quite orthogonal) R_{k+1} is converted back with ``dcm_to_quat`` and
    renormalised (q_w >= 0), as the thesis describes. Returns (N, 4).
    """
    dt = check_dt(dt)
    W = skew(w_I) * _column(_column(dt))
    A = np.eye(3) + W + 0.5 * (W @ W)
    return dcm_to_quat(A @ quat_to_dcm(q))


def attitude_error(q_ref, q):
    """Angular distance between two attitudes, rad, in [0, pi] (eqs. 5.5-5.6).

    q_ref, q: (N, 4) unit quaternions. q_err = q_ref^-1 (x) q (5.5, the inverse of a unit
    quaternion is its conjugate); theta_err = 2 acos(|q_err,w|) (5.6). |q_err,w| is clipped
    to [0, 1]: for unit inputs it exceeds 1 only by rounding, so this is no physical clamp and
    has no flag. acos near 1 resolves angles only down to about 3e-8 rad. Returns (N,).
    """
    q_err = quat_mul(quat_conj(q_ref), q)
    return 2.0 * np.arccos(np.clip(np.abs(q_err[..., 0]), 0.0, 1.0))
