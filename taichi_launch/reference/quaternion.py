"""Unit quaternions and rotation matrices (thesis §5.1.3, eq. 5.1).

Conventions (shared/design.md): scalar first ``q = [w, x, y, z]``, Hamilton product,
``q`` is the orientation of the body frame B with respect to the inertial frame I, and
``R(q)`` of eq. 5.1 maps body components to inertial ones: ``x_I = R(q) x_B``.
After normalisation the sign is chosen so that ``q_w >= 0`` (double cover, §5.1.3).

Shapes: quaternions ``(N, 4)``, vectors ``(N, 3)``, matrices ``(N, 3, 3)``; any leading
shape broadcasts (a single ``(4,)`` quaternion works too). Float64, dimensionless.
"""

from __future__ import annotations

import numpy as np

__all__ = ["quat_mul", "quat_conj", "quat_normalize", "quat_to_dcm", "rotate_b2i", "rotate_i2b", "dcm_to_quat"]


def stack_last(*cols):
    """``np.stack(np.broadcast_arrays(*cols), axis=-1)`` as float64, with less call overhead.

    Helper of the reference modules (not a model function). cols: arrays or scalars that
    broadcast together, shape (...). Returns (..., len(cols)) float64, C-contiguous (as
    np.stack: some numpy reductions, einsum's among them, round differently on other layouts).
    """
    first = cols[0]
    if type(first) is np.ndarray and first.ndim == 1:  # the common case: (N,) float columns
        shape = first.shape
        if all(type(c) is np.ndarray and c.shape == shape and c.dtype == np.float64 for c in cols):
            return np.array(cols).T.copy()  # (N, K), row-major like np.stack
    shapes = {getattr(c, "shape", ()) for c in cols} - {()}  # floats have none: ()
    shape = shapes.pop() if len(shapes) == 1 else np.broadcast_shapes((), *shapes)
    out = np.empty(shape + (len(cols),))
    for k, c in enumerate(cols):
        out[..., k] = c
    return out


def quat_mul(p, q):
    """Hamilton product ``p (x) q`` (eq. 5.2, 5.11).

    p, q: (N, 4) quaternions [w, x, y, z]. Returns (N, 4). ``R(p (x) q) = R(p) R(q)``.
    """
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return stack_last(
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def quat_conj(q):
    """Conjugate ``[w, -x, -y, -z]``; the inverse of a unit quaternion (eq. 5.5).

    q: (N, 4). Returns (N, 4).
    """
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q):
    """Unit quaternion with the sign chosen so that ``q_w >= 0`` (§5.1.3).

    q: (N, 4), non-zero (a zero quaternion gives NaN). Returns (N, 4).
    """
    q = np.asarray(q, dtype=np.float64)
    n = np.sqrt(q[..., 0] * q[..., 0] + q[..., 1] * q[..., 1] + q[..., 2] * q[..., 2] + q[..., 3] * q[..., 3])
    s = np.where(q[..., 0] < 0.0, -1.0, 1.0) / n
    return q * s[..., None]


def quat_to_dcm(q):
    """Rotation matrix ``R(q)`` of eq. 5.1 (body -> inertial: ``x_I = R(q) x_B``).

    q: (N, 4) unit quaternion. Returns (N, 3, 3), read-only: the last matrix is kept and
    returned again for a q of the same values (_LAST_DCM), so callers must not write into it.
    """
    q = np.asarray(q, dtype=np.float64)
    key = (q.shape, q.tobytes())
    last = _LAST_DCM[0]  # one read of an immutable pair: safe with threads
    if last is not None and last[0] == key:  # the same q again (an evaluation rotates 5 times)
        return last[1]
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    xw, yw, zw = x * w, y * w, z * w
    r = stack_last(
        1.0 - 2.0 * (yy + zz),
        2.0 * (xy - zw),
        2.0 * (xz + yw),
        2.0 * (xy + zw),
        1.0 - 2.0 * (xx + zz),
        2.0 * (yz - xw),
        2.0 * (xz - yw),
        2.0 * (yz + xw),
        1.0 - 2.0 * (xx + yy),
    )
    dcm = r.reshape(q.shape[:-1] + (3, 3))
    dcm.setflags(write=False)  # shared with the next call of the same q
    _LAST_DCM[0] = (key, dcm)
    return dcm


#: quat_to_dcm's last (key, matrix) pair, key = (shape, bytes) of q: the matrix of the same
#: values is returned (read-only) instead of computed again. One slot holding one tuple, read
#: and replaced whole, so that threads never see a key with another call's matrix.
_LAST_DCM: list = [None]


def matvec(m, v):
    """``m v`` for stacks (N, 3, 3) and (N, 3), summed left to right like Taichi's ``@``."""
    return m[..., :, 0] * v[..., None, 0] + m[..., :, 1] * v[..., None, 1] + m[..., :, 2] * v[..., None, 2]


def rotate_b2i(q, x_B):
    """Body components to inertial ones, ``x_I = R(q) x_B`` (eq. 5.1).

    q: (N, 4) unit quaternion; x_B: (N, 3) any unit. Returns x_I (N, 3), same unit.
    """
    return matvec(quat_to_dcm(q), np.asarray(x_B, dtype=np.float64))


def rotate_i2b(q, x_I):
    """Inertial components to body ones, ``x_B = R(q)^T x_I`` (eq. 5.1).

    q: (N, 4) unit quaternion; x_I: (N, 3) any unit. Returns x_B (N, 3), same unit.
    """
    return matvec(np.swapaxes(quat_to_dcm(q), -1, -2), np.asarray(x_I, dtype=np.float64))


def _k_matrix(R):
    """Symmetric 4x4 ``K = 4 q q^T`` written with the entries of ``R = R(q)`` (eq. 5.1)."""
    r00, r01, r02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    r10, r11, r12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    r20, r21, r22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    tr = r00 + r11 + r22
    kwx, kwy, kwz = r21 - r12, r02 - r20, r10 - r01
    kxy, kxz, kyz = r01 + r10, r02 + r20, r12 + r21
    return stack_last(
        1.0 + tr,
        kwx,
        kwy,
        kwz,
        kwx,
        1.0 + 2.0 * r00 - tr,
        kxy,
        kxz,
        kwy,
        kxy,
        1.0 + 2.0 * r11 - tr,
        kyz,
        kwz,
        kxz,
        kyz,
        1.0 + 2.0 * r22 - tr,
    ).reshape(R.shape[:-2] + (4, 4))


def dcm_to_quat(R):
    """Quaternion of a rotation matrix, inverse of eq. 5.1 (Shepperd's method).

    ``K = 4 q q^T`` is built from sums and differences of the entries of R; the row of K
    with the largest diagonal entry (the largest of 1 + tr, 1 + 2 R_ii - tr, i.e. the
    largest of tr, R_00, R_11, R_22; first one on ties) gives ``q = K[k] / (2 sqrt(K[k, k]))``,
    which never divides by less than 1/2. The result is normalised (q_w >= 0), so a
    slightly non-orthogonal R (e.g. after eq. 5.3) still gives a unit quaternion.

    R: (N, 3, 3). Returns (N, 4).
    """
    R = np.asarray(R, dtype=np.float64)
    K = _k_matrix(R)
    diag = np.diagonal(K, axis1=-2, axis2=-1)
    k = np.argmax(diag, axis=-1)
    row = np.take_along_axis(K, k[..., None, None], axis=-2)[..., 0, :]
    kk = np.take_along_axis(diag, k[..., None], axis=-1)
    return quat_normalize(row / (2.0 * np.sqrt(kk)))
