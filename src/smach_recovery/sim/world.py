"""The static and movable world: table, collection bin, packaging box, objects.

Frames (all in Baxter's ``base`` frame, x forward, y left, z up):

* the table top is the plane ``z = world.table_z``;
* the collection bin is the rectangle ``bin_min..bin_max`` (x, y) on the table;
* the packaging box frame is the centre of its inner floor plane, z up, rotated
  by ``box.yaw`` about z; its walls are thin boxes around ``inner_size``;
* an object frame is the object's centroid, z up along its height.

Collision geometry is a list of oriented boxes (OBBs; a bottle is approximated
by its square bounding prism).  Objects change status as the co-worker places
them and the robot moves them::

    pending -> bin -> held -> falling -> box | bin | table
    any placed status -> removed          (later anomaly injection)
"""

import math
from dataclasses import dataclass
from typing import Dict, Optional

import numpy as np

from .config import ObjectSpec

__all__ = [
    "ObjectState",
    "World",
    "PENDING", "IN_BIN", "HELD", "FALLING", "IN_BOX", "ON_TABLE", "REMOVED",
    "yaw_quat",
    "quat_yaw",
]

PENDING, IN_BIN, HELD, FALLING, IN_BOX, ON_TABLE, REMOVED = (
    "pending", "bin", "held", "falling", "box", "table", "removed")
_RESTING = (IN_BIN, IN_BOX, ON_TABLE)
GRAVITY = 9.81


def yaw_quat(yaw):
    """Quaternion [qw qx qy qz] of a rotation by ``yaw`` about z."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def quat_yaw(q):
    """Yaw (rad) of the x axis of rotation ``q`` projected on the xy plane."""
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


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
    fall_start: float = 0.0           # sim time the fall started
    fall_z0: float = 0.0              # centroid z at release
    fall_duration: float = 0.0
    fall_target: Optional[np.ndarray] = None   # pose once landed
    fall_status: str = ON_TABLE       # status once landed


class World:
    """Table, bin, box and the objects' states; answers collision and landing queries.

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
        self.version = 0              # bumped whenever the set of obstacles changes
        self._n_falling = 0
        self._static = self._box_obbs(box)
        self.flaps = {}               # side -> height above the wall top (anomaly injection)
        self._cache_version = -1
        self._cache = None

    # ------------------------------------------------------------------ box
    def box_pose(self):
        """(7,) pose of the packaging box frame (centre of its inner floor plane)."""
        return np.concatenate([self.box_origin, yaw_quat(self.box_yaw)])

    def box_slots(self):
        """(S, 3) slot positions in the box frame (``world.box.slots``)."""
        return np.array(self.cfg.box.slots, dtype=float)

    def _box_obbs(self, box):
        ix, iy = box.inner_size
        h, ft = box.wall_height, box.floor_thickness
        # walls collide as slabs at least ``wall_collision_thickness`` thick, growing outwards
        # (the inner faces stay put), so fast or hard pushes cannot tunnel through them
        t = max(box.wall_thickness, box.wall_collision_thickness)
        local = [  # (centre in box frame, half extents)
            ((+(ix + t) / 2, 0.0, h / 2), (t / 2, iy / 2 + t, h / 2)),
            ((-(ix + t) / 2, 0.0, h / 2), (t / 2, iy / 2 + t, h / 2)),
            ((0.0, +(iy + t) / 2, h / 2), (ix / 2 + t, t / 2, h / 2)),
            ((0.0, -(iy + t) / 2, h / 2), (ix / 2 + t, t / 2, h / 2)),
        ]
        if ft > 0:
            local.append(((0.0, 0.0, -ft / 2), (ix / 2 + t, iy / 2 + t, ft / 2)))
        centres = np.array([self.box_origin + self.box_R @ np.array(c) for c, _ in local])
        halves = np.array([hh for _, hh in local])
        rots = np.repeat(self.box_R[None], len(local), axis=0)
        return centres, rots, halves, ["box_wall"] * 4 + ["box_floor"] * (len(local) - 4)

    BOX_SIDES = ("+x", "-x", "+y", "-y")

    def set_box_flap(self, side, height):
        """Raise a flap ``height`` m above the top of the box wall on ``side`` (box frame
        ``+x|-x|+y|-y``); it collides like the wall (a slab growing outwards).  ``height`` 0
        folds it away."""
        if side not in self.BOX_SIDES:
            raise ValueError(f"box side must be one of {self.BOX_SIDES}, got {side!r}")
        if height > 0:
            self.flaps[side] = float(height)
        else:
            self.flaps.pop(side, None)
        box = self.cfg.box
        centres, rots, halves, names = self._box_obbs(box)
        ix, iy = box.inner_size
        t = max(box.wall_thickness, box.wall_collision_thickness)
        extra_c, extra_h = [], []
        for s_, h in self.flaps.items():
            sign = 1.0 if s_[0] == "+" else -1.0
            zc = box.wall_height + h / 2
            if s_[1] == "x":
                c, hh = (sign * (ix + t) / 2, 0.0, zc), (t / 2, iy / 2 + t, h / 2)
            else:
                c, hh = (0.0, sign * (iy + t) / 2, zc), (ix / 2 + t, t / 2, h / 2)
            extra_c.append(self.box_origin + self.box_R @ np.array(c))
            extra_h.append(hh)
        if extra_c:
            centres = np.vstack([centres, extra_c])
            halves = np.vstack([halves, extra_h])
            rots = np.repeat(self.box_R[None], len(centres), axis=0)
            names = names + ["box_wall"] * len(extra_c)
        self._static = (centres, rots, halves, names)
        self.version += 1

    def in_box_footprint(self, xy, outer=True):
        """True if base-frame point ``xy`` is inside the box (outer walls or inner floor)."""
        d = self.box_R[:2, :2].T @ (np.asarray(xy[:2]) - self.box_origin[:2])
        half = self.box_inner / 2 + (self.cfg.box.wall_thickness if outer else 0.0)
        return bool(np.all(np.abs(d) <= half))

    def in_bin(self, xy):
        return bool(np.all(xy[:2] >= self.bin_min) and np.all(xy[:2] <= self.bin_max))

    # ------------------------------------------------------------------ objects
    def placed(self, statuses=None):
        """Names of objects currently in the world (optionally only the given statuses)."""
        keep = statuses or (IN_BIN, HELD, FALLING, IN_BOX, ON_TABLE)
        return [n for n, o in self.objects.items() if o.status in keep]

    def set_status(self, name, status, pose=None):
        obj = self.objects[name]
        self._n_falling += (status == FALLING) - (obj.status == FALLING)
        obj.status = status
        if pose is not None:
            obj.pose = np.asarray(pose, dtype=float).copy()
        self.version += 1

    def footprint_half(self, spec, yaw):
        """Half extents (x, y) of the axis-aligned box around an upright object at ``yaw``."""
        c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
        sx, sy = spec.size[0] / 2, spec.size[1] / 2
        if spec.shape == "bottle":
            return np.array([sx, sy])
        return np.array([c * sx + s * sy, s * sx + c * sy])

    def obstacles(self):
        """Collision OBBs: (centres (B,3), rotations (B,3,3), half extents (B,3), names list)."""
        if self._cache_version != self.version:
            centres, rots, halves, names = [list(x) for x in self._static]
            for name, obj in self.objects.items():
                if obj.status in _RESTING:
                    centres.append(obj.pose[:3])
                    rots.append(_rotz(quat_yaw(obj.pose[3:])))
                    halves.append(np.array(obj.spec.size) / 2)
                    names.append(name)
            centres, rots, halves = np.array(centres), np.array(rots), np.array(halves)
            reach = np.einsum("bij,bj->bi", np.abs(rots), halves)        # AABB half extents
            self._cache = (centres, rots, halves, names)
            self._aabb = (centres - reach, centres + reach)
            self._top = max(self.table_z, float(self._aabb[1][:, 2].max()))
            self._cache_version = self.version
        return self._cache

    def top_z(self):
        """Highest point of the table and every obstacle (contact quick-exit bound)."""
        self.obstacles()
        return self._top

    def obstacle_aabbs(self):
        """Axis-aligned bounds (min (B,3), max (B,3)) of :meth:`obstacles`, same order."""
        self.obstacles()
        return self._aabb

    # ------------------------------------------------------------------ falling
    def release(self, name, pose, t):
        """Let go of ``name`` at ``pose`` (sim time ``t``): it falls upright and settles.

        Above the box it lands inside the walls on the floor or on objects already in
        the box, at the release x, y (clamped so its footprint fits); elsewhere on the
        table (or on top of whatever object is below it).
        """
        obj = self.objects[name]
        spec = obj.spec
        yaw = quat_yaw(pose[3:])
        xy = np.array(pose[:2], dtype=float)
        half = self.footprint_half(spec, yaw - (self.box_yaw if self.in_box_footprint(xy) else 0.0))
        if self.in_box_footprint(xy):
            local = self.box_R[:2, :2].T @ (xy - self.box_origin[:2])
            room = np.maximum(self.box_inner / 2 - half, 0.0)
            local = np.clip(local, -room, room)
            xy = self.box_origin[:2] + self.box_R[:2, :2] @ local
            support = self._support(xy, half, self.box_origin[2], (IN_BOX,), name)
            status = IN_BOX
        else:
            xy = self._clear_of_box(xy, self.footprint_half(spec, yaw - self.box_yaw))
            support = self._support(xy, half, self.table_z, (IN_BIN, ON_TABLE), name)
            status = IN_BIN if self.in_bin(xy) else ON_TABLE
        z_land = support + spec.size[2] / 2
        z0 = float(pose[2])
        obj.pose = np.asarray(pose, dtype=float).copy()
        obj.fall_start = t
        obj.fall_z0 = max(z0, z_land)
        obj.fall_duration = math.sqrt(2 * max(z0 - z_land, 0.0) / GRAVITY)
        obj.fall_target = np.concatenate([[xy[0], xy[1], z_land], yaw_quat(yaw)])
        obj.fall_status = status
        self.set_status(name, FALLING)

    #: m left between an object that falls beside the box and the box walls' collision slabs:
    #: it bounces off the wall's top edge, and the open fingers (up to ~6 cm from the centre of
    #: an object >= 6 cm wide) still fit beside it
    BOX_LANDING_CLEARANCE = 0.04

    def _clear_of_box(self, xy, half_box):
        """``xy`` moved out of the box walls (as they collide: slabs ``wall_collision_thickness``
        thick) for an object falling beside the box with half extents ``half_box`` in the box
        frame: it slides off the wall it would straddle, to the outside, along the axis it is
        farther out on -- no object rests inside a wall."""
        box = self.cfg.box
        t = max(box.wall_thickness, box.wall_collision_thickness)
        local = self.box_R[:2, :2].T @ (np.asarray(xy, float) - self.box_origin[:2])
        reach = self.box_inner / 2 + t + half_box
        if not np.all(np.abs(local) < reach):
            return xy
        axis = int(np.argmax(np.abs(local) - self.box_inner / 2))
        local = local.copy()
        local[axis] = math.copysign(reach[axis] + self.BOX_LANDING_CLEARANCE, local[axis] or 1.0)
        return self.box_origin[:2] + self.box_R[:2, :2] @ local

    def _support(self, xy, half, base_z, statuses, exclude):
        top = base_z
        for other, o in self.objects.items():
            if other == exclude or o.status not in statuses:
                continue
            oh = self.footprint_half(o.spec, quat_yaw(o.pose[3:]))
            if np.all(np.abs(o.pose[:2] - xy) < oh + half):
                top = max(top, o.pose[2] + o.spec.size[2] / 2)
        return top

    def update_falling(self, t):
        """Advance falling objects to sim time ``t``; returns True if any landed."""
        landed = False
        for name, obj in self.objects.items():
            if obj.status != FALLING:
                continue
            tau = t - obj.fall_start
            if tau >= obj.fall_duration:
                self.set_status(name, obj.fall_status, obj.fall_target)
                landed = True
            else:
                frac = tau / obj.fall_duration if obj.fall_duration > 0 else 1.0
                pose = obj.fall_target.copy()
                pose[:2] = obj.pose[:2] + frac * (obj.fall_target[:2] - obj.pose[:2])
                pose[2] = obj.fall_z0 - 0.5 * GRAVITY * tau * tau
                obj.pose = pose
        return landed

    def any_falling(self):
        return self._n_falling > 0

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
