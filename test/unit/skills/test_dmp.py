import time

import numpy as np
import pytest

from smach_recovery.errors import DataError
from smach_recovery.geometry import quat_from_axis_angle, quat_multiply
from smach_recovery.skills import CartesianSkill
from smach_recovery.skills._quat import quat_angles


def _errors(poses, reference):
    dpos = np.linalg.norm(poses[:, :3] - reference[:, :3], axis=1)
    drot = quat_angles(poses[:, 3:], reference[:, 3:])
    return dpos, drot


def test_reproduces_its_demonstration(skill, demo):
    times, poses = demo
    t, y = skill.generate(dt=0.01)
    assert len(t) == len(times)
    np.testing.assert_allclose(t, times - times[0], atol=1e-9)
    dpos, drot = _errors(y, poses)
    print(f"reproduction: pos RMSE {1e3 * np.sqrt(np.mean(dpos ** 2)):.3f} mm, max {1e3 * dpos.max():.3f} mm, "
          f"rot max {drot.max():.5f} rad")
    assert np.sqrt(np.mean(dpos ** 2)) < 0.002
    assert dpos.max() < 0.004
    assert drot.max() < 0.01
    # the learn-time fit report agrees
    assert skill.fit["pos_rmse"] < 0.002
    assert skill.fit["final_pos"] < 0.001


def test_keeps_demo_duration_start_and_goal(skill, demo):
    times, poses = demo
    assert skill.duration == pytest.approx(times[-1] - times[0])
    # the default 20 ms smoothing leaves a demonstration that starts/ends at rest unchanged there
    np.testing.assert_allclose(skill.start, poses[0], atol=1e-4)
    np.testing.assert_allclose(skill.goal, poses[-1], atol=1e-4)
    assert skill.n_samples == len(times)
    raw = CartesianSkill.learn("raw", times, poses, smoothing=0.0)
    np.testing.assert_allclose(raw.start, poses[0], atol=1e-12)
    np.testing.assert_allclose(raw.goal, poses[-1], atol=1e-12)


def test_sensor_noise_is_smoothed(demo):
    times, poses = demo
    noisy = poses.copy()
    noisy[:, :3] += np.random.default_rng(1).normal(0.0, 5e-4, size=(len(poses), 3))
    errors = {}
    for smoothing in (0.0, 0.02):
        skill = CartesianSkill.learn("noisy", times, noisy, smoothing=smoothing)
        _, y = skill.generate(poses[0], poses[-1])
        errors[smoothing] = np.sqrt(np.mean(np.sum((y[:, :3] - poses[:, :3]) ** 2, axis=1)))
    print(f"0.5 mm sensor noise: RMSE {1e3 * errors[0.0]:.2f} mm raw, {1e3 * errors[0.02]:.2f} mm smoothed")
    assert errors[0.02] < 0.0015 < errors[0.0]


def _rotated(pose, angle):
    out = pose.copy()
    out[3:] = quat_multiply(quat_from_axis_angle([0, 0, 1], angle), pose[3:])
    return out


@pytest.mark.parametrize("which", ["goal", "start", "both"])
def test_reaches_shifted_goal_and_start(skill, which):
    shift = np.r_[0.06, -0.04, 0.02, 0, 0, 0, 0]
    start = skill.start.copy()
    goal = skill.goal.copy()
    if which in ("goal", "both"):
        goal = _rotated(goal + shift, 0.3)
    if which in ("start", "both"):
        start = _rotated(start - shift, -0.2)
    t, raw = skill.generate(start, goal, converge=False)
    dpos, drot = _errors(raw[-1:], goal[None])
    print(f"shifted {which}: raw final error {1e3 * dpos[0]:.3f} mm, {drot[0]:.5f} rad")
    assert dpos[0] < 0.001 and drot[0] < 0.01            # the DMP itself converges
    t, y = skill.generate(start, goal)
    dpos, drot = _errors(y[-1:], goal[None])
    assert dpos[0] < 1e-9 and drot[0] < 1e-6             # the blend removes the residual
    np.testing.assert_allclose(y[0], start, atol=1e-12)
    assert t[-1] == pytest.approx(skill.duration)
    # the converge blend is a polish: it moves no sample by more than the raw residual
    assert np.abs(y[:, :3] - raw[:, :3]).max() < 0.001


def test_new_duration_scales_time(skill):
    t1, y1 = skill.generate(dt=0.01)
    t2, y2 = skill.generate(duration=2.0 * skill.duration, dt=0.02)
    assert t2[-1] == pytest.approx(2.0 * skill.duration)
    assert len(t2) == len(t1)                            # same phase samples
    dpos, drot = _errors(y2, y1)
    assert dpos.max() < 5e-4 and drot.max() < 5e-3
    # twice as slow
    v1 = np.linalg.norm(np.diff(y1[:, :3], axis=0), axis=1).max() / np.diff(t1)[0]
    v2 = np.linalg.norm(np.diff(y2[:, :3], axis=0), axis=1).max() / np.diff(t2)[0]
    assert v2 == pytest.approx(v1 / 2.0, rel=0.03)


def test_output_grid_and_quaternions(skill):
    t, y = skill.generate(duration=1.234, dt=0.01)
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.234)
    assert np.all(np.diff(t) > 0) and np.diff(t).max() <= 0.01 + 1e-12
    np.testing.assert_allclose(np.linalg.norm(y[:, 3:], axis=1), 1.0, atol=1e-12)
    assert np.all(np.sum(y[1:, 3:] * y[:-1, 3:], axis=1) > 0)   # sign-continuous


def test_quaternion_sign_of_inputs_does_not_matter(skill):
    goal = skill.goal.copy()
    goal[3:] *= -1.0
    start = skill.start.copy()
    _, a = skill.generate()
    _, b = skill.generate(start, goal)
    np.testing.assert_allclose(a, b, atol=1e-9)
    start[3:] *= -1.0
    _, c = skill.generate(start, goal)
    np.testing.assert_allclose(c[:, :3], a[:, :3], atol=1e-9)
    assert np.allclose(c[:, 3:], -a[:, 3:], atol=1e-9)   # hemisphere of the given start


def test_generate_is_fast_enough(skill):
    t0 = time.perf_counter()
    skill.generate()
    elapsed = time.perf_counter() - t0
    print(f"generate() for a {skill.duration:.2f} s skill: {1e3 * elapsed:.1f} ms")
    assert elapsed < 2.0


def test_arrays_round_trip(skill):
    clone = CartesianSkill.from_arrays(skill.name, skill.to_arrays())
    for key, value in skill.to_arrays().items():
        np.testing.assert_array_equal(clone.to_arrays()[key], value)
    np.testing.assert_array_equal(clone.generate()[1], skill.generate()[1])


def test_from_arrays_reports_missing_and_wrong_version(skill):
    arrays = skill.to_arrays()
    del arrays["weights"]
    with pytest.raises(DataError, match="weights"):
        CartesianSkill.from_arrays("x", arrays)
    arrays = skill.to_arrays()
    arrays["format_version"] = np.array(99)
    with pytest.raises(DataError, match="format_version 99"):
        CartesianSkill.from_arrays("x", arrays)


@pytest.mark.parametrize("times, poses, match", [
    (np.arange(50) * 0.01, np.zeros((50, 6)), r"shape \(T, 7\)"),
    (np.arange(5) * 0.01, np.tile([0, 0, 0, 1, 0, 0, 0.0], (5, 1)), "too short"),
    (np.r_[np.arange(25), np.arange(25)] * 0.01, np.tile([0, 0, 0, 1, 0, 0, 0.0], (50, 1)), "strictly increasing"),
    (np.arange(40) * 0.01, np.vstack([np.tile([0, 0, 0, 1, 0, 0, 0.0], (39, 1)), [[np.nan] * 7]]), "NaN"),
    (np.r_[np.arange(20), 50 + np.arange(20)] * 0.01, np.tile([0, 0, 0, 1, 0, 0, 0.0], (40, 1)), "gap"),
    (np.arange(40) * 0.01, np.zeros((40, 7)), "zero quaternion"),
    (np.arange(40) * 0.01, np.zeros((39, 7)), "40 times but 39 poses"),
])
def test_learn_validates_demonstration(times, poses, match):
    with pytest.raises(DataError, match=match):
        CartesianSkill.learn("bad", times, poses)


def test_generate_validates_arguments(skill):
    with pytest.raises(DataError, match="goal"):
        skill.generate(goal=np.zeros(6))
    with pytest.raises(DataError, match="duration"):
        skill.generate(duration=-1.0)
    with pytest.raises(DataError, match="dt"):
        skill.generate(dt=0.0)


def test_learns_a_non_uniformly_sampled_demo(demo):
    times, poses = demo
    rng = np.random.default_rng(3)
    jitter = times + rng.uniform(-0.002, 0.002, size=len(times))
    jitter[0], jitter[-1] = times[0], times[-1]
    skill = CartesianSkill.learn("jittered", jitter + 100.0, poses)
    assert skill.fit["pos_rmse"] < 0.003
    assert skill.duration == pytest.approx(times[-1] - times[0], abs=0.011)


def test_a_goal_yaw_skill_turns_its_shape_with_the_goal_and_a_base_one_does_not():
    """A sideways approach taught at one grasp works at a grasp turned about the base z: the
    rollout toward a goal turned by a yaw is the taught rollout turned by it."""
    from smach_recovery.geometry import quat_from_axis_angle, quat_multiply
    from smach_recovery.skills.dmp import _turn, yaw_of

    t = np.linspace(0.0, 2.0, 201)
    down = quat_multiply(quat_from_axis_angle([0, 0, 1], 0.3), [0.0, 1.0, 0.0, 0.0])
    p = np.zeros((201, 7))
    p[:, 0] = 0.6 + 0.06 * np.sin(1.5 * t)                # out to the side and back in
    p[:, 1] = 0.05 * t
    p[:, 2] = 0.1 - 0.05 * t
    p[:, 3:] = down
    turned = _turn(p, 1.0)
    assert yaw_of(turned[-1, 3:]) == pytest.approx(yaw_of(p[-1, 3:]) + 1.0)
    for frame, equal in (("goal_yaw", True), ("base", False)):
        skill = CartesianSkill.learn("side", t, p, frame=frame)
        _, y0 = skill.generate(p[0], p[-1])
        _, y1 = skill.generate(turned[0], turned[-1])
        err = float(np.abs(_turn(y0, 1.0)[:, :3] - y1[:, :3]).max())
        assert (err < 1e-9) == equal, (frame, err)
        assert skill.fit["pos_rmse"] < 0.005
        back = CartesianSkill.from_arrays("side", skill.to_arrays())
        assert back.frame == frame
        np.testing.assert_allclose(back.generate(turned[0], turned[-1])[1], y1)
    with pytest.raises(DataError, match="frame must be one of"):
        CartesianSkill.learn("side", t, p, frame="tool")
    arrays = CartesianSkill.learn("side", t, p, frame="goal_yaw").to_arrays()
    arrays["frame"] = np.array(7)
    with pytest.raises(DataError, match="frame code"):
        CartesianSkill.from_arrays("side", arrays)
