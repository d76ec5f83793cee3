"""Learning an adaptive node from one demonstration (paper, "Adaptive Policies", Appendix A).

When the critic finds an anomaly persistent (``teach``), the machine's anomaly handling asks a
:class:`Teaching` for a new node.  Teaching

1. announces what it needs -- a :class:`TeachRequest` (the node, the anomaly, the compound key
   the new node gets, the parent's goal at the time) -- and waits for the demonstration from its
   ``operator`` (a callable: the scripted operator of the mock world, or the ROS teaching service
   that records a bag between the operator's start and finish);
2. checks the demonstration (:func:`check_demonstration`: long enough, not too jerky to learn
   from) -- a bad one is refused with the reason and the task stays paused for another;
3. learns the adaptive node's DMP (the same :class:`~smach_recovery.skills.CartesianSkill` as the
   nominal skills) and its goal as the demonstration's last pose in the frame of the parent's
   goal (:class:`~smach_recovery.skills.adaptive.AdaptiveGoal`), applied at run time to the
   parent's live goal;
4. inserts the node into the graph by its key (:meth:`~.graph.TaskGraph.add_adaptive`: a new
   branch ending at the parent's next milestone, the parent's behaviour and so its re-enactment
   policies) and writes skill and graph to the :class:`~.store.GraphStore` (skill first, each
   write atomic).

Introspection on an adaptive node (one demonstration is too little nominal data for a
detector): the node is watched with its nominal root's model and a conservative threshold
placed below what that model says of the demonstration itself
(:meth:`~smach_recovery.introspection.detector.ForwardGradientDetector.conservative`), and
classified with the shared class models; the reference is kept in the graph
(:func:`conservative_reference`).  See docs/recovery.md.  No ROS here.
"""

import logging
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from ..errors import DataError, SmachRecoveryError
from .graph import adaptive_key

__all__ = ["TeachRequest", "Demonstration", "TeachingCancelled", "Teaching", "check_demonstration",
           "conservative_reference", "parse_conservative_reference", "conservative_detectors", "TEACHING_TAG", "MIN_DEMO_SECONDS",
           "MAX_DEMO_ACCELERATION", "without_release", "RELEASE_DISTANCE", "GRIPPER_TOLERANCE"]

#: skill tag while a demonstration is being recorded (not a node: no detector watches it)
TEACHING_TAG = -2
#: a demonstration shorter than this (s) cannot be a motion a DMP should learn
MIN_DEMO_SECONDS = 0.5
#: m/s^2 of the smoothed demonstration above which it is refused as too jerky (a slipped grip on
#: the arm, a bump): a person guiding Baxter stays far below it
MAX_DEMO_ACCELERATION = 8.0
_log = logging.getLogger("smach_recovery.teaching")


def conservative_reference(parent_id, threshold):
    """``NodeSpec.introspection_model`` of an adaptive node watched by node ``parent_id``'s model
    with ``threshold``: ``"conservative:<parent id>:<threshold>"``."""
    return f"conservative:{int(parent_id)}:{float(threshold):.6g}"


def parse_conservative_reference(ref):
    """``(parent id, threshold)`` of a :func:`conservative_reference`, or None for anything else."""
    if not isinstance(ref, str) or not ref.startswith("conservative:"):
        return None
    try:
        _, parent, threshold = ref.split(":")
        return int(parent), float(threshold)
    except ValueError:
        raise DataError(f"introspection model reference {ref!r} is malformed "
                        f"(expected conservative:<parent id>:<threshold>)") from None


def conservative_detectors(graph, detectors):
    """``{node id: detector}`` for the adaptive nodes of ``graph`` that carry a
    :func:`conservative_reference` and have no detector of their own in ``detectors`` (node id ->
    ForwardGradientDetector): their nominal root's detector with the stored threshold."""
    out = {}
    for spec in graph.nodes.values():
        ref = parse_conservative_reference(spec.introspection_model) if spec.kind == "adaptive" else None
        if ref is None or spec.node_id in detectors or ref[0] not in detectors:
            continue
        out[spec.node_id] = detectors[ref[0]].with_threshold(ref[1])
    return out


class TeachingCancelled(SmachRecoveryError):
    """The operator cancelled the demonstration (the task stays paused)."""


@dataclass
class TeachRequest:
    """What the robot needs a demonstration for."""

    node: str                      # the node the persistent anomaly happened in (the parent)
    node_id: int
    label: str                     # the anomaly class
    key: str                       # the new adaptive node's name: nominal_node_<id>_anomaly_type_<label>
    parent_goal: np.ndarray        # (7,) the parent's goal when the anomaly happened
    start_pose: np.ndarray         # (7,) where the arm holds now
    skill: str                     # the parent's skill (what the demonstration replaces)
    goal_rule: str
    reason: str = ""

    def to_dict(self):
        return {"node": self.node, "node_id": self.node_id, "label": self.label, "key": self.key,
                "parent_goal": np.round(np.asarray(self.parent_goal, float), 5).tolist(),
                "start_pose": np.round(np.asarray(self.start_pose, float), 5).tolist(),
                "skill": self.skill, "goal_rule": self.goal_rule, "reason": self.reason}


@dataclass
class Demonstration:
    """A recorded demonstration: end-effector ``times`` (T,) and ``poses`` (T, 7), base frame;
    ``source``: where it came from (a bag path, "scripted operator"); ``gripper_width``: m the
    fingers were open at the end of it (the gripper state recorded with it; None: not recorded)."""

    times: np.ndarray
    poses: np.ndarray
    source: str = ""
    metadata: dict = field(default_factory=dict)
    gripper_width: Optional[float] = None


def check_demonstration(demo, what="demonstration", min_seconds=MIN_DEMO_SECONDS,
                        max_acceleration=MAX_DEMO_ACCELERATION):
    """``(times, poses)`` of ``demo`` if a DMP can be learned from it, else DataError saying why
    (too short, too few samples, non-finite values, too jerky)."""
    from ..skills.demonstration import validate_demonstration

    times, poses = validate_demonstration(demo.times, demo.poses, min_samples=20, max_gap=0.1, what=what)
    span = float(times[-1] - times[0])
    if span < min_seconds:
        raise DataError(f"{what}: too short to learn from ({span:.2f} s, need at least {min_seconds:.2f} s)")
    # the acceleration of the demonstration smoothed over ~50 ms: tremor passes, a jolt does not
    dt = 0.01
    grid = np.arange(times[0], times[-1], dt)
    if len(grid) >= 12:
        p = np.stack([np.interp(grid, times, poses[:, k]) for k in range(3)], axis=1)
        kernel = np.ones(5) / 5.0
        p = np.stack([np.convolve(p[:, k], kernel, mode="valid") for k in range(3)], axis=1)
        acc = np.linalg.norm(np.diff(p, 2, axis=0), axis=1) / dt ** 2
        peak = float(acc.max()) if len(acc) else 0.0
        if peak > max_acceleration:
            raise DataError(f"{what}: too jerky to learn from (peak acceleration {peak:.1f} m/s^2 > "
                            f"{max_acceleration:.1f}); demonstrate it again, smoothly")
    return times, poses


#: goal rules whose goal turns with an object: an adaptive skill under them is learned in its goal's yaw frame
OBJECT_RULES = ("pre_pick", "pick", "post_pick")
#: m a demonstrated gripper opening must differ from the parent's to be the node's own
GRIPPER_TOLERANCE = 0.005
#: m the operator pulls the arm before the learned skill starts (see :func:`without_release`)
RELEASE_DISTANCE = 0.02


def without_release(times, poses, distance=RELEASE_DISTANCE):
    """The demonstration from where the arm is ``distance`` m from where it started: a
    demonstration begins where the robot held after the collision -- pressed on what it hit --
    and its first centimetres are the operator pulling it off.  That is not part of the skill:
    the node, dispatched after the same collision, first transits to the skill's start on its
    own (a recovery motion, tag 1000 + node id, that no model scores), so the contact's release
    -- as deep as the contact was hard -- never happens inside the node's scored run.  Returns
    ``(times, poses, trimmed seconds)``; unchanged when the arm never gets that far."""
    d = np.linalg.norm(poses[:, :3] - poses[0, :3], axis=1)
    far = np.flatnonzero(d >= float(distance))
    if not len(far) or far[0] == 0 or far[0] >= len(times) - 20:
        return times, poses, 0.0
    k = int(far[0])
    return times[k:] - times[k], poses[k:], float(times[k] - times[0])


class Teaching:
    """Turns a persistent anomaly into an adaptive node (see the module docs).

    Parameters
    ----------
    graph : TaskGraph
        The live graph: the new node is added to it (the critic shares it and finds the node).
    store : GraphStore or None
        Where the grown graph and the learned skill are written (None: memory only).
    skills : SkillLibrary or None
        Where the adaptive skill goes (default: ``store``'s skill library).
    operator : callable(TeachRequest) -> Demonstration
        Gives the demonstration (raises :class:`TeachingCancelled` for a cancel).
    on_announce : callable(dict) or None
        Told what the robot needs (the ROS node publishes it); the request as a dict.
    policy : ReenactmentPolicy or None
        Kept with each graph revision.
    attempts : int
        Demonstrations asked for before teaching gives up (a refused one counts).
    introspection : callable(TeachRequest, Demonstration, NodeSpec) -> str or None
        Sets up the new node's introspection (e.g. its conservative detector) and returns the
        reference stored as ``NodeSpec.introspection_model`` (:func:`conservative_reference`).
    open_width : float
        m the task opens the gripper to: a grasp demonstrated with the fingers held open
        otherwise (by more than ``GRIPPER_TOLERANCE``) gives the node that opening
        (``NodeSpec.gripper_width``).

    An adaptive skill of a node whose goal follows an object (``OBJECT_RULES``: the pick) is
    learned in its goal's yaw frame (``CartesianSkill.learn(frame="goal_yaw")``): a sideways part
    of the demonstration turns with the next object's grasp.  The others (move-to-box, place)
    keep the base frame: their goals are the box's, which stands still, while their yaw follows
    how the object was grasped.
    """

    def __init__(self, graph, operator: Callable, store=None, skills=None, on_announce=None, policy=None,
                 attempts=3, logger=None, introspection=None, open_width=0.1):
        from ..skills import SkillLibrary

        self.graph = graph
        self.operator = operator
        self.store = store
        if skills is None and store is not None:
            skills = SkillLibrary(store.skills_path)
        self.skills = skills
        self.on_announce = on_announce
        self.policy = policy
        self.attempts = int(attempts)
        self.introspection = introspection
        self.open_width = float(open_width)
        self.logger = logger or _log
        self.log = []                      # one entry per teaching: request, result, refusals

    def demonstrated_opening(self, request, demo):
        """The opening (m) the new node approaches its grasp with, when the demonstration held
        the fingers otherwise than its parent does; else None (the parent's).  Only for a grasp
        (the parent closes the gripper at its end): while an object is held the width is the
        object's."""
        parent = self.graph.node(request.node)
        if parent.on_exit_gripper != "close" or demo.gripper_width is None:
            return None
        width = float(demo.gripper_width)
        if not 0.0 <= width <= 0.3:
            raise DataError(f"demonstration for '{request.key}': gripper width {width!r} m is not an opening")
        current = self.open_width if parent.gripper_width is None else float(parent.gripper_width)
        return round(width, 4) if abs(width - current) > GRIPPER_TOLERANCE else None

    def request(self, node, label, parent_goal, start_pose, reason=""):
        spec = self.graph.node(node)
        return TeachRequest(spec.name, spec.node_id, label, adaptive_key(spec.node_id, label),
                            np.asarray(parent_goal, float).copy(), np.asarray(start_pose, float).copy(),
                            spec.skill, spec.goal_rule, reason)

    def teach(self, request: TeachRequest):
        """Ask for demonstrations until one is learned; returns the new node's NodeSpec.

        Raises TeachingCancelled (the operator cancelled) or DataError (every attempt refused)."""
        from ..skills import CartesianSkill
        from ..skills.adaptive import AdaptiveGoal

        entry = {"request": request.to_dict(), "refused": [], "node": None}
        self.log.append(entry)
        message = (f"teaching needed: a demonstration for '{request.key}' (anomaly {request.label} persists "
                   f"at node {request.node_id} '{request.node}')")
        self.logger.warning(message)
        if self.on_announce is not None:
            self.on_announce(dict(request.to_dict(), message=message))
        last = None
        for attempt in range(1, self.attempts + 1):
            try:
                demo = self.operator(request)            # TeachingCancelled goes up: nothing learned
                what = f"demonstration {attempt} for '{request.key}'"
                times, poses = check_demonstration(demo, what=what)
                times, poses, trimmed = without_release(times, poses)
                if times[-1] < MIN_DEMO_SECONDS:
                    raise DataError(f"{what}: too short to learn from after the first {RELEASE_DISTANCE:.2f} m "
                                    f"({times[-1]:.2f} s left, need {MIN_DEMO_SECONDS:.2f} s)")
                goal = AdaptiveGoal.from_demonstration(request.parent_goal, poses[-1])
                frame = "goal_yaw" if request.goal_rule in OBJECT_RULES else "base"
                skill = CartesianSkill.learn(request.key, times, poses, adaptive_goal=goal, frame=frame)
                width = self.demonstrated_opening(request, demo)
            except DataError as exc:
                entry["refused"].append(str(exc))
                self.logger.warning("teaching: %s", exc)
                last = exc
                continue
            if self.skills is not None:          # the skill first: a graph never names a missing one
                self.skills.save(skill, source_bag=demo.source or None,
                                 metadata={"parent": request.node, "label": request.label,
                                           "request": request.to_dict(), **demo.metadata})
            spec = self.graph.add_adaptive(request.node, request.label, request.key, goal.to_list(),
                                           gripper_width=width)
            if self.introspection is not None:
                spec.introspection_model = self.introspection(request, demo, spec)
            if self.store is not None:
                revision = self.store.save(self.graph, note=f"learned {spec.name} from one demonstration",
                                           policy=self.policy)
                entry["revision"] = revision
            entry["node"] = spec.name
            entry["node_id"] = spec.node_id
            entry["fit"] = {k: round(float(v), 5) for k, v in skill.fit.items()}
            entry["gripper_width"] = spec.gripper_width
            entry["release_trimmed_s"] = round(trimmed, 3)
            self.logger.warning("teaching: learned adaptive node %d '%s' (parent '%s', behaviour %d)",
                                spec.node_id, spec.name, spec.parent, spec.behavior)
            return spec
        raise DataError(f"teaching '{request.key}': no demonstration could be learned in {self.attempts} "
                        f"attempts (last: {last})")
