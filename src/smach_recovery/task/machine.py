"""SMACH states for task-graph nodes and the machine built from a TaskGraph.

A :class:`NominalNode` is a ``smach.State`` holding a DMP skill, a goal rule
and a successor rule, with the paper's members ``get_dmp_model()``,
``get_pose_goal()`` and ``determine_successor()`` and an integer ``node_id``.
It commands the robot only through a :class:`RobotInterface`, so the same
machine runs on ROS (mock or real Baxter) and in the batch simulator.

With a :class:`~.recovery_state.RecoveryRuntime` (``NodeRuntime.recovery``) the nodes are
preemptible: a node arms the runtime's :class:`~.anomaly.FlagWatch`, a flag for it makes the
robot hold (the watch's trip callback cancels the trajectory) and the node leaves with the
``anomaly`` outcome, the flag in ``ctx.anomaly``; the machine's ``anomaly_handling`` state
(:class:`~.recovery_state.AnomalyHandling`) classifies it, asks the critic and transitions to
the node it names.  Without one the machine is the nominal task of before.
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
from .interfaces import ABORTED, PREEMPTED, SUCCEEDED
from .context import NodeRecord
from .anomaly import ANOMALY_TAG, RECOVERY_TAG_BASE
from .goals import _yaw_of
from ..geometry import quat_angle, quat_conjugate, quat_multiply, quat_slerp, quat_yaw


__all__ = ["NodeRuntime", "NominalNode", "build_state_machine", "FAILED", "ANOMALY", "ANOMALY_HANDLING"]

FAILED = "failed"
#: a node's outcome when a flag preempted it
ANOMALY = "anomaly"
#: the machine's anomaly-handling state (classification, critic, dispatch)
ANOMALY_HANDLING = "anomaly_handling"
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
    recovery: object = None              # RecoveryRuntime or None (nominal machine: flags do nothing)
    rejoin_tolerance: float = 0.01       # m: a re-enacted node farther from its nominal path transits first
    rejoin_far: float = 0.05             # m: ... and farther than this rejoins at or above the transit height
    rejoin_turn: float = 0.05            # rad: ... or turned more than this from it
    look_pose: object = None             # (7,) where the arm re-scans from (out of the camera's way); None: never
    rescan_settle: float = 1.0           # s waited at the look pose for fresh camera frames
    sleep: Callable[[float], None] = time.sleep

    def look(self, why):
        """A re-scan (the goal provider's ``rescan``): the arm moves to ``look_pose`` -- straight,
        at transit speed, skill tag 0 (no skill: nothing scores it) -- and waits
        ``rescan_settle`` s, so the camera sees what the arm hid."""
        if self.look_pose is None:
            return
        self.logger.warning("no goal (%s): re-scanning from the look pose", why)
        start = np.asarray(self.robot.current_pose(), dtype=float)
        times, poses = _transit(start, np.asarray(self.look_pose, dtype=float), min(0.25, self.max_linear_speed))
        self.robot.set_active_tag(0)
        result = self.robot.execute_trajectory(times, poses, timeout=times[-1] + self.trajectory_timeout_margin)
        if result.status != SUCCEEDED:
            self.logger.warning("re-scan: the move to the look pose ended %s (%s)", result.status, result.message)
        self.sleep(self.rescan_settle)


class NominalNode(smach.State):
    """A task-graph node as a SMACH state (outcomes = its successors + ``failed``)."""

    def __init__(self, spec: NodeSpec, runtime: NodeRuntime):
        extra = [ANOMALY] if runtime.recovery is not None else []
        outcomes = list(dict.fromkeys(spec.successors + [FAILED] + extra))
        super().__init__(outcomes=outcomes, io_keys=["context"])
        self.spec = spec
        self.node_id = spec.node_id
        self.name = spec.name
        self.runtime = runtime
        self._skill = None
        self._execution_started = float("nan")        # robot clock; set when an execution begins (_run)
        self.lineage = [(spec.name, spec.node_id)]     # build_state_machine adds an adaptive node's parents
        # the goal transforms from the outermost adaptive ancestor down to this node (an N_ijk's
        # parent's live goal is N_ij's: the rule's goal turned by N_ij's transform, then its own)
        self.goal_chain = [] if spec.goal_transform is None else [spec.goal_transform]

    # the paper's three members --------------------------------------------------
    def get_dmp_model(self):
        if self._skill is None:
            self._skill = self.runtime.skills.load(self.spec.skill)
        return self._skill

    def get_pose_goal(self, ctx):
        """The goal of this run: the goal rule's pose now; an adaptive node's is its taught
        transform applied to its parent's live goal (Appendix A) -- for N_ijk the rule's pose
        turned by N_ij's transform, then by its own."""
        goal = self.runtime.goals.goal(self.spec.goal_rule, ctx, what=f"node {self.node_id} '{self.name}'")
        if self.spec.goal_transform is not None:
            from ..skills.adaptive import AdaptiveGoal
            for transform in self.goal_chain:
                goal = AdaptiveGoal(transform).apply(goal)
            if self.spec.goal_rule == "pick":
                # the grasp the arm makes is the adapted one (a wrist turned by pi/2): the lift
                # after it goes back up above it as it is, not turning the wrist back, and the box
                # and place goals keep the turn (the object lands in the box as it would have)
                ctx.grasp_turn = 0.0 if ctx.grasp_pose is None else float(
                    (_yaw_of(goal[3:]) - _yaw_of(ctx.grasp_pose[3:]) + np.pi) % (2 * np.pi) - np.pi)
                ctx.grasp_pose = np.asarray(goal, float).copy()
        return goal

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

    def _gripper(self, action):
        rt = self.runtime
        width = rt.gripper_close_width
        if action == "open":
            width = rt.gripper_open_width if self.spec.gripper_width is None else float(self.spec.gripper_width)
        return rt.robot.set_gripper(width, timeout=5.0)

    def execute(self, userdata):
        ctx = userdata.context
        rt = self.runtime
        rec = rt.recovery
        t0 = rt.clock()
        if rec is not None:
            rec.watch.arm(self.node_id)
        goal = None
        outcome, message = FAILED, f"node {self.node_id} '{self.name}' raised"
        try:
            outcome, message, goal = self._run(ctx)
        except (SmachRecoveryError, LookupError) as exc:
            outcome, message = FAILED, f"node {self.node_id} '{self.name}': {exc}"
        finally:
            if rec is not None:
                rec.watch.disarm()
                if outcome != ANOMALY and rec.watch.tripped():   # tripped after the last check
                    outcome, message = ANOMALY, ""
            if rec is not None and outcome == ANOMALY:
                rt.robot.set_active_tag(ANOMALY_TAG)
            else:
                rt.robot.set_active_tag(0)
        ctx.reenacting.discard(self.name)
        ctx.adapting.discard(self.name)
        if outcome == ANOMALY:
            flag = rec.watch.flag()
            ctx.anomaly = {"flag": flag, "node": self.name, "node_id": self.node_id, "goal": goal,
                           "time": rt.clock(), "tripped_at": rec.watch.tripped_at}
            message = (f"node {self.node_id} '{self.name}': anomaly flagged at {flag.stamp:.3f} "
                       f"(score {flag.score:.2f} < threshold {flag.threshold:.2f})")
            rt.logger.warning(message)
        elif outcome == FAILED:
            ctx.error = message
            rt.logger.error(message)
        else:
            rt.logger.info("node %d '%s' done in %.2f s -> %s", self.node_id, self.name, rt.clock() - t0, outcome)
            ctx.resume.pop(self.name, None)
            ctx.released_by = None
            if rec is not None:
                rec.node_succeeded(self, ctx)
        ctx.history.append(NodeRecord(self.node_id, self.name, outcome, t0, rt.clock(),
                                      None if goal is None else np.round(goal, 5).tolist(), message))
        return outcome

    def _flagged(self):
        rec = self.runtime.recovery
        return rec is not None and rec.watch.tripped()

    def _blocked(self, result):
        """With the recovery loop, a trajectory the arm could not finish (something stopped it:
        Baxter's squish reaction against an obstacle, then the time-out) is an anomaly the
        detector missed -- a slow push into a wall barely moves ∇L.  It is posted to the watch
        as a flag (source ``blocked_trajectory``) on the robot's clock, so it is classified and
        recovered like any other.  True when the watch tripped on it."""
        from .anomaly import AnomalyFlag

        rt = self.runtime
        rec = rt.recovery
        if rec is None or rt.shutdown_requested():
            return False
        now = self._robot_now()
        rec.watch.arm(self.node_id)           # the node is still the armed one; a fresh trip
        rec.watch.post(AnomalyFlag(float(now), self.node_id, float("nan"), float("nan"), source="blocked_trajectory",
                                   since=float(self._execution_started)))
        rt.logger.warning("node %d '%s': trajectory %s (%s): handled as an anomaly", self.node_id, self.name,
                          result.status, result.message)
        return rec.watch.tripped()

    def _robot_now(self):
        """Now on the robot's clock (the stamps flags carry), else the runtime's clock."""
        rt = self.runtime
        return rt.robot.robot_time() if hasattr(rt.robot, "robot_time") else rt.clock()

    def _trajectory(self, times, poses, timeout):
        rt = self.runtime
        if rt.recovery is None:
            return rt.robot.execute_trajectory(times, poses, timeout=timeout)
        return rt.robot.execute_trajectory(times, poses, timeout=timeout, preempt=rt.recovery.watch.tripped)

    def _run(self, ctx):
        rt = self.runtime
        # a blocked trajectory's flag looks for the true anomaly since this execution began, its
        # transits included (task.anomaly.true_label_of_flag)
        self._execution_started = self._robot_now()
        if rt.shutdown_requested():
            return FAILED, "shutdown requested", None
        if ctx.released_by == self.name:
            # re-run after the object was already released (an anomaly during the withdrawal):
            # only the withdrawal is left to do
            rt.robot.set_active_tag(self.node_id)
            return self._after_release(ctx, ctx.goals.get(self.node_id))
        resume = ctx.resume.get(self.name)
        if resume is None:
            if self.spec.on_enter_gripper:
                self._gripper(self.spec.on_enter_gripper)
            elif self.name in ctx.reenacting and self.spec.on_exit_gripper == "close":
                self._gripper("open")          # re-enacting a grasp: re-open the fingers first
            if self._flagged():
                return ANOMALY, "", None
            tracked = ctx.current_object
            goals = rt.goals
            goals.require_fresh = self.name in ctx.reenacting
            try:
                goal = self.get_pose_goal(ctx)
            finally:
                goals.require_fresh = False
            if self.spec.goal_rule == "pick" and tracked is not None and (
                    ctx.current_object != tracked
                    or (ctx.hover_grasp is not None and not _same_goal(ctx.hover_grasp, goal))):
                # the tracked object is gone and the goal rule chose another, or it was moved (a
                # knock) since pre_pick hovered over it: approach it through its own hover pose
                # now (a rejoin), not diagonally from the hover over where it was
                ctx.reenacting.add(self.name)
        else:
            goal = np.asarray(resume, dtype=float)     # a false alarm: on toward the same goal
        ctx.goals[self.node_id] = goal
        # the skill tag goes up when the motion starts: waiting for an object to appear, or
        # re-opening the fingers for a re-enacted grasp, is not part of the skill
        rt.robot.set_active_tag(self.node_id)
        start = rt.robot.current_pose()
        if resume is None and self.name not in ctx.reenacting:
            ctx.node_starts[self.name] = (np.asarray(goal, float).copy(), np.asarray(start, float).copy())
            times, poses = self.plan(start, goal)
        elif resume is None and self.name in ctx.adapting:
            ctx.adapting.discard(self.name)
            times, poses = self._adaptive_start(start, goal)
            if self._flagged():
                return ANOMALY, "", goal
        else:
            started = ctx.node_starts.get(self.name)
            origin = started[1] if started is not None and _same_goal(started[0], goal) else None
            times, poses = self._rejoin(start, goal, origin)
            if self._flagged():
                return ANOMALY, "", goal
        result = self._trajectory(times, poses, times[-1] + rt.trajectory_timeout_margin)
        if self._flagged():
            return ANOMALY, "", goal
        if result.status == ABORTED and self._blocked(result):
            return ANOMALY, "", goal
        if result.status != SUCCEEDED:
            return FAILED, f"node {self.node_id} '{self.name}': trajectory {result.status}: {result.message}", goal
        if self.spec.on_exit_gripper == "close":
            grip = self._gripper("close")
            if self._flagged():
                return ANOMALY, "", goal
            if not grip.gripping and rt.verify_grasp:
                return FAILED, (f"node {self.node_id} '{self.name}': gripper closed to {grip.width:.3f} m "
                                f"without gripping '{ctx.current_object}'"), goal
        elif self.spec.on_exit_gripper == "open":
            self._gripper("open")
            if self.spec.goal_rule == "place":
                ctx.object_packed(ctx.current_object)
            ctx.released_by = self.name
            return self._after_release(ctx, goal)
        return self.determine_successor(ctx), "", goal

    def nominal_start(self, goal):
        """Where this skill starts for ``goal`` when run nominally: the demonstration's start
        relative to its goal (position offset in the base frame, orientation relative to the
        goal's), applied to ``goal``."""
        skill = self.get_dmp_model()
        start = np.empty(7)
        offset = skill.start[:3] - skill.goal[:3]
        if getattr(skill, "frame", "base") == "goal_yaw":      # the offset turns with the goal
            a = quat_yaw(goal[3:]) - quat_yaw(skill.goal[3:])
            c, s_ = np.cos(a), np.sin(a)
            offset = np.array([c * offset[0] - s_ * offset[1], s_ * offset[0] + c * offset[1], offset[2]])
        start[:3] = np.asarray(goal[:3], float) + offset
        start[3:] = quat_multiply(goal[3:], quat_multiply(quat_conjugate(skill.goal[3:]), skill.start[3:]))
        return start

    def _adaptive_start(self, start, goal):
        """An adaptive node the critic dispatched to (``adapt``) after its anomaly (the arm stopped where it met it --
        pressed on a neighbour, against a flap): first straight up by the release distance the
        operator's demonstration began with (a recovery motion, tag 1000 + node id, that no model
        scores: the contact's release, as deep as the contact was hard), then the skill from
        there to its goal.  Not the skill's nominal start: that is the first object's collision
        pose relative to the first goal, which means nothing for an object of another height."""
        from .adaptation import RELEASE_DISTANCE

        rt = self.runtime
        up = np.asarray(start, float).copy()
        up[2] += RELEASE_DISTANCE
        rt.robot.set_active_tag(RECOVERY_TAG_BASE + self.node_id)
        t_tr, p_tr = _transit(start, up, min(0.1, rt.max_linear_speed))
        self._trajectory(t_tr, p_tr, t_tr[-1] + rt.trajectory_timeout_margin)
        rt.robot.set_active_tag(self.node_id)
        return self.plan(rt.robot.current_pose(), goal)

    def _rejoin(self, start, goal, origin=None):
        """A re-enactment or a resume: the skill starts from the pose where the arm stopped
        (paper, "Re-Enactment Target Nodes"), toward the goal the goal rules give now.

        The skill's nominal rollout for ``goal`` is planned -- from ``origin``, where this node
        started before it was interrupted when its goal then is the goal now (within 2 cm and
        0.1 rad: an object that was knocked elsewhere is a new goal), else from the skill's
        nominal start (:meth:`nominal_start`) -- and the arm
        rejoins it at the rollout point nearest to where it is, then follows the rest of the
        rollout: the node's own part has the skill's nominal speeds and directions, the ones its
        introspection model knows.  (Running the DMP from the stopping pose instead -- at rest,
        over the share of the duration left -- made the re-run's own detector flag it in most
        human-collision re-enactments of the batch benchmark: docs/recovery.md.)  When the
        nearest point is more than ``rejoin_tolerance`` away the arm first moves there -- up to
        the target's height if it is higher, then straight; skill tag ``1000 + node id``, a
        recovery motion no nominal model scores.  When it is more than ``rejoin_far`` away (a
        re-pick from above the box, a new object after an empty grasp) only rollout points at or
        above the transit height are candidates, so the arm never crosses the bin low.  A node
        that ends on the gripper (a grasp or a placement: an approach) always rejoins at its
        start -- it backs off to its approach pose and approaches again, all of it nominal.
        Returns the (times, poses) left to run."""
        rt = self.runtime
        times, poses = self.plan(self.nominal_start(goal) if origin is None else origin, goal)
        dist = np.linalg.norm(poses[:, :3] - np.asarray(start[:3], float), axis=1)
        k = int(np.argmin(dist))
        if dist[k] > rt.rejoin_far:
            safe_z = getattr(getattr(rt.goals, "cell", None), "transit_z", -np.inf)
            high = np.flatnonzero(poses[:, 2] >= min(safe_z, float(poses[:, 2].max())) - 1e-6)
            k = int(high[np.argmin(dist[high])])
        if self.spec.on_exit_gripper in ("close", "open"):
            k = 0              # an approach (a grasp, a placement) re-starts from its approach pose
        k = min(k, len(times) - 2) if len(times) > 1 else 0
        turn = quat_angle(np.asarray(start[3:], float), poses[k, 3:])
        if k == 0 and dist[0] <= rt.rejoin_tolerance and turn <= rt.rejoin_turn:
            # at the skill's start already (within the tolerance): the skill runs from the pose
            # the arm is in, like a nominal run -- a rollout starting a few mm away would make
            # the impedance controller jerk the arm onto it, a transient its model never saw
            return self.plan(start, goal)
        if dist[k] > rt.rejoin_tolerance or turn > rt.rejoin_turn:
            rt.robot.set_active_tag(RECOVERY_TAG_BASE + self.node_id)
            t_tr, p_tr = _transit(start, poses[k], min(0.25, rt.max_linear_speed))
            self._trajectory(t_tr, p_tr, t_tr[-1] + rt.trajectory_timeout_margin)
            rt.robot.set_active_tag(self.node_id)
            start = rt.robot.current_pose()
        rest_t, rest_p = times[k:] - times[k], poses[k:]
        if k > 0:
            rest_t = _ramped(rest_t)     # mid-way: start from rest, not at the rollout's speed there
        rest_p = _blend_from(start, rest_t, rest_p)
        if len(rest_t) < 2:
            rest_t, rest_p = np.array([0.0, 0.3]), np.vstack([poses[-1], poses[-1]])
        return rest_t, rest_p

    def _after_release(self, ctx, goal):
        if self.spec.retreat > 0:
            result = self._retreat(self.spec.retreat)
            if self._flagged():
                return ANOMALY, "", goal
            if result.status != SUCCEEDED:
                return FAILED, (f"node {self.node_id} '{self.name}': retreat {result.status}: "
                                f"{result.message}"), goal
        return self.determine_successor(ctx), "", goal

    def _retreat(self, height):
        rt = self.runtime
        times, poses = _straight_up(rt.robot.current_pose(), height, min(0.25, rt.max_linear_speed))
        return self._trajectory(times, poses, times[-1] + rt.trajectory_timeout_margin)


def _same_goal(a, b, tol=0.02, angle=0.1):
    """Two goal poses within ``tol`` m and ``angle`` rad (the interrupted run's start still fits)."""
    return bool(np.linalg.norm(np.asarray(a[:3]) - np.asarray(b[:3])) <= tol and quat_angle(a[3:], b[3:]) <= angle)


def _blend_from(start, times, poses, blend=0.5):
    """``poses`` shifted so they begin exactly at ``start``'s position, the offset fading out
    (smoothstep) over the first ``blend`` s: a rollout rejoined within the tolerance, or after a
    transit that stopped a few mm short, does not jerk the arm onto its first point."""
    offset = np.asarray(start[:3], float) - poses[0, :3]
    if not np.any(offset) or len(times) == 0:
        return poses
    s = np.clip(np.asarray(times, float) / blend, 0.0, 1.0)
    fade = 1.0 - s * s * (3.0 - 2.0 * s)
    out = poses.copy()
    out[:, :3] += fade[:, None] * offset
    return out


def _ramped(times, ramp=0.6, floor=0.05):
    """Re-time the first ``ramp`` seconds of a trajectory so that it starts from rest: the time
    steps are stretched by 1 / w with w rising smoothly from ``floor`` to 1 (the path and the
    rest of the timing are unchanged).  A rejoin mid-way then does not jerk the arm (and the
    held object) to the skill's cruising speed at once."""
    times = np.asarray(times, float)
    if len(times) < 2:
        return times
    mid = 0.5 * (times[1:] + times[:-1])
    u = np.clip(mid / ramp, 0.0, 1.0)
    w = np.maximum(floor, u * u * (3 - 2 * u))
    return np.concatenate([[0.0], np.cumsum(np.diff(times) / w)])


def _transit(start, end, speed):
    """Up to ``end``'s height if it is higher, then a straight line to ``end`` (orientation
    slerped on the way), both minimum-jerk: (times, poses)."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    if end[2] > start[2] + 0.01:
        up = start.copy()
        up[2] = end[2]
        t1, p1 = _line(start, up, speed)
        t2, p2 = _line(up, end, speed)
        t, p = np.concatenate([t1, t1[-1] + t2[1:]]), np.vstack([p1, p2[1:]])
    else:
        t, p = _line(start, end, speed)
    # hold the end a moment: the compliant arm settles before the skill starts from rest
    settle = np.arange(1, 41) * 0.01
    return np.concatenate([t, t[-1] + settle]), np.vstack([p, np.repeat(p[-1:], len(settle), axis=0)])


def _line(start, end, speed):
    """A minimum-jerk straight line from ``start`` to ``end`` (orientation slerped): (times, poses)."""
    dist = float(np.linalg.norm(end[:3] - start[:3]))
    duration = max(0.6, 1.875 * dist / speed, 1.5 * quat_angle(start[3:], end[3:]))
    n = int(np.ceil(duration / 0.01)) + 1
    t = np.linspace(0.0, duration, n)
    u = t / duration
    s = u ** 3 * (10 - 15 * u + 6 * u ** 2)
    poses = np.empty((n, 7))
    poses[:, :3] = start[:3] + s[:, None] * (end[:3] - start[:3])
    for i, si in enumerate(s):
        poses[i, 3:] = quat_slerp(start[3:], end[3:], float(si))
    return t, poses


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


def build_state_machine(graph: TaskGraph, runtime: NodeRuntime, validate=True, initial=None):
    """A ``smach.StateMachine`` with one NominalNode per graph node (adaptive ones included).

    Outcomes: ``task_done`` and ``task_failed`` (and, with recovery, ``graph_grown``: teaching
    added a node and the machine must be rebuilt); userdata key ``context`` holds the
    :class:`~smach_recovery.task.context.TaskContext`.  ``initial``: the node to start at
    (default the graph's start).
    """
    if validate:
        skills = runtime.skills.names() if hasattr(runtime.skills, "names") else None
        rules = runtime.goals.rule_names() if hasattr(runtime.goals, "rule_names") else None
        graph.validate(skills=skills, goal_rules=rules)
    from .recovery_state import GRAPH_GROWN

    outcomes = [TASK_DONE, TASK_FAILED] + ([GRAPH_GROWN] if runtime.recovery is not None else [])
    sm = smach.StateMachine(outcomes=outcomes, input_keys=["context"], output_keys=["context"])
    first = graph.start if initial is None else graph.node(initial).name
    order = [first] + [n for n in graph.nodes if n != first]
    with sm:
        for name in order:
            spec = graph.nodes[name]
            transitions = {s: s for s in spec.successors}
            transitions[FAILED] = TASK_FAILED
            if runtime.recovery is not None:
                transitions[ANOMALY] = ANOMALY_HANDLING
            node = NominalNode(spec, runtime)
            node.lineage = [(s.name, s.node_id) for s in graph.lineage(name)]   # itself, then its parents
            node.goal_chain = [s.goal_transform for s in reversed(graph.lineage(name)) if s.goal_transform is not None]
            if validate:
                node.get_dmp_model()     # a missing/corrupt skill file fails here, before the robot moves
            smach.StateMachine.add(name, node, transitions=transitions)
        if runtime.recovery is not None:
            from .recovery_state import HALT, AnomalyHandling
            handling = AnomalyHandling(graph, runtime)
            transitions = {n: n for n in graph.nodes}
            transitions[HALT] = TASK_FAILED
            transitions[TASK_DONE] = TASK_DONE
            transitions[GRAPH_GROWN] = GRAPH_GROWN
            smach.StateMachine.add(ANOMALY_HANDLING, handling, transitions=transitions)
    try:
        sm.check_consistency()
    except smach.InvalidTransitionError as exc:  # pragma: no cover - validate() catches these first
        raise GraphError(f"task graph '{graph.name}' does not form a valid SMACH machine: {exc}") from None
    return sm
