"""Taichi twin of ``taichi_launch.reference.attitude`` (one member, ``@ti.func``).

dt > 0 is not checked here (the numpy twin raises ValueError); the scheme choice of the
simulation is a compile-time switch between ``attitude_improved`` and ``attitude_previous``.
"""

import taichi as ti

from taichi_launch.kernels import polymath
from taichi_launch.kernels.quaternion import dcm_to_quat, quat_conj, quat_mul, quat_normalize, quat_to_dcm
from taichi_launch.reference.attitude import THETA_SMALL


@ti.func
def quaternion_rate(q, w_I):
    """dq/dt = 1/2 [0, w_I] (x) q [1/s]; q: vec4, w_I: vec3 rad/s (inertial). Returns vec4."""
    return 0.5 * quat_mul(ti.math.vec4(0.0, w_I[0], w_I[1], w_I[2]), q)


@ti.func
def attitude_improved(q, w_I, dw_I, dt):
    """Quaternion after one step, midpoint-rate axis-angle scheme (eqs. 5.7-5.11).

    q: unit vec4 at t_k; w_I: vec3, rad/s; dw_I: vec3, rad/s^2 (inertial, at t_k); dt: f64, s.
    Returns normalise(dq (x) q) (q_w >= 0), dq from (5.9) if theta > 1e-12 rad else (5.10).
    """
    w_mid = w_I + 0.5 * dw_I * dt
    n = ti.sqrt(w_mid[0] * w_mid[0] + w_mid[1] * w_mid[1] + w_mid[2] * w_mid[2])
    theta = n * dt
    small = 0.5 * w_mid * dt
    dq = ti.math.vec4(1.0, small[0], small[1], small[2])
    if theta > THETA_SMALL:
        half = 0.5 * theta
        s = polymath.sin(half) / n
        dq = ti.math.vec4(polymath.cos(half), w_mid[0] * s, w_mid[1] * s, w_mid[2] * s)
    return quat_normalize(quat_mul(dq, q))


@ti.func
def skew(w):
    """Antisymmetric matrix Omega of eq. 5.4 (``Omega x = w x x``). w: vec3. Returns mat3."""
    return ti.math.mat3(0.0, -w[2], w[1], w[2], 0.0, -w[0], -w[1], w[0], 0.0)


@ti.func
def attitude_previous(q, w_I, dt):
    """Quaternion after one step, truncated matrix exponential (eqs. 5.3-5.4).

    q: unit vec4 at t_k; w_I: vec3, rad/s (inertial, at t_k); dt: f64, s.
    Returns dcm_to_quat((I + Omega dt + Omega^2 dt^2 / 2) R(q)), normalised (q_w >= 0).
    """
    W = skew(w_I) * dt
    A = ti.math.eye(3) + W + 0.5 * (W @ W)
    return dcm_to_quat(A @ quat_to_dcm(q))


@ti.func
def attitude_error(q_ref, q):
    """Angular distance 2 acos(|(q_ref^-1 (x) q)_w|), rad, |.| clipped to 1 (eqs. 5.5-5.6)."""
    q_err = quat_mul(quat_conj(q_ref), q)
    return 2.0 * polymath.acos(ti.min(ti.abs(q_err[0]), 1.0))
