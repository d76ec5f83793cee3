import numpy as np
import pytest

from smach_recovery.errors import DataError
from smach_recovery.skills import KITTING_SKILLS, ScriptedTeacher, gripper_down_quat, object_yaw
from smach_recovery.skills._quat import quat_angles


WALL = {"wall_top_z": 0.20, "object_hang": 0.04, "clearance": 0.04}


def _cases(p):
    return [
        ("move_to_pre_pick", p["home"], p["pre_pick"], {}),
        ("pre_pick_to_pick", p["pre_pick"], p["pick"], {}),
        ("pick_to_pre_pick", p["pick"], p["pre_pick"], {}),
        ("move_to_box", p["pre_pick"], p["box"], WALL),
        ("place", p["box"], p["slot"], {}),
    ]


def test_deterministic_per_seed(kitting_poses):
    for name, start, goal, ctx in _cases(kitting_poses):
        a = ScriptedTeacher(np.random.default_rng(5)).demonstrate(name, start, goal, ctx)
        b = ScriptedTeacher(np.random.default_rng(5)).demonstrate(name, start, goal, ctx)
        c = ScriptedTeacher(np.random.default_rng(6)).demonstrate(name, start, goal, ctx)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        assert a[1].shape != c[1].shape or not np.array_equal(a[1], c[1])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_human_like(kitting_poses, seed):
    teacher = ScriptedTeacher(np.random.default_rng(seed))
    for name, start, goal, ctx in _cases(kitting_poses):
        times, poses = teacher.demonstrate(name, start, goal, ctx)
        duration = times[-1]
        assert 1.5 <= duration <= 4.0, name
        np.testing.assert_allclose(np.diff(times), 0.01, atol=1e-12)          # 100 Hz
        np.testing.assert_allclose(poses[0], start, atol=1e-12)
        np.testing.assert_allclose(poses[-1], goal, atol=1e-12)               # ends at goal
        np.testing.assert_allclose(np.linalg.norm(poses[:, 3:], axis=1), 1.0, atol=1e-12)
        speed = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1) / 0.01
        peak = int(np.argmax(speed))
        # bell: ~0 at both ends, one dominant peak before/around the middle
        assert speed[:3].max() < 0.1 * speed[peak] and speed[-3:].max() < 0.1 * speed[peak], name
        assert 0.2 < peak / len(speed) < 0.6, (name, peak / len(speed))
        smooth = np.convolve(speed, np.ones(15) / 15, mode="same")
        rising = np.all(np.diff(smooth[10:peak - 10]) > -0.01)
        falling = np.all(np.diff(smooth[peak + 10:-10]) < 0.01)
        assert rising and falling, name
        # tremor is present but small: deviation from a smoothed copy ~ 1 mm
        kernel = np.ones(31) / 31
        smoothed = np.stack([np.convolve(poses[:, d], kernel, mode="same") for d in range(3)], axis=1)
        dev = np.linalg.norm(poses[40:-40, :3] - smoothed[40:-40], axis=1)
        assert 5e-5 < np.sqrt(np.mean(dev ** 2)) < 3e-3, name
        # orientation wobble: a fraction of a degree around the slerp path
        assert quat_angles(poses[:, 3:], goal[None, 3:]).max() <= quat_angles(start[None, 3:], goal[None, 3:])[0] + 0.06


def test_move_to_box_clears_the_wall(kitting_poses):
    for seed in range(5):
        teacher = ScriptedTeacher(np.random.default_rng(seed))
        times, poses = teacher.demonstrate("move_to_box", kitting_poses["pre_pick"], kitting_poses["box"], WALL)
        u = np.linalg.norm(poses[:, :2] - poses[0, :2], axis=1) / np.linalg.norm(poses[-1, :2] - poses[0, :2])
        crossing = (u > 0.3) & (u < 0.9)
        clear = WALL["wall_top_z"] + WALL["object_hang"] + WALL["clearance"]
        assert poses[crossing, 2].min() >= clear - 0.003    # tremor tolerance


def test_wall_from_box_footprint(kitting_poses):
    start = np.r_[0.75, 0.0, 0.17, gripper_down_quat(0.0)]
    goal = np.r_[0.55, 0.35, 0.22, gripper_down_quat(0.0)]
    ctx = dict(WALL, box_center=[0.55, 0.35], box_size=[0.3, 0.2], box_yaw=0.0)
    times, poses = ScriptedTeacher(1).demonstrate("move_to_box", start, goal, ctx)
    assert poses[:, 2].max() > WALL["wall_top_z"] + WALL["object_hang"] + WALL["clearance"]


def test_vertical_skills_are_vertical(kitting_poses):
    teacher = ScriptedTeacher(np.random.default_rng(0))
    times, poses = teacher.demonstrate("pre_pick_to_pick", kitting_poses["pre_pick"], kitting_poses["pick"])
    assert np.abs(poses[:, :2] - kitting_poses["pick"][:2]).max() < 0.01
    assert np.all(np.diff(poses[:, 2]) < 0.002)    # descends (tremor aside)


def test_longer_moves_take_longer(kitting_poses):
    teacher = ScriptedTeacher(0)
    short = teacher.nominal_duration("pick_to_pre_pick", kitting_poses["pick"], kitting_poses["pre_pick"])
    long = teacher.nominal_duration("move_to_box", kitting_poses["home"], kitting_poses["box"])
    assert short < long


def test_holds_and_validation(kitting_poses):
    teacher = ScriptedTeacher(0, hold=(0.3, 0.5))
    times, poses = teacher.demonstrate("place", kitting_poses["box"], kitting_poses["slot"])
    assert np.all(poses[:30] == poses[0]) and np.all(poses[-50:] == poses[-1])
    with pytest.raises(DataError, match="unknown kitting skill"):
        teacher.demonstrate("fly", kitting_poses["box"], kitting_poses["slot"])
    with pytest.raises(DataError, match="below the wall"):
        teacher.demonstrate("move_to_box", kitting_poses["pick"], kitting_poses["slot"],
                            dict(WALL, wall_crossing=(0.0, 1.0)))
    assert len(KITTING_SKILLS) == 5


def test_goal_helpers():
    q = gripper_down_quat(0.4)
    assert object_yaw(np.r_[0, 0, 0, q]) == pytest.approx(0.4)
    # a parallel gripper is symmetric: yaw wrapped into (-pi/2, pi/2]
    assert object_yaw(np.r_[0, 0, 0, gripper_down_quat(0.4 + np.pi)]) == pytest.approx(0.4)


def test_wall_height_context_as_keywords(kitting_poses):
    """The task graph passes ``wall_height`` (above the box floor) as keyword arguments."""
    start, goal = kitting_poses["pre_pick"], kitting_poses["box"]
    teacher = ScriptedTeacher(3)
    times, poses = teacher.demonstrate("move_to_box", start, goal, wall_height=0.11, box_z=0.10, object_hang=0.04)
    u = np.linalg.norm(poses[:, :2] - start[:2], axis=1) / np.linalg.norm(goal[:2] - start[:2])
    crossing = (u > 0.3) & (u < 0.9)
    assert poses[crossing, 2].min() >= 0.10 + 0.11 + 0.04 + 0.04 - 0.003
    # without the floor height: never below the over-box goal while over the wall
    times, poses = teacher.demonstrate("move_to_box", start, goal, wall_height=0.11)
    u = np.linalg.norm(poses[:, :2] - start[:2], axis=1) / np.linalg.norm(goal[:2] - start[:2])
    assert poses[(u > 0.3) & (u < 0.9), 2].min() >= goal[2] - 0.003


def test_leaving_the_box_lifts_out_before_moving_across():
    teacher = ScriptedTeacher(np.random.default_rng(3))
    box_z, wall = -0.196, 0.11
    start = np.r_[0.60, -0.61, -0.12, 0.0, 1.0, 0.0, 0.0]     # just released an object in the box
    goal = np.r_[0.70, 0.10, 0.17, 0.0, 1.0, 0.0, 0.0]        # hovering over the next object
    t, p = teacher.demonstrate("move_to_pre_pick", start, goal, wall_height=wall, box_z=box_z)
    wall_top = box_z + wall
    # while the hand is still within the box's footprint (|dy| < 0.15 from the start) it must be
    # above the wall top once it has moved more than 2 cm sideways
    lateral = np.linalg.norm(p[:, :2] - start[:2], axis=1)
    inside = (lateral > 0.02) & (np.abs(p[:, 1] - start[1]) < 0.15)
    assert np.all(p[inside, 2] > wall_top), p[inside, 2].min()
    np.testing.assert_allclose(p[-1], goal, atol=1e-9)
