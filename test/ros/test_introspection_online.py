#!/usr/bin/env python3
"""rostest: online introspection while the kitting task runs on the mock Baxter.

With the fixture bundle (test/data/introspection_bundle: detectors trained on batch-simulated
nominal trials, class models on windows recorded inside the recovery loop) and the loop on:

1. the first, nominal pick-and-place cycle raises no /anomaly_detection_signal;
2. a human collision (a push on the gripper) injected in the second cycle's move-to-box is
   flagged during that node, and /anomaly_classification labels it HC; bad requests get an
   error response and the server stays up.  (Move-to-box, not move-to-pre-pick: with the empty
   hand a push on the gripper is the classifier's weak case -- docs/recovery.md, "False alarms".)
"""

import json
import threading
import unittest

import rospy
import rostest

from smach_recovery.msg import AnomalySignal, SkillTag
from smach_recovery.ros import names
from smach_recovery.srv import AnomalyClassification, GetJson, InjectAnomaly


class IntrospectionOnlineTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_introspection_online")
        cls.lock = threading.Lock()
        cls.flags = []
        cls.tags = []              # (tag stamp, tag) of every change
        rospy.Subscriber(names.ANOMALY_SIGNAL, AnomalySignal, cls._on_flag)
        rospy.Subscriber(names.SKILL_TAG, SkillTag, cls._on_tag)
        for srv in (names.INJECT_ANOMALY, names.ANOMALY_GROUND_TRUTH, names.ANOMALY_CLASSIFICATION):
            rospy.wait_for_service(srv, 90)
        cls.inject = rospy.ServiceProxy(names.INJECT_ANOMALY, InjectAnomaly)
        cls.truth = rospy.ServiceProxy(names.ANOMALY_GROUND_TRUTH, GetJson)
        cls.classify = rospy.ServiceProxy(names.ANOMALY_CLASSIFICATION, AnomalyClassification)

    @classmethod
    def _on_flag(cls, m):
        with cls.lock:
            cls.flags.append((m.header.stamp.to_sec(), m.node_id, m.score, m.threshold))

    @classmethod
    def _on_tag(cls, m):
        with cls.lock:
            if not cls.tags or cls.tags[-1][1] != m.tag:
                # the tag's own stamp: the robot's clock, the time base of the sensor stamps
                # (and so of the flags), which lags the wall clock on a loaded machine
                cls.tags.append((m.header.stamp.to_sec(), m.tag))

    def _wait_for(self, cond, timeout, what):
        deadline = rospy.get_time() + timeout
        while rospy.get_time() < deadline and not rospy.is_shutdown():
            with self.lock:
                if cond():
                    return
            rospy.sleep(0.02)
        self.fail(f"timed out after {timeout} s waiting for {what}; tags {self.tags[-12:]}")

    def _visits(self, tag):
        return sum(1 for _, t in self.tags if t == tag)

    def test_1_nominal_cycle_raises_no_flag(self):
        # the first cycle: nodes 1..5 once, then node 1 of the second cycle starts
        self._wait_for(lambda: self._visits(1) >= 2, 120, "the second move-to-pre-pick")
        t_cycle = [t for t, tag in self.tags if tag == 1][1]
        with self.lock:
            early = [f for f in self.flags if f[0] < t_cycle]
        self.assertEqual(early, [], f"false alarms during the nominal first cycle: {early}")

    def test_2_injected_collision_is_flagged_in_its_node_and_classified(self):
        self._wait_for(lambda: self._visits(4) >= 2 and self.tags[-1][1] == 4, 150, "the second move-to-box")
        rospy.sleep(0.5)                                  # well inside the node's motion
        with self.lock:
            self.assertEqual(self.tags[-1][1], 4, f"not in move-to-box: {self.tags[-3:]}")
        res = self.inject("HC", 0.0, json.dumps({"link": "tool", "force": [0.0, 20.0, 4.0], "duration": 0.4}))
        self.assertTrue(res.ok, res.message)
        self._wait_for(lambda: bool(json.loads(self.truth().json)), 10, "the ground-truth log entry")
        log = json.loads(self.truth().json)
        onset, node = float(log[0]["stamp"]), int(log[0]["node_id"])
        self.assertEqual(node, 4)
        self._wait_for(lambda: any(onset - 0.25 <= f[0] <= onset + 2.0 for f in self.flags), 20,
                       f"a flag within 2 s of the onset {onset:.3f}")
        with self.lock:
            flag = next(f for f in self.flags if onset - 0.25 <= f[0] <= onset + 2.0)
        self.assertEqual(flag[1], 4, f"flagged in node {flag[1]}, not move-to-box")
        self.assertLess(flag[2], flag[3])
        out = self.classify(flag[0], "move_to_box", 4)
        self.assertTrue(out.ok, out.message)
        self.assertEqual(out.predicted_label, "HC", f"{out.best_label} {list(out.labels)} {list(out.log_likelihoods)}")
        self.assertGreaterEqual(out.window_rows, 795)            # the whole ±2 s window at 200 Hz
        self.assertEqual(len(out.labels), len(out.log_likelihoods))
        # bad requests: an error response naming the cause, and the server stays up
        old = self.classify(flag[0] - 3600.0, "", 4)
        self.assertFalse(old.ok)
        self.assertIn("outside the buffer", old.message)
        bad = self.classify(flag[0], "", 42)
        self.assertFalse(bad.ok)
        self.assertIn("node 42", bad.message)
        again = self.classify(flag[0], "move_to_box", 4)
        self.assertTrue(again.ok, again.message)
        self.assertEqual(again.window_rows, out.window_rows, "the repeat scored other rows")
        self.assertEqual(again.predicted_label, out.predicted_label)
        for a, b in zip(again.log_likelihoods, out.log_likelihoods):    # other chunking: rounding only
            self.assertAlmostEqual(a, b, delta=1e-9 * max(1.0, abs(b)))


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "introspection_online", IntrospectionOnlineTest)
