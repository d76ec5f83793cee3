"""Baxter's right arm as a compliant Cartesian end-effector tracker.

The commanded timed waypoints are interpolated in time (linear position, slerp
orientation; before the first waypoint from the pose at command time).  The
end effector follows that reference with a critically damped second-order servo

.. math::

    \\ddot x = \\operatorname{sat}_{a_{max}}\\big(\\omega^2 (x_r - x) + 2\\omega (k_{ff} \\dot x_r - \\dot x)\\big)
               + F_{ext} / m + d(t), \\qquad \\omega = 1/\\tau,

with the speed clipped to ``max_linear_velocity`` (and the same on SO(3) with
the rotation-vector error, ``effective_inertia`` and the angular limits).  The
servo's stiffness :math:`m\\omega^2` is the arm's Cartesian compliance: contact
forces push the end effector off its reference.  :math:`d(t)` is a small
coloured (AR(1)) acceleration disturbance giving sub-millimetre vibration.
"""

import bisect
import math

import numpy as np

from ..errors import DataError
from ..geometry import quat_slerp

__all__ = ["WorkspaceError", "Trajectory", "CartesianArm", "validate_trajectory",
           "quat_to_rotvec", "quat_exp_step"]


class WorkspaceError(DataError):
    """A commanded waypoint lies outside the arm's configured workspace."""


def quat_to_rotvec(q):
    """Rotation vector (axis * angle, rad) of unit quaternion ``q`` (shortest way)."""
    w, x, y, z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return np.array([2 * x, 2 * y, 2 * z])
    k = 2 * math.atan2(s, w) / s
    return np.array([k * x, k * y, k * z])


def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def quat_exp_step(q, w, dt):
    """Integrate orientation ``q`` by base-frame angular velocity ``w`` over ``dt``."""
    wx, wy, wz = float(w[0]) * dt, float(w[1]) * dt, float(w[2]) * dt
    ang = math.sqrt(wx * wx + wy * wy + wz * wz)
    if ang < 1e-12:
        return np.array(q, dtype=float)
    s = math.sin(ang / 2) / ang
    out = np.array(_qmul((math.cos(ang / 2), wx * s, wy * s, wz * s), q))
    return out / math.sqrt(float(out @ out))


def validate_trajectory(times, poses, ws_min, ws_max):
    """Check a commanded trajectory; returns (times (N,), poses (N,7) with unit quaternions).

    Raises
    ------
    DataError
        bad shapes, NaN/inf, non-increasing or negative times, zero quaternions.
    WorkspaceError
        a waypoint position outside ``[ws_min, ws_max]`` (names the waypoint).
    """
    times = np.asarray(times, dtype=float)
    poses = np.asarray(poses, dtype=float)
    if times.ndim != 1 or times.size == 0:
        raise DataError(f"trajectory times must have shape (N,) with N >= 1, got shape {times.shape}")
    if poses.shape != (times.size, 7):
        raise DataError(f"trajectory poses must have shape ({times.size}, 7) [x y z qw qx qy qz], "
                        f"got shape {poses.shape}")
    if not np.all(np.isfinite(times)):
        raise DataError(f"trajectory times contain NaN/inf: {times.tolist()}")
    bad = np.where(~np.all(np.isfinite(poses), axis=1))[0]
    if bad.size:
        raise DataError(f"trajectory waypoint {int(bad[0])} contains NaN/inf: {poses[bad[0]].tolist()}")
    if times[0] < 0 or np.any(np.diff(times) <= 0):
        raise DataError(f"trajectory times must be >= 0 and strictly increasing, got {times.tolist()}")
    norms = np.linalg.norm(poses[:, 3:], axis=1)
    if np.any(norms < 1e-9):
        raise DataError(f"trajectory waypoint {int(np.argmin(norms))} has a zero quaternion")
    lo, hi = np.asarray(ws_min), np.asarray(ws_max)
    outside = np.where(np.any((poses[:, :3] < lo) | (poses[:, :3] > hi), axis=1))[0]
    if outside.size:
        i = int(outside[0])
        raise WorkspaceError(
            f"trajectory waypoint {i} (t={times[i]:g} s) position {np.round(poses[i, :3], 4).tolist()} "
            f"is outside the arm workspace min {list(lo)} max {list(hi)}")
    poses = poses.copy()
    poses[:, 3:] /= norms[:, None]
    return times, poses


class Trajectory:
    """Piecewise-linear (slerp) reference through timed waypoints.

    Parameters
    ----------
    t0 : float
        Sim time of the command; waypoint ``i`` is due at ``t0 + times[i]``.
    start_pose : (7,) array
        Pose at ``t0`` (the reference starts there if ``times[0] > 0``).
    times, poses : (N,), (N, 7) arrays
        Already validated (see :func:`validate_trajectory`).
    """

    def __init__(self, t0, start_pose, times, poses):
        if times[0] > 0:
            times = np.concatenate([[0.0], times])
            poses = np.vstack([start_pose, poses])
        self.t = (t0 + times).tolist()
        self.p = poses[:, :3].copy()
        q = poses[:, 3:].copy()
        for i in range(1, len(q)):           # shortest-path hemisphere
            if q[i] @ q[i - 1] < 0:
                q[i] = -q[i]
        self.q = q
        n = len(self.t)
        self.v = np.zeros((n, 3))            # segment i -> i+1 velocities (last: 0)
        self.w = np.zeros((n, 3))
        for i in range(n - 1):
            dt = self.t[i + 1] - self.t[i]
            self.v[i] = (self.p[i + 1] - self.p[i]) / dt
            qi = q[i]
            rel = _qmul(q[i + 1], (qi[0], -qi[1], -qi[2], -qi[3]))
            self.w[i] = quat_to_rotvec(rel) / dt
        self.t_end = self.t[-1]
        self.final_pose = np.concatenate([self.p[-1], q[-1]])

    def sample(self, t):
        """Reference (position (3,), quaternion (4,), velocity (3,), angular velocity (3,)) at ``t``."""
        if t >= self.t_end:
            return self.p[-1], self.q[-1], self.v[-1], self.w[-1]
        i = bisect.bisect_right(self.t, t) - 1
        if i < 0:
            return self.p[0], self.q[0], self.v[-1], self.w[-1]
        s = (t - self.t[i]) / (self.t[i + 1] - self.t[i])
        p = self.p[i] + s * (self.p[i + 1] - self.p[i])
        q = quat_slerp(self.q[i], self.q[i + 1], s)
        return p, q, self.v[i], self.w[i]


class CartesianArm:
    """End-effector state and its servo towards a :class:`Trajectory` (or a held pose).

    Parameters
    ----------
    cfg : ArmConfig
    dt : float
        Physics step (s).
    """

    def __init__(self, cfg, dt):
        self.cfg = cfg
        self.dt = float(dt)
        home = np.asarray(cfg.home_pose, dtype=float)
        self.p = home[:3].copy()
        self.q = home[3:] / np.linalg.norm(home[3:])
        self.v = np.zeros(3)
        self.w = np.zeros(3)
        self.a = np.zeros(3)                 # last linear acceleration (m/s^2)
        self.trajectory = None
        self.hold_p = self.p.copy()
        self.hold_q = self.q.copy()
        self.omega = 1.0 / cfg.time_constant
        self._disturbance = np.zeros(6)
        self._phi = math.exp(-dt / cfg.vibration_time_constant)
        self._dist_scale = math.sqrt(1 - self._phi ** 2) * np.array(
            [cfg.vibration_accel_std] * 3 + [cfg.vibration_angular_accel_std] * 3)

    def pose(self):
        return np.concatenate([self.p, self.q])

    def twist(self):
        return np.concatenate([self.v, self.w])

    def command(self, trajectory):
        """Track ``trajectory`` (replaces any running one); ``None`` holds the current pose."""
        self.trajectory = trajectory
        if trajectory is None:
            self.hold_p, self.hold_q = self.p.copy(), self.q.copy()

    def reference(self, t):
        if self.trajectory is None:
            return self.hold_p, self.hold_q, np.zeros(3), np.zeros(3)
        return self.trajectory.sample(t)

    def settled(self, t):
        """True once a trajectory's last point is due, reached and the arm is still.

        Latches: the trajectory is then dropped and its final pose held.
        """
        traj = self.trajectory
        if traj is None:
            return True
        if t < traj.t_end:
            return False
        c = self.cfg
        err_p = np.linalg.norm(traj.p[-1] - self.p)
        err_q = np.linalg.norm(quat_to_rotvec(_qmul(traj.q[-1], (self.q[0], -self.q[1], -self.q[2], -self.q[3]))))
        if (err_p < c.settle_position_tolerance and err_q < c.settle_orientation_tolerance
                and np.linalg.norm(self.v) < c.settle_velocity_tolerance):
            self.trajectory = None
            self.hold_p, self.hold_q = traj.p[-1].copy(), traj.q[-1].copy()
            return True
        return False

    def noise(self, rng, n):
        """Pre-draw the disturbance innovations for ``n`` steps (one (n, 6) array)."""
        return rng.standard_normal((n, 6)) * self._dist_scale

    def step(self, t, force, torque, innovation):
        """Advance one physics step from time ``t`` under external ``force``/``torque`` (base frame)."""
        c, dt, om = self.cfg, self.dt, self.omega
        p_r, q_r, v_r, w_r = self.reference(t)
        d = self._disturbance = self._phi * self._disturbance + innovation
        # translation
        a = om * om * (p_r - self.p) + 2 * om * (c.velocity_feedforward * v_r - self.v)
        na = math.sqrt(float(a @ a))
        if na > c.max_linear_acceleration:
            a *= c.max_linear_acceleration / na
        a += force / c.effective_mass + d[:3]
        v = self.v + a * dt
        nv = math.sqrt(float(v @ v))
        if nv > c.max_linear_velocity:
            v *= c.max_linear_velocity / nv
        self.a = (v - self.v) / dt
        self.v = v
        self.p = self.p + v * dt
        # rotation
        q = self.q
        err = quat_to_rotvec(_qmul(q_r, (q[0], -q[1], -q[2], -q[3])))
        al = om * om * err + 2 * om * (c.velocity_feedforward * w_r - self.w)
        nal = math.sqrt(float(al @ al))
        if nal > c.max_angular_acceleration:
            al *= c.max_angular_acceleration / nal
        al += torque / c.effective_inertia + d[3:]
        w = self.w + al * dt
        nw = math.sqrt(float(w @ w))
        if nw > c.max_angular_velocity:
            w *= c.max_angular_velocity / nw
        self.w = w
        self.q = quat_exp_step(q, w, dt)
