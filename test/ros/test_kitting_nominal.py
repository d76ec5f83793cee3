#!/usr/bin/env python3
"""rostest: the kitting SMACH machine packs every object; ground truth from the simulator."""

import json
import os
import unittest

import rospy
import rostest

from smach_recovery.msg import SkillTag
from smach_recovery.srv import GetJson
from smach_recovery.ros import names


class KittingNominalTest(unittest.TestCase):
    def test_all_six_objects_end_in_the_box(self):
        rospy.init_node("test_kitting_nominal")
        summary_path = rospy.get_param("/summary_path")
        if os.path.exists(summary_path) and os.path.getmtime(summary_path) < rospy.get_time() - 30:
            os.unlink(summary_path)         # a stale file from an earlier run
        tags = []
        rospy.Subscriber(names.SKILL_TAG, SkillTag, lambda m: tags.append(m.tag))
        rospy.wait_for_service(names.WORLD_SUMMARY, 60)
        world = rospy.ServiceProxy(names.WORLD_SUMMARY, GetJson)
        deadline = rospy.get_time() + 360.0
        in_box = []
        while rospy.get_time() < deadline and not rospy.is_shutdown():
            try:
                in_box = json.loads(world().json)["objects_in_box"]
            except rospy.ServiceException:
                break                       # the launch is shutting down: the task node has finished
            if len(in_box) == 6 and os.path.exists(summary_path):
                break
            rospy.sleep(1.0)
        self.assertEqual(len(in_box), 6, f"objects in the box (ground truth): {in_box}")
        for _ in range(50):
            if os.path.exists(summary_path):
                break
            rospy.sleep(0.2)
        with open(summary_path) as handle:
            summary = json.load(handle)
        self.assertEqual(summary["outcome"], "task_done", summary.get("error"))
        self.assertEqual(summary["objects_packed"], 6)
        self.assertEqual(sorted(summary["packed_objects"]), sorted(in_box))
        self.assertEqual([h["node_id"] for h in summary["history"]], [1, 2, 3, 4, 5] * 6)
        self.assertGreaterEqual(summary["topic_rates"][names.WRENCH]["hz"], 500)
        # every node announced itself on the skill tag topic, in graph order
        self.assertEqual([t for t in tags if t > 0][:5], [1, 2, 3, 4, 5])


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "kitting_nominal", KittingNominalTest)
