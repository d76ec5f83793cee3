"""Pose and quaternion helpers in the package convention.

A pose is ``[x, y, z, qw, qx, qy, qz]`` (scalar-first unit quaternion).  All
functions accept array-likes and return new float arrays.
"""

import math

import numpy as np

from .errors import DataError

__all__ = [
    "as_pose",
    "quat_normalize",
    "quat_yaw",
    "yaw_quat",
    "quat_multiply",
    "quat_conjugate",
    "quat_rotate",
    "quat_from_axis_angle",
    "quat_to_matrix",
    "quat_from_matrix",
    "quat_angle",
    "quat_slerp",
    "pose_to_matrix",
    "matrix_to_pose",
    "pose_compose",
    "pose_inverse",
    "pose_relative",
    "IDENTITY_POSE",
    "DOWN_QUAT",
]

IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
# Gripper pointing straight down (tool z axis = -base z): rotation of pi about base x.
DOWN_QUAT = np.array([0.0, 1.0, 0.0, 0.0])


def as_pose(pose, name="pose"):
    """Validate and return ``pose`` as a (7,) float array with a unit quaternion."""
    arr = np.asarray(pose, dtype=float)
    if arr.shape != (7,):
        raise DataError(f"{name} must have shape (7,) [x y z qw qx qy qz], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{name} contains NaN or inf: {arr.tolist()}")
    norm = np.linalg.norm(arr[3:])
    if norm < 1e-9:
        raise DataError(f"{name} has a zero quaternion: {arr.tolist()}")
    out = arr.copy()
    out[3:] /= norm
    return out


def yaw_quat(yaw):
    """Quaternion [qw qx qy qz] of a rotation by ``yaw`` about z."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def quat_yaw(q):
    """Yaw (rad) of the x axis of rotation ``q`` [qw qx qy qz] projected on the xy plane."""
    w, x, y, z = (float(v) for v in q)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_normalize(q):
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_multiply(a, b):
    """Hamilton product a*b (scalar-first); broadcasts over leading axes."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_conjugate(q):
    q = np.array(q, dtype=float)
    q[..., 1:] *= -1.0
    return q


def quat_rotate(q, v):
    """Rotate vector(s) v by unit quaternion q."""
    return quat_to_matrix(q) @ np.asarray(v, dtype=float)


def quat_from_axis_angle(axis, angle):
    axis = np.asarray(axis, dtype=float)
    n = np.linalg.norm(axis)
    if n < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis = axis / n
    half = 0.5 * float(angle)
    return np.concatenate([[np.cos(half)], np.sin(half) * axis])


def quat_to_matrix(q):
    w, x, y, z = quat_normalize(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_from_matrix(m):
    m = np.asarray(m, dtype=float)
    tr = np.trace(m)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = quat_normalize(q)
    return q if q[0] >= 0 else -q


def quat_angle(a, b):
    """Rotation angle (rad, in [0, pi]) between two unit quaternions."""
    d = abs(float(np.dot(quat_normalize(a), quat_normalize(b))))
    return 2.0 * np.arccos(min(1.0, d))


def rotation_angle(Ra, Rb):
    """Rotation angle (rad, in [0, pi]) between two rotation matrices."""
    c = (np.trace(np.asarray(Ra, dtype=float).T @ np.asarray(Rb, dtype=float)) - 1.0) / 2.0
    return float(np.arccos(min(1.0, max(-1.0, c))))


def quat_slerp(a, b, t):
    a = quat_normalize(a)
    b = quat_normalize(b)
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    if d > 0.9995:
        return quat_normalize(a + t * (b - a))
    theta = np.arccos(d)
    return (np.sin((1 - t) * theta) * a + np.sin(t * theta) * b) / np.sin(theta)


def pose_to_matrix(pose):
    pose = np.asarray(pose, dtype=float)
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(pose[3:])
    m[:3, 3] = pose[:3]
    return m


def matrix_to_pose(m):
    m = np.asarray(m, dtype=float)
    return np.concatenate([m[:3, 3], quat_from_matrix(m[:3, :3])])


def pose_compose(a, b):
    """a ∘ b: the pose b expressed in a's frame, mapped to a's parent frame."""
    return matrix_to_pose(pose_to_matrix(a) @ pose_to_matrix(b))


def pose_inverse(a):
    return matrix_to_pose(np.linalg.inv(pose_to_matrix(a)))


def pose_relative(a, b):
    """The transform T with a ∘ T = b (b expressed in a's frame)."""
    return matrix_to_pose(np.linalg.inv(pose_to_matrix(a)) @ pose_to_matrix(b))
