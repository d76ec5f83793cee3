#!/usr/bin/env python3
"""rostest: a false alarm is resumed, not re-enacted.

During the first pre-pick-to-pick (the descent onto the object) the test makes the mock's FT
sensor burst with noise for 0.15 s
(``ft_glitch``: a nominal disturbance, never in the ground truth).  The detector flags it, the
arm holds (tag -1), the classification service answers ``unknown`` (the bundle's false-alarm
class FP wins, its best label says FP) with the signal back inside the threshold, and the critic
answers ``resume``: the descent runs on toward the same goal -- no other node runs in between, the
critic keeps no count -- and the task ends with the object in the box.  The summary lists the
resumed false alarm (its window is nominal data for the next detector training).
"""

import json
import os
import threading
import time
import unittest

import rospy
import rostest

from smach_recovery.msg import AnomalySignal, SkillTag
from smach_recovery.ros import names
from smach_recovery.srv import GetJson, InjectAnomaly

CRITIC = "/recovery_critic"


class RecoveryFalseAlarmTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("recovery_false_alarm_test")
        cls.lock = threading.Lock()
        cls.flags, cls.tags = [], []
        cls.summary_path = rospy.get_param("summary_path")
        cls.state_path = rospy.get_param("state_path")
        rospy.Subscriber(names.ANOMALY_SIGNAL, AnomalySignal, cls._on_flag)
        rospy.Subscriber(names.SKILL_TAG, SkillTag, cls._on_tag)
        for srv in (names.INJECT_ANOMALY, names.ANOMALY_CLASSIFICATION, names.RECOVERY_DECIDE):
            rospy.wait_for_service(srv, 120)
        cls.inject = rospy.ServiceProxy(names.INJECT_ANOMALY, InjectAnomaly)

    @classmethod
    def tearDownClass(cls):
        for path in (cls.summary_path, cls.state_path):       # this run's own files
            try:
                os.unlink(path)
            except OSError:
                pass

    @classmethod
    def _on_flag(cls, m):
        with cls.lock:
            cls.flags.append((m.header.stamp.to_sec(), m.node_id))

    @classmethod
    def _on_tag(cls, m):
        with cls.lock:
            if not cls.tags or cls.tags[-1][1] != m.tag:
                cls.tags.append((m.header.stamp.to_sec(), m.tag))

    def wait_for(self, cond, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not rospy.is_shutdown():
            with self.lock:
                if cond():
                    return
            time.sleep(0.02)
        self.fail(f"timed out after {timeout} s waiting for {what}; tags {self.tags[-14:]}, flags {self.flags}")

    def test_false_alarm_resumes_the_node(self):
        self.wait_for(lambda: any(t == 2 for _, t in self.tags), 150, "the first pre-pick-to-pick")
        time.sleep(0.3)
        res = self.inject("ft_glitch", 0.0, json.dumps({"std": 3.0, "duration": 0.15}))
        self.assertTrue(res.ok, res.message)
        self.wait_for(lambda: any(n == 2 for _, n in self.flags), 20, "a flag in pre-pick-to-pick")
        self.wait_for(lambda: any(t == -1 for _, t in self.tags), 10, "the anomaly-handling tag")
        self.wait_for(lambda: os.path.exists(self.summary_path), 200, "the task's summary")
        with open(self.summary_path) as f:
            s = json.load(f)
        self.assertEqual(s["outcome"], "task_done", s.get("error"))
        self.assertEqual(len(s["world"]["objects_in_box"]), 1, s["world"])
        self.assertEqual(s["anomalies"], [], "a nominal disturbance is no anomaly")
        rounds = s["recoveries"]
        self.assertEqual(len(rounds), 1, rounds)
        r = rounds[0]
        if r["label"] != "unknown":
            # the class models are ~73 % accurate on held-out loop windows: a burst they take for an
            # anomaly -- an anomaly class best, or FP best below the launch file's 0.5 posterior,
            # when the best anomaly class answers (classifier.py, "False alarms") -- must then be
            # handled as one: re-enacted, resolved, no false alarm recorded
            print(f"[false alarm test] the burst was classified {r['label']} ({r['confidence']:.2f}, best label "
                  f"{r['best_label']}): re-enactment path", flush=True)
            self.assertIn(r["label"], ("HC", "TC", "OS", "NO", "WC"), r)
            self.assertIn(r["best_label"], (r["label"], "FP"), r)
            self.assertEqual((r["node_id"], r["decision"], r["result"]), (2, "reenact", "resolved"), r)
            self.assertEqual(s["false_alarms"], [], s["false_alarms"])
            return
        # FP best with >= the launch file's 0.5 posterior: a false alarm, resumed
        self.assertEqual((r["node_id"], r["label"], r["best_label"], r["signal_returned"], r["decision"],
                          r["target"]), (2, "unknown", "FP", True, "resume", "pre_pick_to_pick"), r)
        self.assertEqual(r["result"], "resumed", r)
        self.assertEqual([a["node_id"] for a in s["false_alarms"]], [2], s["false_alarms"])
        # resumed: after the handling tag the same node runs on (with its own re-entry transit,
        # tag 1002, when the arm stopped off the rollout), then the task's next node
        after = [t for _, t in self.tags[[t for _, t in self.tags].index(-1) + 1:] if t > 0]
        nominal = [t for t in after if t < 1000]
        nominal = [t for i, t in enumerate(nominal) if i == 0 or t != nominal[i - 1]]
        self.assertEqual(nominal[:2], [2, 3], self.tags)
        self.assertTrue(set(after[:after.index(3)]) <= {2, 1002}, self.tags)
        stats = json.loads(rospy.ServiceProxy(CRITIC + "/stats", GetJson)().json)
        self.assertEqual(stats["counts"], [], "a false alarm is no unresolved anomaly")
        # the feature buffer got the resumed false alarm: node 2 was watched with the paper's rule
        # re-applied (a lower threshold) while it ran on, and with its own again once node 3 ran
        rospy.wait_for_service("/feature_buffer/stats", timeout=10)
        fb = json.loads(rospy.ServiceProxy("/feature_buffer/stats", GetJson)().json)
        relaxed = [x for x in fb["false_alarm_relaxations"] if x["node_id"] == 2]
        self.assertEqual(len(relaxed), 1, fb["false_alarm_relaxations"])
        old, new = relaxed[0]["threshold"]
        self.assertLess(new, old, relaxed)
        self.assertNotEqual(fb["relaxed_node"], 2, fb)


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "recovery_false_alarm_test", RecoveryFalseAlarmTest)
