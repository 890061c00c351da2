"""Tests of depthbench.geometry.rotations: golden values, round trips, interpolation, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from depthbench.core.errors import ShapeError
from depthbench.geometry.errors import GeometryError
from depthbench.geometry.rotations import (
    check_unit_quaternions,
    compose_poses_np,
    interpolate_poses,
    invert_pose_np,
    is_rotation,
    matrix_to_quat_wxyz,
    matrix_to_quat_xyzw,
    pose_from_translation_quat_wxyz,
    pose_from_translation_quat_xyzw,
    quat_wxyz_to_matrix,
    quat_xyzw_to_matrix,
    rotation_angle,
    so3_exp,
    so3_log,
)

S = math.sqrt(0.5)
YAW_90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # +90 deg about z


def _yaw(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _random_poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = so3_exp(rng.uniform(-2.0, 2.0, (n, 3)))
    T[:, :3, 3] = rng.normal(size=(n, 3))
    return T


# ----- golden values ------------------------------------------------------------------------------


def test_yaw_90_quaternion_in_both_orders():
    np.testing.assert_allclose(quat_wxyz_to_matrix([S, 0.0, 0.0, S]), YAW_90, atol=1e-15)
    np.testing.assert_allclose(quat_xyzw_to_matrix([0.0, 0.0, S, S]), YAW_90, atol=1e-15)
    np.testing.assert_allclose(matrix_to_quat_wxyz(YAW_90), [S, 0.0, 0.0, S], atol=1e-15)
    np.testing.assert_allclose(matrix_to_quat_xyzw(YAW_90), [0.0, 0.0, S, S], atol=1e-15)


def test_half_turn_about_x():
    np.testing.assert_allclose(
        quat_wxyz_to_matrix([0.0, 1.0, 0.0, 0.0]), np.diag([1.0, -1.0, -1.0]), atol=1e-15
    )
    np.testing.assert_allclose(
        matrix_to_quat_wxyz(np.diag([1.0, -1.0, -1.0])), [0.0, 1.0, 0.0, 0.0], atol=1e-15
    )


def test_pose_maps_points_from_b_to_a():
    # Frame b is yawed 90 deg and sits at (1, 2, 3) in frame a: b's x axis is a's y axis.
    T_a_b = pose_from_translation_quat_wxyz([1.0, 2.0, 3.0], [S, 0.0, 0.0, S])
    np.testing.assert_allclose(T_a_b @ [1.0, 0.0, 0.0, 1.0], [1.0, 3.0, 3.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(T_a_b[3], [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(pose_from_translation_quat_xyzw([1.0, 2.0, 3.0], [0.0, 0.0, S, S]), T_a_b)


def test_so3_exp_golden():
    np.testing.assert_allclose(so3_exp([0.0, 0.0, math.pi / 2]), YAW_90, atol=1e-15)
    np.testing.assert_array_equal(so3_exp(np.zeros(3)), np.eye(3))
    np.testing.assert_allclose(so3_log(YAW_90), [0.0, 0.0, math.pi / 2], atol=1e-15)
    np.testing.assert_allclose(rotation_angle(_yaw(0.3)), 0.3, atol=1e-15)


# ----- round trips and agreement ------------------------------------------------------------------


def test_quaternion_matrix_quaternion_round_trip():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0  # the canonical sign returned by matrix_to_quat_wxyz
    R = quat_wxyz_to_matrix(q)
    assert is_rotation(R, 1e-12).all()
    np.testing.assert_allclose(matrix_to_quat_wxyz(R), q, atol=1e-12)
    # agreement with scipy (scalar-last) in both directions
    np.testing.assert_allclose(R, Rotation.from_quat(np.roll(q, -1, axis=-1)).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(matrix_to_quat_xyzw(R), np.roll(q, -1, axis=-1), atol=1e-12)


def test_batch_shapes_are_kept():
    q = np.tile([S, 0.0, 0.0, S], (2, 5, 1))
    R = quat_wxyz_to_matrix(q)
    assert R.shape == (2, 5, 3, 3)
    np.testing.assert_allclose(R[1, 4], YAW_90, atol=1e-15)
    assert matrix_to_quat_wxyz(R).shape == (2, 5, 4)


def test_non_unit_quaternions_are_normalised_and_reported():
    q = np.array([[S, 0.0, 0.0, S], [2 * S, 0.0, 0.0, 2 * S], [1.0005, 0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(check_unit_quaternions(q), [True, False, True])
    np.testing.assert_array_equal(check_unit_quaternions(q, tol=1e-4), [True, False, False])
    np.testing.assert_allclose(quat_wxyz_to_matrix(q[1]), YAW_90, atol=1e-15)


def test_zero_quaternion_raises():
    with pytest.raises(GeometryError, match=r"index \(1,\) has zero norm"):
        quat_wxyz_to_matrix([[1.0, 0, 0, 0], [0.0, 0, 0, 0]])


def test_so3_log_exp_round_trip_including_small_and_near_pi_angles():
    rng = np.random.default_rng(2)
    axes = rng.normal(size=(300, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    angles = np.concatenate([rng.uniform(0.0, math.pi - 1e-3, 296), [0.0, 1e-12, 1e-6, math.pi - 1e-6]])
    omega = axes * angles[:, None]
    R = so3_exp(omega)
    np.testing.assert_allclose(R, Rotation.from_rotvec(omega).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(so3_log(R), omega, atol=1e-9)  # near pi the log is ill-conditioned
    np.testing.assert_allclose(so3_log(R[:-1]), omega[:-1], atol=1e-12)


def test_invert_and_compose_give_identity():
    T = _random_poses(50)
    np.testing.assert_allclose(
        compose_poses_np(invert_pose_np(T), T), np.tile(np.eye(4), (50, 1, 1)), atol=1e-12
    )
    np.testing.assert_allclose(invert_pose_np(T), np.linalg.inv(T), atol=1e-12)


def test_is_rotation():
    assert is_rotation(YAW_90)
    assert not is_rotation(np.diag([1.0, 1.0, -1.0]))  # a reflection
    assert not is_rotation(1.01 * YAW_90)
    np.testing.assert_array_equal(is_rotation(np.stack([YAW_90, 2 * YAW_90])), [True, False])


# ----- interpolation ------------------------------------------------------------------------------


def test_interpolate_at_sample_times_returns_the_samples():
    t = np.array([10, 25, 40, 90], dtype=np.int64)
    T = _random_poses(4, seed=3)
    out, valid = interpolate_poses(t, T, t[::-1])
    assert valid.all()
    np.testing.assert_array_equal(out, T[::-1])


def test_slerp_halfway_between_identity_and_yaw_90_is_yaw_45():
    T = np.tile(np.eye(4), (2, 1, 1))
    T[1, :3, :3] = YAW_90
    T[1, :3, 3] = [2.0, 0.0, -4.0]
    out, valid = interpolate_poses(np.array([0, 1000]), T, np.array([500, 250]))
    assert valid.all()
    np.testing.assert_allclose(out[0, :3, :3], _yaw(math.pi / 4), atol=1e-15)
    np.testing.assert_allclose(out[0, :3, 3], [1.0, 0.0, -2.0], atol=1e-15)
    np.testing.assert_allclose(out[1, :3, :3], _yaw(math.pi / 8), atol=1e-15)
    np.testing.assert_allclose(out[1, :3, 3], [0.5, 0.0, -1.0], atol=1e-15)


def test_interpolation_keeps_nanosecond_precision_of_epoch_timestamps():
    # float64 has a 256 ns spacing at 1.7e18 ns; the interpolation must still resolve 1 ns.
    t0 = 1_700_000_000_123_456_789
    T = np.tile(np.eye(4), (2, 1, 1))
    T[1, 0, 3] = 2.0
    out, valid = interpolate_poses(np.array([t0, t0 + 2]), T, np.array([t0 + 1]))
    assert valid.all()
    assert out[0, 0, 3] == 1.0


def test_queries_outside_the_samples_are_invalid_identity():
    T = _random_poses(3, seed=4)
    out, valid = interpolate_poses(np.array([100, 200, 300]), T, np.array([99, 100, 300, 301]))
    np.testing.assert_array_equal(valid, [False, True, True, False])
    np.testing.assert_array_equal(out[0], np.eye(4))
    np.testing.assert_array_equal(out[3], np.eye(4))
    np.testing.assert_array_equal(out[2], T[2])


def test_single_sample_trajectory():
    T = _random_poses(1, seed=5)
    out, valid = interpolate_poses(np.array([7]), T, np.array([6, 7, 8]))
    np.testing.assert_array_equal(valid, [False, True, False])
    np.testing.assert_array_equal(out[1], T[0])


def test_non_increasing_timestamps_raise_with_the_index():
    T = _random_poses(3)
    with pytest.raises(GeometryError, match=r"t_src_ns\[2\] = 20 <= t_src_ns\[1\] = 20"):
        interpolate_poses(np.array([10, 20, 20]), T, np.array([15]))
    T[1, 0, 3] = -np.inf  # e.g. ScanNet's lost-tracking marker
    with pytest.raises(GeometryError, match=r"T_src\[1\] is not finite"):
        interpolate_poses(np.array([10, 20, 30]), T, np.array([15]))


# ----- bad shapes ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "pattern"),
    [
        (lambda: quat_wxyz_to_matrix(np.zeros((3, 3))), r"^q: expected shape \(\.\.\., 4\)"),
        (lambda: matrix_to_quat_wxyz(np.zeros((4, 4))), r"^R: expected shape \(\.\.\., 3, 3\)"),
        (lambda: pose_from_translation_quat_wxyz(np.zeros(4), [1.0, 0, 0, 0]), r"^t: expected shape"),
        (lambda: invert_pose_np(np.eye(3)), r"^T: expected shape \(\.\.\., 4, 4\)"),
        (lambda: so3_exp(np.zeros(4)), r"^omega: expected shape"),
        (lambda: interpolate_poses(np.array([0.0, 1.0]), np.tile(np.eye(4), (2, 1, 1)), np.array([0])),
         r"^t_src_ns: expected integer nanoseconds"),
        (lambda: interpolate_poses(np.array([0, 1]), np.tile(np.eye(4), (3, 1, 1)), np.array([0])),
         r"^T_src: expected shape \(2, 4, 4\)"),
        (lambda: interpolate_poses(np.array([0, 1]), np.tile(np.eye(4), (2, 1, 1)), np.array([[0]])),
         r"^t_query_ns: expected shape \(N,\)"),
    ],
)  # fmt: skip
def test_bad_shapes_raise_shape_error_naming_the_argument(call, pattern):
    with pytest.raises(ShapeError, match=pattern):
        call()
