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


class KnockingRobot(TeleportRobot):
    """Moves object o0 by ``shift`` at the end of the first move-to-pre-pick (a knock after the
    pre-pick goal was set)."""

    def __init__(self, frames, start, shift):
        super().__init__(frames, start)
        self.shift = np.asarray(shift, float)
        self.knocked = False
        self.tag = 0

    def set_active_tag(self, tag):
        self.tag = tag
        super().set_active_tag(tag)

    def execute_trajectory(self, times, poses, timeout=None):
        out = super().execute_trajectory(times, poses, timeout)
        if self.tag == 1 and not self.knocked:
            self.frames.poses["object_o0"][:3] += self.shift
            self.knocked = True
        return out


def _knock_world(shift):
    frames, _, runtime = make_world(1)
    robot = KnockingRobot(frames, pose(0.6, -0.2, 0.15), shift)
    runtime.robot = robot
    return frames, robot, runtime


def test_a_pick_whose_object_moved_since_the_hover_approaches_through_its_new_hover():
    from smach_recovery.task.machine import RECOVERY_TAG_BASE
    frames, robot, runtime = _knock_world([0.06, 0.03, 0.0])
    sm = build_state_machine(kitting_graph(), runtime)
    ctx = TaskContext(objects_total=1)
    assert sm.execute(_ud(ctx)) == TASK_DONE, ctx.error
    # node 2 first transits (recovery tag) to the hover over where the object is now ...
    assert RECOVERY_TAG_BASE + 2 in robot.tags
    i = robot.tags.index(RECOVERY_TAG_BASE + 2)
    assert robot.tags[i + 1] == 2
    # ... and its own motion is the nominal straight descent onto the moved object
    grasp = ctx.history[1].goal
    descent = [p for t, p in robot.trajectories if np.allclose(p[-1, :3], grasp[:3])][-1]
    np.testing.assert_allclose(descent[0, :2], grasp[:2], atol=1e-9)
    np.testing.assert_allclose(descent[0, 2] - grasp[2], 0.1, atol=1e-9)


def test_a_pick_whose_object_stayed_put_runs_nominally_from_the_hover():
    from smach_recovery.task.machine import RECOVERY_TAG_BASE
    frames, robot, runtime = _knock_world([0.005, 0.0, 0.0])       # within the 2 cm "same goal"
    sm = build_state_machine(kitting_graph(), runtime)
    ctx = TaskContext(objects_total=1)
    assert sm.execute(_ud(ctx)) == TASK_DONE, ctx.error
    assert not any(t >= RECOVERY_TAG_BASE for t in robot.tags)


def _node(runtime, name="pick_to_pre_pick"):
    spec = kitting_graph().node(name)
    return NominalNode(spec, runtime)


def test_a_rejoin_within_the_tolerance_starts_from_where_the_arm_is():
    from smach_recovery.task.machine import RECOVERY_TAG_BASE
    _, robot, runtime = make_world(1)
    node = _node(runtime, "pre_pick_to_pick")
    goal = pose(0.7, 0.0, -0.14)
    start = node.nominal_start(goal)
    start[2] -= 0.007                      # stopped 7 mm short of the approach pose
    times, poses = node._rejoin(start, goal)
    np.testing.assert_allclose(poses[0], start, atol=1e-9)      # no jump onto the rollout
    np.testing.assert_allclose(poses[-1], goal, atol=1e-9)
    assert not any(t >= RECOVERY_TAG_BASE for t in robot.tags)
    # farther than the tolerance: a recovery transit first, then the rollout from its start
    robot.pose = start + np.r_[0.0, 0.0, -0.03, 0, 0, 0, 0]
    times, poses = node._rejoin(robot.current_pose(), goal)
    assert RECOVERY_TAG_BASE + 2 in robot.tags
    np.testing.assert_allclose(poses[0], node.nominal_start(goal), atol=1e-9)


def test_a_rejoin_mid_way_fades_a_small_offset_out_instead_of_jumping():
    _, robot, runtime = make_world(1)
    node = _node(runtime, "move_to_box")
    goal = pose(0.6, -0.55, 0.05)
    ns = node.nominal_start(goal)
    mid = ns + 0.5 * (goal - ns)
    mid[3:] = ns[3:]
    start = mid + np.r_[0.004, -0.003, 0.0, 0, 0, 0, 0]          # 5 mm off the nominal path
    times, poses = node._rejoin(start, goal)
    np.testing.assert_allclose(poses[0, :3], start[:3], atol=1e-9)
    np.testing.assert_allclose(poses[-1], goal, atol=1e-9)
    steps = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1)
    assert steps.max() < 0.01                                     # smooth: no jump anywhere
