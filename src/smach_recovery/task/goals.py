"""Goal setting (the paper's Visualization module), behind one interface.

Rules (paper, "Goal Setting"):

* ``pre_pick`` — the next object in queue order, right to left (smallest y
  first) -- or, re-enacted, the object the robot was working on while it is still in the bin
  (a re-enactment re-attempts the same object at its new pose; an object put down by the
  co-worker meanwhile waits its turn) --, hovering ``hover_height`` above its grasp point (never below
  ``transit_z``, so what the gripper carries clears the tallest object in the bin);
* ``pick`` — the grasp pose of the tracked object (looked up again: it may have moved);
* ``post_pick`` — back to the hover pose above where the object was grasped;
* ``box`` — above the centroid of the box's flat plane, clearing the walls and
  the objects already packed;
* ``place`` — the box slot chosen by how many objects are already packed.

``box`` and ``place`` face the box's yaw, turned by ``ctx.grasp_turn``: an object grasped the
adapted way (a wrist turned by pi/2 at an adaptive pick) is carried and put down as grasped --
the wrist is not turned back on the way, and the object lands in the box as it would have.

Poses come from a :class:`~smach_recovery.task.interfaces.FrameSource`: tf2 frames from the
AprilTag goal node (the camera) or the mock world's ground truth.

**A re-enactment looks again**: while a node is re-enacted (``require_fresh``, set by the node),
a pose the camera keeps only because the arm hides the object is not used -- the arm hovering or
grasping where an object was taken away would otherwise be sent to it again.

**When a frame is not there** (out of view, hidden, older than the frame source's maximum age)
the provider does not guess: with a ``rescan`` callable (the runtime's: move the arm to the look
pose, out of the camera's way, and wait for fresh frames) it re-scans once and looks again for up
to ``rescan_wait`` s (the camera may be behind on a loaded machine), then answers "no goal" (:class:`~.errors.GoalUnavailable`, with the frame source's reason and age).
The pick rule then chooses the next object in the bin, as after a no-object anomaly.
"""

import time
from abc import ABC, abstractmethod
from typing import Callable, Dict, Optional

import numpy as np

from ..geometry import DOWN_QUAT, pose_to_matrix, quat_from_axis_angle, quat_multiply, quat_to_matrix
from .errors import GoalError, GoalUnavailable

__all__ = ["GoalRule", "PrePickGoal", "PickGoal", "PostPickGoal", "BoxGoal", "PlaceGoal",
           "GoalProvider", "grasp_orientation", "default_rules"]


def _yaw_of(quat):
    m = quat_to_matrix(quat)
    return float(np.arctan2(m[1, 0], m[0, 0]))


def grasp_orientation(object_quat, size=None):
    """Gripper-down orientation whose fingers close across the object's narrower side.

    The fingers close along the tool y axis.  The yaw is wrapped into (-pi/2, pi/2]
    because the parallel gripper is symmetric.
    """
    yaw = _yaw_of(object_quat)
    if size is not None and size[0] < size[1]:
        yaw += np.pi / 2
    yaw = (yaw + np.pi / 2) % np.pi - np.pi / 2
    return quat_multiply(quat_from_axis_angle([0, 0, 1], yaw), DOWN_QUAT)


class GoalRule(ABC):
    name = "rule"

    @abstractmethod
    def goal(self, provider, ctx):
        """Return the (7,) goal pose; may update ``ctx`` (e.g. the tracked object)."""


class PrePickGoal(GoalRule):
    name = "pre_pick"

    def goal(self, provider, ctx):
        name = ctx.current_object
        if not (provider.require_fresh and name is not None and name in provider.objects_in_bin()):
            name = provider.next_object()
        ctx.current_object = name
        grasp = provider.grasp_pose(name)
        ctx.hover_grasp = grasp
        return provider.hover_above(grasp)


class PickGoal(GoalRule):
    """The tracked object's grasp pose, wherever it is now.  When it is gone (taken away: its
    frame is unknown) or out of reach (fallen outside the workspace), the next object in the bin
    is chosen instead -- a re-enacted pick after a no-object or a slip picks what is there."""

    name = "pick"

    def goal(self, provider, ctx):
        if ctx.current_object is None:
            raise GoalError("pick goal: no object is being tracked (pre_pick has not chosen one)")
        try:
            grasp = provider.grasp_pose(ctx.current_object)
            provider.cell.workspace.check(grasp, f"grasp pose of '{ctx.current_object}'")
        except GoalError:                  # gone (no goal even after a re-scan) or out of reach
            ctx.current_object = provider.next_object()
            grasp = provider.grasp_pose(ctx.current_object)
        ctx.grasp_pose = grasp
        ctx.grasp_turn = 0.0
        ctx.held_object_size = provider.cell.object_sizes.get(ctx.current_object)
        return grasp


class PostPickGoal(GoalRule):
    name = "post_pick"

    def goal(self, provider, ctx):
        if ctx.grasp_pose is None:
            raise GoalError("post_pick goal: no grasp pose recorded (pick has not run)")
        return provider.hover_above(ctx.grasp_pose)


class BoxGoal(GoalRule):
    name = "box"

    def goal(self, provider, ctx):
        box = provider.frame(provider.cell.box_frame)
        below = 0.0
        cell = provider.cell
        if ctx.held_object_size is not None:
            below = cell.grasp_height(ctx.held_object_size)    # tool above the held object's bottom
        # clear the walls and whatever is already standing in the box
        top = max([cell.box_wall_height] + [float(cell.object_sizes[n][2]) for n in ctx.packed_objects
                                            if n in cell.object_sizes])
        goal = np.empty(7)
        goal[:3] = box[:3]
        goal[2] = box[2] + top + cell.box_hover_clearance + below
        goal[3:] = quat_multiply(quat_from_axis_angle([0, 0, 1], _yaw_of(box[3:]) + ctx.grasp_turn), DOWN_QUAT)
        return goal


class PlaceGoal(GoalRule):
    name = "place"

    def goal(self, provider, ctx):
        cell = provider.cell
        slots = cell.box_slots
        index = ctx.objects_packed
        if index >= len(slots):
            raise GoalError(f"place goal: {index} objects already packed but the box has only {len(slots)} slots")
        box = provider.frame(cell.box_frame)
        slot = pose_to_matrix(box) @ np.r_[slots[index], 1.0]
        half = cell.grasp_height(ctx.held_object_size) if ctx.held_object_size is not None else 0.05
        goal = np.empty(7)
        goal[:3] = slot[:3]
        goal[2] = slot[2] + half + cell.place_clearance
        goal[3:] = quat_multiply(quat_from_axis_angle([0, 0, 1], _yaw_of(box[3:]) + ctx.grasp_turn), DOWN_QUAT)
        return goal


def default_rules():
    return {r.name: r for r in (PrePickGoal(), PickGoal(), PostPickGoal(), BoxGoal(), PlaceGoal())}


class GoalProvider:
    """Computes goal poses by rule name from a FrameSource and the cell geometry.

    ``wait_for_object`` seconds are spent polling for an object in the bin before
    the pre-pick rule gives up (the co-worker may not have placed one yet).
    """

    def __init__(self, frames, cell, rules=None, wait_for_object=60.0,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
                 poll_period=0.1, rescan: Optional[Callable[[str], None]] = None, rescan_after=2.0,
                 rescan_wait=5.0):
        self.frames = frames
        self.rescan = rescan
        self.rescan_after = float(rescan_after)
        self.rescan_wait = float(rescan_wait)
        self.rescans = []                    # (clock, why) of every re-scan
        self.require_fresh = False           # set by a re-enacted node: frames must be seen anew
        self.cell = cell
        self.rules: Dict[str, GoalRule] = dict(rules or default_rules())
        self.wait_for_object = float(wait_for_object)
        self._clock = clock
        self._sleep = sleep
        self._poll = poll_period

    def rule_names(self):
        return sorted(self.rules)

    def goal(self, rule_name, ctx, what="goal"):
        try:
            rule = self.rules[rule_name]
        except KeyError:
            raise GoalError(f"{what}: unknown goal rule '{rule_name}'; known rules: {self.rule_names()}") from None
        pose = np.asarray(rule.goal(self, ctx), dtype=float)
        self.cell.workspace.check(pose, f"{what} (rule '{rule_name}')")
        return pose

    def _rescan(self, why):
        if self.rescan is None:
            return False
        self.rescans.append((self._clock(), why))
        self.rescan(why)
        return True

    def _lookup(self, name):
        fresh = getattr(self.frames, "lookup_fresh", None) if self.require_fresh else None
        return np.asarray((fresh or self.frames.lookup)(name), dtype=float)

    def frame(self, name):
        """(7,) pose of frame ``name``; re-scans once if it is not served, then GoalUnavailable.
        With ``require_fresh`` (a re-enacted node) a frame source that can tell a pose seen now
        from one kept while the arm hides it (``lookup_fresh``) must have seen it now."""
        try:
            return self._lookup(name)
        except LookupError as exc:
            first = exc
        if self._rescan(f"frame '{name}': {first}"):
            # the camera may be behind (a loaded machine renders late): look again for up to
            # rescan_wait s before it is no goal
            deadline = self._clock() + self.rescan_wait
            while True:
                try:
                    return self._lookup(name)
                except LookupError as exc:
                    if self._clock() >= deadline:
                        raise GoalUnavailable(name, f"no goal: frame '{name}' is not available {self.rescan_wait:g} s "
                                                    f"after a re-scan: {exc}") from None
                self._sleep(self._poll)
        raise GoalUnavailable(name, f"no goal: frame '{name}' is not available: {first}")

    def object_in_box(self, name):
        """True if object ``name`` lies in the packaging box now (False if it is not in view):
        over the box floor with its bottom below the wall top -- a tall bottle standing in the box
        has its centroid above the walls."""
        try:
            pose = self.frames.lookup(self.cell.object_prefix + name)
            box = self.frames.lookup(self.cell.box_frame)
        except LookupError:
            return False
        bottom = np.asarray(pose[:3], dtype=float).copy()
        size = self.cell.object_sizes.get(name)
        if size is not None:
            bottom[2] -= float(size[2]) / 2
        return self.cell.in_box(bottom, box)

    def objects_in_bin(self):
        """Object names in the bin, in queue order: right to left (ascending y)."""
        found = []
        for frame in self.frames.frames(self.cell.object_prefix):
            try:
                pose = self.frames.lookup(frame)
            except LookupError:
                continue
            if self.cell.in_bin(pose[:3]):
                found.append((float(pose[1]), frame[len(self.cell.object_prefix):]))
        return [name for _, name in sorted(found)]

    def next_object(self):
        start = self._clock()
        deadline = start + self.wait_for_object
        scanned = False
        while True:
            queue = self.objects_in_bin()
            if queue:
                return queue[0]
            if not scanned and self.rescan is not None and self._clock() - start >= self.rescan_after:
                scanned = True                # nothing in view for a while: look again, out of the camera's way
                self._rescan(f"no object seen in the collection bin for {self._clock() - start:.1f} s")
                continue
            if self._clock() >= deadline:
                raise GoalError(f"pre_pick goal: no object appeared in the collection bin within "
                                f"{self.wait_for_object:.1f} s (bin x,y in {self.cell.bin_lower.tolist()}.."
                                f"{self.cell.bin_upper.tolist()})")
            self._sleep(self._poll)

    def hover_above(self, grasp):
        """The pre-/post-pick pose: ``hover_height`` above ``grasp``, at least at ``transit_z``."""
        hover = np.array(grasp, dtype=float)
        hover[2] = max(hover[2] + self.cell.hover_height, self.cell.transit_z)
        return hover

    def grasp_pose(self, name):
        pose = self.frame(self.cell.object_prefix + name)
        goal = np.empty(7)
        goal[:3] = pose[:3]
        size = self.cell.object_sizes.get(name)
        if size is not None:
            goal[2] += self.cell.grasp_height(size) - 0.5 * float(size[2])
        else:
            goal[2] += self.cell.grasp_offset_z
        goal[3:] = grasp_orientation(pose[3:], self.cell.object_sizes.get(name))
        return goal
