"""The task's knowledge of the cell: bin region, box geometry, workspace, offsets.

On the real robot these numbers come from the task YAML; with the mock Baxter
the same values are read from ``config/mock_baxter.yaml`` (world section) so the
simulated world and the task agree.
"""

from dataclasses import dataclass, field
from typing import Optional, Dict, List

import numpy as np

from ..config import ConfigReader
from ..errors import ConfigError
from .errors import WorkspaceViolation

__all__ = ["Workspace", "CellGeometry"]


@dataclass(frozen=True)
class Workspace:
    lower: np.ndarray
    upper: np.ndarray

    def check(self, pose, what):
        p = np.asarray(pose, dtype=float)[:3]
        if np.any(p < self.lower) or np.any(p > self.upper):
            raise WorkspaceViolation(
                f"{what}: position {np.round(p, 4).tolist()} is outside the workspace "
                f"[{self.lower.tolist()} .. {self.upper.tolist()}] (m, base frame)")


@dataclass(frozen=True)
class CellGeometry:
    workspace: Workspace
    bin_lower: np.ndarray            # (2,) x, y of the collection bin region
    bin_upper: np.ndarray
    box_frame: str                   # tf frame of the packaging box (floor centre)
    box_wall_height: float           # m above the box floor
    box_slots: np.ndarray            # (n, 3) slot positions in the box frame
    object_prefix: str               # tf prefix of object frames
    object_sizes: Dict[str, np.ndarray] = field(default_factory=dict)   # name -> (3,) extents (m)
    hover_height: float = 0.15       # pre-pick height above the grasp point
    transit_z: float = -float("inf")  # pre-pick/post-pick never lower than this (clears tall objects in the bin)
    grasp_offset_z: float = 0.0      # grasp point relative to the object frame origin
    grasp_max_depth: Optional[float] = 0.065  # pads' centre at most this far below the object's top (palm)
    box_hover_clearance: float = 0.12  # move-to-box height above the wall top
    place_clearance: float = 0.02    # released object's bottom above the slot floor

    @classmethod
    def from_reader(cls, r: ConfigReader):
        ws = r.sub("workspace")
        lower = np.array(ws.vector("lower", 3))
        upper = np.array(ws.vector("upper", 3))
        if np.any(lower >= upper):
            raise ConfigError(f"{ws.source}: lower {lower.tolist()} must be < upper {upper.tolist()}")
        slots = r.get("box.slots")
        slots = np.asarray(slots, dtype=float) if slots is not None else None
        if slots is None or slots.ndim != 2 or slots.shape[1] != 3 or len(slots) == 0:
            raise ConfigError(f"{r.source}: 'box.slots' must be a non-empty list of [x, y, z] slot positions")
        sizes = {}
        for item in r.get("objects", []) or []:
            if not isinstance(item, dict) or "name" not in item or "size" not in item:
                raise ConfigError(f"{r.source}: every entry of 'objects' needs 'name' and 'size', got {item!r}")
            sizes[str(item["name"])] = np.asarray(item["size"], dtype=float)
        return cls(
            workspace=Workspace(lower, upper),
            bin_lower=np.array(r.vector("bin.lower", 2)),
            bin_upper=np.array(r.vector("bin.upper", 2)),
            box_frame=r.str("box.frame", "packaging_box"),
            box_wall_height=r.float("box.wall_height", min=0.0),
            box_slots=slots,
            object_prefix=r.str("object_prefix", "object_"),
            object_sizes=sizes,
            hover_height=r.float("hover_height", 0.15, min=0.02),
            transit_z=r.float("transit_z", -1e9),
            grasp_offset_z=r.float("grasp_offset_z", 0.0),
            grasp_max_depth=(None if r.get("grasp_max_depth") is None
                             else r.float("grasp_max_depth", min=0.0)),
            box_hover_clearance=r.float("box_hover_clearance", 0.12, min=0.0),
            place_clearance=r.float("place_clearance", 0.02, min=0.0),
        )

    def grasp_height(self, size):
        """Height (m) of the grasp point above the bottom of an object of extents ``size`` (3,):
        its mid-height plus ``grasp_offset_z``, but no deeper than ``grasp_max_depth`` below its
        top (the palm sits on a tall object's top otherwise)."""
        h = float(size[2])
        z = 0.5 * h + self.grasp_offset_z
        if self.grasp_max_depth is not None:
            z = max(min(z, h), h - self.grasp_max_depth)
        return z

    def in_box(self, position, box_pose, margin=0.06):
        """True if ``position`` lies over the box's floor (the slots' extent plus ``margin``, in the
        box frame) and below its wall top."""
        from ..geometry import pose_to_matrix
        local = np.linalg.inv(pose_to_matrix(box_pose)) @ np.r_[np.asarray(position, float)[:3], 1.0]
        half = np.max(np.abs(self.box_slots[:, :2]), axis=0) + margin
        return bool(np.all(np.abs(local[:2]) <= half) and local[2] <= self.box_wall_height)

    def in_bin(self, position):
        p = np.asarray(position, dtype=float)
        return bool(np.all(p[:2] >= self.bin_lower) and np.all(p[:2] <= self.bin_upper))
