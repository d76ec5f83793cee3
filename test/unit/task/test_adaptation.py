"""Adaptive nodes: graph insertion and nesting, key lookup, goal transforms, inherited policies,
the learned-graph store (interrupted writes included) and teaching from one demonstration."""

import json
import os

import numpy as np
import pytest

from smach_recovery import io as sio
from smach_recovery.errors import DataError, ModelFileError
from smach_recovery.geometry import pose_compose, quat_from_axis_angle, quat_multiply
from smach_recovery.recovery import ADAPT, REENACT, TEACH, RecoveryCritic
from smach_recovery.skills import ScriptedTeacher, SkillLibrary
from smach_recovery.task.adaptation import (Demonstration, Teaching, TeachingCancelled, check_demonstration,
                                            conservative_reference, parse_conservative_reference)
from smach_recovery.task.errors import GraphError
from smach_recovery.task.context import TaskContext
from smach_recovery.task.graph import TASK_DONE, adaptive_key
from smach_recovery.task.kitting import kitting_graph
from smach_recovery.task.machine import NodeRuntime, NominalNode
from smach_recovery.task.store import GraphStore, LayeredSkills

IDENTITY = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def _pose(x, y, z, q=DOWN):
    return np.r_[x, y, z, q]


# ----------------------------------------------------------------------------- the graph
def test_an_adaptive_node_is_a_branch_to_the_parents_milestone_named_by_its_key():
    g = kitting_graph()
    spec = g.add_adaptive("pre_pick_to_pick", "TC", "turned_pick", [0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 1.0])
    assert spec.name == adaptive_key(2, "TC") == "nominal_node_2_anomaly_type_TC"
    assert spec.node_id == 6 and spec.kind == "adaptive" and spec.parent == "pre_pick_to_pick"
    assert spec.successors == ["pick_to_pre_pick"]                 # ends where the parent ends
    assert spec.behavior == 2 and spec.goal_rule == "pick" and spec.on_exit_gripper == "close"
    assert g.node(6) is spec and g.depth(spec.name) == 1 and g.nominal_root(spec.name).name == "pre_pick_to_pick"
    g.validate()
    with pytest.raises(GraphError, match="already has the adaptive node"):
        g.add_adaptive(2, "TC", "again", IDENTITY)
    with pytest.raises(GraphError, match="7 finite numbers"):
        g.add_adaptive(2, "WC", "bad", [0.0, 1.0])
    # place's adaptive node keeps the successor rule that ends the task
    last = g.add_adaptive("place", "TC", "shifted_place", IDENTITY)
    assert last.successors == ["move_to_pre_pick", TASK_DONE] and last.successor_rule == "until_all_packed"


def test_an_anomaly_during_an_adaptive_node_nests_a_new_layer():
    g = kitting_graph()
    first = g.add_adaptive("move_to_box", "WC", "over_the_flap", IDENTITY)
    second = g.add_adaptive(first.name, "HC", "nested", IDENTITY)
    assert second.name == f"nominal_node_{first.node_id}_anomaly_type_HC" and second.parent == first.name
    assert g.depth(second.name) == 2 and g.nominal_root(second.name).name == "move_to_box"
    assert second.successors == ["place"] and second.behavior == 3
    back = type(g).from_dict(json.loads(json.dumps(g.to_dict())))
    assert back.node(second.node_id).goal_transform == IDENTITY and back.node(second.name).parent == first.name


def test_the_critic_dispatches_by_key_and_adaptive_nodes_inherit_the_parents_policies():
    g = kitting_graph()
    critic = RecoveryCritic(g)
    assert critic.decide("pre_pick_to_pick", "TC").action == REENACT      # accidental first
    assert critic.decide("pre_pick_to_pick", "TC").action == REENACT
    d = critic.decide("pre_pick_to_pick", "TC")
    assert d.action == TEACH and d.key == "nominal_node_2_anomaly_type_TC"
    spec = g.add_adaptive("pre_pick_to_pick", "TC", "turned_pick", IDENTITY)
    critic.adaptive_learned(spec.name)
    d = critic.decide("pre_pick_to_pick", "TC")
    assert d.action == ADAPT and d.target == spec.name and d.target_node_id == spec.node_id
    # an anomaly during the adaptive node: the parent's behaviour's policies (the paper's table)
    hc = critic.decide(spec.name, "HC")
    assert hc.action == REENACT and hc.target == spec.name           # (2, HC) -> 2: re-run itself
    tc = critic.decide(spec.name, "TC")
    assert tc.action == REENACT and tc.target == "move_to_pre_pick"   # (2, TC) -> 1: the nominal entry
    assert critic.entry_node(2) == "pre_pick_to_pick"                   # entries are nominal nodes


class _Goals:
    def __init__(self, goal):
        self.value = np.asarray(goal, float)

    def goal(self, rule, ctx, what=""):
        if rule == "pick" and ctx is not None:          # as PickGoal: the grasp it gives
            ctx.grasp_pose, ctx.grasp_turn = self.value.copy(), 0.0
        return self.value.copy()


def test_an_adaptive_goal_follows_the_parents_live_goal():
    g = kitting_graph()
    turn = quat_from_axis_angle([0.0, 0.0, 1.0], np.pi / 2)
    transform = np.r_[0.0, 0.0, -0.02, turn]               # taught: 2 cm further along tool z, wrist turned
    spec = g.add_adaptive("pre_pick_to_pick", "TC", "turned_pick", transform)
    goals = _Goals(_pose(0.7, 0.1, 0.05))
    node = NominalNode(spec, NodeRuntime(robot=None, goals=goals, skills=None))
    ctx = TaskContext(objects_total=1)
    got = node.get_pose_goal(ctx)
    assert np.allclose(got, pose_compose(goals.value, transform))
    assert got[2] == pytest.approx(0.07)                    # tool z points down: -2 cm along it is up
    # the grasp made is the adapted one: the lift after it hovers above it, wrist still turned,
    # and the box and place goals keep the turn
    assert np.allclose(ctx.grasp_pose, got)
    assert abs(ctx.grasp_turn) == pytest.approx(np.pi / 2)      # about tool z (pointing down): -pi/2 about base z
    # the object moved and turned: the taught correction moves and turns with it
    yaw = quat_from_axis_angle([0.0, 0.0, 1.0], 0.4)
    goals.value = _pose(0.6, -0.1, 0.05, quat_multiply(yaw, DOWN))
    assert np.allclose(node.get_pose_goal(ctx), pose_compose(goals.value, transform))


# ----------------------------------------------------------------------------- the store
def test_the_store_keeps_every_revision_and_reloads_the_grown_graph(tmp_path):
    store = GraphStore(tmp_path / "learned")
    assert not store.exists() and store.revision() == 0
    assert store.load(default=kitting_graph).nodes.keys() == kitting_graph().nodes.keys()
    with pytest.raises(ModelFileError, match="no learned graph"):
        store.read()
    g = kitting_graph()
    assert store.save(g, note="bootstrap") == 1
    g.add_adaptive("move_to_box", "WC", "over_the_flap", IDENTITY)
    assert store.save(g, note="learned") == 2
    assert store.revisions() == [1, 2] and store.revision() == 2
    again = GraphStore(tmp_path / "learned").load()
    assert "nominal_node_4_anomaly_type_WC" in again.nodes
    old, record = store.read(revision=1)
    assert "nominal_node_4_anomaly_type_WC" not in old.nodes and record["note"] == "bootstrap"


def test_a_kill_mid_write_leaves_the_previous_graph_loadable(tmp_path, monkeypatch):
    store = GraphStore(tmp_path / "learned")
    g = kitting_graph()
    store.save(g)
    g.add_adaptive("move_to_box", "WC", "over_the_flap", IDENTITY)
    real = sio.atomic_write_bytes

    def killed_during_rename(path, data):             # the new graph.json is written, never renamed
        if os.path.basename(path) == "graph.json":
            tmp = os.path.join(os.path.dirname(path), ".graph.json.killed.tmp")
            with open(tmp, "wb") as handle:
                handle.write(data[: len(data) // 2])  # half a file, as a kill would leave it
            raise KeyboardInterrupt("killed")
        return real(path, data)

    monkeypatch.setattr(sio, "atomic_write_bytes", killed_during_rename)
    with pytest.raises(KeyboardInterrupt):
        store.save(g, note="interrupted")
    monkeypatch.setattr(sio, "atomic_write_bytes", real)
    current = GraphStore(tmp_path / "learned").load()
    assert "nominal_node_4_anomaly_type_WC" not in current.nodes          # the previous revision, whole
    assert GraphStore(tmp_path / "learned").save(g, note="again") == 3     # numbering goes on after the history


def test_an_unreadable_current_file_falls_back_to_the_newest_good_revision(tmp_path):
    warnings = []
    store = GraphStore(tmp_path / "learned", warn=warnings.append)
    g = kitting_graph()
    store.save(g)
    g.add_adaptive("move_to_box", "WC", "over_the_flap", IDENTITY)
    store.save(g)
    with open(store.current_path, "w") as handle:
        handle.write("{ not json")
    got = store.load()
    assert "nominal_node_4_anomaly_type_WC" in got.nodes
    assert warnings and "using revision 2" in warnings[0] and "not valid JSON" in warnings[0]
    for rev in store.revisions():
        with open(store._revision_file(rev), "w") as handle:
            handle.write("[]")
    with pytest.raises(ModelFileError, match="corrupt"):
        store.load()


def test_layered_skills_prefer_the_learned_library(tmp_path):
    from smach_recovery.skills import CartesianSkill

    times = np.linspace(0.0, 1.0, 101)
    poses = np.array([_pose(0.5 + 0.1 * t, 0.0, 0.2) for t in times])
    learned, nominal = SkillLibrary(tmp_path / "learned"), SkillLibrary(tmp_path / "nominal")
    nominal.save(CartesianSkill.learn("move_to_box", times, poses))
    nominal.save(CartesianSkill.learn("place", times, poses))
    layered = LayeredSkills(learned, nominal)
    assert layered.names() == ["move_to_box", "place"]                    # no learned library yet
    learned.save(CartesianSkill.learn("move_to_box", times, poses[::-1].copy()))
    assert layered.load("move_to_box").start[0] == pytest.approx(0.6, abs=1e-3)   # the learned one
    assert layered.load("place").start[0] == pytest.approx(0.5, abs=1e-3)


# ----------------------------------------------------------------------------- teaching
def _smooth_demo(seed=0, start=None, goal=None):
    start = _pose(0.6, -0.3, 0.10) if start is None else start
    goal = _pose(0.7, 0.2, 0.04) if goal is None else goal
    t, p = ScriptedTeacher(seed).demonstrate("move_to_box", start, goal, wall_top_z=0.25)
    return Demonstration(t, p, source="test")


def test_demonstrations_too_short_or_too_jerky_are_refused_with_the_reason():
    check_demonstration(_smooth_demo())
    t = np.linspace(0.0, 0.3, 31)
    with pytest.raises(DataError, match="too short"):
        check_demonstration(Demonstration(t, np.array([_pose(0.5 + 0.1 * x, 0.0, 0.2) for x in t])))
    demo = _smooth_demo()
    jolt = demo.poses.copy()
    jolt[len(jolt) // 2:, 0] += 0.05                                    # a 5 cm jump in one sample
    with pytest.raises(DataError, match="too jerky"):
        check_demonstration(Demonstration(demo.times, jolt))
    bad = demo.poses.copy()
    bad[3, 1] = np.nan
    with pytest.raises(DataError):
        check_demonstration(Demonstration(demo.times, bad))


def _request(teaching, node="move_to_box", label="WC"):
    return teaching.request(node, label, parent_goal=_pose(0.7, 0.2, 0.04), start_pose=_pose(0.6, -0.3, 0.10))


def test_teaching_learns_the_node_stores_skill_and_graph_and_refuses_bad_demos(tmp_path):
    g = kitting_graph()
    store = GraphStore(tmp_path / "learned")
    end = _pose(0.72, 0.18, 0.07)                       # the operator ended off the parent's goal
    demos = [Demonstration(np.linspace(0, 0.2, 21), np.tile(_pose(0.6, -0.3, 0.1), (21, 1))),
             _smooth_demo(goal=end)]
    announced = []
    teaching = Teaching(g, operator=lambda req: demos.pop(0), store=store, on_announce=announced.append,
                        introspection=lambda req, demo, spec: conservative_reference(4, -123.4))
    spec = teaching.teach(_request(teaching))
    assert spec.name == "nominal_node_4_anomaly_type_WC" and spec.node_id == 6 and spec.parent == "move_to_box"
    assert announced[0]["key"] == spec.name and "persists" in announced[0]["message"]
    assert len(teaching.log[0]["refused"]) == 1 and "too short" in teaching.log[0]["refused"][0]
    # the goal transform takes the parent's goal to the demonstration's last pose
    assert np.allclose(pose_compose(_pose(0.7, 0.2, 0.04), spec.goal_transform)[:3], end[:3], atol=1e-6)
    assert not np.allclose(spec.goal_transform, IDENTITY)
    reloaded = GraphStore(tmp_path / "learned").load()
    assert reloaded.node(spec.name).introspection_model == "conservative:4:-123.4"
    assert parse_conservative_reference(reloaded.node(spec.name).introspection_model) == (4, -123.4)
    skill = SkillLibrary(store.skills_path).load(spec.name)
    assert skill.adaptive_goal is not None and np.allclose(skill.adaptive_goal.to_list(), spec.goal_transform)
    assert SkillLibrary(store.skills_path).info(spec.name)["metadata"]["label"] == "WC"


def test_a_cancelled_or_unlearnable_teaching_changes_nothing(tmp_path):
    g = kitting_graph()
    store = GraphStore(tmp_path / "learned")

    def cancel(_req):
        raise TeachingCancelled("the operator pressed cancel")

    teaching = Teaching(g, operator=cancel, store=store)
    with pytest.raises(TeachingCancelled, match="cancel"):
        teaching.teach(_request(teaching))
    still = Demonstration(np.linspace(0, 0.2, 21), np.tile(_pose(0.6, -0.3, 0.1), (21, 1)))
    teaching = Teaching(g, operator=lambda req: still, store=store, attempts=2)
    with pytest.raises(DataError, match="no demonstration could be learned in 2 attempts"):
        teaching.teach(_request(teaching))
    assert set(g.nodes) == set(kitting_graph().nodes) and not store.exists()
    assert not SkillLibrary(store.skills_path).exists()


def test_a_demonstration_that_cannot_be_read_is_asked_for_again(tmp_path):
    g = kitting_graph()
    answers = [DataError("demonstration bag x.bag: cannot open bag"), _smooth_demo()]

    def operator(_req):
        a = answers.pop(0)
        if isinstance(a, Exception):
            raise a
        return a

    teaching = Teaching(g, operator=operator, store=GraphStore(tmp_path / "learned"))
    spec = teaching.teach(_request(teaching))
    assert spec.name in g.nodes and "cannot open bag" in teaching.log[0]["refused"][0]


def test_the_skill_starts_where_the_operator_has_pulled_the_arm_off_what_it_pressed_on():
    from smach_recovery.task.adaptation import RELEASE_DISTANCE, without_release

    times = np.linspace(0.0, 3.0, 301)
    poses = np.tile(_pose(0.7, 0.2, 0.04), (301, 1))
    poses[:, 2] += np.clip(times - 0.5, 0.0, None) * 0.05         # held still 0.5 s, then up at 5 cm/s
    t, p, trimmed = without_release(times, poses)
    assert trimmed == pytest.approx(0.5 + RELEASE_DISTANCE / 0.05, abs=0.011)
    assert t[0] == 0.0 and np.isclose(t[-1], 3.0 - trimmed) and np.allclose(p[-1], poses[-1])
    assert np.linalg.norm(p[0, :3] - poses[0, :3]) >= RELEASE_DISTANCE
    # an arm that never gets that far from its start is left as it is
    small = poses.copy()
    small[:, 2] = poses[0, 2] + 0.001 * times
    t2, p2, trimmed2 = without_release(times, small)
    assert trimmed2 == 0.0 and t2 is times and p2 is small


# ----------------------------------------------------------------------------- Exp. 6 AOA parts
def test_a_nested_adaptive_node_turns_its_parents_live_goal_not_the_rules():
    """N_ijk's parent's live goal is N_ij's goal (the rule's pose turned by N_ij's transform):
    its own transform applies to that (paper Appendix A)."""
    from smach_recovery.task.machine import build_state_machine

    g = kitting_graph()
    turn = np.r_[0.0, 0.0, 0.0, quat_from_axis_angle([0.0, 0.0, 1.0], np.pi / 2)]
    first = g.add_adaptive("pre_pick_to_pick", "TC", "turned_pick", turn)
    shift = np.r_[0.0, 0.01, 0.0, 1.0, 0.0, 0.0, 0.0]
    second = g.add_adaptive(first.name, "TC", "slid_pick", shift)
    goals = _Goals(_pose(0.7, 0.1, 0.05))
    sm = build_state_machine(g, NodeRuntime(robot=None, goals=goals, skills=None), validate=False)
    node = sm.get_children()[second.name]
    got = node.get_pose_goal(TaskContext(objects_total=1))
    assert np.allclose(got, pose_compose(pose_compose(goals.value, turn), shift))
    assert not np.allclose(got, pose_compose(goals.value, shift))


def _descent(width, start=(0.6, 0.1, 0.12), goal=(0.62, 0.1, 0.05)):
    t, p = ScriptedTeacher(0).demonstrate("pre_pick_to_pick", _pose(*start), _pose(*goal))
    return Demonstration(t, p, source="test", gripper_width=width)


def test_a_grasp_demonstrated_with_the_fingers_held_narrower_gives_the_node_that_opening(tmp_path):
    g = kitting_graph()
    narrow = _descent(0.072)
    teaching = Teaching(g, operator=lambda req: narrow, store=GraphStore(tmp_path / "learned"), open_width=0.1)
    spec = teaching.teach(teaching.request("pre_pick_to_pick", "TC", _pose(0.62, 0.1, 0.05), _pose(0.6, 0.1, 0.12)))
    assert spec.gripper_width == pytest.approx(0.072) and spec.on_enter_gripper == "open"
    assert teaching.log[0]["gripper_width"] == pytest.approx(0.072)
    assert GraphStore(tmp_path / "learned").load().node(spec.name).gripper_width == pytest.approx(0.072)
    # learned in its goal's yaw frame: the sideways part turns with the next object's grasp
    assert SkillLibrary(GraphStore(tmp_path / "learned").skills_path).load(spec.name).frame == "goal_yaw"
    # a nested node inherits the opening unless its own demonstration changes it
    nested = g.add_adaptive(spec.name, "HC", "again", IDENTITY)
    assert nested.gripper_width == pytest.approx(0.072) and nested.on_enter_gripper == "open"
    # the fingers as they were (within 5 mm), or a node that carries the object: no opening of its own
    same = _descent(0.097)
    t2 = Teaching(kitting_graph(), operator=lambda req: same, open_width=0.1)
    assert t2.demonstrated_opening(t2.request("pre_pick_to_pick", "TC", _pose(0.6, 0.1, 0.05), _pose(0.6, 0.1, 0.1)),
                                   same) is None
    held = _smooth_demo()
    held.gripper_width = 0.06
    assert t2.demonstrated_opening(_request(t2), held) is None          # move-to-box: the object's width
    bad = _descent(-0.2)
    with pytest.raises(DataError, match="not an opening"):
        t2.demonstrated_opening(t2.request("pre_pick_to_pick", "TC", _pose(0.6, 0.1, 0.05), _pose(0.6, 0.1, 0.1)), bad)


def test_gripper_width_is_checked_in_a_graph_file():
    g = kitting_graph()
    data = g.to_dict()
    data["nodes"][1]["gripper_width"] = 0.9
    with pytest.raises(ModelFileError, match="gripper_width must be an opening"):
        type(g).from_dict(data)
    data["nodes"][1]["gripper_width"] = 0.07
    assert type(g).from_dict(data).node(2).gripper_width == 0.07
    old = g.to_dict()
    for n in old["nodes"]:
        n.pop("gripper_width")                                  # a graph written before the field existed
    assert type(g).from_dict(old).node(2).gripper_width is None
