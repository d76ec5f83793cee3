"""The machine's anomaly handling: classify the flag, ask the critic, dispatch on its answer.

A preempted node leaves with ``anomaly`` and the flag in ``ctx.anomaly``; the robot is holding
where the flag stopped it and the skill tag shows anomaly handling (−1).  :class:`AnomalyHandling`

1. asks the :class:`~.anomaly.Classifier` for the flag's label (it waits for the post-window).
   With the ``perfect`` modality the simulator's true class replaces the classifier's label for
   a flag that has one (a true positive); the classifier is asked anyway, so classification is
   measured inside the recovery runs.  A classification that fails is retried while the robot
   holds (a restarted service), and after ``hold_timeout`` the task halts with the reason: a
   failed recovery, never a default label;
2. halts when the current object already had ``max_rounds_per_object`` recovery rounds since
   its last resolved one (a flagged node reaching its milestone is progress and resets the count,
   and so does a node learned from a demonstration: the graph grew; rounds without either are a
   loop that is not converging); a resumed false alarm is not a round, nor is a dispatch to an
   adaptive node already learned for the pair (the graph's own path, bounded by the critic's
   per-pair ``max_rounds``), but more than ``max_resumes_in_a_row`` false alarms without any
   node reaching its milestone halt too.  A false alarm is a transient: once one run of a node
   (since it last reached its milestone) has had ``reenact_after_false_alarms`` false alarms
   resumed, its next ``unknown`` is not taken for one -- the critic is told the signal has not
   returned and re-enacts the node's own behaviour (a cause that stays, e.g. a wall the label
   missed, is met again by the re-run and may be named there; docs/recovery.md);
3. asks the :class:`~.anomaly.Critic` (retried like the classifier) and dispatches:
   Before ``reenact`` / ``adapt`` / ``resume`` into a node that carries the object (the lift,
   move-to-box, place) the gripper is asked (``robot.gripper_state()``, with ``check_grip``):
   closed on nothing -- a slip or a removal the label missed -- means the object is picked again
   (the pick node; an object that fell into the box counts as packed).
   ``reenact`` / ``adapt`` go to the target node (which then starts from where the arm stopped,
   its goal from the goal rules now; a grasping node re-opens the gripper first), ``resume``
   goes back to the same node toward the same goal (a false alarm; its window is handed to
   ``store_false_alarm`` as nominal data), ``teach`` holds for a demonstration (``teaching``),
   ``ask`` (no policy for the pair) holds and asks the operator (``asking``) which behaviour to
   re-enact or whether to teach -- the critic learns the answer (``critic.answer``) and its
   decision is dispatched like any other; ``halt`` (or ``teach`` / ``ask`` with nobody to do it)
   stops the task with the reason.

Every handled flag is one entry of ``ctx.recoveries`` (and of ``on_event``): the flag, the
label, its source and confidence, the decision, and later its ``result`` -- ``resolved`` when
the flagged node reaches its milestone.  No ROS: the classifier and the critic are ROS
service clients over ROS, in-process objects in the batch runner.
"""

import logging
from dataclasses import dataclass
from typing import Callable, Optional

import smach

from ..errors import SmachRecoveryError
from .anomaly import ANOMALY_TAG, AnomalyFlag, FlagWatch
from ..introspection.classifier import UNKNOWN
from ..labels import ANOMALY_LABELS
from .graph import TASK_DONE, adaptive_key, adaptive_key_parts

__all__ = ["RecoveryRuntime", "AnomalyHandling", "Unavailable", "HALT", "GRAPH_GROWN", "MODALITIES",
           "timeline_line"]

HALT = "halt"
#: the machine's outcome after teaching added a node: the runner rebuilds the machine from the
#: grown graph and goes on at ``ctx.restart_at`` with the same context
GRAPH_GROWN = "graph_grown"
#: classification modalities of the paper's Exp. 3: the classifier's label, or the true class
MODALITIES = ("imperfect", "perfect")
_log = logging.getLogger("smach_recovery.recovery")


def timeline_line(event):
    """A readable line for one recovery event: time, node, true anomaly, flag, label, decision, result."""
    if event.get("kind") == "resolved":
        return (f"t={event.get('resolved_at', 0):9.3f}  node {event['node_id']} {event['node']}: recovered "
                f"(the node reached its milestone)")
    flag = event.get("flag") or {}
    conf = event.get("confidence")
    label = f"{event.get('label')} ({conf:.2f}, {event.get('source')})" if conf is not None else "no label"
    if event.get("source") == "oracle" and event.get("classifier_label"):
        label += f" [classifier: {event['classifier_label']}]"
    target = f" -> {event['target']}" if event.get("target") else ""
    return (f"t={flag.get('stamp', 0):9.3f}  node {event['node_id']} {event['node']}: true {event.get('true_label') or '-'}"
            f"  flag grad L {flag.get('score')} < {flag.get('threshold')}  label {label}"
            f"  decision {event.get('decision') or 'halt'}{target}  {event.get('reason') or ''}").rstrip()


class Unavailable(SmachRecoveryError):
    """A service the recovery needs did not answer (it may come back: the call is retried)."""


@dataclass
class RecoveryRuntime:
    """What the recovery loop needs at run time (all injected).

    ``oracle(flag)``: the true class of the anomaly behind a flag, or None for a false positive
    (batch runs only; needed by the ``perfect`` modality).  ``clock`` / ``sleep``: the runtime's
    time (sim time in the batch runner).  ``hold_timeout``: s a failing classifier or critic is
    retried (every ``retry_period``) before the task halts.
    """

    watch: FlagWatch
    classifier: object
    critic: object
    modality: str = "imperfect"
    oracle: Optional[Callable[[AnomalyFlag], Optional[str]]] = None
    max_rounds_per_object: int = 4
    max_resumes_in_a_row: int = 5        # false alarms resumed without a node reaching its milestone
    reenact_after_false_alarms: int = 2  # false alarms resumed in one run of a node before its next is re-enacted (0: never)
    hold_timeout: float = 30.0
    retry_period: float = 1.0
    clock: Callable[[], float] = None
    sleep: Callable[[float], None] = None
    store_false_alarm: Optional[Callable[[AnomalyFlag, object], None]] = None
    on_event: Optional[Callable[[dict], None]] = None
    teaching: object = None               # task.adaptation.Teaching, or None: ``teach`` halts
    asking: Optional[Callable[[dict], dict]] = None   # the operator: question -> answer, or None: ``ask`` halts
    check_grip: bool = True               # re-pick instead of re-running a node that needs the object with an empty hand
    logger: logging.Logger = _log

    def __post_init__(self):
        if self.modality not in MODALITIES:
            raise SmachRecoveryError(f"recovery modality must be one of {MODALITIES}, got {self.modality!r}")
        if self.modality == "perfect" and self.oracle is None:
            raise SmachRecoveryError("the perfect modality needs an oracle (the simulator's true anomaly classes)")
        if isinstance(self.max_rounds_per_object, bool) or int(self.max_rounds_per_object) < 1:
            raise SmachRecoveryError(f"max_rounds_per_object must be >= 1, got {self.max_rounds_per_object!r}")
        if isinstance(self.reenact_after_false_alarms, bool) or int(self.reenact_after_false_alarms) < 0:
            raise SmachRecoveryError(f"reenact_after_false_alarms must be >= 0, got {self.reenact_after_false_alarms!r}")
        import time
        self.clock = self.clock or time.monotonic
        self.sleep = self.sleep or time.sleep

    # called by the nodes -------------------------------------------------------
    def node_succeeded(self, node, ctx):
        """``node`` reached its milestone: the recovery of its anomaly (if any) is resolved -- and,
        for an adaptive node, its parents' (the adaptive node reached their milestone for them)."""
        ctx.resumes_in_a_row = 0
        for name, node_id in getattr(node, "lineage", None) or [(node.name, node.node_id)]:
            ctx.false_alarms_this_run.pop(name, None)
            label = ctx.unresolved.pop(name, None)
            for event in ctx.recoveries:
                if event["node"] == name and event.get("result") is None:
                    event["result"] = "resolved"
                    event["resolved_at"] = round(float(self.clock()), 3)
                    self._emit(dict(event, kind="resolved", node=name, node_id=node_id))
            if label is None:
                continue
            ctx.rounds_this_object = 0        # progress: the cap counts rounds since the last milestone
            try:
                self.critic.outcome(node_id, label, True)
            except SmachRecoveryError as exc:
                self.logger.warning("recovery critic: could not report (%s, %s) resolved: %s", name, label, exc)

    def _emit(self, event):
        if self.on_event is not None:
            self.on_event(event)


class AnomalyHandling(smach.State):
    """The ``anomaly_handling`` state (see the module docs); outcomes: every node name, ``halt``."""

    def __init__(self, graph, runtime):
        super().__init__(outcomes=list(graph.nodes) + [HALT, TASK_DONE, GRAPH_GROWN], io_keys=["context"])
        self.graph = graph
        self.runtime = runtime

    def execute(self, userdata):
        ctx = userdata.context
        rt, rec = self.runtime, self.runtime.recovery
        anomaly, ctx.anomaly = ctx.anomaly, None
        rt.robot.set_active_tag(ANOMALY_TAG)
        flag = anomaly["flag"]
        ctx.rounds_this_object += 1
        event = {"time": round(float(anomaly["time"]), 3), "node": anomaly["node"], "node_id": anomaly["node_id"],
                 "flag": flag.to_dict(), "round": ctx.rounds_this_object, "object": ctx.current_object,
                 "true_label": None, "label": None, "confidence": None, "source": None,
                 "classifier_label": None, "classifier_confidence": None, "signal_returned": None,
                 "decision": None, "target": None, "reason": "", "result": None}
        ctx.recoveries.append(event)
        outcome = self._handle(ctx, anomaly, flag, event, rec)
        event["dispatch_delay"] = round(float(rec.clock()) - float(flag.stamp), 4)    # from the flag's row stamp
        if anomaly.get("tripped_at") is not None:                                   # from the flag's arrival
            event["flag_to_dispatch"] = round(float(rec.clock()) - float(anomaly["tripped_at"]), 4)
        if outcome == HALT:
            event["result"] = event["result"] or "halted"
            ctx.error = f"recovery halted at node {anomaly['node_id']} '{anomaly['node']}': {event['reason']}"
            rec.logger.error(ctx.error)
        rec._emit(dict(event, kind="decision"))
        return outcome

    # ------------------------------------------------------------------ steps
    def _retry(self, rec, call, what):
        """``call()``, retried while it raises :class:`Unavailable` for up to ``hold_timeout``."""
        deadline = rec.clock() + rec.hold_timeout
        attempts = 0
        while True:
            attempts += 1
            try:
                return call()
            except Unavailable as exc:
                if rec.clock() + rec.retry_period > deadline or self.runtime.shutdown_requested():
                    raise Unavailable(f"{what}: {exc} (holding; gave up after {attempts} attempts in "
                                      f"{rec.hold_timeout:.0f} s)") from None
                rec.logger.warning("%s unavailable, holding and retrying: %s", what, exc)
                rec.sleep(rec.retry_period)

    def _handle(self, ctx, anomaly, flag, event, rec):
        # 1. classification -------------------------------------------------------
        truth = rec.oracle(flag) if rec.oracle is not None else None
        event["true_label"] = truth
        c, error = None, None
        try:
            c = self._retry(rec, lambda: rec.classifier.classify(flag), "anomaly classification")
        except SmachRecoveryError as exc:
            error = str(exc)
        if c is not None:
            event.update(classifier_label=c.label, classifier_confidence=round(float(c.confidence), 4),
                         signal_returned=bool(c.signal_returned), best_label=c.best_label,
                         end_score=None if c.end_score is None else round(float(c.end_score), 3))
        if rec.modality == "perfect" and truth is not None:
            label, confidence, source = truth, 1.0, "oracle"
        elif c is not None:
            label, confidence, source = c.label, float(c.confidence), "classifier"
        else:
            event["reason"] = f"classification failed: {error}"
            event["result"] = "failed"
            return HALT
        event.update(label=label, confidence=round(confidence, 4), source=source)
        signal_returned = bool(c.signal_returned) if c is not None and source == "classifier" else False
        if getattr(flag, "source", None) == "blocked_trajectory":
            # the arm could not finish: the statistic is back only because the arm stands still
            # against what stopped it -- never a false alarm to resume into
            signal_returned = False
        repeated = ctx.false_alarms_this_run.get(anomaly["node"], 0)
        if (label == UNKNOWN and signal_returned and rec.reenact_after_false_alarms
                and repeated >= rec.reenact_after_false_alarms):
            # the same run of the node flagged again after its false alarms were resumed (and its
            # detector relaxed): what keeps coming back is not a transient
            signal_returned = False
            event["repeated_false_alarm"] = repeated
        # 2. the per-object cap ----------------------------------------------------
        learned = label in ANOMALY_LABELS and adaptive_key(int(anomaly["node_id"]), label) in self.graph.nodes
        if ctx.rounds_this_object > rec.max_rounds_per_object and not learned:   # (a dispatch to a learned node is not a round)
            event["decision"] = HALT
            event["reason"] = (f"{ctx.rounds_this_object - 1} recovery rounds for the current object already "
                               f"(max_rounds_per_object {rec.max_rounds_per_object}): recovery is not converging")
            return HALT
        # 3. the critic ----------------------------------------------------------
        try:
            d = self._retry(rec, lambda: rec.critic.decide(anomaly["node_id"], label, confidence,
                                                           float(flag.stamp), signal_returned), "recovery critic")
        except SmachRecoveryError as exc:
            event["reason"] = f"recovery critic: {exc}"
            return HALT
        event.update(decision=d.action, target=d.target, reason=d.reason, key=d.key, failures=d.failures)
        if event.get("repeated_false_alarm"):
            event["reason"] = (f"{repeated} false alarms of this run of '{anomaly['node']}' resumed already "
                               f"(reenact_after_false_alarms {rec.reenact_after_false_alarms}): not a transient; "
                               f"{d.reason}")
        return self._dispatch(ctx, anomaly, flag, c, d, label, rec)

    def _fell_into_box(self, ctx, target):
        """A re-pick of an object that dropped into the box: it is packed (the goal rules see it
        there), so the task goes on with the next object -- or is done."""
        goals = self.runtime.goals
        rule = self.graph.nodes[target].goal_rule
        name = ctx.current_object
        if name is None or rule not in ("pick", "pre_pick") or not hasattr(goals, "object_in_box") \
                or not goals.object_in_box(name):
            return None
        ctx.object_packed(name)
        ctx.recoveries[-1]["reason"] += f"; '{name}' dropped into the box: counted as packed"
        ctx.recoveries[-1]["result"] = "resolved"
        ctx.unresolved.pop(ctx.recoveries[-1]["node"], None)
        if ctx.objects_packed >= ctx.objects_total:
            return TASK_DONE
        ctx.reenacting.add(self.graph.start)
        return self.graph.start

    #: goal rules of the nodes that carry the object (after the grasp, before the release)
    HOLDING_RULES = ("post_pick", "box", "place")

    def _empty_hand(self, ctx, target, rec):
        """The node ``target`` needs the object in the hand and the gripper says it closed on
        nothing (a slip or a removal the labels missed): the name of the node that picks it
        again, else None."""
        spec = self.graph.nodes.get(target)
        robot = self.runtime.robot
        if (not rec.check_grip or spec is None or spec.goal_rule not in self.HOLDING_RULES
                or ctx.current_object is None or not hasattr(robot, "gripper_state")):
            return None
        try:
            state = robot.gripper_state()
        except SmachRecoveryError as exc:
            rec.logger.warning("recovery: no gripper state (%s): going on without the empty-hand check", exc)
            return None
        if state is None or state.gripping:
            return None
        picks = [s for s in self.graph.nodes.values() if s.kind == "nominal" and s.goal_rule == "pick"]
        return min(picks, key=lambda s: s.node_id).name if picks else None

    def _dispatch(self, ctx, anomaly, flag, c, d, label, rec):
        node = anomaly["node"]
        parts = adaptive_key_parts(d.key) if d.action in ("adapt", "teach") else None
        if parts is not None and parts[1] != label:
            # a persistent cause seen under several labels: the critic's key names the pair
            # (RecoveryCritic persistence "node"); it is taught, dispatched and resolved as that
            ctx.recoveries[-1]["decided_label"] = parts[1]
            label = parts[1]
        if d.action in ("resume", "reenact", "adapt"):
            repick = self._empty_hand(ctx, d.target, rec)
            if repick is not None:
                event = ctx.recoveries[-1]
                event["empty_hand"] = True
                event["reason"] = (f"{event.get('reason') or d.reason}; the gripper holds nothing and '{d.target}' "
                                   f"needs the object: pick it again from {repick}")
                event["decision"], event["target"] = "reenact", repick
                rec.logger.warning("recovery: %s", event["reason"])
                fell_in = self._fell_into_box(ctx, repick)
                if fell_in is not None:
                    return fell_in
                if d.action == "resume":
                    ctx.rounds_this_object += 1          # not a false alarm after all: a recovery round
                    ctx.resumes_in_a_row = 0
                ctx.unresolved[node] = label
                ctx.resume.pop(repick, None)
                ctx.reenacting.add(repick)
                if ctx.released_by is not None and ctx.released_by != repick:
                    ctx.released_by = None
                return repick
        if d.action == "resume":
            # a false alarm is not a recovery round (the cap on those counts recoveries that do
            # not converge); a robot that keeps resuming without a milestone stops all the same
            ctx.rounds_this_object -= 1
            ctx.resumes_in_a_row += 1
            ctx.false_alarms_this_run[node] = ctx.false_alarms_this_run.get(node, 0) + 1
            if ctx.resumes_in_a_row > rec.max_resumes_in_a_row:
                ctx.recoveries[-1]["reason"] = (f"{ctx.resumes_in_a_row} false alarms resumed in a row without a "
                                                f"node reaching its milestone (max_resumes_in_a_row "
                                                f"{rec.max_resumes_in_a_row})")
                ctx.recoveries[-1]["decision"] = HALT
                return HALT
            ctx.recoveries[-1]["result"] = "resumed"
            if anomaly.get("goal") is not None:
                ctx.resume[d.target] = anomaly["goal"]
            if rec.store_false_alarm is not None and c is not None:
                rec.store_false_alarm(flag, c)
            return d.target
        if d.action in ("reenact", "adapt"):
            target = d.target
            if target not in self.graph.nodes:
                ctx.recoveries[-1]["reason"] = f"the critic named node {target!r}, which the graph does not have"
                return HALT
            fell_in = self._fell_into_box(ctx, target)
            if fell_in is not None:
                return fell_in
            ctx.unresolved[node] = label
            ctx.resume.pop(target, None)
            ctx.reenacting.add(target)
            if d.action == "adapt":
                ctx.adapting.add(target)         # from where its anomaly stopped the arm
                # the graph's own branch for this anomaly, not a retry: not a round of the cap
                # (the critic's max_rounds still bounds the pair)
                ctx.rounds_this_object -= 1
            if ctx.released_by is not None and ctx.released_by != target:
                ctx.released_by = None
            return target
        if d.action == "teach" and rec.teaching is not None:
            return self._teach(ctx, anomaly, d, label, rec)
        if d.action == "ask" and rec.asking is not None and not ctx.recoveries[-1].get("asked"):
            return self._ask(ctx, anomaly, flag, c, d, label, rec)
        if d.action == "teach":
            ctx.recoveries[-1]["reason"] = (f"{d.reason} -- the robot holds: no teaching is set up "
                                            f"(RecoveryRuntime.teaching)")
        if d.action == "ask":
            ctx.recoveries[-1]["reason"] = (f"{d.reason} -- the robot holds: no operator to ask "
                                            f"(RecoveryRuntime.asking)")
        return HALT

    def _ask(self, ctx, anomaly, flag, c, d, label, rec):
        """No policy for the pair: the robot holds and asks the operator; the critic learns the
        answer and its decision (re-enact the named behaviour, or teach) is dispatched."""
        event = ctx.recoveries[-1]
        behaviours = {}
        for spec in self.graph.nodes.values():
            if spec.kind == "nominal" and spec.behavior >= 1:
                behaviours.setdefault(spec.behavior, spec.name)
        question = {"node": anomaly["node"], "node_id": int(anomaly["node_id"]), "label": label, "key": d.key,
                    "behavior": self.graph.nodes[anomaly["node"]].behavior, "object": ctx.current_object, "reason": d.reason,
                    "behaviors": {str(b): n for b, n in sorted(behaviours.items())}}
        event["asked"] = True
        try:
            answer = rec.asking(question)
        except SmachRecoveryError as exc:
            event["reason"] = f"{d.reason}; nobody answered: {exc}"
            event["result"] = "not_answered"
            return HALT
        teach = bool(answer.get("teach", False))
        target = answer.get("target_behavior")
        event["answer"] = {"teach": teach, "target_behavior": target}
        try:
            d2 = self._retry(rec, lambda: rec.critic.answer(anomaly["node_id"], label, target, teach),
                             "recovery critic (answer)")
        except SmachRecoveryError as exc:
            event["reason"] = f"{d.reason}; the answer was not taken: {exc}"
            return HALT
        event.update(decision=d2.action, target=d2.target, reason=f"{d.reason}; {d2.reason}", failures=d2.failures)
        rec.logger.warning("recovery: asked about (%s, %s): %s", anomaly["node"], label, d2.reason)
        return self._dispatch(ctx, anomaly, flag, c, d2, label, rec)

    def _teach(self, ctx, anomaly, d, label, rec):
        """A persistent anomaly: the robot holds while the operator demonstrates; the learned
        adaptive node joins the graph and the machine is rebuilt to run it from here."""
        from .adaptation import TEACHING_TAG

        event = ctx.recoveries[-1]
        rt = self.runtime
        parent_goal = anomaly.get("goal")
        if parent_goal is None:
            parent_goal = ctx.goals.get(anomaly["node_id"])
        if parent_goal is None:
            event["reason"] = f"{d.reason}; no goal of node '{anomaly['node']}' to teach relative to"
            return HALT
        request = rec.teaching.request(anomaly["node"], label, parent_goal, rt.robot.current_pose(), d.reason)
        rt.robot.set_active_tag(TEACHING_TAG)
        try:
            spec = rec.teaching.teach(request)
        except SmachRecoveryError as exc:
            event["reason"] = f"{d.reason}; teaching failed: {exc}"
            event["result"] = "teaching_failed"
            return HALT
        finally:
            rt.robot.set_active_tag(ANOMALY_TAG)
        event.update(taught=spec.name, taught_node_id=spec.node_id, target=spec.name)
        event["reason"] = f"{d.reason}; learned adaptive node {spec.node_id} '{spec.name}' from one demonstration"
        learned = getattr(rec.critic, "adaptive_learned", None)
        if learned is not None:
            try:
                learned(spec.name)
            except SmachRecoveryError as exc:
                rec.logger.warning("recovery critic: could not report %s learned: %s", spec.name, exc)
        # the demonstration brought the arm to the new node's goal; the node runs from here (a
        # short rejoin), then does the parent's exit actions and hands over to its successor
        ctx.unresolved[anomaly["node"]] = label
        ctx.reenacting.add(spec.name)
        ctx.resume.pop(spec.name, None)
        ctx.restart_at = spec.name
        ctx.rounds_this_object = 0           # progress: the graph grew (the cap counts from here)
        return GRAPH_GROWN
