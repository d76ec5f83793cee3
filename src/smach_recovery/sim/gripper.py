"""Baxter's electric parallel gripper: finger motion, grasp detection, held object.

Tool frame (attached to the end effector, see :class:`GripperConfig`): origin
at the centre between the finger pads, x along the pad width, y the closing
axis (finger ``0`` on +y, finger ``1`` on -y), z the approach direction.

* The fingers move at ``speed`` towards the commanded width.  Closing stops
  when the pads touch an object lying between them (its extent along tool y);
  the object is then centred between the pads and held at that relative pose;
  the squeeze force rises to ``grip_force`` (first order, ``force_time_constant``)
  while the pads compress (``pad_stiffness``).
* Opening relaxes the squeeze (force = pad stiffness x remaining compression)
  and releases the object once the pads are ``release_clearance`` clear.
* A held object slips along the pads when the tangential load it needs from
  the fingers exceeds static friction ``2 mu F`` (two pads); it then slides with
  kinetic friction (0.8 mu) and is released once it leaves the pads.
"""

import math
from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np

from .arm import quat_matrix

__all__ = ["GripperState", "HeldObject", "Gripper", "tool_extents"]

GRAVITY_VEC = np.array([0.0, 0.0, -9.81])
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


class Gripper:
    """Finger width/force state machine plus the held object.

    Parameters
    ----------
    cfg : GripperConfig
    dt : float
        Physics step (s).
    """

    def __init__(self, cfg, dt):
        self.cfg = cfg
        self.dt = float(dt)
        self.width = float(cfg.max_width)
        self.target = float(cfg.max_width)
        self.force = 0.0
        self.moving = False
        self.held: Optional[HeldObject] = None
        self._grasps = 0
        self.slip_gain = 1.0                 # friction multiplier (anomaly injection hook)

    def state(self):
        return GripperState(self.width, self.moving, self.held is not None,
                            self.held.name if self.held else None, self.force)

    def command(self, width):
        self.target = float(width)
        self.moving = abs(self.target - self.width) > 1e-6 or (
            self.held is not None and self.target < self.width)

    # ------------------------------------------------------------------ grasp detection
    def find_between(self, p, R, objects):
        """The object the closing pads touch at the current width, or None.

        ``objects`` is an iterable of (name, spec, pose) of resting objects.
        Returns (name, spec, centre in tool frame, R_rel, extents) of the widest one.
        """
        c = self.cfg
        best = None
        half_pad_z = c.pad_length / 2
        for name, spec, pose in objects:
            d = pose[:3] - p
            if d @ d > 0.09:                  # farther than 0.3 m: cannot be between the pads
                continue
            centre = R.T @ d
            R_obj = quat_matrix(pose[3:])
            R_rel = R.T @ R_obj
            ext = tool_extents(spec, R_rel)
            if abs(centre[1]) >= self.width / 2 or 2 * ext[1] < self.width:
                continue
            if abs(centre[0]) >= ext[0] + c.pad_width / 2:
                continue
            overlap = min(half_pad_z + c.tip_extension, centre[2] + ext[2]) - max(-half_pad_z, centre[2] - ext[2])
            if overlap < c.min_pad_overlap:
                continue
            if best is None or ext[1] > best[4][1]:
                best = (name, spec, centre, R_rel, ext)
        return best

    def grasp(self, name, spec, centre, R_rel, ext):
        centre = centre.copy()
        centre[1] = 0.0                       # the pads centre the object
        self._grasps += 1
        self.held = HeldObject(name, spec, centre, R_rel, ext, 2 * float(ext[1]), self._grasps)
        self.width = self.held.grip_width

    # ------------------------------------------------------------------ fingers
    def step_fingers(self, p, R, resting_objects):
        """Move the fingers one step; ``resting_objects()`` lists (name, spec, pose) candidates.

        Returns ``'grasp'`` when a new object was gripped, ``'release'`` when the held
        object was let go, else None.
        """
        c, dt = self.cfg, self.dt
        held = self.held
        if held is not None:
            if self.target < held.grip_width + c.release_clearance:      # keep squeezing
                self.force += (c.grip_force - self.force) * dt / c.force_time_constant
                self.width = held.grip_width - self.force / c.pad_stiffness
                if self.moving and self.force > 0.9 * c.grip_force:
                    self.moving = False
                return None
            self.width = min(self.target, self.width + c.speed * dt)
            self.moving = self.width < self.target
            self.force = max(0.0, c.pad_stiffness * (held.grip_width - self.width))
            if self.width >= held.grip_width + c.release_clearance:
                self.force = 0.0
                return "release"
            return None
        self.force = 0.0
        if not self.moving:
            return None
        if self.target > self.width:
            self.width = min(self.target, self.width + c.speed * dt)
        else:
            self.width = max(self.target, self.width - c.speed * dt)
            found = self.find_between(p, R, resting_objects())
            if found is not None:
                self.grasp(*found)
                self.moving = True
                return "grasp"
        if self.width == self.target:
            self.moving = False
        return None

    def drop_held(self):
        """Forget the held object (it was released, slipped out or removed)."""
        self.held = None
        self.force = 0.0
        if self.target < self.width:
            self.moving = True                # keep closing on nothing

    # ------------------------------------------------------------------ held object dynamics
    def held_force(self, R, a_ee, ext_force, support):
        """Force (3,, base) the held object exerts on the tool; updates slipping.

        Parameters
        ----------
        R : (3, 3) tool rotation.
        a_ee : (3,) end-effector acceleration.
        ext_force : (3,) external force acting on the object (base frame).
        support : (3,) force the environment exerts on the object through contact.

        Returns
        -------
        force : (3,) array, and ``'slipped_out'`` or None.
        """
        held = self.held
        m = held.spec.mass
        # force the pads must supply to keep the object rigid with the tool
        need = m * (a_ee - GRAVITY_VEC) - ext_force - support
        need_t = R.T @ need
        tang = np.array([need_t[0], 0.0, need_t[2]])       # pad-plane part (tool x, z)
        cap = 2.0 * held.spec.friction * self.slip_gain * self.force
        nt = math.sqrt(float(tang @ tang))
        if held.slip_v is None:
            if nt <= cap:
                return -need, None
            held.slip_v = np.zeros(3)
            slide_dir = -tang / nt           # onset: the object starts moving against the load
        else:
            ns = math.sqrt(float(held.slip_v @ held.slip_v))
            slide_dir = held.slip_v / ns if ns > 1e-9 else -tang / max(nt, 1e-12)
        # kinetic friction on the object opposes its sliding relative to the pads
        friction = -KINETIC_RATIO * cap * slide_dir
        rel_a = (friction - tang) / m
        new_v = held.slip_v + rel_a * self.dt
        if float(new_v @ held.slip_v) < 0.0 and nt <= cap:   # came to rest and static friction holds
            held.slip_v = None
            return -need, None
        held.slip_v = new_v
        held.p_rel = held.p_rel + new_v * self.dt
        held.moves += 1
        supplied = R @ np.array([friction[0], need_t[1], friction[2]])
        c = self.cfg
        top = min(c.pad_length / 2 + c.tip_extension, held.p_rel[2] + held.extents[2])
        bottom = max(-c.pad_length / 2, held.p_rel[2] - held.extents[2])
        out_x = abs(held.p_rel[0]) >= held.extents[0] + c.pad_width / 2
        if top - bottom < 0.5 * c.min_pad_overlap or out_x:
            return -supplied, "slipped_out"
        return -supplied, None
