import numpy as np
import pytest

from smach_recovery.errors import DataError
from smach_recovery.skills import (CartesianSkill, ScriptedTeacher, resample, segment_by_tag,
                                   trim_standstill, validate_demonstration)
from smach_recovery.skills._quat import quat_angles


def _recording(kitting_poses, noise=0.0, rate=100.0):
    """idle 0.5 s | tag 1: 0.4 s still + move_to_pre_pick + 0.3 s still | idle 0.5 s |
    tag 2: 0.2 s still + pre_pick_to_pick + 0.4 s still | idle 0.3 s."""
    teacher = ScriptedTeacher(np.random.default_rng(11))
    p = kitting_poses
    d1 = teacher.demonstrate("move_to_pre_pick", p["home"], p["pre_pick"])
    d2 = teacher.demonstrate("pre_pick_to_pick", p["pre_pick"], p["pick"])

    def still(pose, seconds):
        return np.repeat(pose[None], int(round(seconds * rate)), axis=0)

    chunks = [(0, still(p["home"], 0.5)),
              (1, still(p["home"], 0.4)), (1, d1[1]), (1, still(p["pre_pick"], 0.3)),
              (0, still(p["pre_pick"], 0.5)),
              (2, still(p["pre_pick"], 0.2)), (2, d2[1]), (2, still(p["pick"], 0.4)),
              (0, still(p["pick"], 0.3))]
    poses = np.vstack([c for _, c in chunks])
    labels = np.concatenate([np.full(len(c), tag) for tag, c in chunks])
    stamps = 1000.0 + np.arange(len(poses)) / rate
    rng = np.random.default_rng(0)
    poses = poses.copy()
    poses[:, :3] += rng.normal(0.0, noise, size=(len(poses), 3))
    # the tag topic at 10 Hz, aligned to the label changes
    onsets = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
    tag_stamps, tags = [], []
    for j, i in enumerate(onsets):
        end = onsets[j + 1] if j + 1 < len(onsets) else len(labels)
        for k in range(i, end, 10):
            tag_stamps.append(stamps[k])
            tags.append(labels[i])
    return stamps, poses, np.array(tag_stamps), np.array(tags), d1, d2


@pytest.mark.parametrize("noise", [0.0, 1e-4])
def test_segment_by_tag(kitting_poses, noise):
    stamps, poses, tag_stamps, tags, d1, d2 = _recording(kitting_poses, noise)
    segments = segment_by_tag(stamps, poses, tag_stamps, tags)
    assert sorted(segments) == [1, 2]
    assert len(segments[2]) == 1 and len(segments[1]) == 1
    for tag, demo in [(1, d1), (2, d2)]:
        times, seg = segments[tag][0]
        np.testing.assert_allclose(np.diff(times), 0.01, atol=1e-9)
        duration = demo[0][-1]
        # standstill trimmed to within ~0.1 s on each side
        assert duration - 0.02 < times[-1] - times[0] < duration + 0.25, (tag, times[-1] - times[0], duration)
        np.testing.assert_allclose(seg[0, :3], demo[1][0, :3], atol=1e-3)
        np.testing.assert_allclose(seg[-1, :3], demo[1][-1, :3], atol=1e-3)
        # learnable
        skill = CartesianSkill.learn(f"tag{tag}", times, seg)
        assert skill.fit["pos_rmse"] < 0.002


def test_standstill_only_segment_is_an_error(kitting_poses):
    stamps, poses, tag_stamps, tags, _, _ = _recording(kitting_poses)
    tags = tags.copy()
    tags[-3:] = 3                        # the final idle stretch becomes a still "skill"
    with pytest.raises(DataError, match="tag 3.*never moves"):
        segment_by_tag(stamps, poses, tag_stamps, tags)


def test_gap_is_an_error(kitting_poses):
    stamps, poses, tag_stamps, tags, _, _ = _recording(kitting_poses)
    keep = ~((stamps > 1001.5) & (stamps < 1001.8))          # inside the tag-1 segment
    with pytest.raises(DataError, match="tag 1.*gap"):
        segment_by_tag(stamps[keep], poses[keep], tag_stamps, tags)


def test_too_few_samples_is_an_error(kitting_poses):
    stamps, poses, tag_stamps, tags, _, _ = _recording(kitting_poses)
    # a 0.1 s blip of tag 5
    tag_stamps = np.r_[tag_stamps, 1000.05, 1000.15]
    tags = np.r_[tags, 5, 0]
    order = np.argsort(tag_stamps, kind="stable")
    with pytest.raises(DataError, match="tag 5.*too short"):
        segment_by_tag(stamps, poses, tag_stamps[order], tags[order])


def test_tag_stream_validation():
    stamps = np.arange(100) * 0.01
    poses = np.tile([0, 0, 0, 1.0, 0, 0, 0], (100, 1))
    with pytest.raises(DataError, match="tags must be >= 0"):
        segment_by_tag(stamps, poses, [0.0], [-1])
    with pytest.raises(DataError, match="non-decreasing"):
        segment_by_tag(stamps, poses, [0.5, 0.1], [1, 0])
    assert segment_by_tag(stamps, poses, [], []) == {}
    assert segment_by_tag(stamps, poses, [0.0], [0]) == {}


def test_resample_and_trim():
    t = np.r_[0.0, 0.013, 0.021, 0.035, 0.05]
    p = np.tile([0.0, 0, 0, 1, 0, 0, 0], (5, 1))
    p[:, 0] = t
    grid, q = resample(t, p, 0.01)
    np.testing.assert_allclose(grid, [0.0, 0.01, 0.02, 0.03, 0.04, 0.05])
    np.testing.assert_allclose(q[:, 0], grid, atol=1e-12)
    # trimming
    times = np.arange(300) * 0.01
    poses = np.tile([0.0, 0, 0, 1, 0, 0, 0], (300, 1))
    poses[100:200, 0] = np.linspace(0, 0.2, 100)
    poses[200:, 0] = 0.2
    tt, pp = trim_standstill(times, poses)
    assert 0.9 <= tt[0] <= 1.0 and 2.0 <= tt[-1] <= 2.1
    # validation makes quaternions sign-continuous
    poses[150:, 3:] *= -1
    _, v = validate_demonstration(times, poses)
    assert np.all(np.sum(v[1:, 3:] * v[:-1, 3:], axis=1) > 0)
    assert quat_angles(v[:, 3:], poses[:, 3:]).max() < 1e-12


def test_first_motion_cuts_a_second_separate_motion():
    from smach_recovery.skills import first_motion
    rng = np.random.default_rng(0)
    t = np.arange(0, 5.0, 0.01)
    z = np.where(t < 2.0, -0.1 * (t / 2.0) ** 2 * (3 - 2 * t / 2.0), -0.1)         # place: 2 s down
    later = (t >= 2.6) & (t < 4.6)
    u = np.clip((t - 2.6) / 2.0, 0, 1)
    z = np.where(t >= 2.6, -0.1 + 0.15 * u ** 2 * (3 - 2 * u), z)                 # rest, then withdraw
    poses = np.tile([0.6, -0.6, 0.0, 0.0, 1.0, 0.0, 0.0], (len(t), 1))
    poses[:, 2] = z + rng.normal(0, 2e-5, len(t))                                  # sensor jitter
    tc, pc = first_motion(t, poses)
    assert 2.0 <= tc[-1] <= 2.6
    assert abs(pc[-1, 2] + 0.1) < 1e-3
    assert later.any()
    t1, p1 = first_motion(t[t < 2.3], poses[t < 2.3])       # one motion only: unchanged
    assert len(t1) == int((t < 2.3).sum())
