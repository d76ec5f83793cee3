"""The static and movable world: table, collection bin, packaging box, objects.

Frames (all in Baxter's ``base`` frame, x forward, y left, z up):

* the table top is the plane ``z = world.table_z``;
* the collection bin is the rectangle ``bin_min..bin_max`` (x, y) on the table;
* the packaging box frame is the centre of its inner floor plane, z up, rotated
  by ``box.yaw`` about z; its walls are thin boxes around ``inner_size``;
* an object frame is the object's centroid, z up along its height.

The collision geometry is MuJoCo's (``sim/mj_scene.py``); this module keeps the
statuses and the queries the task-level code asks.  Objects change status as the
co-worker places them and the robot moves them (the physics tells where a released
or knocked object comes to rest)::

    pending -> bin -> held -> falling -> box | bin | table
    any placed status -> removed          (later anomaly injection)
"""

import math
from dataclasses import dataclass
from typing import Dict, Optional

import numpy as np

from ..geometry import quat_yaw, yaw_quat  # noqa: F401  (re-exported: the sim's callers import them from here)
from .config import ObjectSpec

__all__ = [
    "ObjectState",
    "World",
    "PENDING", "IN_BIN", "HELD", "FALLING", "IN_BOX", "ON_TABLE", "REMOVED", "IN_WORLD",
    "yaw_quat",
    "quat_yaw",
]

PENDING, IN_BIN, HELD, FALLING, IN_BOX, ON_TABLE, REMOVED = (
    "pending", "bin", "held", "falling", "box", "table", "removed")
#: the statuses of an object that is in the world (not pending, not removed)
IN_WORLD = (IN_BIN, HELD, FALLING, IN_BOX, ON_TABLE)


def _rotz(yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class ObjectState:
    """Mutable state of one object.  ``pose`` is valid for every status but pending/removed
    (for a held object it is refreshed by the simulator)."""
    spec: ObjectSpec
    status: str = PENDING
    pose: Optional[np.ndarray] = None
    fall_status: str = ON_TABLE       # where a falling object is over (its status once at rest)


class World:
    """Table, bin, box, the raised flaps and the objects' states.

    Parameters
    ----------
    world_cfg : WorldConfig
    objects : sequence of ObjectSpec
    """

    def __init__(self, world_cfg, objects):
        self.cfg = world_cfg
        self.table_z = float(world_cfg.table_z)
        self.bin_min = np.array(world_cfg.bin_min, dtype=float)
        self.bin_max = np.array(world_cfg.bin_max, dtype=float)
        box = world_cfg.box
        self.box_yaw = float(box.yaw)
        self.box_R = _rotz(self.box_yaw)
        self.box_origin = np.array([box.position[0], box.position[1], self.table_z + box.floor_thickness])
        self.box_inner = np.array(box.inner_size, dtype=float)
        self.box_wall_height = float(box.wall_height)
        self.objects: Dict[str, ObjectState] = {s.name: ObjectState(spec=s) for s in objects}
        self.flaps = {}               # side -> height above the wall top (anomaly injection)

    # ------------------------------------------------------------------ box
    def box_pose(self):
        """(7,) pose of the packaging box frame (centre of its inner floor plane)."""
        return np.concatenate([self.box_origin, yaw_quat(self.box_yaw)])

    def box_slots(self):
        """(S, 3) slot positions in the box frame (``world.box.slots``)."""
        return np.array(self.cfg.box.slots, dtype=float)

    BOX_SIDES = ("+x", "-x", "+y", "-y")

    def set_box_flap(self, side, height):
        """Raise a flap ``height`` m above the top of the box wall on ``side`` (box frame
        ``+x|-x|+y|-y``); the world's physics makes it collide.  ``height`` 0 folds it away."""
        if side not in self.BOX_SIDES:
            raise ValueError(f"box side must be one of {self.BOX_SIDES}, got {side!r}")
        if height > 0:
            self.flaps[side] = float(height)
        else:
            self.flaps.pop(side, None)

    def in_box_footprint(self, xy, outer=True):
        """True if base-frame point ``xy`` is inside the box (outer walls or inner floor)."""
        (r00, r01), (r10, r11) = self.box_R[:2, :2].tolist()
        dx, dy = float(xy[0]) - float(self.box_origin[0]), float(xy[1]) - float(self.box_origin[1])
        hx, hy = (self.box_inner / 2 + (self.cfg.box.wall_thickness if outer else 0.0)).tolist()
        return abs(r00 * dx + r10 * dy) <= hx and abs(r01 * dx + r11 * dy) <= hy     # R^T d, box frame

    def in_bin(self, xy):
        x, y = float(xy[0]), float(xy[1])
        return bool(self.bin_min[0] <= x <= self.bin_max[0] and self.bin_min[1] <= y <= self.bin_max[1])

    def on_table(self, xy):
        """True if base-frame point ``xy`` is over the table top (``table_min`` / ``table_max``)."""
        (x0, y0), (x1, y1) = self.cfg.table_min, self.cfg.table_max
        return x0 <= float(xy[0]) <= x1 and y0 <= float(xy[1]) <= y1

    #: m: an object in the box footprint counts as in the box while its centre is below the
    #: wall top plus this (higher up it is passing over the box)
    BOX_TOP_MARGIN = 0.05

    def resting_place(self, position):
        """Where an object centred at ``position`` (x, y, z) would rest: ``IN_BOX``, ``IN_BIN``,
        ``ON_TABLE``, or None when it is beyond the table's edge."""
        if not self.on_table(position):
            return None
        if (self.in_box_footprint(position)
                and position[2] < self.box_origin[2] + self.box_wall_height + self.BOX_TOP_MARGIN):
            return IN_BOX
        return IN_BIN if self.in_bin(position) else ON_TABLE

    # ------------------------------------------------------------------ objects
    def placed(self, statuses=None):
        """Names of objects currently in the world (optionally only the given statuses)."""
        keep = statuses or IN_WORLD
        return [n for n, o in self.objects.items() if o.status in keep]

    def set_status(self, name, status, pose=None):
        obj = self.objects[name]
        obj.status = status
        if pose is not None:
            obj.pose = np.asarray(pose, dtype=float).copy()

    def footprint_half(self, spec, yaw):
        """Half extents (x, y) of the axis-aligned box around an upright object at ``yaw``."""
        c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
        sx, sy = spec.size[0] / 2, spec.size[1] / 2
        if spec.shape == "bottle":
            return np.array([sx, sy])
        return np.array([c * sx + s * sy, s * sx + c * sy])

    def summary(self, placed_by_coworker):
        names = lambda st: sorted(n for n, o in self.objects.items() if o.status == st)
        return {
            "objects_total": len(self.objects),
            "objects_placed_by_coworker": int(placed_by_coworker),
            "objects_in_box": names(IN_BOX),
            "objects_in_bin": names(IN_BIN),
            "objects_dropped": sorted(n for n, o in self.objects.items()
                                      if o.status == ON_TABLE
                                      or (o.status == FALLING and o.fall_status == ON_TABLE)),
            "objects_held": names(HELD),
            "objects_removed": names(REMOVED),
        }
