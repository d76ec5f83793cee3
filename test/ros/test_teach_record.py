#!/usr/bin/env python3
"""rostest: a teaching run is recorded as a real rosbag and every skill is learnable from it."""

import json
import os
import tempfile
import unittest

import rosnode
import rospy
import rostest

from smach_recovery.ros.bagio import read_endpoint_and_tags
from smach_recovery.skills import SkillLibrary
from smach_recovery.task.kitting import KITTING_SKILLS, kitting_graph
from smach_recovery.task.teaching import learn_skills_from_recording


def wait_for(predicate, timeout, period=0.5):
    deadline = rospy.get_time() + timeout
    while rospy.get_time() < deadline and not rospy.is_shutdown():
        if predicate():
            return True
        rospy.sleep(period)
    return predicate()


class TeachRecordTest(unittest.TestCase):
    def test_demonstrations_are_recorded_and_learned(self):
        rospy.init_node("test_teach_record")
        bag, status = rospy.get_param("/bag"), rospy.get_param("/status")
        for stale in (bag, status):
            if os.path.exists(stale) and os.path.getmtime(stale) < rospy.get_time() - 30:
                os.unlink(stale)
        self.assertTrue(wait_for(lambda: os.path.exists(status), 180), "the teacher never finished")
        with open(status) as handle:
            result = json.load(handle)
        self.assertEqual(result["outcome"], "task_done", result["error"])
        self.assertEqual(result["nodes"], list(KITTING_SKILLS) * 2)
        rosnode.kill_nodes(["/demo_recorder"])            # rosbag record closes the bag on shutdown
        self.assertTrue(wait_for(lambda: os.path.exists(bag), 30), f"rosbag record left no {bag}")
        stamps, poses, tag_stamps, tags = read_endpoint_and_tags(bag)
        self.assertEqual([t for t in tags if t > 0], [1, 2, 3, 4, 5] * 2)   # two taught cycles
        lib = SkillLibrary(tempfile.mkdtemp(prefix="skills_"))
        report = learn_skills_from_recording(stamps, poses, tag_stamps, tags, kitting_graph(), lib, source=bag)
        self.assertEqual(sorted(lib.names()), sorted(KITTING_SKILLS))
        for name, _node, n, seconds, err in report:
            self.assertGreater(seconds, 1.0, name)
            self.assertLess(err["pos_rmse"], 0.003, (name, err))


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "teach_record", TeachRecordTest)
