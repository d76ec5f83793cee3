"""The recovery loop on the task machine: preemption by a flag, classification, the critic's
dispatch, resume, the per-object cap (fakes for the robot, the classifier and the critic)."""

import numpy as np
import pytest
import smach

from smach_recovery.recovery import RecoveryCritic
from smach_recovery.task.anomaly import ANOMALY_TAG, AnomalyFlag, ClassifiedAnomaly, FlagWatch
from smach_recovery.task.context import TaskContext
from smach_recovery.task.graph import TASK_DONE, TASK_FAILED
from smach_recovery.task.interfaces import ABORTED, PREEMPTED, SUCCEEDED, TrajectoryResult
from smach_recovery.task.kitting import kitting_graph
from smach_recovery.task.machine import RECOVERY_TAG_BASE, build_state_machine
from smach_recovery.task.recovery_state import RecoveryRuntime, Unavailable

from .test_machine import make_world


class FlaggingRobot:
    """TeleportRobot that raises a flag during the n-th trajectory of given nodes (a script)."""

    def __init__(self, robot, watch, script):
        self.robot, self.watch, self.script = robot, watch, list(script)   # [(node id, visit)]
        self.tag = 0
        self.visits = {}
        self.holds = 0
        self.preempted = []

    def __getattr__(self, name):
        return getattr(self.robot, name)

    def set_active_tag(self, tag):
        if 0 < tag < RECOVERY_TAG_BASE and self.tag not in (tag, RECOVERY_TAG_BASE + tag):
            self.visits[tag] = self.visits.get(tag, -1) + 1
        self.tag = tag
        self.robot.set_active_tag(tag)

    def hold(self):
        self.holds += 1

    def execute_trajectory(self, times, poses, timeout=None, preempt=None):
        key = (self.tag, self.visits.get(self.tag, 0))
        if key in self.script:
            self.script.remove(key)
            self.watch.post(AnomalyFlag(100.0 + len(self.preempted), self.tag, -50.0, -10.0))
            assert preempt is not None and preempt()
            self.preempted.append(key)
            half = len(poses) // 2
            self.robot.pose = poses[half].copy()
            return TrajectoryResult(PREEMPTED, self.robot.pose.copy(), "preempted")
        return self.robot.execute_trajectory(times, poses, timeout)


class ScriptedClassifier:
    def __init__(self, answers):
        self.answers = list(answers)      # label, (label, returned), or an exception to raise
        self.calls = []

    def classify(self, flag):
        self.calls.append(flag)
        a = self.answers.pop(0) if self.answers else "HC"
        if isinstance(a, Exception):
            raise a
        label, returned = a if isinstance(a, tuple) else (a, True)
        return ClassifiedAnomaly(label=label, confidence=0.9, best_label=label, signal_returned=returned,
                                 window_rows=800)


def own_behaviour(question):
    """An operator who always names the behaviour the anomaly happened in."""
    return {"target_behavior": question["behavior"]}


def machine(script, answers, modality="imperfect", oracle=None, cap=3, critic=None, hold_timeout=2.0,
            asking=own_behaviour, reenact_after_false_alarms=2):
    frames, robot, runtime = make_world(1)
    watch = FlagWatch()
    frobot = FlaggingRobot(robot, watch, script)
    watch.on_trip(lambda f: frobot.hold())
    runtime.robot = frobot
    runtime.goals.frames = frames
    graph = kitting_graph()
    clock = [0.0]
    stored = []
    runtime.recovery = RecoveryRuntime(
        watch=watch, classifier=ScriptedClassifier(answers), critic=critic or RecoveryCritic(graph),
        modality=modality, oracle=oracle, max_rounds_per_object=cap, hold_timeout=hold_timeout, retry_period=0.5,
        clock=lambda: clock[0], sleep=lambda s: clock.__setitem__(0, clock[0] + s),
        store_false_alarm=lambda f, c: stored.append(f), asking=asking,
        reenact_after_false_alarms=reenact_after_false_alarms)
    sm = build_state_machine(graph, runtime)
    ctx = TaskContext(objects_total=1)
    ud = smach.UserData()
    ud.context = ctx
    return sm, ud, ctx, frobot, runtime, stored


def test_hc_during_move_to_box_is_reenacted_and_the_task_completes():
    sm, ud, ctx, robot, runtime, _ = machine([(4, 0)], ["HC"])
    assert sm.execute(ud) == TASK_DONE, ctx.error
    assert robot.holds == 1 and robot.preempted == [(4, 0)]
    assert [h.node_id for h in ctx.history] == [1, 2, 3, 4, 4, 5]
    assert ctx.history[3].outcome == "anomaly"
    assert ANOMALY_TAG in robot.robot.tags
    (event,) = ctx.recoveries
    assert (event["label"], event["decision"], event["target"], event["result"]) == \
        ("HC", "reenact", "move_to_box", "resolved")
    assert event["flag"]["node_id"] == 4
    # the critic was told: nothing left to count
    assert runtime.recovery.critic.counts() == {}


def test_re_enactment_rejoins_the_nominal_path_through_a_recovery_transit():
    sm, ud, ctx, robot, _, _ = machine([(4, 0)], ["HC"])
    sm.execute(ud)
    # the arm stopped half-way; the re-enacted node is already on its nominal path (straight line
    # from 0.1 m above the goal): no transit.  OS re-picks from pick's entry node instead.
    sm, ud, ctx, robot, _, _ = machine([(4, 0)], ["OS"])
    assert sm.execute(ud) == TASK_DONE, ctx.error
    assert [h.node_id for h in ctx.history] == [1, 2, 3, 4, 2, 3, 4, 5]
    assert RECOVERY_TAG_BASE + 2 in robot.robot.tags      # transit from the box side onto the pick descent


def test_a_false_alarm_resumes_toward_the_same_goal_and_is_stored():
    sm, ud, ctx, robot, _, stored = machine([(3, 0)], [("unknown", True)])
    assert sm.execute(ud) == TASK_DONE, ctx.error
    assert [h.node_id for h in ctx.history] == [1, 2, 3, 3, 4, 5]
    assert ctx.history[2].goal == ctx.history[3].goal
    assert ctx.recoveries[0]["decision"] == "resume" and len(stored) == 1
    assert ctx.recoveries[0]["result"] == "resumed"


def test_an_unknown_window_whose_signal_did_not_return_is_reenacted_not_resumed():
    sm, ud, ctx, robot, _, stored = machine([(3, 0)], [("unknown", False)])
    assert sm.execute(ud) == TASK_DONE, ctx.error
    assert ctx.recoveries[0]["decision"] == "reenact" and stored == []


def test_a_misclassification_is_corrected_by_the_next_flag():
    # OS misread as HC at node 3: re-run node 3, flagged again, now OS: re-pick from node 2
    sm, ud, ctx, robot, _, _ = machine([(3, 0), (3, 1)], ["HC", "OS"])
    assert sm.execute(ud) == TASK_DONE, ctx.error
    assert [e["target"] for e in ctx.recoveries] == ["pick_to_pre_pick", "pre_pick_to_pick"]


def test_the_per_object_cap_halts_safely_instead_of_looping():
    script = [(4, v) for v in range(10)]
    sm, ud, ctx, robot, _, _ = machine(script, ["HC", "TC", "WC", "HC"], cap=3)
    assert sm.execute(ud) == TASK_FAILED
    assert len(ctx.recoveries) == 4 and ctx.recoveries[-1]["decision"] == "halt"
    assert "max_rounds_per_object 3" in ctx.error


def test_a_failed_classification_halts_with_the_reason_never_a_default_label():
    from smach_recovery.task.anomaly import ClassificationError
    sm, ud, ctx, robot, _, _ = machine([(4, 0)], [ClassificationError("the bundle has no class models")])
    assert sm.execute(ud) == TASK_FAILED
    assert ctx.recoveries[0]["label"] is None and "no class models" in ctx.error
    assert robot.holds == 1


def test_an_unavailable_classifier_is_retried_while_holding():
    sm, ud, ctx, robot, runtime, _ = machine([(4, 0)], [Unavailable("service down"), Unavailable("down"), "HC"])
    assert sm.execute(ud) == TASK_DONE, ctx.error
    assert len(runtime.recovery.classifier.calls) == 3


def test_an_unavailable_classifier_halts_after_the_hold_timeout():
    sm, ud, ctx, robot, runtime, _ = machine([(4, 0)], [Unavailable("down")] * 20, hold_timeout=2.0)
    assert sm.execute(ud) == TASK_FAILED
    assert "gave up" in ctx.error and 2 <= len(runtime.recovery.classifier.calls) <= 6


def test_perfect_modality_uses_the_true_class_but_still_asks_the_classifier():
    sm, ud, ctx, robot, runtime, _ = machine([(4, 0)], ["TC"], modality="perfect", oracle=lambda f: "HC")
    assert sm.execute(ud) == TASK_DONE, ctx.error
    e = ctx.recoveries[0]
    assert (e["label"], e["source"], e["classifier_label"]) == ("HC", "oracle", "TC")


def test_perfect_modality_needs_an_oracle():
    with pytest.raises(Exception, match="oracle"):
        RecoveryRuntime(watch=FlagWatch(), classifier=None, critic=None, modality="perfect")


def test_flag_watch_trips_only_for_the_armed_node():
    watch = FlagWatch(grace=0.5, clock=lambda: 0.0)
    tripped = []
    watch.on_trip(tripped.append)
    assert not watch.post(AnomalyFlag(1.0, 3, -5.0, -1.0))          # nothing armed
    watch.arm(2)
    assert not watch.post(AnomalyFlag(1.0, 3, -5.0, -1.0))          # another node
    assert watch.post(AnomalyFlag(1.1, 2, -5.0, -1.0)) and watch.tripped()
    assert not watch.post(AnomalyFlag(1.2, 2, -6.0, -1.0))          # already tripped
    assert len(tripped) == 1 and watch.flag().stamp == 1.1
    assert watch.stats["ignored_unarmed"] == 1 and watch.stats["ignored_other_node"] == 1
    watch.disarm()
    watch.arm(3)                                                      # the next node starts ...
    assert watch.post(AnomalyFlag(1.3, 2, -5.0, -1.0))               # ... a late flag of node 2 still trips


def test_flag_rejects_a_non_finite_stamp():
    with pytest.raises(ValueError, match="finite"):
        AnomalyFlag(float("nan"), 1, 0.0, 0.0)


def test_resumed_false_alarms_are_not_recovery_rounds_but_a_storm_of_them_halts():
    # (re-enacting repeated false alarms off: every `unknown` with its signal back is resumed)
    # three false alarms resumed on the way to the box, then a real push: still recovered (the
    # per-object cap of 3 counts recoveries, not resumes)
    sm, ud, ctx, robot, _, stored = machine([(4, 0), (4, 1), (4, 2), (4, 3)],
                                            [("unknown", True)] * 3 + ["HC"], cap=3, reenact_after_false_alarms=0)
    assert sm.execute(ud) == TASK_DONE, ctx.error
    assert [e["decision"] for e in ctx.recoveries] == ["resume"] * 3 + ["reenact"] and len(stored) == 3
    # false alarms without end: after max_resumes_in_a_row (5) resumes with no milestone, halt
    sm, ud, ctx, robot, _, _ = machine([(4, v) for v in range(10)], [("unknown", True)] * 10, cap=3,
                                       reenact_after_false_alarms=0)
    assert sm.execute(ud) == TASK_FAILED
    assert [e["decision"] for e in ctx.recoveries] == ["resume"] * 5 + ["halt"]
    assert "max_resumes_in_a_row 5" in ctx.recoveries[-1]["reason"]


def test_a_false_alarm_that_keeps_coming_back_in_one_run_is_re_enacted():
    # the default: after 2 resumed false alarms in this run of move-to-box, its third `unknown`
    # (signal back) is not a transient -- the critic re-enacts the node; the re-run succeeds
    sm, ud, ctx, robot, runtime, stored = machine([(4, 0), (4, 1), (4, 2)], [("unknown", True)] * 3, cap=3)
    assert sm.execute(ud) == TASK_DONE, ctx.error
    assert [e["decision"] for e in ctx.recoveries] == ["resume", "resume", "reenact"] and len(stored) == 2
    last = ctx.recoveries[-1]
    assert last["repeated_false_alarm"] == 2 and last["target"] == "move_to_box"
    assert "not a transient" in last["reason"] and "reenact_after_false_alarms 2" in last["reason"]
    assert last["result"] == "resolved"
    assert ctx.false_alarms_this_run == {}                         # the milestone cleared the count
    # false alarms counted per node: one at pick-to-pre-pick, two in the run of move-to-box, one at
    # place -- each resumed
    sm, ud, ctx, robot, _, stored = machine([(3, 0), (4, 0), (4, 1), (5, 0)], [("unknown", True)] * 4, cap=3)
    assert sm.execute(ud) == TASK_DONE, ctx.error
    assert [e["decision"] for e in ctx.recoveries] == ["resume", "resume", "resume", "resume"]
    # a re-enacted `unknown` that keeps coming back is persistent (the paper's rule: two unresolved
    # re-enactments): a demonstration is asked for -- here nobody can teach, so the task stops
    sm, ud, ctx, robot, _, _ = machine([(4, v) for v in range(10)], [("unknown", True)] * 10, cap=3)
    assert sm.execute(ud) == TASK_FAILED
    assert [e["decision"] for e in ctx.recoveries] == ["resume", "resume", "reenact", "reenact", "teach"]
    assert "nominal_node_4_anomaly_type_unknown" in ctx.recoveries[-1]["reason"]


def test_reenact_after_false_alarms_must_be_a_count():
    for bad in (-1, True):
        with pytest.raises(Exception, match="reenact_after_false_alarms"):
            RecoveryRuntime(watch=FlagWatch(), classifier=None, critic=None, reenact_after_false_alarms=bad)


class BlockedRobot(FlaggingRobot):
    """A trajectory that the arm cannot finish (an obstacle the detector did not flag): aborted."""

    def __init__(self, robot, watch, blocked):
        super().__init__(robot, watch, [])
        self.blocked = list(blocked)           # [(node id, visit)]

    def execute_trajectory(self, times, poses, timeout=None, preempt=None):
        key = (self.tag, self.visits.get(self.tag, 0))
        if key in self.blocked:
            self.blocked.remove(key)
            self.robot.pose = poses[len(poses) // 3].copy()
            return TrajectoryResult(ABORTED, self.robot.pose.copy(), "did not reach its last waypoint")
        return self.robot.execute_trajectory(times, poses, timeout)


def blocked_machine(answers, blocked):
    """``machine`` whose robot cannot finish the trajectories of ``blocked`` ([(node, visit)])."""
    _sm, ud, ctx, robot, runtime, stored = machine([], answers)
    robot = BlockedRobot(robot.robot, runtime.recovery.watch, blocked)
    runtime.recovery.watch.on_trip(lambda f: robot.hold())
    runtime.robot = robot
    return build_state_machine(kitting_graph(), runtime), ud, ctx, runtime, stored


def test_a_blocked_trajectory_the_detector_missed_is_handled_as_an_anomaly():
    sm, ud, ctx, runtime, _ = blocked_machine(["WC"], [(4, 0)])
    assert sm.execute(ud) == TASK_DONE, ctx.error
    (event,) = ctx.recoveries
    assert event["flag"]["source"] == "blocked_trajectory" and event["flag"]["score"] is None
    assert (event["node_id"], event["label"], event["decision"], event["result"]) == (4, "WC", "reenact", "resolved")
    # without the recovery loop an aborted trajectory still fails the node, as before
    frames, robot2, runtime2 = make_world(1)
    runtime2.robot = BlockedRobot(robot2, FlagWatch(), [(4, 0)])
    runtime2.goals.frames = frames
    ctx2 = TaskContext(objects_total=1)
    ud2 = smach.UserData()
    ud2.context = ctx2
    assert build_state_machine(kitting_graph(), runtime2).execute(ud2) == TASK_FAILED
    assert "aborted" in ctx2.error


def test_a_pair_without_a_policy_asks_the_operator_and_the_answer_becomes_its_policy():
    questions = []

    def operator(question):
        questions.append(question)
        return {"target_behavior": 3}

    critic = RecoveryCritic(kitting_graph())          # the paper's table: nothing for (3, WC)
    sm, ud, ctx, robot, runtime, _ = machine([(4, 0), (4, 1)], ["WC", "WC"], critic=critic, asking=operator)
    assert sm.execute(ud) == TASK_DONE, ctx.error
    (q,) = questions                                  # the second WC has a policy now: not asked again
    assert (q["node"], q["label"], q["behavior"], q["key"]) == ("move_to_box", "WC", 3, "nominal_node_4_anomaly_type_WC")
    assert q["behaviors"] == {"1": "move_to_pre_pick", "2": "pre_pick_to_pick", "3": "move_to_box", "4": "place"}
    first, second = ctx.recoveries
    assert first["asked"] and first["answer"] == {"teach": False, "target_behavior": 3}
    assert (first["decision"], first["target"]) == ("reenact", "move_to_box")
    assert "operator chose behaviour 3" in first["reason"]
    assert not second.get("asked") and second["decision"] == "reenact"
    assert critic.policy.counts(3, "WC") == {3: 1}


def test_ask_without_an_operator_or_with_a_bad_answer_halts_with_the_reason():
    sm, ud, ctx, *_ = machine([(4, 0)], ["WC"], critic=RecoveryCritic(kitting_graph()), asking=None)
    assert sm.execute(ud) == TASK_FAILED
    assert "no operator to ask" in ctx.error
    sm, ud, ctx, *_ = machine([(4, 0)], ["WC"], critic=RecoveryCritic(kitting_graph()),
                              asking=lambda q: {"target_behavior": 9})
    assert sm.execute(ud) == TASK_FAILED
    assert "the answer was not taken" in ctx.error and "one of [1, 2, 3, 4]" in ctx.error


def test_an_empty_hand_is_picked_again_instead_of_re_running_a_node_that_carries_the_object():
    from smach_recovery.task.interfaces import GripperResult

    sm, ud, ctx, robot, runtime, _ = machine([(4, 0)], ["HC"])
    closes = []                                     # the object slips out unseen after the first pick
    robot.gripper_state = lambda: GripperResult(0.0, len(closes) != 1, "")
    real_set = robot.robot.set_gripper

    def set_gripper(width, timeout=None):
        if width <= 0.01:
            closes.append(width)
        return real_set(width, timeout)
    robot.robot.set_gripper = set_gripper
    assert sm.execute(ud) == TASK_DONE, ctx.error
    (event,) = ctx.recoveries
    assert event["empty_hand"] and (event["decision"], event["target"]) == ("reenact", "pre_pick_to_pick")
    assert "the gripper holds nothing" in event["reason"]
    assert [h.node_id for h in ctx.history] == [1, 2, 3, 4, 2, 3, 4, 5]
    # with the check off, the flagged node is re-run as the critic said
    sm, ud, ctx, robot, runtime, _ = machine([(4, 0)], ["HC"])
    robot.gripper_state = lambda: GripperResult(0.0, False, "")
    runtime.recovery.check_grip = False
    assert sm.execute(ud) == TASK_DONE, ctx.error
    assert ctx.recoveries[0]["target"] == "move_to_box" and not ctx.recoveries[0].get("empty_hand")


def test_a_blocked_trajectory_is_never_resumed_as_a_false_alarm():
    """The arm stood still against what stopped it: the classifier's window looks quiet at its
    end, but resuming would only push again -- it is re-enacted."""
    sm, ud, ctx, runtime, stored = blocked_machine([("unknown", True)], [(4, 0)])
    assert sm.execute(ud) == TASK_DONE, ctx.error
    (event,) = ctx.recoveries
    assert event["flag"]["source"] == "blocked_trajectory" and event["classifier_label"] == "unknown"
    assert event["decision"] == "reenact" and stored == []


def test_dispatches_to_a_learned_adaptive_node_and_a_teaching_do_not_use_up_the_per_object_cap():
    """Exp. 6 AOA's first object: pick's TC goes to its adaptive node every time (the graph's own
    path), and learning a node is progress; only the re-enactments in between count."""
    from smach_recovery.task.recovery_state import AnomalyHandling

    graph = kitting_graph()
    node6 = graph.add_adaptive("pre_pick_to_pick", "TC", "pre_pick_to_pick", [0, 0, 0, 1, 0, 0, 0])
    critic = RecoveryCritic(graph)
    ctx = TaskContext(objects_total=1)
    rec = RecoveryRuntime(watch=FlagWatch(), classifier=ScriptedClassifier(["TC"] * 9), critic=critic,
                          modality="imperfect", max_rounds_per_object=3, clock=lambda: 0.0, sleep=lambda s: None)

    class _Runtime:
        recovery = rec
        goals = None
        robot = type("R", (), {"set_active_tag": lambda self, t: None})()

        def shutdown_requested(self):
            return False

    handling = AnomalyHandling(graph, _Runtime())
    ud = smach.UserData()
    ud.context = ctx
    outcomes = []
    for _ in range(4):          # pick -> adapt, node 6 -> re-enact, pick -> adapt, node 6 -> re-enact
        for node in ("pre_pick_to_pick", node6.name):
            spec = graph.nodes[node]
            ctx.anomaly = {"flag": AnomalyFlag(1.0, spec.node_id, -50.0, -10.0), "node": node,
                           "node_id": spec.node_id, "goal": None, "time": 1.0}
            outcomes.append((handling.execute(ud), ctx.recoveries[-1]["decision"], ctx.rounds_this_object))
            if outcomes[-1][0] == "halt":
                break
        if outcomes[-1][0] == "halt":
            break
    assert outcomes[:2] == [(node6.name, "adapt", 0), ("move_to_pre_pick", "reenact", 1)]
    assert outcomes[2] == (node6.name, "adapt", 1)
    # three rounds allowed, two re-enactments used: the pair's own bound decides -- (node 6, TC)
    # re-enacted, re-enacted, then persistent -> teach
    # (nobody to teach here: the robot holds)
    assert [o[1] for o in outcomes] == ["adapt", "reenact", "adapt", "reenact", "adapt", "teach"]


def test_a_cause_misread_between_reruns_is_taught_under_the_label_seen_most_with_node_persistence():
    """RecoveryCritic(persistence="node"): pick's flags read TC, TC, HC -- the third is persistent
    and the demonstration is requested (and the node named, the outcome kept) for TC, not for
    the anomaly's own reading of the moment."""
    from smach_recovery.task.recovery_state import GRAPH_GROWN, AnomalyHandling

    graph = kitting_graph()
    requests = []

    class Teaching:
        def request(self, node, label, parent_goal, pose, reason):
            requests.append((node, label))
            return (node, label)

        def teach(self, request):
            return graph.add_adaptive(request[0], request[1], "pre_pick_to_pick", [0, 0, 0, 1, 0, 0, 0])

    rec = RecoveryRuntime(watch=FlagWatch(), classifier=ScriptedClassifier(["TC", "HC", "HC"]),
                          critic=RecoveryCritic(graph, persistence="node"), modality="imperfect",
                          max_rounds_per_object=4, clock=lambda: 0.0, sleep=lambda s: None, teaching=Teaching())

    class _Runtime:
        recovery = rec
        goals = None
        robot = type("R", (), {"set_active_tag": lambda self, t: None, "current_pose": lambda self: np.zeros(7)})()

        def shutdown_requested(self):
            return False

    handling = AnomalyHandling(graph, _Runtime())
    ud = smach.UserData()
    ctx = ud.context = TaskContext(objects_total=1)
    spec = graph.nodes["pre_pick_to_pick"]
    outs = []
    for label in ("TC", "TC", "HC"):
        rec.classifier.answers = [label]
        ctx.anomaly = {"flag": AnomalyFlag(1.0, spec.node_id, -50.0, -10.0), "node": spec.name,
                       "node_id": spec.node_id, "goal": np.zeros(7), "time": 1.0}
        outs.append(handling.execute(ud))
    assert [e["decision"] for e in ctx.recoveries] == ["reenact", "reenact", "teach"]
    assert outs[-1] == GRAPH_GROWN
    assert requests == [("pre_pick_to_pick", "TC")]
    assert ctx.recoveries[-1]["label"] == "HC" and ctx.recoveries[-1]["decided_label"] == "TC"
    assert ctx.unresolved["pre_pick_to_pick"] == "TC"
    assert "nominal_node_2_anomaly_type_TC" in graph.nodes
