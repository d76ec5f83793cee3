#!/usr/bin/env python3
"""rostest: an object taken out of view after pre-pick chose it is "no goal" for the pick, which
re-scans and goes on with the next object (vision_rescan.test)."""

import json
import os
import threading
import unittest

import rospy
import rostest
import tf2_ros
from std_msgs.msg import String

from smach_recovery.msg import SkillTag
from smach_recovery.ros import names
from smach_recovery.srv import InjectAnomaly

BIN = ((0.50, -0.12), (0.85, 0.40))          # config/task.yaml cell.bin


class VisionRescanTest(unittest.TestCase):
    def test_the_pick_rescans_and_takes_the_next_object(self):
        rospy.init_node("test_vision_rescan")
        summary_path = rospy.get_param("/summary_path")
        buf = tf2_ros.Buffer(rospy.Duration(10.0))
        tf2_ros.TransformListener(buf)
        started = threading.Event()
        rospy.Subscriber(names.SKILL_TAG, SkillTag, lambda m: started.set() if m.tag == 1 else None)
        rospy.wait_for_service(names.INJECT_ANOMALY, 60)
        inject = rospy.ServiceProxy(names.INJECT_ANOMALY, InjectAnomaly)
        self.assertTrue(started.wait(180.0), "move_to_pre_pick never started")
        # pre-pick chose the first object in queue order: the lowest y in the bin
        queue = []
        for name in ("cracker_box", "juice_bottle", "soap_box", "spray_bottle", "tea_box", "water_bottle"):
            try:
                t = buf.lookup_transform("base", "truth/object_" + name, rospy.Time(0), rospy.Duration(0.02))
            except (tf2_ros.LookupException, tf2_ros.ConnectivityException, tf2_ros.ExtrapolationException):
                continue
            x, y = t.transform.translation.x, t.transform.translation.y
            if BIN[0][0] <= x <= BIN[1][0] and BIN[0][1] <= y <= BIN[1][1]:
                queue.append((y, name))
        self.assertTrue(queue, "no object in the bin")
        chosen = sorted(queue)[0][1]
        r = inject("NO", 0.0, json.dumps({"target": chosen, "action": "remove"}))
        self.assertTrue(r.ok, r.message)
        states = []
        rospy.Subscriber(names.VISION_OBJECTS, String, lambda m: states.append(
            (rospy.get_time(), (json.loads(m.data)["objects"].get("object_" + chosen) or {}).get("state"))))
        t_removed = rospy.get_time()
        deadline = rospy.get_time() + 240.0
        while not os.path.exists(summary_path) and rospy.get_time() < deadline and not rospy.is_shutdown():
            rospy.sleep(0.5)
        self.assertTrue(os.path.exists(summary_path), "the task wrote no summary")
        with open(summary_path) as f:
            s = json.load(f)
        seen = [(round(t - t_removed, 2), st) for t, st in states[:15]]     # the goal node's word on it after the removal
        self.assertEqual(s["goals"]["source"], "camera")
        self.assertEqual(s["outcome"], "task_done", f"{s.get('error')}; {chosen} after its removal: {seen}")
        self.assertEqual(s["objects_packed"], 2)
        whys = [r["why"] for r in s["goals"]["rescans"]]
        self.assertTrue(any(chosen in w for w in whys), f"no re-scan for {chosen}: {whys}; after its removal: {seen}")
        picks = [h for h in s["history"] if h["name"] == "pre_pick_to_pick"]
        self.assertTrue(picks and all(h["outcome"] != "failed" for h in s["history"]), s["history"])


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "vision_rescan", VisionRescanTest)
