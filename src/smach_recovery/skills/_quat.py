"""Vectorised quaternion helpers used by the skills package (scalar-first).

Private: the public pose helpers live in :mod:`smach_recovery.geometry`.
"""

import numpy as np

from ..geometry import quat_conjugate, quat_multiply

__all__ = ["quat_log", "quat_exp", "make_continuous", "slerp_batch", "quat_angles"]


def quat_log(q):
    """Rotation vectors (..., 3) of unit quaternions (..., 4), shortest path (angle <= pi)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0.0, -q, q)
    w = np.clip(q[..., 0], -1.0, 1.0)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, w)
    # angle / s -> 2 as s -> 0
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-300), 2.0)
    return v * scale[..., None]


def quat_exp(r):
    """Unit quaternions (..., 4) of rotation vectors (..., 3)."""
    r = np.asarray(r, dtype=float)
    angle = np.linalg.norm(r, axis=-1)
    half = 0.5 * angle
    # sin(half)/angle -> 0.5 as angle -> 0
    k = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-300), 0.5)
    return np.concatenate([np.cos(half)[..., None], r * k[..., None]], axis=-1)


def make_continuous(q, reference=None):
    """Flip signs so consecutive quaternions have a non-negative dot product.

    The first quaternion is put in the hemisphere of ``reference`` if given.
    """
    q = np.array(q, dtype=float)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    if reference is not None and np.dot(q[0], reference) < 0.0:
        q[0] = -q[0]
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0.0:
            q[i] = -q[i]
    return q


def slerp_batch(qa, qb, t):
    """Row-wise slerp between (N,4) arrays ``qa`` and ``qb`` at fractions (N,)."""
    qa = np.asarray(qa, dtype=float)
    qb = np.asarray(qb, dtype=float)
    t = np.asarray(t, dtype=float)
    rel = quat_multiply(quat_conjugate(qa), qb)
    return quat_multiply(qa, quat_exp(quat_log(rel) * t[..., None]))


def quat_angles(qa, qb):
    """Row-wise rotation angle (rad) between unit quaternions."""
    d = np.abs(np.sum(np.asarray(qa) * np.asarray(qb), axis=-1))
    d /= np.linalg.norm(qa, axis=-1) * np.linalg.norm(qb, axis=-1)
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))
