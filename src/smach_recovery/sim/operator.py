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

import numpy as np

from ..geometry import quat_from_axis_angle, quat_multiply, quat_to_matrix
from ..skills.teacher import ScriptedTeacher
from ..task.adaptation import Demonstration, TeachingCancelled

__all__ = ["ScriptedOperator", "plan_demonstration", "choose_reenactment", "PICK", "MOVE_TO_PICK"]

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


def plan_demonstration(request, scene, teacher, clearance=0.05):
    """The operator's hand path ``(times, poses)`` for ``request`` in ``scene`` (a
    :meth:`~smach_recovery.sim.api.SimulatorAPI.scene_view` dict): chosen by what the person
    sees, not by the robot's label -- a standing flap at move-to-box, the pick descent blocked.
    Raises TeachingCancelled when the operator sees nothing to show."""
    start = np.asarray(request.start_pose, float)
    goal = np.asarray(request.parent_goal, float)
    if request.goal_rule == "box" and scene.get("flaps"):
        # up until the held object clears the highest flap, across, down to the goal
        top = float(scene["box_wall_top"]) + max(scene["flaps"].values())
        z = max(top + clearance + float(scene.get("held_hang") or 0.0), float(goal[2]), float(start[2]))
        up, above = start.copy(), goal.copy()
        up[2] = above[2] = z
        return _segments(teacher, [("pick_to_pre_pick", start, up), ("move_to_pre_pick", up, above),
                                   ("pre_pick_to_pick", above, goal)])
    if request.goal_rule == "pick" and request.label in ("TC", "HC"):
        # back off the neighbour, turn the wrist by pi/2 about the approach axis, descend again
        goal = goal.copy()
        approach = quat_to_matrix(goal[3:])[:, 2]
        goal[3:] = quat_multiply(quat_from_axis_angle(approach, math.pi / 2), goal[3:])
        up = start.copy()
        up[2] = max(start[2], goal[2]) + 0.06
        above = goal.copy()
        above[2] = up[2]
        return _segments(teacher, [("pick_to_pre_pick", start, up), ("move_to_pre_pick", up, above),
                                   ("pre_pick_to_pick", above, goal)])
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
                                       ("pre_pick_to_pick", above, down)])
    raise TeachingCancelled(f"the scripted operator sees nothing to demonstrate for {request.label} at "
                            f"'{request.node}' (goal rule {request.goal_rule}, scene {scene})")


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
        times, poses = plan_demonstration(request, self.sim.scene_view(), self.teacher, self.clearance)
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
        return Demonstration(t, p, source="scripted operator", metadata={"operator_seconds": float(times[-1])})
