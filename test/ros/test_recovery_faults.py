#!/usr/bin/env python3
"""rostest: the classification service killed while the task waits on it during a recovery.

A push during move-to-box is flagged; as soon as the flag is on /anomaly_detection_signal the
task node's request to /anomaly_classification is in flight (it waits for the flag's post-window)
and the test kills the service's process (SIGKILL).  The task must hold (no node runs), retry,
get its classification from the respawned service (the window is in Redis, not in the dead
process), re-enact move-to-box and finish with the object in the box.
"""

import json
import os
import signal
import threading
import time
import unittest
import xmlrpc.client

import rosgraph
import rospy
import rostest

from smach_recovery.msg import AnomalySignal, SkillTag
from smach_recovery.ros import names
from smach_recovery.srv import InjectAnomaly

CLASSIFIER = "/anomaly_classification"


def node_pid(name):
    try:
        uri = rosgraph.Master("/recovery_faults_test").lookupNode(name)
        code, _msg, pid = xmlrpc.client.ServerProxy(uri).getPid("/recovery_faults_test")
        return pid if code == 1 else None
    except (OSError, xmlrpc.client.Error, rosgraph.MasterError):
        return None


class RecoveryFaultsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("recovery_faults_test")
        cls.lock = threading.Lock()
        cls.flags, cls.tags = [], []
        cls.killed = {}
        cls.summary_path = rospy.get_param("summary_path")
        for srv in (names.INJECT_ANOMALY, names.ANOMALY_CLASSIFICATION, names.RECOVERY_DECIDE):
            rospy.wait_for_service(srv, 120)
        cls.classifier_pid = node_pid(CLASSIFIER)
        rospy.Subscriber(names.ANOMALY_SIGNAL, AnomalySignal, cls._on_flag)
        rospy.Subscriber(names.SKILL_TAG, SkillTag, cls._on_tag)
        cls.inject = rospy.ServiceProxy(names.INJECT_ANOMALY, InjectAnomaly)

    @classmethod
    def _on_flag(cls, m):
        with cls.lock:
            cls.flags.append((m.header.stamp.to_sec(), m.node_id, time.monotonic()))
            first = m.node_id == 4 and not cls.killed
            if first:
                cls.killed["at"] = time.monotonic()
        if first and cls.classifier_pid:
            # 0.6 s on, the task's request is in flight (the service answers 2 s after the flag)
            threading.Timer(0.6, os.kill, (cls.classifier_pid, signal.SIGKILL)).start()

    @classmethod
    def _on_tag(cls, m):
        with cls.lock:
            if not cls.tags or cls.tags[-1][1] != m.tag:
                cls.tags.append((m.header.stamp.to_sec(), m.tag, time.monotonic()))

    def wait_for(self, cond, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not rospy.is_shutdown():
            with self.lock:
                if cond():
                    return
            time.sleep(0.02)
        self.fail(f"timed out after {timeout} s waiting for {what}; tags {self.tags[-14:]}")

    def visits(self, tag):
        return sum(1 for _, t, _w in self.tags if t == tag)

    def test_a_killed_classifier_is_waited_for_and_the_recovery_completes(self):
        self.assertIsNotNone(self.classifier_pid, "no pid for the classification service")
        self.wait_for(lambda: self.visits(4) >= 1, 150, "the first move-to-box")
        time.sleep(0.5)
        res = self.inject("HC", 0.0, json.dumps({"link": "tool", "force": [0.0, 22.0, 4.0], "duration": 0.4}))
        self.assertTrue(res.ok, res.message)
        self.wait_for(lambda: "at" in self.killed, 30, "a flag in move-to-box")
        self.wait_for(lambda: node_pid(CLASSIFIER) not in (None, self.classifier_pid), 60,
                      "the classification service respawned")
        self.wait_for(lambda: self.visits(4) >= 2, 60, "move-to-box re-enacted")
        with self.lock:
            killed_at = self.killed["at"]
            # between the kill and the re-enactment no skill ran: the arm held (tag -1, or the
            # recovery transit's 1000 + id just before the re-run)
            between = [t for _, t, w in self.tags if w > killed_at and t not in (-1, 0, 1004)]
        self.assertEqual(between[:1], [4], self.tags)
        self.wait_for(lambda: os.path.exists(self.summary_path), 200, "the task's summary")
        with open(self.summary_path) as f:
            s = json.load(f)
        self.assertEqual(s["outcome"], "task_done", s.get("error"))
        self.assertEqual(len(s["world"]["objects_in_box"]), 1, s["world"])
        first = s["recoveries"][0]
        self.assertEqual((first["node_id"], first["decision"], first["target"], first["result"]),
                         (4, "reenact", "move_to_box", "resolved"), first)
        self.assertTrue(first["label"], first)          # classified by the respawned service, no default


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "recovery_faults_test", RecoveryFaultsTest)
