"""Taichi twin of ``taichi_launch.reference.quaternion`` (one member, ``@ti.func``).

Quaternions are ``ti.math.vec4`` [w, x, y, z] (scalar first, Hamilton product), vectors
``ti.math.vec3``, matrices ``ti.math.mat3``; float64 under the project's ``runtime.init``.
``R(q)`` (eq. 5.1) maps body components to inertial ones: ``x_I = R(q) x_B``.
"""

from __future__ import annotations

import taichi as ti


@ti.func
def quat_mul(p, q):
    """Hamilton product ``p (x) q`` (eq. 5.2, 5.11). p, q: vec4. Returns vec4."""
    return ti.math.vec4(
        p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
        p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
        p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
        p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0],
    )


@ti.func
def quat_conj(q):
    """Conjugate ``[w, -x, -y, -z]`` (inverse of a unit quaternion). q: vec4. Returns vec4."""
    return ti.math.vec4(q[0], -q[1], -q[2], -q[3])


@ti.func
def quat_normalize(q):
    """Unit quaternion with ``q_w >= 0`` (§5.1.3). q: vec4, non-zero. Returns vec4."""
    n = ti.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = 1.0
    if q[0] < 0.0:
        sign = -1.0
    return q * (sign / n)


@ti.func
def quat_to_dcm(q):
    """Rotation matrix ``R(q)`` of eq. 5.1 (body -> inertial). q: unit vec4. Returns mat3."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ti.math.mat3(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - z * w),
        2.0 * (x * z + y * w),
        2.0 * (x * y + z * w),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - x * w),
        2.0 * (x * z - y * w),
        2.0 * (y * z + x * w),
        1.0 - 2.0 * (x * x + y * y),
    )


@ti.func
def rotate_b2i(q, x_B):
    """``x_I = R(q) x_B`` (eq. 5.1). q: unit vec4; x_B: vec3. Returns vec3."""
    return quat_to_dcm(q) @ x_B


@ti.func
def rotate_i2b(q, x_I):
    """``x_B = R(q)^T x_I`` (eq. 5.1). q: unit vec4; x_I: vec3. Returns vec3."""
    return quat_to_dcm(q).transpose() @ x_I


@ti.func
def dcm_to_quat(R):
    """Quaternion of a rotation matrix (Shepperd), as the numpy twin. R: mat3. Returns vec4.

    The rows of ``K = 4 q q^T`` are built from R; the row with the largest diagonal entry
    (first one on ties) gives ``q = K[k] / (2 sqrt(K[k, k]))``, then normalised (q_w >= 0).
    """
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    kwx, kwy, kwz = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    kxy, kxz, kyz = R[0, 1] + R[1, 0], R[0, 2] + R[2, 0], R[1, 2] + R[2, 1]
    row = ti.math.vec4(1.0 + tr, kwx, kwy, kwz)
    kk = row[0]
    kxx = 1.0 + 2.0 * R[0, 0] - tr
    kyy = 1.0 + 2.0 * R[1, 1] - tr
    kzz = 1.0 + 2.0 * R[2, 2] - tr
    if kxx > kk:
        row = ti.math.vec4(kwx, kxx, kxy, kxz)
        kk = kxx
    if kyy > kk:
        row = ti.math.vec4(kwy, kxy, kyy, kyz)
        kk = kyy
    if kzz > kk:
        row = ti.math.vec4(kwz, kxz, kyz, kzz)
        kk = kzz
    return quat_normalize(row / (2.0 * ti.sqrt(kk)))
