"""Truth tests of the numpy quaternion module against scipy.spatial.transform.Rotation.

scipy stores quaternions scalar LAST ([x, y, z, w]); we are scalar first: convert.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taichi_launch.reference import quaternion as qm

N = 500


def to_scipy(q):
    """[w, x, y, z] -> scipy Rotation."""
    return Rotation.from_quat(np.roll(q, -1, axis=-1))


def from_scipy(rot):
    """scipy Rotation -> [w, x, y, z] with w >= 0."""
    q = np.roll(rot.as_quat(), 1, axis=-1)
    return q * np.where(q[..., :1] < 0.0, -1.0, 1.0)


@pytest.fixture
def quats(rng):
    """Random unit quaternions [w, x, y, z], both signs of w."""
    q = rng.normal(size=(N, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def test_quat_to_dcm_matches_scipy(quats):
    np.testing.assert_allclose(qm.quat_to_dcm(quats), to_scipy(quats).as_matrix(), rtol=0, atol=1e-14)


def test_dcm_is_orthonormal_with_unit_determinant(quats):
    R = qm.quat_to_dcm(quats)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, rtol=0, atol=1e-14)


def test_quat_mul_composes_like_scipy(quats, rng):
    p = to_scipy(quats)
    q = Rotation.random(N, random_state=rng.integers(2**31))
    got = qm.quat_normalize(qm.quat_mul(quats, from_scipy(q)))
    np.testing.assert_allclose(got, from_scipy(p * q), rtol=0, atol=1e-14)


def test_quat_mul_identity_and_unit_basis():
    one, i, j, k = np.eye(4)
    np.testing.assert_array_equal(qm.quat_mul(i, j), k)  # Hamilton: ij = k
    np.testing.assert_array_equal(qm.quat_mul(j, i), -k)
    np.testing.assert_array_equal(qm.quat_mul(i, i), -one)
    np.testing.assert_array_equal(qm.quat_mul(one, np.array([0.3, -0.1, 0.5, 0.7])), [0.3, -0.1, 0.5, 0.7])


def test_quat_conj_is_inverse_rotation(quats):
    np.testing.assert_allclose(
        qm.quat_normalize(qm.quat_conj(quats)), from_scipy(to_scipy(quats).inv()), rtol=0, atol=1e-14
    )


def test_quat_normalize_unit_norm_sign_and_same_rotation(quats, rng):
    raw = quats * rng.uniform(0.1, 10.0, size=(N, 1))
    q = qm.quat_normalize(raw)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, rtol=0, atol=1e-15)
    assert np.all(q[:, 0] >= 0.0)
    np.testing.assert_allclose(q, from_scipy(to_scipy(raw)), rtol=0, atol=1e-15)


def test_rotate_b2i_and_i2b_match_scipy_apply(quats, rng):
    x = rng.normal(size=(N, 3)) * 100.0
    rot = to_scipy(quats)
    np.testing.assert_allclose(qm.rotate_b2i(quats, x), rot.apply(x), rtol=0, atol=1e-12)
    np.testing.assert_allclose(qm.rotate_i2b(quats, x), rot.apply(x, inverse=True), rtol=0, atol=1e-12)
    np.testing.assert_allclose(qm.rotate_i2b(quats, qm.rotate_b2i(quats, x)), x, rtol=0, atol=1e-12)


def test_body_x_axis_of_a_90_deg_yaw_points_along_inertial_y():
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])  # +90 deg about z
    np.testing.assert_allclose(qm.rotate_b2i(q, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-15)


def test_dcm_to_quat_matches_scipy_and_round_trips(quats):
    R = to_scipy(quats).as_matrix()
    np.testing.assert_allclose(qm.dcm_to_quat(R), from_scipy(Rotation.from_matrix(R)), rtol=0, atol=1e-14)
    np.testing.assert_allclose(qm.dcm_to_quat(qm.quat_to_dcm(quats)), qm.quat_normalize(quats), rtol=0, atol=1e-14)


@pytest.mark.parametrize("axis", [None, 0, 1, 2])
def test_dcm_to_quat_every_branch(axis, rng):
    """Near-identity (trace branch) and near-180 deg about x, y, z (diagonal branches)."""
    if axis is None:
        rotvec = rng.normal(size=(50, 3)) * 0.1
    else:
        rotvec = rng.normal(size=(50, 3)) * 0.05
        rotvec[:, axis] = np.pi - 0.01 * rng.uniform(size=50)
    R = Rotation.from_rotvec(rotvec).as_matrix()
    q = qm.dcm_to_quat(R)
    expected = from_scipy(Rotation.from_rotvec(rotvec))
    np.testing.assert_allclose(q, expected, rtol=0, atol=1e-14)
    if axis is not None:  # the branch is really the diagonal one: w is small
        assert np.all(np.abs(q[:, 0]) < 0.1)


def test_dcm_to_quat_exact_180_deg_and_identity():
    np.testing.assert_array_equal(qm.dcm_to_quat(np.eye(3)), [1.0, 0.0, 0.0, 0.0])
    for k in range(3):
        R = Rotation.from_rotvec(np.pi * np.eye(3)[k]).as_matrix()
        q = qm.dcm_to_quat(R)
        np.testing.assert_allclose(np.abs(q), np.eye(4)[k + 1], atol=1e-15)


def test_dcm_to_quat_of_slightly_non_orthogonal_matrix_is_unit(quats, rng):
    R = to_scipy(quats).as_matrix() + 1e-6 * rng.normal(size=(N, 3, 3))
    q = qm.dcm_to_quat(R)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15)
    assert np.all(q[:, 0] >= 0.0)
    # close to scipy's orthogonal projection's quaternion
    np.testing.assert_allclose(q, from_scipy(Rotation.from_matrix(R)), atol=1e-5)


def test_broadcast_single_quaternion_over_vectors(rng):
    q = Rotation.random(random_state=1)
    x = rng.normal(size=(7, 3))
    np.testing.assert_allclose(qm.rotate_b2i(from_scipy(q), x), q.apply(x), atol=1e-14)


def test_the_kept_matrix_follows_the_values_of_q(quats):
    """quat_to_dcm keeps its last matrix (issue 30): the same q again gives it, read-only; a q
    changed in place, or another q, gives its own matrix (scipy's), never the kept one."""
    q = quats[:8].copy()
    first = qm.quat_to_dcm(q)
    assert qm.quat_to_dcm(q) is first and not first.flags.writeable
    np.testing.assert_allclose(first, to_scipy(q).as_matrix(), atol=1e-15)
    q[3] = quats[20]  # the same array object, other values
    np.testing.assert_allclose(qm.quat_to_dcm(q), to_scipy(q).as_matrix(), atol=1e-15)
    other = quats[8:16]
    np.testing.assert_allclose(qm.quat_to_dcm(other), to_scipy(other).as_matrix(), atol=1e-15)
    with pytest.raises(ValueError):
        first[0, 0, 0] = 2.0  # a caller cannot corrupt the kept matrix
