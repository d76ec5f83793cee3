import numpy as np
import pytest

from smach_recovery.geometry import quat_to_matrix
from smach_recovery.task.context import TaskContext
from smach_recovery.task.errors import GoalError, WorkspaceViolation
from smach_recovery.task.goals import GoalProvider, grasp_orientation

from .helpers import DictFrames, cell, pose


def make(frames, **kw):
    clock = [0.0]

    def sleep(dt):
        clock[0] += dt

    return GoalProvider(frames, cell(**kw), wait_for_object=1.0, clock=lambda: clock[0], sleep=sleep)


def world():
    return DictFrames({
        "object_a": pose(0.70, 0.20, -0.14, [1, 0, 0, 0]),
        "object_b": pose(0.65, -0.05, -0.10, [1, 0, 0, 0]),
        "object_c": pose(0.60, -0.55, -0.15, [1, 0, 0, 0]),   # already in the box: not in the bin
        "packaging_box": pose(0.60, -0.55, -0.20, [1, 0, 0, 0]),
    })


def test_pre_pick_takes_objects_right_to_left_and_hovers():
    frames = world()
    goals = make(frames)
    ctx = TaskContext(objects_total=6)
    assert goals.objects_in_bin() == ["b", "a"]
    g = goals.goal("pre_pick", ctx)
    assert ctx.current_object == "b"
    np.testing.assert_allclose(g[:3], [0.65, -0.05, -0.10 + 0.15])
    # gripper points down
    np.testing.assert_allclose(quat_to_matrix(g[3:])[:, 2], [0, 0, -1], atol=1e-9)


def test_pick_tracks_the_object_where_it_is_now():
    frames = world()
    goals = make(frames)
    ctx = TaskContext(objects_total=6)
    goals.goal("pre_pick", ctx)
    frames.poses["object_b"][:3] = [0.66, -0.04, -0.10]
    g = goals.goal("pick", ctx)
    np.testing.assert_allclose(g[:3], [0.66, -0.04, -0.10])
    post = goals.goal("post_pick", ctx)
    np.testing.assert_allclose(post[:3], [0.66, -0.04, 0.05])


def test_place_slot_follows_packed_count():
    goals = make(world())
    ctx = TaskContext(objects_total=6, held_object_size=np.array([0.06, 0.1, 0.12]))
    first = goals.goal("place", ctx)
    ctx.objects_packed = 4
    fifth = goals.goal("place", ctx)
    np.testing.assert_allclose(first[:2], [0.60 - 0.08, -0.55 - 0.06])
    np.testing.assert_allclose(fifth[:2], [0.60 + 0.0, -0.55 + 0.06])
    np.testing.assert_allclose(first[2], -0.20 + 0.06 + 0.02)
    ctx.objects_packed = 6
    with pytest.raises(GoalError, match="only 6 slots"):
        goals.goal("place", ctx)


def test_box_goal_clears_the_wall():
    goals = make(world())
    ctx = TaskContext(objects_total=6, held_object_size=np.array([0.07, 0.07, 0.20]))
    g = goals.goal("box", ctx)
    assert g[2] >= -0.20 + 0.10 + 0.10   # wall top + half the held object
    np.testing.assert_allclose(g[:2], [0.60, -0.55])


def test_goal_outside_workspace_names_the_value():
    frames = world()
    frames.poses["object_b"][:3] = [0.65, -0.05, 0.9]   # in the bin's x,y but far too high
    goals = make(frames)
    with pytest.raises(WorkspaceViolation, match=r"outside the workspace"):
        goals.goal("pre_pick", TaskContext(objects_total=6))


def test_no_object_times_out_with_a_clear_error():
    goals = make(DictFrames({"packaging_box": pose(0.6, -0.55, -0.2, [1, 0, 0, 0])}))
    with pytest.raises(GoalError, match="no object appeared in the collection bin"):
        goals.goal("pre_pick", TaskContext(objects_total=6))


def test_unknown_rule():
    with pytest.raises(GoalError, match="unknown goal rule 'fly'"):
        make(world()).goal("fly", TaskContext(objects_total=1))


def test_grasp_closes_across_the_narrow_side():
    # object long along its y axis (0.06 x 0.10): fingers (tool y) must close along object x
    q = grasp_orientation([1, 0, 0, 0], np.array([0.06, 0.10, 0.1]))
    tool_y = quat_to_matrix(q)[:, 1]
    assert abs(tool_y[0]) == pytest.approx(1.0, abs=1e-9)
    q = grasp_orientation([1, 0, 0, 0], np.array([0.10, 0.06, 0.1]))
    assert abs(quat_to_matrix(q)[:, 1][1]) == pytest.approx(1.0, abs=1e-9)


def test_a_tall_object_standing_in_the_box_is_in_the_box_one_held_above_it_is_not():
    # a bottle taller than twice the wall: its centroid is above the wall top, its bottom on the floor
    sizes = {"tall": np.array([0.07, 0.07, 0.26]), "a": np.array([0.06, 0.10, 0.12])}
    box = pose(0.60, -0.55, -0.20, [1, 0, 0, 0])
    frames = DictFrames({"packaging_box": box,
                         "object_tall": pose(0.62, -0.53, -0.20 + 0.13, [1, 0, 0, 0]),
                         "object_a": pose(0.58, -0.56, -0.20 + 0.10 + 0.06 + 0.05, [1, 0, 0, 0])})
    goals = make(frames, object_sizes=sizes)
    assert goals.object_in_box("tall")
    assert not goals.object_in_box("a")              # carried 5 cm above the wall top
    frames.poses["object_tall"][:2] = [0.80, 0.10]   # back in the bin
    assert not goals.object_in_box("tall")


# ----------------------------------------------------------------------------- no goal, re-scan
class _HiddenFrames(DictFrames):
    """Frames that are not served until a re-scan has happened (the arm was in the way)."""

    def __init__(self, poses, hidden):
        super().__init__(poses)
        self.hidden = set(hidden)
        self.scans = []

    def lookup(self, frame, timeout=1.0):
        if frame in self.hidden:
            raise LookupError(f"{frame} was last updated 3.2 s ago: hidden by the robot's arm")
        return super().lookup(frame, timeout)

    def frames(self, prefix=""):
        return [f for f in super().frames(prefix) if f not in self.hidden]

    def rescan(self, why):
        self.scans.append(why)
        self.hidden.clear()


def test_a_frame_not_served_is_rescanned_for_then_used():
    from smach_recovery.task.errors import GoalUnavailable

    frames = _HiddenFrames(world().poses, ["packaging_box"])
    goals = make(frames)
    goals.rescan = frames.rescan
    ctx = TaskContext(objects_total=6, held_object_size=np.array([0.06, 0.1, 0.12]))
    g = goals.goal("box", ctx)
    assert len(frames.scans) == 1 and "hidden by the robot's arm" in frames.scans[0]
    assert abs(g[0] - 0.60) < 1e-9 and len(goals.rescans) == 1
    # without a re-scan (ground truth): no goal at once, with the frame source's reason
    frames2 = _HiddenFrames(world().poses, ["packaging_box"])
    goals2 = make(frames2)
    with pytest.raises(GoalUnavailable, match="no goal: frame 'packaging_box'.*3.2 s ago") as e:
        goals2.goal("box", ctx)
    assert e.value.frame == "packaging_box" and isinstance(e.value, GoalError)


def _working_on_b():
    """A provider over ``world()`` whose pre-pick chose object ``b``: (frames, goals, ctx)."""
    frames = world()
    goals = make(frames)
    ctx = TaskContext(objects_total=6)
    goals.goal("pre_pick", ctx)
    assert ctx.current_object == "b"
    return frames, goals, ctx


def test_pick_rescans_for_its_object_and_takes_the_next_if_it_stays_gone():
    frames, goals, ctx = _working_on_b()
    scans = []

    def rescan(why):                        # the object really is gone: a re-scan does not bring it back
        scans.append(why)

    goals.rescan = rescan
    del frames.poses["object_b"]
    g = goals.goal("pick", ctx)
    assert len(scans) == 1 and "object_b" in scans[0]
    assert ctx.current_object == "a"
    np.testing.assert_allclose(g[:2], [0.70, 0.20])


def test_pre_pick_rescans_once_when_the_bin_looks_empty():
    frames = _HiddenFrames(world().poses, ["object_a", "object_b"])
    goals = make(frames)
    goals.wait_for_object = 10.0
    goals.rescan_after = 2.0
    goals.rescan = frames.rescan
    ctx = TaskContext(objects_total=6)
    goals.goal("pre_pick", ctx)
    assert len(frames.scans) == 1 and "no object seen in the collection bin for 2.0 s" in frames.scans[0]
    assert ctx.current_object == "b"
    # an empty bin for real: one re-scan, then the usual time-out
    frames3 = DictFrames({"packaging_box": pose(0.60, -0.55, -0.20, [1, 0, 0, 0])})
    goals3 = make(frames3)
    calls = []
    goals3.rescan = calls.append
    goals3.rescan_after = 0.5
    with pytest.raises(GoalError, match="no object appeared"):
        goals3.goal("pre_pick", ctx)
    assert len(calls) == 1


def test_the_runtime_rescans_from_the_look_pose_only_with_vision():
    from smach_recovery.config import default_config_path, load_yaml
    from smach_recovery.task.runner import runtime_from_config

    from .helpers import LineLibrary, TeleportRobot

    cfg = load_yaml(default_config_path("task.yaml"))
    frames = world()
    robot = TeleportRobot(frames, pose(0.6, -0.5, 0.2))
    slept = []
    rt, _cell, _n = runtime_from_config(cfg, robot, frames, LineLibrary([]), sleep=slept.append, vision=True)
    np.testing.assert_allclose(rt.look_pose, cfg["vision"]["look_pose"])
    assert rt.goals.rescan == rt.look
    rt.goals.rescan("frame 'object_a': not seen")
    np.testing.assert_allclose(robot.pose[:3], cfg["vision"]["look_pose"][:3])
    assert robot.tags[-1] == 0 and slept == [cfg["vision"]["rescan_settle"]]
    # ground truth: a missing frame is gone, no re-scan
    rt2, _c, _n = runtime_from_config(cfg, robot, frames, LineLibrary([]))
    assert rt2.look_pose is None and rt2.goals.rescan is None
    bad = dict(cfg, vision=dict(cfg["vision"], look_pose=[3.0, 0.0, 0.2, 0, 1, 0, 0]))
    with pytest.raises(WorkspaceViolation, match="vision.look_pose"):
        runtime_from_config(bad, robot, frames, LineLibrary([]), vision=True)


def test_a_reenacted_pick_does_not_use_a_pose_kept_while_the_arm_hid_the_object():
    class KeptFrames(DictFrames):
        """object_b is served from its last sighting only (the arm hides it)."""
        kept = {"object_b"}

        def lookup_fresh(self, frame, timeout=1.0):
            if frame in self.kept:
                raise LookupError(f"{frame} is served from its last sighting only (hidden by the robot's arm)")
            return self.lookup(frame, timeout)

    frames = KeptFrames(world().poses)
    goals = make(frames)
    ctx = TaskContext(objects_total=6)
    goals.goal("pre_pick", ctx)
    assert ctx.current_object == "b"
    goals.goal("pick", ctx)                         # a first pick may use it
    assert ctx.current_object == "b"
    scans = []
    goals.rescan = lambda why: (scans.append(why), frames.kept.clear())
    goals.require_fresh = True                      # re-enacted: the camera must see it again
    g = goals.goal("pick", ctx)
    assert len(scans) == 1 and "last sighting only" in scans[0]
    assert ctx.current_object == "b" and abs(g[0] - 0.65) < 1e-9


def test_a_reenacted_pre_pick_goes_back_to_its_object_while_it_is_in_the_bin():
    frames, goals, ctx = _working_on_b()
    # the robot backed off "b" (a finger hit a neighbour); meanwhile the co-worker put "d" down,
    # first in queue order (smallest y)
    frames.poses["object_d"] = pose(0.62, -0.08, -0.14, [1, 0, 0, 0])
    assert goals.objects_in_bin()[0] == "d"
    assert goals.goal("pre_pick", ctx) is not None and ctx.current_object == "d"     # nominal: queue order
    ctx.current_object = "b"
    goals.require_fresh = True                       # what a re-enacted node sets
    g = goals.goal("pre_pick", ctx)
    assert ctx.current_object == "b"                 # re-enacted: the same object, at its pose now
    np.testing.assert_allclose(g[:3], [0.65, -0.05, -0.10 + 0.15])
    del frames.poses["object_b"]                     # taken away: the next one in the bin
    assert goals.goal("pre_pick", ctx) is not None and ctx.current_object == "d"


def test_box_and_place_goals_keep_an_adapted_grasp_turn():
    goals = make(world())
    ctx = TaskContext(objects_total=6, held_object_size=np.array([0.06, 0.1, 0.12]))
    x0 = quat_to_matrix(goals.goal("place", ctx)[3:])[:, 0]
    ctx.grasp_turn = np.pi / 2                        # grasped with the wrist turned (an adaptive pick)
    for rule in ("box", "place"):
        x = quat_to_matrix(goals.goal(rule, ctx)[3:])[:, 0]
        assert np.degrees(np.arctan2(x0[0] * x[1] - x0[1] * x[0], x0 @ x)) == pytest.approx(90.0, abs=1e-6)
    goals.goal("pre_pick", ctx)
    goals.goal("pick", ctx)                           # a nominal grasp: no turn any more
    assert ctx.grasp_turn == 0.0
