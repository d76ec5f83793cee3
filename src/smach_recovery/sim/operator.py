"""The mock world's scripted operator: the person who demonstrates an adaptive skill.

When the robot asks for a demonstration (:class:`~smach_recovery.task.adaptation.TeachRequest`)
the operator looks at the scene -- as a person would: here the simulator's world, which is what
the person sees -- takes the arm and guides it along a human-like path
(:class:`~smach_recovery.skills.teacher.ScriptedTeacher`'s minimum-jerk timing, tremor and
wobble), while the robot records its own endpoint poses (kinesthetic teaching: the recording is
what the arm did, deflections included, not the operator's plan).

What the operator knows how to show (paper, Exp. 4):

* **WC during move-to-box** (a flap left standing on the box wall): carry the object to the
  box goal over the flap -- the arc clears the highest raised flap by ``clearance`` with
  the held object hanging below the tool.
* **TC during the pick descent** (a neighbour placed so close that a finger lands on it):
  back up, turn the wrist by pi/2 about the approach axis and descend to the grasp again.

Anything else raises :class:`~smach_recovery.task.adaptation.TeachingCancelled` (the operator
does not know what to show: the task stays paused).  Deterministic from its generator.
"""

import math

import numpy as np

from ..geometry import quat_from_axis_angle, quat_multiply, quat_to_matrix
from ..skills.teacher import ScriptedTeacher
from ..task.adaptation import Demonstration, TeachingCancelled

__all__ = ["ScriptedOperator"]


class ScriptedOperator:
    """Demonstrations for persistent anomalies in the mock world (see the module docs).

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

    def __call__(self, request):
        if request.label == "WC" and request.goal_rule == "box":
            times, poses = self._over_the_flap(request)
        elif request.label == "TC" and request.goal_rule == "pick":
            times, poses = self._turned_wrist(request)
        else:
            raise TeachingCancelled(f"the scripted operator has no demonstration for {request.label} at "
                                    f"'{request.node}' (goal rule {request.goal_rule})")
        demo = self._guide(times, poses)
        self.shown.append((request.key, round(float(demo.times[-1] - demo.times[0]), 3)))
        return demo

    # ------------------------------------------------------------------ what to show
    def _hang(self):
        """m the held object reaches below the tool origin (0 without one)."""
        held = self.sim.gripper.held
        if held is None:
            return 0.0
        tool_z = float(self.sim.endpoint_pose()[2])
        obj = self.sim.object_poses()[held.name]
        return max(0.0, tool_z - (float(obj[2]) - float(held.spec.size[2]) / 2))

    def _over_the_flap(self, request):
        """Up until the held object clears the highest raised flap, across, down to the goal."""
        w = self.sim.world
        top = float(w.box_origin[2] + w.box_wall_height) + max(w.flaps.values(), default=0.0)
        start = np.asarray(request.start_pose, float)
        goal = np.asarray(request.parent_goal, float)
        z = max(top + self.clearance + self._hang(), float(goal[2]), float(start[2]))
        up, above = start.copy(), goal.copy()
        up[2] = above[2] = z
        up[3:] = start[3:]
        return self._segments([("pick_to_pre_pick", start, up), ("move_to_pre_pick", up, above),
                               ("pre_pick_to_pick", above, goal)])

    def _segments(self, parts):
        """One continuous demonstration of consecutive human-like moves (the teacher's skills)."""
        dt = 1.0 / self.teacher.rate
        times, poses, t0 = [], [], 0.0
        for skill, a, b in parts:
            t, p = self.teacher.demonstrate(skill, a, b)
            times.append(t0 + t)
            poses.append(p)
            t0 += float(t[-1]) + dt
        return np.concatenate(times), np.vstack(poses)

    def _turned_wrist(self, request):
        start = np.asarray(request.start_pose, float)
        goal = np.asarray(request.parent_goal, float).copy()
        approach = quat_to_matrix(goal[3:])[:, 2]             # tool z: the approach axis
        goal[3:] = quat_multiply(quat_from_axis_angle(approach, math.pi / 2), goal[3:])
        up = start.copy()
        up[2] = max(start[2], goal[2]) + 0.06                  # back off the neighbour first
        above = goal.copy()
        above[2] = up[2]
        return self._segments([("pick_to_pre_pick", start, up), ("move_to_pre_pick", up, above),
                               ("pre_pick_to_pick", above, goal)])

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
