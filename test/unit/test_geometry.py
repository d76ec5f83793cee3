"""smach_recovery.geometry against rotations worked out by hand.

Convention: quaternions are scalar-first [w, x, y, z]; a rotation of angle a about
the unit axis n is [cos(a/2), sin(a/2) n].  With c = s = sqrt(1/2):
  qz90 = [c, 0, 0, s],  qx90 = [c, s, 0, 0],
  qz90 * qx90 = [1/2, 1/2, 1/2, 1/2]  (120 deg about (1,1,1)/sqrt(3): x -> y -> z -> x).
"""
import math

import numpy as np
import pytest

from smach_recovery.errors import DataError
from smach_recovery.geometry import (DOWN_QUAT, IDENTITY_POSE, as_pose, matrix_to_pose, pose_compose,
                                     pose_inverse, pose_relative, pose_to_matrix, quat_angle,
                                     quat_conjugate, quat_from_axis_angle, quat_from_matrix, quat_multiply,
                                     quat_normalize, quat_rotate, quat_slerp, quat_to_matrix)

C = math.sqrt(0.5)
Q_ID = np.array([1.0, 0.0, 0.0, 0.0])
QX90 = np.array([C, C, 0.0, 0.0])
QZ90 = np.array([C, 0.0, 0.0, C])
QZ45 = np.array([math.cos(math.pi / 8), 0.0, 0.0, math.sin(math.pi / 8)])
I, J, K = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]


def test_axis_angle_gives_half_angle_quaternions():
    np.testing.assert_allclose(quat_from_axis_angle([0, 0, 1], math.pi / 2), QZ90)
    np.testing.assert_allclose(quat_from_axis_angle([0, 0, 5], math.pi / 2), QZ90)   # axis normalised
    np.testing.assert_allclose(quat_from_axis_angle([1, 0, 0], math.pi), [0, 1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(quat_from_axis_angle([0, 0, 0], 1.0), Q_ID)             # no axis: identity


def test_hamilton_product_of_the_unit_quaternions():
    np.testing.assert_allclose(quat_multiply(I, J), K)
    np.testing.assert_allclose(quat_multiply(J, I), -K)
    np.testing.assert_allclose(quat_multiply(J, K), I)
    np.testing.assert_allclose(quat_multiply(K, I), J)
    np.testing.assert_allclose(quat_multiply(I, I), -Q_ID)
    np.testing.assert_allclose(quat_multiply(Q_ID, QZ90), QZ90)


def test_product_composes_rotations_right_to_left():
    q = quat_multiply(QZ90, QX90)          # first 90 deg about x, then 90 deg about z
    np.testing.assert_allclose(q, [0.5, 0.5, 0.5, 0.5])
    np.testing.assert_allclose(quat_rotate(q, [1, 0, 0]), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(quat_rotate(q, [0, 1, 0]), [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(quat_rotate(q, [0, 0, 1]), [1, 0, 0], atol=1e-15)
    # the other order is another rotation: Rz takes x to y first, then Rx takes y to z
    np.testing.assert_allclose(quat_rotate(quat_multiply(QX90, QZ90), [1, 0, 0]), [0, 0, 1], atol=1e-15)


def test_product_broadcasts_over_leading_axes():
    out = quat_multiply(np.stack([QZ90, Q_ID]), QX90)
    np.testing.assert_allclose(out, [[0.5, 0.5, 0.5, 0.5], QX90])


def test_conjugate_is_the_inverse_of_a_unit_quaternion():
    np.testing.assert_allclose(quat_conjugate(QZ90), [C, 0, 0, -C])
    np.testing.assert_allclose(quat_multiply(QZ90, quat_conjugate(QZ90)), Q_ID, atol=1e-15)
    q = quat_normalize([0.3, -0.2, 0.9, 0.1])
    np.testing.assert_allclose(quat_multiply(quat_conjugate(q), q), Q_ID, atol=1e-15)
    original = QZ90.copy()
    quat_conjugate(QZ90)
    np.testing.assert_array_equal(QZ90, original)    # a new array, the input is untouched


def test_rotation_matrix_of_90_degrees_about_z():
    np.testing.assert_allclose(quat_to_matrix(QZ90), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(quat_rotate(QZ90, [1, 0, 0]), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(quat_to_matrix(2 * QZ90), quat_to_matrix(QZ90))      # normalised first


@pytest.mark.parametrize("matrix, expected", [
    (np.diag([1.0, -1.0, -1.0]), [0, 1, 0, 0]),      # 180 deg about x (trace -1: the x branch)
    (np.diag([-1.0, 1.0, -1.0]), [0, 0, 1, 0]),      # about y
    (np.diag([-1.0, -1.0, 1.0]), [0, 0, 0, 1]),      # about z
    (np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]), [C, 0, 0, C]),   # trace > 0 branch
])
def test_quaternion_from_matrix_in_every_branch(matrix, expected):
    np.testing.assert_allclose(quat_from_matrix(matrix), expected, atol=1e-15)


def test_quaternion_from_matrix_picks_the_non_negative_scalar_part():
    np.testing.assert_allclose(quat_from_matrix(quat_to_matrix(-QZ90)), QZ90, atol=1e-15)
    q = quat_normalize([-0.3, 0.2, -0.9, 0.1])
    np.testing.assert_allclose(quat_from_matrix(quat_to_matrix(q)), -q, atol=1e-12)


def test_angle_between_quaternions_ignores_the_sign():
    assert quat_angle(Q_ID, QZ90) == pytest.approx(math.pi / 2)
    assert quat_angle(QZ90, -QZ90) == pytest.approx(0.0, abs=1e-7)
    assert quat_angle(Q_ID, [0, 1, 0, 0]) == pytest.approx(math.pi)


def test_slerp_halfway_is_half_the_rotation_along_the_short_arc():
    np.testing.assert_allclose(quat_slerp(Q_ID, QZ90, 0.0), Q_ID, atol=1e-15)
    np.testing.assert_allclose(quat_slerp(Q_ID, QZ90, 1.0), QZ90, atol=1e-15)
    np.testing.assert_allclose(quat_slerp(Q_ID, QZ90, 0.5), QZ45, atol=1e-15)
    np.testing.assert_allclose(quat_slerp(Q_ID, -QZ90, 0.5), QZ45, atol=1e-15)   # -q is the same rotation
    close = quat_from_axis_angle([0, 0, 1], 1e-3)                                # nearly equal: lerp branch
    np.testing.assert_allclose(quat_slerp(Q_ID, close, 0.5), quat_from_axis_angle([0, 0, 1], 5e-4), atol=1e-9)


def test_pose_compose_rotates_then_translates():
    a = np.r_[1.0, 0.0, 0.0, QZ90]       # at x = 1, turned 90 deg about z
    b = np.r_[1.0, 0.0, 0.0, Q_ID]       # 1 m along a's own x axis
    np.testing.assert_allclose(pose_compose(a, b), np.r_[1.0, 1.0, 0.0, QZ90], atol=1e-15)
    np.testing.assert_allclose(pose_compose(IDENTITY_POSE, a), a, atol=1e-15)


def test_pose_inverse_by_hand():
    a = np.r_[1.0, 0.0, 0.0, QZ90]
    # R^T = Rz(-90); -R^T t = -(0, -1, 0) = (0, 1, 0)
    np.testing.assert_allclose(pose_inverse(a), np.r_[0.0, 1.0, 0.0, C, 0.0, 0.0, -C], atol=1e-15)
    np.testing.assert_allclose(pose_compose(a, pose_inverse(a)), IDENTITY_POSE, atol=1e-15)


def test_pose_relative_is_b_in_a_frame():
    a = np.r_[1.0, 0.0, 0.0, QZ90]
    b = np.r_[1.0, 2.0, 0.5, Q_ID]
    # b - a = (0, 2, 0.5) in the base frame = (2, 0, 0.5) in a's frame (its x axis is base y)
    t = pose_relative(a, b)
    np.testing.assert_allclose(t, np.r_[2.0, 0.0, 0.5, C, 0.0, 0.0, -C], atol=1e-15)
    np.testing.assert_allclose(pose_compose(a, t), b, atol=1e-15)


def test_pose_matrix_round_trip():
    pose = np.r_[0.1, -0.2, 0.3, quat_normalize([0.9, 0.1, -0.3, 0.2])]
    m = pose_to_matrix(pose)
    np.testing.assert_allclose(m[3], [0, 0, 0, 1])
    np.testing.assert_allclose(m[:3, 3], pose[:3])
    np.testing.assert_allclose(matrix_to_pose(m), pose, atol=1e-12)


def test_down_quaternion_points_the_tool_axis_down():
    np.testing.assert_allclose(quat_rotate(DOWN_QUAT, [0, 0, 1]), [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(quat_rotate(DOWN_QUAT, [1, 0, 0]), [1, 0, 0], atol=1e-15)


def test_as_pose_normalises_the_quaternion_and_copies():
    raw = [1.0, 2.0, 3.0, 2.0, 0.0, 0.0, 0.0]
    out = as_pose(raw)
    np.testing.assert_array_equal(out, [1, 2, 3, 1, 0, 0, 0])
    assert raw[3] == 2.0


@pytest.mark.parametrize("pose, message", [
    ([0, 0, 0, 1, 0, 0], r"goal must have shape \(7,\) \[x y z qw qx qy qz\], got shape \(6,\)"),
    ([0, 0, float("nan"), 1, 0, 0, 0], "goal contains NaN or inf"),
    ([0, 0, 0, 0, 0, 0, 0], "goal has a zero quaternion"),
])
def test_as_pose_errors_name_the_argument_and_what_it_got(pose, message):
    with pytest.raises(DataError, match=message):
        as_pose(pose, name="goal")
