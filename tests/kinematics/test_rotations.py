"""Rotations from scipy (and the two hand-kept kernels) against closed forms, to 1e-12.

The oracles are products of elementary rotations and the textbook quaternion matrix, written
out here independently of the code under test; the angles are random, with extra draws near
the gimbal lock (middle angle near +-90 deg) where Euler conversions lose precision.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bayeskino.demos.bvh import euler_from_matrix, euler_to_matrix
from bayeskino.errors import ValidationError
from bayeskino.kinematics import gen3_spec, pose_error, quaternion_to_rotation, rotation_to_quaternion, rpy_to_rotation

ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
N = 5000


def elementary(axis: int, angle: np.ndarray) -> np.ndarray:
    """(N, 3, 3) right-handed rotations by ``angle`` (rad) about coordinate axis ``axis``."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((*np.shape(angle), 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = out[..., j, j] = c
    out[..., i, j], out[..., j, i] = -s, s
    return out


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """The textbook rotation matrix of unit quaternions (w, x, y, z)."""
    w, x, y, z = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def euler_angles(rng: np.random.Generator, n: int = N) -> np.ndarray:
    """(n, 3) angles, rad: uniform, and a third of them within 1e-3..1e-7 rad of the gimbal lock."""
    a = rng.uniform(-np.pi, np.pi, (n, 3))
    a[:, 1] /= 2
    k = n // 3
    a[:k, 1] = rng.choice([-1.0, 1.0], k) * (np.pi / 2 - 10.0 ** rng.uniform(-7, -3, k))
    return a


def test_rpy_matches_fixed_axis_product(rng):
    # Catches a wrong convention (intrinsic "XYZ", or yaw applied first): R = Rz(yaw) Ry(pitch) Rx(roll).
    rpy = euler_angles(rng)
    oracle = elementary(2, rpy[:, 2]) @ elementary(1, rpy[:, 1]) @ elementary(0, rpy[:, 0])
    np.testing.assert_allclose(rpy_to_rotation(rpy), oracle, rtol=0, atol=1e-12)
    # batch shapes of any rank
    assert rpy_to_rotation(rpy.reshape(50, 100, 3)).shape == (50, 100, 3, 3)
    np.testing.assert_allclose(rpy_to_rotation(rpy[0]), oracle[0], rtol=0, atol=1e-12)


def test_rpy_quarter_turns_are_exact_signed_permutations():
    # Catches a dropped snap: scipy gives 6e-17 for cos(pi/2), which the FK's fast path
    # (exact 0 / +-1 coefficients) and the exact-offset check against pytorch-kinematics rely on.
    grid = np.array(np.meshgrid(*[np.arange(-2, 3) * np.pi / 2] * 3)).reshape(3, -1).T
    r = rpy_to_rotation(grid)
    assert np.all(np.isin(r, (-1.0, 0.0, 1.0)))
    assert np.all(np.abs(r).sum(axis=-1) == 1.0)
    origins = gen3_spec().joint_origins[:, :3, :3]
    assert np.all(np.isin(origins[np.abs(origins) < 1e-9], (0.0,)))


def test_quaternions_match_the_closed_form_and_round_trip(rng):
    # Catches scalar-last (scipy's default) read as scalar-first, and a missing normalisation.
    q = rng.normal(size=(N, 4))
    np.testing.assert_allclose(quaternion_to_rotation(q), quaternion_matrix(q), rtol=0, atol=1e-12)
    unit = q / np.linalg.norm(q, axis=1, keepdims=True)
    unit[unit[:, 0] < 0] *= -1
    back = rotation_to_quaternion(quaternion_matrix(unit))
    np.testing.assert_allclose(back, unit, rtol=0, atol=1e-12)
    assert np.all(back[:, 0] >= 0)
    # half turns (w = 0): sign fixed by the first non-zero component
    for axis in np.eye(3):
        np.testing.assert_allclose(rotation_to_quaternion(quaternion_matrix(np.r_[0.0, axis])), np.r_[0.0, axis])
    assert rotation_to_quaternion(quaternion_matrix(unit).reshape(50, 100, 3, 3)).shape == (50, 100, 4)


def test_zero_quaternion_is_a_validation_error():
    # Catches scipy's bare ValueError leaking out of Robot.ik(orientation=...).
    with pytest.raises(ValidationError, match="non-zero"):
        quaternion_to_rotation(np.zeros(4))


@pytest.mark.parametrize("order", ORDERS)
def test_bvh_euler_to_matrix_is_the_intrinsic_product(order, rng):
    # The hand-kept kernel (hot path of the BVH reader) equals both the product of elementary
    # rotations in channel order and scipy's intrinsic Euler sequence; catches a reversed order.
    a = euler_angles(rng)
    axes = ["XYZ".index(c) for c in order]
    oracle = elementary(axes[0], a[:, 0]) @ elementary(axes[1], a[:, 1]) @ elementary(axes[2], a[:, 2])
    got = euler_to_matrix(np.rad2deg(a), order)
    np.testing.assert_allclose(got, oracle, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got, Rotation.from_euler(order, a).as_matrix(), rtol=0, atol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_bvh_euler_from_matrix_inverts_near_and_at_the_gimbal_lock(order, rng):
    # Catches extrinsic angles (lower-case sequence), a middle angle outside [-90, 90], and a
    # lock convention other than "last angle zero".
    a = euler_angles(rng)
    m = euler_to_matrix(np.rad2deg(a), order)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # scipy's gimbal-lock warning must not escape
        e = euler_from_matrix(m, order)
    np.testing.assert_allclose(euler_to_matrix(e, order), m, rtol=0, atol=1e-12)
    # away from the lock the angles themselves come back (degrees)
    ok = np.abs(a[:, 1]) < np.deg2rad(85)
    np.testing.assert_allclose(e[ok], np.rad2deg(a[ok]), rtol=0, atol=1e-12)
    assert np.all(np.abs(e[:, 1]) <= 90.0)
    locked = a[:200].copy()
    locked[:, 1] = np.sign(locked[:, 1]) * np.pi / 2
    ml = euler_to_matrix(np.rad2deg(locked), order)
    el = euler_from_matrix(ml, order)
    np.testing.assert_allclose(euler_to_matrix(el, order), ml, rtol=0, atol=1e-12)
    assert np.all(el[:, 2] == 0.0)


def test_pose_error_is_scipys_rotation_vector(rng):
    # The hand-kept kernel (hot path of the IK) against scipy, near the half turn included;
    # catches a transposed error rotation (R_current^T R_target), and the old near-half-turn
    # branch, which flipped the largest axis component when it was below 1/sqrt(2) and lost
    # 1e-8 rad to the approximation sqrt((R_ii + 1) / 2) = |a_i|.
    q1 = rng.normal(size=(N, 4))
    err = rng.normal(size=(N, 4))  # the error rotation R_target R_current^T
    err[:100] = np.r_[1.0, 0, 0, 0] + 1e-9 * rng.normal(size=(100, 4))  # near identity
    half = np.pi - 10.0 ** rng.uniform(-7, -4, 100)  # near a half turn
    axis = rng.normal(size=(100, 3))
    err[100:200] = np.c_[np.cos(half / 2), np.sin(half / 2)[:, None] * axis / np.linalg.norm(axis, axis=1)[:, None]]
    cur, tgt = np.tile(np.eye(4), (N, 1, 1)), np.tile(np.eye(4), (N, 1, 1))
    cur[:, :3, :3] = quaternion_matrix(q1)
    tgt[:, :3, :3] = quaternion_matrix(err) @ cur[:, :3, :3]
    _, dw = pose_error(cur, tgt)
    rv = Rotation.from_matrix(tgt[:, :3, :3] @ np.swapaxes(cur[:, :3, :3], 1, 2)).as_rotvec()
    assert np.sum(np.linalg.norm(rv, axis=1) > np.pi - 1e-2) >= 100  # the symmetric-part branch ran
    np.testing.assert_allclose(dw, rv, rtol=0, atol=1e-12)
    # at the half turn itself either sign of the axis is right
    flip = Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis, axis=1)[:, None]).as_matrix()
    tgt[:100, :3, :3] = flip @ cur[:100, :3, :3]
    _, dw = pose_error(cur[:100], tgt[:100])
    want = np.pi * axis / np.linalg.norm(axis, axis=1)[:, None]
    np.testing.assert_allclose(np.minimum(np.abs(dw - want), np.abs(dw + want)), 0.0, atol=1e-7)
