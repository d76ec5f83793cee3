"""Baxter's electric parallel gripper: what it reports and what it holds.

Tool frame (attached to the end effector, see :class:`GripperConfig`): origin
at the centre between the finger pads, x along the pad width, y the closing
axis (finger ``0`` on +y, finger ``1`` on -y), z the approach direction.
The fingers, their force limit and the grasp itself are MuJoCo's
(:class:`~.mj_simulator.MjGripper`); a held object that slides on the pads
rubs with kinetic friction, :data:`KINETIC_RATIO` of the static one.
"""

from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np


__all__ = ["GripperState", "HeldObject", "tool_extents", "KINETIC_RATIO"]

KINETIC_RATIO = 0.8


class GripperState(NamedTuple):
    """What the gripper reports (Baxter's ``EndEffectorState`` essentials)."""
    width: float
    moving: bool
    gripping: bool
    held_object: Optional[str]
    force: float = 0.0


def tool_extents(spec, R_rel):
    """Half extents (3,) along the tool axes of an object with rotation ``R_rel`` in the tool frame."""
    half = np.asarray(spec.size, dtype=float) / 2
    if spec.shape == "bottle":
        u = R_rel[:, 2]                      # bottle axis in tool coordinates
        r = half[0]
        return r * np.sqrt(np.maximum(1 - u * u, 0.0)) + half[2] * np.abs(u)
    return np.abs(R_rel) @ half


@dataclass
class HeldObject:
    """A gripped object: pose relative to the tool frame and its contact geometry."""
    name: str
    spec: object
    p_rel: np.ndarray                        # (3,) centroid in the tool frame
    R_rel: np.ndarray                        # (3, 3) rotation in the tool frame
    extents: np.ndarray                      # (3,) half extents along the tool axes
    grip_width: float
    grasp_id: int
    slip_v: Optional[np.ndarray] = None      # (3,) relative sliding velocity (tool frame) or None
    moves: int = 0                           # bumped whenever p_rel changes (cache key)
