r"""Baxter's right arm as a compliant Cartesian end-effector tracker.

Two layers, as on the robot (a limited trajectory controller under a compliant
joint impedance):

1. **Set-point.**  The commanded timed waypoints are interpolated in time
   (linear position, slerp orientation; before the first waypoint from the pose
   at command time).  A critically damped second-order filter follows that
   reference with lag ``time_constant`` and saturations

   .. math::

       \ddot x_c = \operatorname{sat}_{a_{max}}\big(\omega^2 (x_r - x_c)
                    + 2\omega (k_{ff} \dot x_r - \dot x_c)\big),
       \qquad \|\dot x_c\| \le v_{max}, \qquad \omega = 1/\tau,

   and the same on SO(3) with the rotation-vector error and the angular limits.
2. **Compliance.**  The end effector is not computed here: the physics engine
   (``sim/mj_scene.py``) holds the hand on the set-point through Baxter's endpoint
   impedance (stiffness, damping and force limits from this config) and reports the
   measured state back (:meth:`CartesianArm.sync`).

The payload weight is gravity-compensated by the engine (it does not deflect the arm).
"""

import bisect
import math

import numpy as np

from ..errors import DataError

__all__ = ["WorkspaceError", "Trajectory", "CartesianArm", "validate_trajectory",
           "quat_to_rotvec", "quat_exp_step", "quat_matrix"]


class WorkspaceError(DataError):
    """A commanded waypoint lies outside the arm's configured workspace."""


def quat_to_rotvec(q):
    """Rotation vector (3,) (axis * angle, rad) of unit quaternion ``q`` (shortest way)."""
    return np.array(_rotvec([float(x) for x in q]))


def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def quat_exp_step(q, w, dt):
    """Integrate orientation ``q`` (4,) by base-frame angular velocity ``w`` (3,) over ``dt``."""
    return np.array(_exp_step([float(x) for x in q], [float(x) for x in w], dt))


def quat_matrix(q):
    """(3, 3) rotation matrix of one unit quaternion [qw qx qy qz] (fast, no normalisation)."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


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
        self._lists = (self.p.tolist(), self.q.tolist(), self.v.tolist(), self.w.tolist())
        self.final_pose = np.concatenate([self.p[-1], q[-1]])
        self._packed, self._packed_t = None, None

    def packed(self):
        """The waypoints as one float64 array ``[t (n), p (n, 3), q (n, 4), v (n, 3), w (n, 3)]``
        (what the compiled control law samples; rebuilt after a :meth:`shift`)."""
        if self._packed_t is not self.t:
            self._packed = np.concatenate([np.asarray(self.t, dtype=float), self.p.ravel(), self.q.ravel(),
                                           self.v.ravel(), self.w.ravel()])
            self._packed_t = self.t
        return self._packed

    def shift(self, dt):
        """Delay the whole schedule by ``dt`` seconds (a protective pause)."""
        self.t = [x + dt for x in self.t]
        self.t_end += dt

    def sample(self, t):
        """Reference (position, quaternion, velocity, angular velocity; lists of floats) at ``t``."""
        L = self._lists
        if t >= self.t_end:
            return L[0][-1], L[1][-1], L[2][-1], L[3][-1]
        i = bisect.bisect_right(self.t, t) - 1
        if i < 0:
            return L[0][0], L[1][0], L[2][-1], L[3][-1]
        s = (t - self.t[i]) / (self.t[i + 1] - self.t[i])
        a, b = L[0][i], L[0][i + 1]
        p = [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), a[2] + s * (b[2] - a[2])]
        return p, _slerp(L[1][i], L[1][i + 1], s), L[2][i], L[3][i]


class CartesianArm:
    """Trajectory handling and the set-point filter towards a :class:`Trajectory` (or a held
    pose); the measured end-effector state comes from the physics (:meth:`sync`).

    The state is kept in Python floats (stepped every control period);
    :attr:`p`, :attr:`q`, :attr:`v`, :attr:`w`, :attr:`a` return arrays.

    Parameters
    ----------
    cfg : ArmConfig
    dt : float
        Control period (s).
    """

    def __init__(self, cfg, dt):
        self.cfg = cfg
        self.dt = float(dt)
        home = np.asarray(cfg.home_pose, dtype=float)
        self._pc = home[:3].tolist()                 # set-point
        self._qc = (home[3:] / np.linalg.norm(home[3:])).tolist()
        self._vc = [0.0, 0.0, 0.0]
        self._wc = [0.0, 0.0, 0.0]
        self._p, self._q = list(self._pc), list(self._qc)   # end effector
        self._v = [0.0, 0.0, 0.0]
        self._w = [0.0, 0.0, 0.0]
        self._a = [0.0, 0.0, 0.0]
        self.trajectory = None
        self._hold = (list(self._p), list(self._q), [0.0] * 3, [0.0] * 3)
        self.paused_until = -math.inf
        self._pause_hold = self._hold
        self.omega = 1.0 / cfg.time_constant

    p = property(lambda self: np.array(self._p), doc="(3,) position (m)")
    q = property(lambda self: np.array(self._q), doc="(4,) orientation [qw qx qy qz]")
    v = property(lambda self: np.array(self._v), doc="(3,) linear velocity (m/s)")
    w = property(lambda self: np.array(self._w), doc="(3,) angular velocity (rad/s), base frame")
    a = property(lambda self: np.array(self._a), doc="(3,) linear acceleration of the last step (m/s^2)")

    def state_list(self):
        """[p(3), q(4), v(3), w(3), a(3)] as one list of 16 floats (the record row layout)."""
        return self._p + self._q + self._v + self._w + self._a

    def pose(self):
        return np.array(self._p + self._q)

    def twist(self):
        return np.array(self._v + self._w)

    def command(self, trajectory):
        """Track ``trajectory`` (replaces any running one).

        ``None`` holds the current (measured) pose, like Baxter's position hold: the
        set-point jumps to the end effector, so a deflection (e.g. pressing on an
        obstacle) is released, and the remaining motion is braked.
        """
        self.trajectory = trajectory
        self.paused_until = -math.inf
        if trajectory is None:
            self._pc, self._qc = list(self._p), list(self._q)
            self._vc, self._wc = list(self._v), list(self._w)
            self._hold = (list(self._p), list(self._q), [0.0] * 3, [0.0] * 3)

    def pause(self, t, duration):
        """Baxter's squish reaction: hold the current set-point for ``duration`` s, then go on
        with the rest of the trajectory (its schedule is delayed by ``duration``).

        The set-point stays where it is, so an arm pressing on an obstacle keeps pressing
        with the force it had reached.  Returns False if there is no trajectory to pause.
        """
        if self.trajectory is None or duration <= 0 or t < self.paused_until:
            return False
        self.trajectory.shift(duration)
        self._vc, self._wc = [0.0] * 3, [0.0] * 3          # the joints stop at once
        self._pause_hold = (list(self._pc), list(self._qc), [0.0] * 3, [0.0] * 3)
        self.paused_until = t + duration
        return True

    def reference(self, t):
        """(position, quaternion, velocity, angular velocity) lists of the reference at ``t``."""
        src = self.reference_source(t)
        return src.sample(t) if isinstance(src, Trajectory) else src

    def reference_source(self, t):
        """Where the reference at ``t`` comes from: the running :class:`Trajectory`, or the held
        pose as :meth:`reference`'s tuple of lists (paused, or no trajectory)."""
        if t < self.paused_until:
            return self._pause_hold
        if self.trajectory is None:
            return self._hold
        return self.trajectory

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
        q = self._q
        err_q = np.linalg.norm(quat_to_rotvec(_qmul(traj.q[-1], (q[0], -q[1], -q[2], -q[3]))))
        if (err_p < c.settle_position_tolerance and err_q < c.settle_orientation_tolerance
                and np.linalg.norm(self._v) < c.settle_velocity_tolerance):
            self.trajectory = None
            self._hold = (traj.p[-1].tolist(), traj.q[-1].tolist(), [0.0] * 3, [0.0] * 3)
            return True
        return False

    def step_setpoint(self, t, dt):
        """Advance the saturated set-point filter by ``dt`` towards the reference
        at ``t``; returns the set-point (position, velocity, quaternion, angular velocity), lists."""
        c, om = self.cfg, self.omega
        p_r, q_r, v_r, w_r = self.reference(t)
        kp, kd, ff = om * om, 2 * om, c.velocity_feedforward
        pc, vc = self._pc, self._vc
        a = _clip_norm([kp * (p_r[i] - pc[i]) + kd * (ff * v_r[i] - vc[i]) for i in range(3)],
                       c.max_linear_acceleration)
        vc = self._vc = _clip_norm([vc[i] + a[i] * dt for i in range(3)], c.max_linear_velocity)
        pc = self._pc = [pc[i] + vc[i] * dt for i in range(3)]
        qc, wc = self._qc, self._wc
        err = _rotvec(_qmul(q_r, (qc[0], -qc[1], -qc[2], -qc[3])))
        al = _clip_norm([kp * err[i] + kd * (ff * w_r[i] - wc[i]) for i in range(3)], c.max_angular_acceleration)
        wc = self._wc = _clip_norm([wc[i] + al[i] * dt for i in range(3)], c.max_angular_velocity)
        qc = self._qc = _exp_step(qc, wc, dt)
        return pc, vc, qc, wc

    def sync(self, p, q, v, w, a):
        """Set the measured end-effector state (a physics engine measures it)."""
        self._p, self._q, self._v, self._w, self._a = list(p), list(q), list(v), list(w), list(a)


def _rotvec(q):
    w, x, y, z = q
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return [2 * x, 2 * y, 2 * z]
    k = 2 * math.atan2(s, w) / s
    return [k * x, k * y, k * z]


def _exp_step(q, w, dt):
    wx, wy, wz = w[0] * dt, w[1] * dt, w[2] * dt
    ang = math.sqrt(wx * wx + wy * wy + wz * wz)
    if ang < 1e-12:
        return list(q)
    s = math.sin(ang / 2) / ang
    out = _qmul((math.cos(ang / 2), wx * s, wy * s, wz * s), q)
    n = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3])
    return [out[0] / n, out[1] / n, out[2] / n, out[3] / n]


def _slerp(a, b, s):
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]    # same hemisphere (see Trajectory)
    if d > 0.9995:
        q = [a[i] + s * (b[i] - a[i]) for i in range(4)]
    else:
        th = math.acos(max(-1.0, min(1.0, d)))
        sa, sb = math.sin((1 - s) * th), math.sin(s * th)
        q = [sa * a[i] + sb * b[i] for i in range(4)]
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return [x / n for x in q]


def _clip_norm(vec, limit):
    n = math.sqrt(vec[0] * vec[0] + vec[1] * vec[1] + vec[2] * vec[2])
    if n > limit:
        k = limit / n
        return [vec[0] * k, vec[1] * k, vec[2] * k]
    return vec
