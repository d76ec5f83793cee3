"""SMACH states for task-graph nodes and the machine built from a TaskGraph.

A :class:`NominalNode` is a ``smach.State`` holding a DMP skill, a goal rule
and a successor rule, with the paper's members ``get_dmp_model()``,
``get_pose_goal()`` and ``determine_successor()`` and an integer ``node_id``.
It commands the robot only through a :class:`RobotInterface`, so the same
machine runs on ROS (mock or real Baxter) and in the batch simulator.
"""

import logging
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import smach

from ..errors import SmachRecoveryError
from .errors import GraphError
from .graph import TASK_DONE, TASK_FAILED, NodeSpec, TaskGraph
from .interfaces import SUCCEEDED
from .context import NodeRecord

__all__ = ["NodeRuntime", "NominalNode", "build_state_machine", "FAILED"]

FAILED = "failed"
_log = logging.getLogger("smach_recovery.task")


@dataclass
class NodeRuntime:
    """What every node needs at run time (all injected: no globals, no ROS)."""

    robot: object                        # RobotInterface
    goals: object                        # GoalProvider
    skills: object                       # SkillLibrary (load(name) -> CartesianSkill)
    gripper_open_width: float = 0.1
    gripper_close_width: float = 0.0
    verify_grasp: bool = True            # fail a closing node whose gripper closed on nothing
    max_linear_speed: float = 0.5        # m/s: a skill's duration is stretched to respect it
    dt: float = 0.01                     # trajectory sampling period sent to the arm (s)
    trajectory_timeout_margin: float = 10.0
    clock: Callable[[], float] = time.monotonic
    logger: logging.Logger = field(default_factory=lambda: _log)
    shutdown_requested: Callable[[], bool] = lambda: False


class NominalNode(smach.State):
    """A task-graph node as a SMACH state (outcomes = its successors + ``failed``)."""

    def __init__(self, spec: NodeSpec, runtime: NodeRuntime):
        outcomes = list(dict.fromkeys(spec.successors + [FAILED]))
        super().__init__(outcomes=outcomes, io_keys=["context"])
        self.spec = spec
        self.node_id = spec.node_id
        self.name = spec.name
        self.runtime = runtime
        self._skill = None

    # the paper's three members --------------------------------------------------
    def get_dmp_model(self):
        if self._skill is None:
            self._skill = self.runtime.skills.load(self.spec.skill)
        return self._skill

    def get_pose_goal(self, ctx):
        return self.runtime.goals.goal(self.spec.goal_rule, ctx,
                                       what=f"node {self.node_id} '{self.name}'")

    def determine_successor(self, ctx):
        if self.spec.successor_rule == "until_all_packed":
            return self.spec.successors[1] if ctx.objects_packed >= ctx.objects_total else self.spec.successors[0]
        return self.spec.successors[0]

    # execution ----------------------------------------------------------------
    def plan(self, start, goal):
        """DMP rollout from ``start`` to ``goal``: (times, poses), duration stretched to the speed limit."""
        skill = self.get_dmp_model()
        duration = float(skill.duration)
        times, poses = skill.generate(start, goal, duration=duration, dt=self.runtime.dt)
        speed = _peak_speed(times, poses)
        if speed > self.runtime.max_linear_speed:
            duration *= speed / self.runtime.max_linear_speed * 1.05
            times, poses = skill.generate(start, goal, duration=duration, dt=self.runtime.dt)
        return times, poses

    def _retreat(self, height):
        rt = self.runtime
        times, poses = _straight_up(rt.robot.current_pose(), height, min(0.25, rt.max_linear_speed))
        return rt.robot.execute_trajectory(times, poses, timeout=times[-1] + rt.trajectory_timeout_margin)

    def _gripper(self, action):
        rt = self.runtime
        width = rt.gripper_open_width if action == "open" else rt.gripper_close_width
        return rt.robot.set_gripper(width, timeout=5.0)

    def execute(self, userdata):
        ctx = userdata.context
        rt = self.runtime
        t0 = rt.clock()
        rt.robot.set_active_tag(self.node_id)
        goal = None
        try:
            outcome, message, goal = self._run(ctx)
        except (SmachRecoveryError, LookupError) as exc:
            outcome, message = FAILED, f"node {self.node_id} '{self.name}': {exc}"
        finally:
            rt.robot.set_active_tag(0)
        if outcome == FAILED:
            ctx.error = message
            rt.logger.error(message)
        else:
            rt.logger.info("node %d '%s' done in %.2f s -> %s", self.node_id, self.name, rt.clock() - t0, outcome)
        ctx.history.append(NodeRecord(self.node_id, self.name, outcome, t0, rt.clock(),
                                      None if goal is None else np.round(goal, 5).tolist(), message))
        return outcome

    def _run(self, ctx):
        rt = self.runtime
        if rt.shutdown_requested():
            return FAILED, "shutdown requested", None
        if self.spec.on_enter_gripper:
            self._gripper(self.spec.on_enter_gripper)
        goal = self.get_pose_goal(ctx)
        ctx.goals[self.node_id] = goal
        start = rt.robot.current_pose()
        times, poses = self.plan(start, goal)
        result = rt.robot.execute_trajectory(times, poses, timeout=times[-1] + rt.trajectory_timeout_margin)
        if result.status != SUCCEEDED:
            return FAILED, f"node {self.node_id} '{self.name}': trajectory {result.status}: {result.message}", goal
        if self.spec.on_exit_gripper == "close":
            grip = self._gripper("close")
            if not grip.gripping and rt.verify_grasp:
                return FAILED, (f"node {self.node_id} '{self.name}': gripper closed to {grip.width:.3f} m "
                                f"without gripping '{ctx.current_object}'"), goal
        elif self.spec.on_exit_gripper == "open":
            self._gripper("open")
            if self.spec.retreat > 0:
                result = self._retreat(self.spec.retreat)
                if result.status != SUCCEEDED:
                    return FAILED, (f"node {self.node_id} '{self.name}': retreat {result.status}: "
                                    f"{result.message}"), goal
            if self.spec.goal_rule == "place":
                ctx.objects_packed += 1
                ctx.packed_objects.append(ctx.current_object)
                ctx.current_object = None
                ctx.grasp_pose = None
                ctx.held_object_size = None
        return self.determine_successor(ctx), "", goal


def _straight_up(start, height, speed):
    """A minimum-jerk vertical withdrawal: (times, poses)."""
    duration = max(0.6, 1.875 * height / speed)        # min-jerk peak speed = 1.875 * mean speed
    n = int(np.ceil(duration / 0.01)) + 1
    t = np.linspace(0.0, duration, n)
    u = t / duration
    s = u ** 3 * (10 - 15 * u + 6 * u ** 2)
    poses = np.tile(np.asarray(start, dtype=float), (n, 1))
    poses[:, 2] += height * s
    return t, poses


def _peak_speed(times, poses):
    if len(times) < 2:
        return 0.0
    v = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1) / np.maximum(np.diff(times), 1e-9)
    return float(v.max())


def build_state_machine(graph: TaskGraph, runtime: NodeRuntime, validate=True):
    """A ``smach.StateMachine`` with one NominalNode per graph node.

    Outcomes: ``task_done`` and ``task_failed``; userdata key ``context`` holds
    the :class:`~smach_recovery.task.context.TaskContext`.
    """
    if validate:
        skills = runtime.skills.names() if hasattr(runtime.skills, "names") else None
        rules = runtime.goals.rule_names() if hasattr(runtime.goals, "rule_names") else None
        graph.validate(skills=skills, goal_rules=rules)
    sm = smach.StateMachine(outcomes=[TASK_DONE, TASK_FAILED], input_keys=["context"], output_keys=["context"])
    order = [graph.start] + [n for n in graph.nodes if n != graph.start]
    with sm:
        for name in order:
            spec = graph.nodes[name]
            transitions = {s: s for s in spec.successors}
            transitions[FAILED] = TASK_FAILED
            node = NominalNode(spec, runtime)
            if validate:
                node.get_dmp_model()     # a missing/corrupt skill file fails here, before the robot moves
            smach.StateMachine.add(name, node, transitions=transitions)
    try:
        sm.check_consistency()
    except smach.InvalidTransitionError as exc:  # pragma: no cover - validate() catches these first
        raise GraphError(f"task graph '{graph.name}' does not form a valid SMACH machine: {exc}") from None
    return sm
