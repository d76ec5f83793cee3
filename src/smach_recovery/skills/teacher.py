"""A scripted, human-like kinesthetic teacher for the five kitting skills.

``ScriptedTeacher(rng).demonstrate(skill, start_pose, goal_pose, context)``
returns a 100 Hz end-effector trajectory that looks like a person guiding the
arm: a smooth path through the skill's via points (an arc over the box wall,
a nearly straight vertical descent, ...), a bell-shaped, slightly asymmetric
speed profile (minimum jerk on a warped clock: the peak comes at ~40-48 % of
the motion and the deceleration is longer, more so for precise descents),
about 1 mm of smoothed hand tremor and a fraction of a degree of orientation
wobble (both fade out at the ends so the demonstration starts and ends
exactly at the given poses), and a duration of 1.5-4 s that grows with the
distance.  Every random choice comes from the generator passed in.

Poses are ``[x y z qw qx qy qz]`` in the base frame.  Goal poses for the
kitting skills are usually built with :func:`gripper_down_quat` /
:func:`object_yaw` (gripper pointing down, yaw aligned with the object).

``context`` keys (all optional):

``duration``
    Force the duration (s).
``wall_top_z``
    Height (base z, m) of the top of the box wall; lateral skills then arc so
    that the tool (and what hangs below it) clears the wall.
``wall_height`` (+ ``box_pose`` or ``box_z``)
    Alternative: wall height (m) above the box floor, whose base z is
    ``box_pose[2]`` / ``box_z``.  Given ``wall_height`` without the floor
    height, the arc keeps the tool at least as high as the higher of start
    and goal while over the wall (the over-box pose already clears it).
``clearance`` (default 0.04)
    Margin (m) above the wall.
``object_hang`` (default 0)
    How far (m) the held object extends below the tool frame origin.
``wall_crossing`` (default (0.3, 0.9) for move_to_box, (0.05, 0.6) otherwise)
    Fraction of the horizontal path over which the wall must be cleared;
    computed from ``box_center`` ((2,) or (3,) xy of the box centre),
    ``box_size`` ((2,) outer length/width, m) and ``box_yaw`` (rad) if given.
"""

import math

import numpy as np

from ..errors import DataError
from ..geometry import DOWN_QUAT, as_pose, quat_from_axis_angle, quat_multiply, quat_to_matrix
from ._quat import make_continuous, quat_exp, slerp_batch

__all__ = ["ScriptedTeacher", "KITTING_SKILLS", "gripper_down_quat", "object_yaw"]

KITTING_SKILLS = ("move_to_pre_pick", "pre_pick_to_pick", "pick_to_pre_pick", "move_to_box", "place")
_LATERAL = {"move_to_pre_pick", "move_to_box"}
_PRECISE = {"pre_pick_to_pick", "place"}


def gripper_down_quat(yaw):
    """Quaternion of the gripper pointing straight down (tool z = -base z), tool x at ``yaw``."""
    return quat_multiply(quat_from_axis_angle([0.0, 0.0, 1.0], yaw), DOWN_QUAT)


def object_yaw(pose, symmetric=True):
    """Yaw (rad) of an object's x axis in the base xy plane.

    With ``symmetric`` (a parallel gripper grasps at yaw and yaw + pi alike) the
    result is wrapped into (-pi/2, pi/2].
    """
    m = quat_to_matrix(as_pose(pose, "object pose")[3:])
    yaw = math.atan2(m[1, 0], m[0, 0])
    if symmetric:
        while yaw > math.pi / 2:
            yaw -= math.pi
        while yaw <= -math.pi / 2:
            yaw += math.pi
    return yaw


def _minimum_jerk(x):
    x = np.clip(x, 0.0, 1.0)
    return x ** 3 * (10.0 - 15.0 * x + 6.0 * x ** 2)


def _taper(times, duration, ramp):
    """0 at both ends, 1 in the middle, smooth (raised-cosine) ramps of ``ramp`` s."""
    ramp = min(ramp, duration / 2.0)
    a = np.clip(times / ramp, 0.0, 1.0)
    b = np.clip((duration - times) / ramp, 0.0, 1.0)
    return (0.5 - 0.5 * np.cos(np.pi * a)) * (0.5 - 0.5 * np.cos(np.pi * b))


class ScriptedTeacher:
    """Human-like demonstrations of the kitting skills.

    Parameters
    ----------
    rng : numpy.random.Generator or int seed
    rate : float, default 100 Hz
    tremor : float, default 0.001
        RMS (m) of the smoothed positional hand tremor (varied +-30 % per demo).
    wobble : float, default 0.012
        RMS (rad, ~0.7 deg) of the orientation wobble.
    hold : (float, float), default (0, 0)
        Standstill (s) prepended / appended (a person pausing before / after).
    """

    def __init__(self, rng, rate=100.0, tremor=0.001, wobble=0.012, hold=(0.0, 0.0)):
        self._rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        if not (np.isfinite(rate) and rate > 0):
            raise DataError(f"teacher rate must be > 0 Hz, got {rate}")
        if tremor < 0 or wobble < 0:
            raise DataError(f"tremor and wobble must be >= 0, got {tremor}, {wobble}")
        if len(hold) != 2 or min(hold) < 0:
            raise DataError(f"hold must be two durations >= 0 s, got {hold}")
        self.rate = float(rate)
        self.tremor = float(tremor)
        self.wobble = float(wobble)
        self.hold = (float(hold[0]), float(hold[1]))

    # ------------------------------------------------------------------ timing
    def nominal_duration(self, skill_name, start_pose, goal_pose):
        """Duration (s) before the per-demo random factor: 1.2 s + 3 s/m + 0.35 s/rad (+0.3 s precise)."""
        start, goal = as_pose(start_pose, "start pose"), as_pose(goal_pose, "goal pose")
        dist = float(np.linalg.norm(goal[:3] - start[:3]))
        angle = 2.0 * math.acos(min(1.0, abs(float(np.dot(start[3:], goal[3:])))))
        base = 1.2 + 3.0 * dist + 0.35 * angle + (0.3 if skill_name in _PRECISE else 0.0)
        return float(np.clip(base, 1.5, 4.0))

    def _clock(self, x, skill_name):
        """Warped minimum-jerk progress: peak speed before mid-motion."""
        a = self._rng.uniform(1.2, 1.4) if skill_name in _PRECISE else self._rng.uniform(1.05, 1.25)
        return _minimum_jerk(1.0 - (1.0 - x) ** a)

    def _smooth_noise(self, n, sigma_s, rms, dims=3):
        if rms == 0.0:
            return np.zeros((n, dims))
        k = max(1, int(round(3 * sigma_s * self.rate)))
        kernel = np.exp(-0.5 * (np.arange(-k, k + 1) / (sigma_s * self.rate)) ** 2)
        white = self._rng.standard_normal((n + 2 * k, dims))
        out = np.stack([np.convolve(white[:, d], kernel, mode="valid") for d in range(dims)], axis=1)
        out = out[:n]
        out /= np.sqrt(np.mean(out ** 2)) + 1e-300
        return out * rms

    # ------------------------------------------------------------------ paths
    def _crossing(self, skill_name, p0, p1, context):
        if "wall_crossing" in context:
            u0, u1 = (float(v) for v in context["wall_crossing"])
            if not 0.0 <= u0 <= u1 <= 1.0:
                raise DataError(f"context wall_crossing must be 0 <= u0 <= u1 <= 1, got {(u0, u1)}")
            return u0, u1
        if "box_center" in context and "box_size" in context:
            center = np.asarray(context["box_center"], dtype=float)[:2]
            half = 0.5 * np.asarray(context["box_size"], dtype=float)[:2]
            yaw = float(context.get("box_yaw", 0.0))
            c, s = math.cos(yaw), math.sin(yaw)
            u = np.linspace(0.0, 1.0, 401)
            xy = p0[:2] + np.outer(u, p1[:2] - p0[:2]) - center
            local = np.stack([c * xy[:, 0] + s * xy[:, 1], -s * xy[:, 0] + c * xy[:, 1]], axis=1)
            inside = np.all(np.abs(local) <= half + 0.03, axis=1)
            edges = np.flatnonzero(inside[1:] != inside[:-1])
            if len(edges) == 0:
                return (0.0, 1.0) if inside[0] else (0.0, 0.0)
            return max(0.0, u[edges[0]] - 0.1), min(1.0, u[edges[-1] + 1] + 0.1)
        return (0.3, 0.9) if skill_name == "move_to_box" else (0.05, 0.6)

    @staticmethod
    def _clear_z(p0, p1, context):
        """Base z the tool must keep over the wall, or None without a wall."""
        margin = float(context.get("clearance", 0.04)) + float(context.get("object_hang", 0.0))
        if context.get("wall_top_z") is not None:
            return float(context["wall_top_z"]) + margin
        if context.get("wall_height") is not None:
            floor = context.get("box_z")
            if floor is None and context.get("box_pose") is not None:
                floor = np.asarray(context["box_pose"], dtype=float)[2]
            if floor is None:
                return max(float(p0[2]), float(p1[2]))
            return float(floor) + float(context["wall_height"]) + margin
        return None

    def _path(self, skill_name, p0, p1, u, context):
        """Positions (N,3) along the skill's path at progress ``u`` (N,)."""
        rng = self._rng
        delta = p1 - p0
        dist = float(np.linalg.norm(delta))
        horiz = delta.copy()
        horiz[2] = 0.0
        hdist = float(np.linalg.norm(horiz))
        bump = np.sin(np.pi * u)
        path = p0 + np.outer(u, delta)
        if skill_name in _LATERAL:
            clear_z = self._clear_z(p0, p1, context)
            if (skill_name == "move_to_pre_pick" and clear_z is not None and p0[2] < clear_z - 0.005
                    and hdist > 1e-6):          # leaving the box after a place: lift out first
                return self._lift_first_path(p0, p1, u, clear_z)
            # sideways curvature of a human reach
            side = np.cross([0.0, 0.0, 1.0], horiz / hdist) if hdist > 1e-6 else np.array([1.0, 0.0, 0.0])
            path += np.outer(bump * rng.normal(0.0, 0.025) * dist, side)
            # arc: lift over the via point above the middle of the path (and the wall)
            height = rng.uniform(0.02, 0.05) * min(1.0, dist / 0.3)
            if clear_z is not None:
                u0, u1 = self._crossing(skill_name, p0, p1, context)
                grid = np.linspace(u0, u1, 201)
                z_lin = p0[2] + grid * delta[2]
                short = clear_z - z_lin
                need = short > 0
                if np.any(need):
                    s = np.sin(np.pi * grid[need])
                    if np.any(s < 0.05):
                        raise DataError(
                            f"{skill_name}: the start or goal (z={p0[2]:.3f}/{p1[2]:.3f}) is below the wall "
                            f"clearance height {clear_z:.3f} inside the wall crossing {u0:.2f}-{u1:.2f}")
                    height = max(height, float(np.max(short[need] / s)) + rng.uniform(0.005, 0.02))
            path[:, 2] += height * bump
        else:
            if skill_name == "place" and hdist > 1e-6:
                # over the slot first, then down: never sweep the held object sideways
                # between objects already standing in the box
                lat_end = rng.uniform(0.4, 0.55)
                z_start = rng.uniform(0.2, 0.3)
                path[:, :2] = p0[:2] + np.outer(_minimum_jerk(u / lat_end), delta[:2])
                path[:, 2] = p0[2] + delta[2] * _minimum_jerk((u - z_start) / (1.0 - z_start))
            # vertical moves: a few millimetres of sideways drift
            drift = rng.normal(0.0, 0.0015, size=2)
            path[:, :2] += np.outer(bump, drift)
        return path

    def _lift_first_path(self, p0, p1, u, clear_z):
        """A reach that starts inside the box (below the wall top): a human first lifts the
        hand out, then moves across -- the sideways travel starts while still rising."""
        rng = self._rng
        z_top = max(clear_z, p1[2]) + rng.uniform(0.01, 0.03)
        a = rng.uniform(0.25, 0.35)                       # share of the motion spent rising
        rise = _minimum_jerk(np.clip(u / a, 0.0, 1.0))
        start_xy = 0.6 * a
        travel = _minimum_jerk(np.clip((u - start_xy) / (1.0 - start_xy), 0.0, 1.0))
        settle = _minimum_jerk(np.clip((u - 0.75) / 0.25, 0.0, 1.0))
        path = np.empty((len(u), 3))
        path[:, :2] = p0[:2] + np.outer(travel, p1[:2] - p0[:2])
        path[:, 2] = p0[2] + (z_top - p0[2]) * rise + (p1[2] - z_top) * settle
        return path

    # ------------------------------------------------------------- demonstrate
    def demonstrate(self, skill_name, start_pose, goal_pose, context=None, **context_items):
        """One demonstration ``(times (N,), poses (N, 7))`` sampled at ``rate``.

        ``context`` (a dict) and/or keyword arguments give the context keys
        listed in the module docstring; unknown keys are ignored.
        """
        if skill_name not in KITTING_SKILLS:
            raise DataError(f"unknown kitting skill {skill_name!r}; expected one of {list(KITTING_SKILLS)}")
        context = dict(context or {}, **context_items)
        start = as_pose(start_pose, f"{skill_name} start pose")
        goal = as_pose(goal_pose, f"{skill_name} goal pose")
        if np.dot(start[3:], goal[3:]) < 0:
            goal[3:] = -goal[3:]
        if "duration" in context:
            duration = float(context["duration"])
            if not (np.isfinite(duration) and duration > 0):
                raise DataError(f"context duration must be > 0 s, got {context['duration']!r}")
        else:
            duration = self.nominal_duration(skill_name, start, goal) * self._rng.uniform(0.9, 1.12)
            duration = float(np.clip(duration, 1.5, 4.0))
        n = max(2, int(round(duration * self.rate)) + 1)
        duration = (n - 1) / self.rate
        times = np.arange(n) / self.rate
        u = self._clock(times / duration, skill_name)
        pos = self._path(skill_name, start[:3], goal[:3], u, context)
        quat = slerp_batch(np.tile(start[3:], (n, 1)), np.tile(goal[3:], (n, 1)), u)
        taper = _taper(times, duration, ramp=min(0.35, 0.2 * duration))[:, None]
        pos += taper * self._smooth_noise(n, 0.04, self.tremor * self._rng.uniform(0.7, 1.3))
        wobble = taper * self._smooth_noise(n, 0.08, self.wobble * self._rng.uniform(0.6, 1.2))
        quat = make_continuous(quat_multiply(quat_exp(wobble), quat), reference=start[3:])
        poses = np.hstack([pos, quat])
        poses[0], poses[-1] = start, goal
        return self._add_holds(times, poses)

    def _add_holds(self, times, poses):
        pre = int(round(self.hold[0] * self.rate))
        post = int(round(self.hold[1] * self.rate))
        if pre == 0 and post == 0:
            return times, poses
        poses = np.vstack([np.repeat(poses[:1], pre, axis=0), poses, np.repeat(poses[-1:], post, axis=0)])
        return np.arange(len(poses)) / self.rate, poses
