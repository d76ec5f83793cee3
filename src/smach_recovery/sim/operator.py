"""The mock world's scripted operator: the person who demonstrates an adaptive skill.

When the robot asks for a demonstration (:class:`~smach_recovery.task.adaptation.TeachRequest`)
the operator looks at the scene -- as a person would: here the simulator's world, which is what
the person sees -- takes the arm and guides it along a human-like path
(:class:`~smach_recovery.skills.teacher.ScriptedTeacher`'s minimum-jerk timing, tremor and
wobble), while the robot records its own endpoint poses (kinesthetic teaching: the recording is
what the arm did, deflections included, not the operator's plan).

What the operator knows how to show (paper, Exp. 4):

* **move-to-box with a flap left standing on the box wall** (the robot reports WC, or whatever
  its classifier made of it): up until the held object clears the highest raised flap by
  ``clearance``, across, down to the box goal.
* **the pick descent blocked** (TC or HC: a neighbour placed so close that a finger lands on
  it): back up, turn the wrist by pi/2 about the approach axis and descend to the grasp again.
* **the place slot taken** (an object standing where the held one is to go): up until the held
  object clears it, across the box to the nearest clear slot of the other row, down to the
  placing height there -- the adaptive node keeps that displacement, relative to whichever slot it is given.

The operator chooses by the scene, as a person would, not by the robot's label.  Anything else
raises :class:`~smach_recovery.task.adaptation.TeachingCancelled` (the operator
does not know what to show: the task stays paused).  Deterministic from its generator.

The operator also answers the robot's questions for a (behaviour, anomaly) pair without a
re-enactment policy (the critic's ``ask``): :func:`choose_reenactment` -- by the scene again.
"""

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import quat_from_axis_angle, quat_multiply, quat_to_matrix
from ..skills.teacher import ScriptedTeacher
from ..task.adaptation import Demonstration, TeachingCancelled
from .coworker import footprints_overlap

__all__ = ["ScriptedOperator", "plan_demonstration", "choose_reenactment", "HandGeometry", "PICK", "MOVE_TO_PICK"]

#: the kitting behaviours a person names (NodeSpec.behavior)
MOVE_TO_PICK, PICK = 1, 2


def choose_reenactment(question, scene):
    """What a person answers when the robot asks which behaviour to re-enact (the critic's
    ``ask``; ``question`` as :class:`~smach_recovery.task.recovery_state.AnomalyHandling` asks
    it): the object the robot works on is not in the hand any more after the pick (a slip or a
    removal; ``scene["held_object"]`` is None) -> pick it again; a collision while picking ->
    back to move-to-pick (the paper's users' choice for TC at pick); else the behaviour where it
    happened, from where the arm is.  Returns ``{"target_behavior": b}``."""
    behaviour = int(question["behavior"])
    label = question.get("label")
    if behaviour > PICK and scene.get("held_object") is None and question.get("object") is not None:
        return {"target_behavior": PICK}
    if behaviour == PICK and label in ("TC", "WC"):
        return {"target_behavior": MOVE_TO_PICK}
    return {"target_behavior": behaviour}


def plan_demonstration(request, scene, teacher, clearance=0.05, hand=None):
    """The operator's hand path ``((times, poses), gripper width or None)`` for ``request`` in
    ``scene`` (a :meth:`~smach_recovery.sim.api.SimulatorAPI.scene_view` dict): chosen by what
    the person sees, not by the robot's label -- a standing flap at move-to-box, the pick descent
    blocked (turned fingers free: the turn; blocked too: the sideways slide).  The width is the
    opening the person sets the fingers to first (None: as they are).  Raises TeachingCancelled
    when the operator sees nothing to show."""
    start = np.asarray(request.start_pose, float)
    goal = np.asarray(request.parent_goal, float)
    if request.goal_rule == "box" and scene.get("flaps"):
        # up until the held object clears the highest flap, across, down to the goal
        top = float(scene["box_wall_top"]) + max(scene["flaps"].values())
        z = max(top + clearance + float(scene.get("held_hang") or 0.0), float(goal[2]), float(start[2]))
        up, above = start.copy(), goal.copy()
        up[2] = above[2] = z
        return _segments(teacher, [("pick_to_pre_pick", start, up), ("move_to_pre_pick", up, above),
                                   ("pre_pick_to_pick", above, goal)]), None
    if request.goal_rule == "pick" and request.label in ("TC", "HC", "WC", "unknown"):
        turned = goal.copy()
        approach = quat_to_matrix(goal[3:])[:, 2]
        turned[3:] = quat_multiply(quat_from_axis_angle(approach, math.pi / 2), goal[3:])
        hand = hand or HandGeometry()
        if _fingers_blocked(turned, scene, hand):
            slide = _slide_plan(goal, scene, hand)
            if slide is not None:
                # the turned fingers would land on something too (paper Exp. 6 AOA): come in
                # sideways at the grasp height, the fingers held just open enough (the cuff's
                # grip buttons), from the side where nothing stands, and slide onto the object
                width, side_pose = slide
                up = start.copy()
                up[2] = max(start[2], goal[2]) + 0.06
                over = side_pose.copy()
                over[2] = up[2]
                return _segments(teacher, [("pick_to_pre_pick", start, up), ("move_to_pre_pick", up, over),
                                           ("pre_pick_to_pick", over, side_pose),
                                           ("pre_pick_to_pick", side_pose, goal)]), width
        # back off the neighbour, turn the wrist by pi/2 about the approach axis, descend again
        goal = turned
        up = start.copy()
        up[2] = max(start[2], goal[2]) + 0.06
        above = goal.copy()
        above[2] = up[2]
        return _segments(teacher, [("pick_to_pre_pick", start, up), ("move_to_pre_pick", up, above),
                                   ("pre_pick_to_pick", above, goal)]), None
    if request.goal_rule == "place" and scene.get("box_objects"):
        target = _clear_slot(goal[:2], scene)
        if target is not None:
            # up until the held object clears what stands in the slot, across to the nearest
            # clear slot, down to the placing height there
            tops = [o["top"] for o in scene["box_objects"]]
            hang = float(scene.get("held_hang") or 0.0)
            z = max(float(start[2]), float(goal[2]), max(tops) + hang + clearance)
            up, above, down = start.copy(), goal.copy(), goal.copy()
            up[2] = z
            above[:2] = down[:2] = target
            above[2] = z
            return _segments(teacher, [("pick_to_pre_pick", start, up), ("move_to_pre_pick", up, above),
                                       ("pre_pick_to_pick", above, down)]), None
    raise TeachingCancelled(f"the scripted operator sees nothing to demonstrate for {request.label} at "
                            f"'{request.node}' (goal rule {request.goal_rule}, scene {scene})")


@dataclass(frozen=True)
class HandGeometry:
    """What the person knows of Baxter's gripper (m; the mock world's ``gripper`` section): the
    fully open width, the fingers' thickness along the closing axis and width along the pad,
    how far the pads' centre sits above the fingertips and below the palm, the palm's half
    extents (tool x, y)."""

    max_width: float = 0.10
    finger_thickness: float = 0.014
    pad_width: float = 0.020
    tip_below_centre: float = 0.0255      # pad_length / 2 + tip_extension
    palm_above_centre: float = 0.0775     # pad_length / 2 + palm_offset
    palm_half: tuple = (0.035, 0.07)

    @classmethod
    def from_config(cls, g):
        # the finger behind the pad stands 2 mm further out than the pad (mj_scene)
        return cls(float(g.max_width), float(g.finger_thickness) + 0.002, float(g.pad_width),
                   float(g.pad_length) / 2 + float(g.tip_extension), float(g.pad_length) / 2 + float(g.palm_offset),
                   tuple(float(v) for v in g.palm_half_size))


def _frame(pose):
    """Yaw of ``pose``'s tool x axis on the table, and its tool x and y axes there (unit 2-vectors;
    a rectangle along them is the same whichever sign the y axis has)."""
    R = quat_to_matrix(np.asarray(pose[3:], float))
    yaw = math.atan2(R[1, 0], R[0, 0])
    x = np.array([math.cos(yaw), math.sin(yaw)])
    return yaw, x, np.array([-x[1], x[0]])


def _target(goal, scene, radius=0.05):
    """The table object the grasp ``goal`` is on (nearest centre within ``radius``), or None."""
    best, dist = None, radius
    for o in scene.get("table_objects") or []:
        d = float(np.linalg.norm(np.asarray(o["xy"], float) - np.asarray(goal[:2], float)))
        if d < dist:
            best, dist = o, d
    return best


def _half_along(o, u):
    """Half extent of table object ``o`` along the table direction ``u``."""
    if o.get("shape") == "bottle":
        return float(max(o["half"]))
    c, s = math.cos(o["yaw"]), math.sin(o["yaw"])
    return float(o["half"][0] * abs(u[0] * c + u[1] * s) + o["half"][1] * abs(-u[0] * s + u[1] * c))


def _hits(rect, scene, above_z, skip, margin):
    """Does the tool rectangle ``(centre, yaw, half)``, grown by ``margin``, overlap a table
    object (but ``skip``) standing higher than ``above_z``?"""
    c, yaw, half = rect
    grown = np.asarray(half, float) + margin
    for o in scene.get("table_objects") or []:
        if (skip is not None and o["name"] == skip["name"]) or o["top"] <= above_z:
            continue
        if o.get("shape") == "bottle":          # a circle: its distance from the rectangle
            d = np.asarray(o["xy"], float) - np.asarray(c, float)
            local = np.array([d[0] * math.cos(yaw) + d[1] * math.sin(yaw), -d[0] * math.sin(yaw) + d[1] * math.cos(yaw)])
            if float(np.linalg.norm(np.maximum(np.abs(local) - grown, 0.0))) < max(o["half"]):
                return True
        elif footprints_overlap((c, yaw, grown), (o["xy"], o["yaw"], o["half"])):
            return True
    return False


def _fingers_blocked(grasp, scene, hand, margin=0.002):
    """Would the fingers, fully open, land on an object standing beside the target when
    descending to ``grasp``?"""
    yaw, _, y = _frame(grasp)
    target = _target(grasp, scene)
    tip = float(grasp[2]) - hand.tip_below_centre + 0.005
    for k in (1.0, -1.0):
        c = np.asarray(grasp[:2], float) + k * y * (hand.max_width / 2 + hand.finger_thickness / 2)
        if _hits((c, yaw, (hand.pad_width / 2, hand.finger_thickness / 2)), scene, tip, target, margin):
            return True
    return False


def _slide_plan(grasp, scene, hand, gap=0.004, margin=0.003):
    """A sideways approach to ``grasp`` (its tool orientation kept): the fingers opened to the
    target's width plus ``gap`` each side, lowered beside the target along the tool x axis and
    slid in at the grasp height.  ``(width, pose beside the target)`` for the side where the
    narrowed fingers and the palm pass clear of everything, or None."""
    target = _target(grasp, scene)
    if target is None:
        return None
    yaw, x, y = _frame(grasp)
    width = 2 * (_half_along(target, y) + gap)
    if width > hand.max_width - 0.004:
        return None
    tip = float(grasp[2]) - hand.tip_below_centre + 0.005
    palm = float(grasp[2]) + hand.palm_above_centre - 0.005
    reach = _half_along(target, x) + hand.pad_width / 2 + 0.015
    at = np.asarray(grasp[:2], float)
    choices = []
    for side in (1.0, -1.0):
        # the fingers' sweep from beside the target to the grasp, and the palm's
        centre = at + side * x * reach / 2
        fingers = [(centre + k * y * (width / 2 + hand.finger_thickness / 2), yaw,
                    (reach / 2 + hand.pad_width / 2, hand.finger_thickness / 2)) for k in (1.0, -1.0)]
        palm_rect = (centre, yaw, (reach / 2 + hand.palm_half[0], hand.palm_half[1]))
        if any(_hits(f, scene, tip, target, margin) for f in fingers) or _hits(palm_rect, scene, palm, None, margin):
            continue
        start = at + side * x * reach
        nearest = min((float(np.linalg.norm(np.asarray(o["xy"], float) - start))
                       for o in scene.get("table_objects") or [] if o["name"] != target["name"]), default=1.0)
        choices.append((-nearest, side))
    if not choices:
        return None
    side = min(choices)[1]
    pose = np.asarray(grasp, float).copy()
    pose[:2] = at + side * x * reach
    return width, pose


def _clear_slot(xy, scene, gap=0.02):
    """Where a person puts the held object when its box slot is taken: a slot of the other row
    (across the box: the slots along the row are the ones the robot fills next), else any, the
    nearest to ``xy`` where the held object stands clear (``gap``) of every object in the box;
    None when there is none."""
    half = float(scene.get("held_half") or 0.05)
    yaw = float(scene.get("box_yaw") or 0.0)
    c, s = np.cos(yaw), np.sin(yaw)
    best, rank = None, None
    for slot in scene.get("box_slots") or []:
        slot = np.asarray(slot, float)
        d = slot - np.asarray(xy, float)
        if float(np.linalg.norm(d)) < 0.01:
            continue
        if not all(np.linalg.norm(slot - np.asarray(o["xy"], float)) > half + o["half"] + gap
                   for o in scene["box_objects"]):
            continue
        along, across = c * d[0] + s * d[1], -s * d[0] + c * d[1]          # box frame
        key = (abs(across) <= abs(along), float(np.linalg.norm(d)))       # the other row first
        if rank is None or key < rank:
            best, rank = slot, key
    return best


def _segments(teacher, parts):
    """One continuous demonstration of consecutive human-like moves (the teacher's skills)."""
    dt = 1.0 / teacher.rate
    times, poses, t0 = [], [], 0.0
    for skill, a, b in parts:
        t, p = teacher.demonstrate(skill, a, b)
        times.append(t0 + t)
        poses.append(p)
        t0 += float(t[-1]) + dt
    return np.concatenate(times), np.vstack(poses)


class ScriptedOperator:
    """Demonstrations for persistent anomalies in the batch world (see the module docs): plans
    with :func:`plan_demonstration` from the simulator's scene and guides the arm.

    Parameters
    ----------
    sim : Simulator
        The world the operator sees (box, raised flaps, the held object).
    robot : SimRobot
        The arm the operator guides; its recorded endpoint poses are the demonstration.
    rng : numpy Generator or int seed
    clearance : float
        m the operator keeps above an obstacle.
    """

    def __init__(self, sim, robot, rng=0, clearance=0.05):
        self.sim = sim
        self.robot = robot
        self.hand = HandGeometry.from_config(sim.cfg.gripper)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.teacher = ScriptedTeacher(self.rng)
        self.clearance = float(clearance)
        self.shown = []                      # (key, seconds) of every demonstration given
        self.answered = []                   # (node, label, target behaviour) of every question answered

    def answer(self, question, think=0.0):
        """The operator's answer to the robot's ``ask`` (:func:`choose_reenactment`), after
        ``think`` s of walking up and looking (the arm holds meanwhile; default 0: the batch
        benchmark does not model a person's pace -- a 2 s hold before the first re-enactment
        shifted a teaching trial's timing enough to end it in a run of false alarms at place,
        see docs/recovery.md)."""
        self.robot.wait(float(think))
        choice = choose_reenactment(question, self.sim.scene_view())
        self.answered.append((question["node"], question["label"], choice["target_behavior"]))
        return choice

    def __call__(self, request):
        (times, poses), width = plan_demonstration(request, self.sim.scene_view(), self.teacher, self.clearance,
                                                   hand=self.hand)
        if width is not None:
            self.robot.set_gripper(float(width), timeout=3.0)     # the cuff's grip buttons
        demo = self._guide(times, poses)
        self.shown.append((request.key, round(float(demo.times[-1] - demo.times[0]), 3)))
        return demo

    # ------------------------------------------------------------------ guiding the arm
    def _guide(self, times, poses):
        """The arm follows the operator's hand; returns what its endpoint state recorded."""
        robot = self.robot
        stamps, recorded = [], []
        previous = robot.on_batch

        def record(batch, tag):
            stamps.append(np.asarray(batch.endpoint_t, float))
            recorded.append(np.asarray(batch.endpoint_pose, float))
            if previous is not None:
                previous(batch, tag)

        robot.on_batch = record
        try:
            robot.execute_trajectory(times[1:] - times[0], poses[1:], timeout=float(times[-1] - times[0]) + 5.0)
            robot.wait(0.3)                                   # the person lets go
        finally:
            robot.on_batch = previous
        t = np.concatenate(stamps) if stamps else np.zeros(0)
        p = np.vstack(recorded) if recorded else np.zeros((0, 7))
        return Demonstration(t, p, source="scripted operator", metadata={"operator_seconds": float(times[-1])},
                             gripper_width=float(robot.gripper_state().width))
