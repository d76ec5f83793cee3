#!/usr/bin/env python3
"""rostest: a persistent anomaly taught over ROS, then handled by the learned adaptive node.

The anomaly is the launch file's (params ``node_id``, ``label``, ``parent``: teaching.test a wall
collision at move-to-box, teaching_tc.test a tool collision at pick).

1. Before anything waits for a demonstration, the teaching button answers ``success: false``
   with the reason (start, finish, cancel).
2. The first object's collision is flagged, re-enacted twice (the flap / the neighbour still
   stands), and the critic answers ``teach``: the request appears on
   /smach_recovery/teaching/request, the scripted operator demonstrates, the bag is learned into
   the store (revision 1) and the new node runs (skill tag 6).
3. The second object's collision goes to the adaptive node by its key (``adapt``), and the task
   ends with both objects in the box (the mock's ground truth); the critic re-read the store.
4. With ``anomaly_in_adaptive_node``: a push during the adaptive node's second run is flagged
   there, classified, re-enacted and resolved (an anomaly during an adaptive node, recovered).
"""

import json
import os
import threading
import time
import unittest

import rospy
import rostest
from std_msgs.msg import String
from std_srvs.srv import Trigger

from smach_recovery.msg import SkillTag
from smach_recovery.ros import names
from smach_recovery.srv import GetJson


class TeachingTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("teaching_test")
        cls.lock = threading.Lock()
        cls.tags, cls.requests = [], []
        cls.summary_path = rospy.get_param("summary_path")
        cls.store_dir = rospy.get_param("store_dir")
        cls.node_id = int(rospy.get_param("node_id", 4))
        cls.label = rospy.get_param("label", "WC")
        cls.parent = rospy.get_param("parent", "move_to_box")
        cls.key = f"nominal_node_{cls.node_id}_anomaly_type_{cls.label}"
        cls.in_adaptive = bool(rospy.get_param("anomaly_in_adaptive_node", False))
        rospy.Subscriber(names.SKILL_TAG, SkillTag, cls._on_tag)
        rospy.Subscriber(names.TEACHING_REQUEST, String, cls._on_request)
        for srv in (names.TEACHING_START, names.TEACHING_FINISH, names.TEACHING_CANCEL, names.RECOVERY_DECIDE):
            rospy.wait_for_service(srv, 120)

    @classmethod
    def _on_tag(cls, m):
        with cls.lock:
            if not cls.tags or cls.tags[-1] != m.tag:
                cls.tags.append(m.tag)

    @classmethod
    def _on_request(cls, m):
        with cls.lock:
            cls.requests.append(json.loads(m.data))

    def wait_for(self, cond, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not rospy.is_shutdown():
            if cond():
                return
            time.sleep(0.1)
        self.fail(f"timed out after {timeout} s waiting for {what}; tags {self.tags[-20:]}")

    def test_a_persistent_collision_is_taught_and_then_adapted(self):
        KEY = self.key
        for srv in (names.TEACHING_START, names.TEACHING_FINISH, names.TEACHING_CANCEL):
            answer = rospy.ServiceProxy(srv, Trigger)()
            self.assertFalse(answer.success, srv)
            self.assertIn("nothing waits", answer.message)
        self.wait_for(lambda: any(r.get("waiting") and r.get("key") == KEY for r in self.requests), 240,
                      "a teaching request")
        request = next(r for r in self.requests if r.get("waiting"))
        self.assertEqual((request["node_id"], request["label"]), (self.node_id, self.label))
        self.wait_for(lambda: 6 in self.tags, 120, "the adaptive node running (tag 6)")
        self.wait_for(lambda: os.path.exists(self.summary_path), 240, "the task's summary")
        with open(self.summary_path) as f:
            s = json.load(f)
        self.assertEqual(s["outcome"], "task_done", s.get("error"))
        self.assertEqual(len(s["world"]["objects_in_box"]), 2)
        decisions = [e["decision"] for e in s["recoveries"] if e["node_id"] == self.node_id]
        self.assertEqual(decisions[:3], ["reenact", "reenact", "teach"])
        self.assertIn("adapt", decisions[3:])
        (taught,) = s["teachings"]
        self.assertEqual(taught["node"], KEY)
        self.assertEqual(s["adaptive_nodes"], [KEY])
        self.assertEqual(s["graph_revision"], 1)
        with open(os.path.join(self.store_dir, "graph.json")) as f:
            stored = json.load(f)
        node = next(n for n in stored["graph"]["nodes"] if n["name"] == KEY)
        self.assertEqual(node["parent"], self.parent)
        self.assertTrue(node["introspection_model"].startswith(f"conservative:{self.node_id}:"))
        bags = os.listdir(os.path.join(self.store_dir, "demonstrations"))
        self.assertTrue(any(b.endswith(".bag") for b in bags), bags)
        stats = json.loads(rospy.ServiceProxy(names.RECOVERY_STATS, GetJson)().json)
        self.assertEqual(stats["graph_revision"], 1)
        self.assertIn(KEY, stats["nodes"])
        if self.in_adaptive:
            during = [e for e in s["recoveries"] if e["node"] == KEY and e.get("true_label")]
            self.assertTrue(during, f"no anomaly flagged during {KEY}: {s['recoveries']}")
            self.assertEqual(during[0]["decision"], "reenact", during[0])
            self.assertEqual(during[0]["result"], "resolved", during[0])


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "teaching_test", TeachingTest)
