"""Test doubles for the task library: a dict FrameSource and a straight-line skill."""

import numpy as np

from smach_recovery.geometry import DOWN_QUAT, quat_slerp
from smach_recovery.task.geometry_config import CellGeometry, Workspace
from smach_recovery.task.interfaces import SUCCEEDED, GripperResult, TrajectoryResult


class DictFrames:
    def __init__(self, poses):
        self.poses = {k: np.asarray(v, dtype=float) for k, v in poses.items()}

    def lookup(self, frame, timeout=1.0):
        if frame not in self.poses:
            raise LookupError(frame)
        return self.poses[frame].copy()

    def frames(self, prefix=""):
        return sorted(f for f in self.poses if f.startswith(prefix))


def cell(**kw):
    args = dict(
        workspace=Workspace(np.array([0.2, -0.9, -0.3]), np.array([1.1, 0.6, 0.7])),
        bin_lower=np.array([0.55, -0.10]), bin_upper=np.array([0.85, 0.35]),
        box_frame="packaging_box", box_wall_height=0.10,
        box_slots=np.array([[-0.08, -0.06, 0.0], [0.0, -0.06, 0.0], [0.08, -0.06, 0.0],
                            [-0.08, 0.06, 0.0], [0.0, 0.06, 0.0], [0.08, 0.06, 0.0]]),
        object_prefix="object_",
        object_sizes={"a": np.array([0.06, 0.10, 0.12]), "b": np.array([0.07, 0.07, 0.20])},
        grasp_max_depth=None,           # grasp at the centroid (tests of grasp_max_depth pass it)
    )
    args.update(kw)
    return CellGeometry(**args)


def pose(x, y, z, q=DOWN_QUAT):
    return np.r_[x, y, z, q]


class LineSkill:
    """A stand-in DMP: straight line with slerp, for testing the graph without movement_primitives."""

    duration = 1.0
    # the "demonstration": 0.1 m straight down onto its goal (nominal_start of a node is 0.1 m above)
    start = np.r_[0.0, 0.0, 0.1, DOWN_QUAT]
    goal = np.r_[0.0, 0.0, 0.0, DOWN_QUAT]

    def generate(self, start, goal, duration=None, dt=0.01):
        duration = duration or self.duration
        n = max(2, int(round(duration / dt)) + 1)
        s = np.linspace(0, 1, n)
        poses = np.empty((n, 7))
        poses[:, :3] = start[:3] + s[:, None] * (goal[:3] - start[:3])
        for i, si in enumerate(s):
            poses[i, 3:] = quat_slerp(start[3:], goal[3:], si)
        return np.linspace(0, duration, n), poses


class LineLibrary:
    def __init__(self, names):
        self._names = list(names)
        self.loaded = []

    def names(self):
        return list(self._names)

    def load(self, name):
        if name not in self._names:
            raise KeyError(name)
        self.loaded.append(name)
        return LineSkill()


class TeleportRobot:
    """Moves instantly to the end of any trajectory; the gripper grips if an object is near."""

    def __init__(self, frames, start):
        self.frames = frames
        self.pose = np.asarray(start, dtype=float)
        self.tags = []
        self.held = None
        self.trajectories = []

    def current_pose(self):
        return self.pose.copy()

    def execute_trajectory(self, times, poses, timeout=None):
        self.trajectories.append((times, poses))
        self.pose = poses[-1].copy()
        if self.held:
            self.frames.poses["object_" + self.held][:3] = self.pose[:3]
        return TrajectoryResult(SUCCEEDED, self.pose.copy())

    def set_gripper(self, width, timeout=None):
        if width <= 0.01:
            for name in self.frames.frames("object_"):
                if np.linalg.norm(self.frames.poses[name][:3] - self.pose[:3]) < 0.02:
                    self.held = name[len("object_"):]
                    return GripperResult(0.06, True)
            return GripperResult(0.0, False)
        self.held = None
        return GripperResult(width, False)

    def set_active_tag(self, tag):
        self.tags.append(tag)
