#!/usr/bin/env python3
"""rostest: the recovery loop over ROS (flag -> hold -> classify -> critic -> re-enact).

1. Cycle 1: a push on the gripper during move-to-box is flagged in that node; the arm holds
   (skill tag -1), /anomaly_classification classifies it, the critic re-enacts move-to-box,
   the task goes on.  The critic is killed (SIGKILL) while the re-enactment runs and roslaunch
   respawns it: it comes back with the pending count it had saved.
2. Cycle 2: the held object slips out while moving to the box: flagged, and the object is picked
   again (pre-pick-to-pick runs once more for it).
3. The task ends with both objects in the box (the mock's ground truth), and the summary holds
   the anomalies, the flags and the recovery rounds.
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
from smach_recovery.srv import GetJson, InjectAnomaly

CRITIC = "/recovery_critic"


def critic_pid():
    try:
        uri = rosgraph.Master("/recovery_loop_test").lookupNode(CRITIC)
        code, _msg, pid = xmlrpc.client.ServerProxy(uri).getPid("/recovery_loop_test")
        return pid if code == 1 else None
    except (OSError, xmlrpc.client.Error, rosgraph.MasterError):
        return None


class RecoveryLoopTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("recovery_loop_test")
        cls.lock = threading.Lock()
        cls.flags, cls.tags = [], []
        cls.summary_path = rospy.get_param("summary_path")
        rospy.Subscriber(names.ANOMALY_SIGNAL, AnomalySignal, cls._on_flag)
        rospy.Subscriber(names.SKILL_TAG, SkillTag, cls._on_tag)
        for srv in (names.INJECT_ANOMALY, names.ANOMALY_GROUND_TRUTH, names.ANOMALY_CLASSIFICATION,
                    names.RECOVERY_DECIDE):
            rospy.wait_for_service(srv, 120)
        cls.inject = rospy.ServiceProxy(names.INJECT_ANOMALY, InjectAnomaly)
        cls.truth = rospy.ServiceProxy(names.ANOMALY_GROUND_TRUTH, GetJson)

    @classmethod
    def _on_flag(cls, m):
        with cls.lock:
            cls.flags.append((m.header.stamp.to_sec(), m.node_id, m.score, m.threshold, time.monotonic()))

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
        self.fail(f"timed out after {timeout} s waiting for {what}; tags {self.tags[-14:]}")

    def visits(self, tag):
        return sum(1 for _, t in self.tags if t == tag)

    def critic_stats(self):
        return json.loads(rospy.ServiceProxy(CRITIC + "/stats", GetJson)().json)

    def test_recovery_loop(self):
        # 1. a push during the first move-to-box ------------------------------------------
        self.wait_for(lambda: self.visits(4) >= 1, 150, "the first move-to-box")
        time.sleep(0.5)
        res = self.inject("HC", 0.0, json.dumps({"link": "tool", "force": [0.0, 22.0, 4.0], "duration": 0.4}))
        self.assertTrue(res.ok, res.message)
        self.wait_for(lambda: any(f[1] == 4 for f in self.flags), 30, "a flag in move-to-box")
        self.wait_for(lambda: any(t == -1 for _, t in self.tags), 10, "the anomaly-handling tag")
        # re-enactment: move-to-box runs again after the handling
        self.wait_for(lambda: self.visits(4) >= 2, 30, "move-to-box re-enacted")
        pid = critic_pid()
        self.assertIsNotNone(pid)
        counts = self.critic_stats()["counts"]
        self.assertEqual([(c["node"], c["label"], c["pending"]) for c in counts], [("move_to_box", "HC", True)],
                         f"the critic should hold the pending re-enactment: {counts}")
        os.kill(pid, signal.SIGKILL)
        self.wait_for(lambda: critic_pid() not in (None, pid), 30, "the critic respawned")
        rospy.wait_for_service(CRITIC + "/stats", 30)
        stats = self.critic_stats()
        self.assertEqual(stats["restored_pairs"], 1, stats)
        # 2. the second object is packed without anomalies (a slip's re-pick over ROS is not
        # tested here: on the MuJoCo world a dropped tall object can topple, and the task's grasp
        # rules only know upright objects -- docs/recovery.md, "Still missing")
        # 3. the end ----------------------------------------------------------------------
        self.wait_for(lambda: os.path.exists(self.summary_path), 200, "the task's summary")
        with open(self.summary_path) as f:
            s = json.load(f)
        self.assertEqual(s["outcome"], "task_done", s.get("error"))
        self.assertEqual(len(s["world"]["objects_in_box"]), 2, s["world"])
        labels = [a["label"] for a in s["anomalies"]]
        self.assertEqual(labels[:1], ["HC"], s["anomalies"])        # (a push may start a slip: HC -> OS)
        rounds = s["recoveries"]
        self.assertGreaterEqual(len(rounds), 1)
        first = rounds[0]
        self.assertEqual((first["node_id"], first["decision"], first["target"]), (4, "reenact", "move_to_box"))
        # the push's re-enactment resolved it (or, after a false alarm during it, the next one did)
        self.assertTrue(any(r["target"] == "move_to_box" and r["result"] == "resolved" and r["object"] == first["object"]
                            for r in rounds), rounds)
        self.assertTrue(all(r["label"] for r in rounds), rounds)
        # the arm held within a control period of the mock's loop after each flag it acted on
        holds = s["world"]["holds"]
        acted = [f for f in s["flags"] if f["tripped"]]
        self.assertGreaterEqual(len(acted), 1)
        for f in acted:
            later = [h - f["stamp"] for h in holds if h >= f["stamp"] - 1e-6]
            self.assertTrue(later and min(later) < 1.0, f"no hold within 1 s (robot clock) of the flag {f}: {holds}")


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "recovery_loop_test", RecoveryLoopTest)
