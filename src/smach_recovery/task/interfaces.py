"""What the task graph needs from the world, as small protocols.

The SMACH states only talk to a :class:`RobotInterface` and a
:class:`FrameSource`.  ``smach_recovery.ros`` implements them over ROS topics,
actions, services and tf2 (the mock Baxter or the real robot); the batch
simulator implements them in-process.  The same state machine runs on both.
"""

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Protocol

import numpy as np

__all__ = [
    "TrajectoryResult",
    "GripperResult",
    "RobotInterface",
    "FrameSource",
    "SUCCEEDED",
    "PREEMPTED",
    "ABORTED",
]

SUCCEEDED = "succeeded"
PREEMPTED = "preempted"
ABORTED = "aborted"


@dataclass
class TrajectoryResult:
    status: str                     # SUCCEEDED | PREEMPTED | ABORTED
    final_pose: np.ndarray          # (7,) pose reached
    message: str = ""


@dataclass
class GripperResult:
    width: float                    # finger opening reached (m)
    gripping: bool                  # fingers stopped on something (force reached)
    message: str = ""


class RobotInterface(Protocol):
    """A Cartesian arm with a parallel gripper."""

    def current_pose(self) -> np.ndarray:
        """(7,) end-effector pose in the base frame."""

    def execute_trajectory(self, times: np.ndarray, poses: np.ndarray,
                           timeout: Optional[float] = None) -> TrajectoryResult:
        """Track ``poses`` (N,7) at ``times`` (N,) seconds from now; block until done."""

    def set_gripper(self, width: float, timeout: Optional[float] = None) -> GripperResult:
        """Move the fingers to ``width`` metres (closing stops on contact)."""

    def set_active_tag(self, tag: int) -> None:
        """Announce the running node/skill (0 idle, >0 node id) for recording and introspection."""


class FrameSource(Protocol):
    """Named poses of things in the world, in the base frame (tf2 or ground truth)."""

    def lookup(self, frame: str, timeout: float = 1.0) -> np.ndarray:
        """(7,) pose of ``frame`` in the base frame; raises LookupError if unknown."""

    def frames(self, prefix: str = "") -> List[str]:
        """Names of the frames currently known that start with ``prefix``."""
