import numpy as np
import pytest

from smach_recovery.task.context import TaskContext
from smach_recovery.task.errors import GraphError
from smach_recovery.task.goals import GoalProvider
from smach_recovery.task.graph import TASK_DONE, TASK_FAILED
from smach_recovery.task.kitting import KITTING_SKILLS, kitting_graph
from smach_recovery.task.machine import NodeRuntime, NominalNode, build_state_machine

from .helpers import DictFrames, LineLibrary, TeleportRobot, cell, pose


def make_world(n_objects=2):
    frames = DictFrames({"packaging_box": pose(0.60, -0.55, -0.20, [1, 0, 0, 0])})
    ys = np.linspace(-0.05, 0.3, n_objects)
    for i, y in enumerate(ys):
        frames.poses[f"object_o{i}"] = pose(0.7, y, -0.14, [1, 0, 0, 0])
    robot = TeleportRobot(frames, pose(0.6, -0.2, 0.15))
    goals = GoalProvider(frames, cell(), wait_for_object=0.0)
    runtime = NodeRuntime(robot=robot, goals=goals, skills=LineLibrary(KITTING_SKILLS))
    return frames, robot, runtime


def test_kitting_machine_packs_every_object_in_order():
    frames, robot, runtime = make_world(2)
    sm = build_state_machine(kitting_graph(), runtime)
    ctx = TaskContext(objects_total=2)
    outcome = sm.execute(_ud(ctx))
    assert outcome == TASK_DONE, ctx.error
    assert ctx.packed_objects == ["o0", "o1"]          # right to left
    assert [r.node_id for r in ctx.history] == [1, 2, 3, 4, 5] * 2
    # the robot announced every node and went idle between them
    assert robot.tags[:4] == [1, 0, 2, 0]
    # both objects ended in box slots 0 and 1
    np.testing.assert_allclose(frames.poses["object_o0"][:2], [0.52, -0.61], atol=1e-6)


def _ud(ctx):
    import smach
    ud = smach.UserData()
    ud.context = ctx
    return ud


def test_nominal_node_exposes_the_paper_members():
    _, _, runtime = make_world(1)
    g = kitting_graph()
    node = NominalNode(g.node(5), runtime)
    assert node.node_id == 5
    assert node.get_dmp_model().duration == 1.0
    ctx = TaskContext(objects_total=1, objects_packed=1)
    assert node.determine_successor(ctx) == TASK_DONE
    ctx.objects_packed = 0
    assert node.determine_successor(ctx) == "move_to_pre_pick"


def test_air_grasp_fails_the_node_with_a_message():
    frames, robot, runtime = make_world(1)
    robot.set_gripper = lambda width, timeout=None: type("G", (), {"width": 0.0, "gripping": False})()
    sm = build_state_machine(kitting_graph(), runtime)
    ctx = TaskContext(objects_total=1)
    assert sm.execute(_ud(ctx)) == TASK_FAILED
    assert "without gripping 'o0'" in ctx.error


def test_missing_skill_is_caught_before_running():
    _, _, runtime = make_world(1)
    runtime.skills = LineLibrary(KITTING_SKILLS[:-1])
    with pytest.raises(GraphError, match="needs skill 'place'"):
        build_state_machine(kitting_graph(), runtime)


def test_speed_limit_stretches_the_duration():
    _, _, runtime = make_world(1)
    runtime.max_linear_speed = 0.1
    node = NominalNode(kitting_graph().node(1), runtime)
    times, poses = node.plan(pose(0.6, -0.2, 0.15), pose(0.6, 0.3, 0.15))
    assert times[-1] > 4.9   # 0.5 m at <= 0.1 m/s


def test_air_grasp_goes_on_when_the_grasp_check_is_off():
    # the paper's stack: no gripper check, a no-object grasp is left to the introspection
    frames, robot, runtime = make_world(1)
    runtime.verify_grasp = False
    robot.set_gripper = lambda width, timeout=None: type("G", (), {"width": 0.0, "gripping": False})()
    sm = build_state_machine(kitting_graph(), runtime)
    ctx = TaskContext(objects_total=1)
    assert sm.execute(_ud(ctx)) == TASK_DONE and ctx.error is None
    assert [h.node_id for h in ctx.history] == [1, 2, 3, 4, 5]
