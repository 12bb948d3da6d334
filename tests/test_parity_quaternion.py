"""Parity: each quaternion @ti.func against its numpy twin on random inputs and edge cases."""

import numpy as np
import pytest
import taichi as ti
from scipy.spatial.transform import Rotation

from taichi_launch.kernels import quaternion as kq
from taichi_launch.reference import quaternion as qm

V3 = ti.types.ndarray(dtype=ti.math.vec3, ndim=1)
V4 = ti.types.ndarray(dtype=ti.math.vec4, ndim=1)
M3 = ti.types.ndarray(dtype=ti.math.mat3, ndim=1)
RTOL, ATOL = 1e-13, 1e-14


@ti.kernel
def probe_q(q: V4, p: V4, x: V3, mul: V4, conj: V4, unit: V4, dcm: M3, b2i: V3, i2b: V3):
    for i in range(q.shape[0]):
        mul[i] = kq.quat_mul(p[i], q[i])
        conj[i] = kq.quat_conj(q[i])
        unit[i] = kq.quat_normalize(q[i])
        dcm[i] = kq.quat_to_dcm(unit[i])
        b2i[i] = kq.rotate_b2i(unit[i], x[i])
        i2b[i] = kq.rotate_i2b(unit[i], x[i])


@ti.kernel
def probe_dcm_to_quat(R: M3, out: V4):
    for i in range(R.shape[0]):
        out[i] = kq.dcm_to_quat(R[i])


def test_quaternion_ops_parity(ti_cpu, rng):
    n = 400
    q = rng.normal(size=(n, 4)) * rng.uniform(0.1, 10.0, size=(n, 1))
    q[0] = [1.0, 0.0, 0.0, 0.0]
    q[1] = [-1.0, 0.0, 0.0, 0.0]
    q[2] = [0.0, 0.0, 0.0, 1.0]
    p = rng.normal(size=(n, 4))
    x = rng.normal(size=(n, 3)) * 1e3
    out = {k: np.zeros((n, 4)) for k in ("mul", "conj", "unit")}
    out.update(dcm=np.zeros((n, 3, 3)), b2i=np.zeros((n, 3)), i2b=np.zeros((n, 3)))
    probe_q(q, p, x, out["mul"], out["conj"], out["unit"], out["dcm"], out["b2i"], out["i2b"])
    unit = qm.quat_normalize(q)
    expected = dict(
        mul=qm.quat_mul(p, q),
        conj=qm.quat_conj(q),
        unit=unit,
        dcm=qm.quat_to_dcm(unit),
        b2i=qm.rotate_b2i(unit, x),
        i2b=qm.rotate_i2b(unit, x),
    )
    for key, want in expected.items():
        np.testing.assert_allclose(out[key], want, rtol=RTOL, atol=ATOL * np.abs(want).max(), err_msg=key)


@pytest.mark.parametrize("axis", [None, 0, 1, 2])
def test_dcm_to_quat_parity_every_branch(ti_cpu, rng, axis):
    """Trace branch (near identity) and the three diagonal branches (near 180 deg)."""
    n = 200
    rotvec = rng.normal(size=(n, 3))
    if axis is not None:
        rotvec *= 0.05
        rotvec[:, axis] = np.pi - 0.01 * rng.uniform(size=n)
    R = Rotation.from_rotvec(rotvec).as_matrix()
    R[:20] += 1e-6 * rng.normal(size=(20, 3, 3))  # slightly non-orthogonal, as after eq. 5.3
    got = np.zeros((n, 4))
    probe_dcm_to_quat(R, got)
    want = qm.dcm_to_quat(R)
    k = np.argmax(np.diagonal(qm._k_matrix(R), axis1=-2, axis2=-1), axis=-1)
    if axis is not None:
        assert np.all(k == axis + 1)
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)


def test_dcm_to_quat_parity_exact_cases(ti_cpu):
    R = np.stack([np.eye(3)] + [Rotation.from_rotvec(np.pi * e).as_matrix() for e in np.eye(3)])
    got = np.zeros((4, 4))
    probe_dcm_to_quat(R, got)
    np.testing.assert_allclose(got, qm.dcm_to_quat(R), rtol=0, atol=1e-15)
