"""The demonstration rosbag in test/data (recorded with launch/teach.launch on the
mock Baxter) reads back, segments into the five skills, and re-learns the committed
fixture skill library used by the kitting rostest."""

import os

import numpy as np
import pytest

from smach_recovery.errors import DataError, ModelFileError
from smach_recovery.ros.bagio import read_endpoint_and_tags   # Debian's rosbag (tools/setup.sh installs it)
from smach_recovery.skills import SkillLibrary
from smach_recovery.task.kitting import kitting_graph
from smach_recovery.task.teaching import learn_skills_from_recording

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "data")
BAG = os.path.join(DATA, "kitting_demonstration.bag")


def test_bag_reads_as_a_tagged_endpoint_recording():
    stamps, poses, tag_stamps, tags = read_endpoint_and_tags(BAG)
    assert len(stamps) > 1000 and poses.shape == (len(stamps), 7)
    assert np.all(np.diff(stamps) > 0)
    assert [t for t in tags if t > 0] == [1, 2, 3, 4, 5] * 2     # two taught cycles


def test_relearning_reproduces_the_fixture_library(tmp_path):
    stamps, poses, tag_stamps, tags = read_endpoint_and_tags(BAG)
    fresh = SkillLibrary(str(tmp_path / "skills"))
    report = learn_skills_from_recording(stamps, poses, tag_stamps, tags, kitting_graph(), fresh)
    assert [r[0] for r in report] == ["move_to_pre_pick", "pre_pick_to_pick", "pick_to_pre_pick",
                                      "move_to_box", "place"]
    for name, _node, _n, _sec, err in report:
        assert err["pos_rmse"] < 0.003, (name, err)
    fixture = SkillLibrary(os.path.join(DATA, "skills"))
    for name in fresh.names():
        a, b = fresh.load(name), fixture.load(name)
        start, goal = a.start.copy(), a.goal.copy()
        goal[:3] += [0.03, -0.02, 0.01]
        ta, pa = a.generate(start, goal)
        tb, pb = b.generate(start, goal)
        np.testing.assert_allclose(pa, pb, atol=1e-9, err_msg=f"fixture skill {name} is stale: "
                                   "re-run `python3 -m smach_recovery skills learn --bag test/data/"
                                   "kitting_demonstration.bag --out test/data/skills`")


def test_missing_topic_and_missing_file_are_named(tmp_path):
    with pytest.raises(ModelFileError, match="cannot open bag"):
        read_endpoint_and_tags(str(tmp_path / "nope.bag"))
    with pytest.raises(DataError, match="has no topic /nowhere"):
        read_endpoint_and_tags(BAG, tag_topic="/nowhere")


def test_a_recording_missing_a_skill_saves_nothing(tmp_path):
    stamps, poses, tag_stamps, tags = read_endpoint_and_tags(BAG)
    keep = tag_stamps < tag_stamps[tags == 5][0]        # cut before 'place' starts
    lib = SkillLibrary(str(tmp_path / "partial"))
    with pytest.raises(DataError, match=r"no demonstration for \['place'\]"):
        learn_skills_from_recording(stamps, poses, tag_stamps[keep], tags[keep], kitting_graph(), lib)
    assert not lib.exists()


def test_the_gripper_opening_at_the_end_of_a_demonstration_bag(tmp_path):
    """A teaching bag records the gripper state with the poses: the last opening by header stamp
    is what the operator held (Exp. 6 AOA's narrowed slide); a bag without one says None."""
    import rosbag
    import rospy

    from smach_recovery.msg import GripperState
    from smach_recovery.ros import names
    from smach_recovery.ros.bagio import read_gripper_width

    path = str(tmp_path / "teach.bag")
    with rosbag.Bag(path, "w") as bag:
        for k, (stamp, width) in enumerate([(10.0, 0.1), (10.5, 0.086), (11.0, 0.073), (10.8, 0.08)]):
            msg = GripperState(width=width, max_width=0.1)
            msg.header.stamp = rospy.Time.from_sec(stamp)
            bag.write(names.GRIPPER_STATE, msg, rospy.Time.from_sec(20.0 + k))   # received out of order
    assert read_gripper_width(path) == pytest.approx(0.073)
    assert read_gripper_width(BAG) is None                    # the nominal teaching bag has none
    with pytest.raises(ModelFileError, match="cannot open bag"):
        read_gripper_width(str(tmp_path / "missing.bag"))
