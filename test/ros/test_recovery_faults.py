#!/usr/bin/env python3
"""rostest: a node of the recovery loop killed while the task waits on it during a recovery.

A push during move-to-box is flagged; 0.6 s after the flag is on /anomaly_detection_signal the
task node's request to /anomaly_classification is in flight (it waits for the flag's post-window)
and the test kills the ``~victim`` node's process (SIGKILL; roslaunch respawns it):

* ``/anomaly_classification`` (default): the task must hold (no node runs), retry, get its
  classification from the respawned service (the window is in Redis, not in the dead process),
  re-enact move-to-box and finish with the object in the box;
* ``redis:PORT``: the redis-server comes back empty; the task holds and either still gets its
  classification and finishes, or halts saying why -- it never runs on with a default label.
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


def redis_pid(port):
    """The pid of the redis-server listening on ``port`` (not a ROS node: found in /proc; it
    retitles itself ``redis-server 127.0.0.1:PORT``)."""
    want = f":{port}".encode()
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as f:
                words = f.read().replace(b"\0", b" ").split()
        except OSError:
            continue
        if words and words[0].endswith(b"redis-server") and any(w.endswith(want) for w in words[1:]):
            return int(d)
    return None


def victim_pid(victim):
    """``redis:PORT`` -> the redis-server's pid; a node name -> the node's pid."""
    if victim.startswith("redis:"):
        return redis_pid(victim.split(":", 1)[1])
    return node_pid(victim)


class RecoveryFaultsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("recovery_faults_test")
        cls.lock = threading.Lock()
        cls.flags, cls.tags = [], []
        cls.killed = {}
        cls.summary_path = rospy.get_param("summary_path")
        cls.victim = rospy.get_param("victim", CLASSIFIER)
        for srv in (names.INJECT_ANOMALY, names.ANOMALY_CLASSIFICATION, names.RECOVERY_DECIDE):
            rospy.wait_for_service(srv, 120)
        cls.victim_pid = victim_pid(cls.victim)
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
        if first and cls.victim_pid:
            # 0.6 s on, the task's request is in flight (the service answers 2 s after the flag)
            threading.Timer(0.6, os.kill, (cls.victim_pid, signal.SIGKILL)).start()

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

    def test_a_killed_node_is_waited_for_and_the_recovery_completes_or_halts_saying_why(self):
        self.assertIsNotNone(self.victim_pid, f"no pid for {self.victim}")
        self.wait_for(lambda: self.visits(4) >= 1, 150, "the first move-to-box")
        time.sleep(0.5)
        res = self.inject("HC", 0.0, json.dumps({"link": "tool", "force": [0.0, 22.0, 4.0], "duration": 0.4}))
        self.assertTrue(res.ok, res.message)
        self.wait_for(lambda: "at" in self.killed, 30, "a flag in move-to-box")
        self.wait_for(lambda: victim_pid(self.victim) not in (None, self.victim_pid), 60, f"{self.victim} respawned")
        self.wait_for(lambda: os.path.exists(self.summary_path), 240, "the task's summary")
        with open(self.summary_path) as f:
            s = json.load(f)
        first = s["recoveries"][0]
        with self.lock:
            killed_at = self.killed["at"]
            after = [t for _, t, w in self.tags if w > killed_at and t not in (0, -1)]
        if self.victim == CLASSIFIER or s["outcome"] == "task_done":
            self.assertEqual(s["outcome"], "task_done", s.get("error"))
            self.assertEqual(len(s["world"]["objects_in_box"]), 1, s["world"])
            self.assertEqual((first["node_id"], first["decision"], first["target"], first["result"]),
                             (4, "reenact", "move_to_box", "resolved"), first)
            self.assertTrue(first["label"], first)      # classified by the respawned service, no default
            # between the kill and the re-enactment no skill ran: the arm held (tag -1; the
            # recovery transit's 1000 + id may precede the re-run)
            self.assertEqual([t for t in after if t != 1004][:1], [4], self.tags)
        else:
            # halted: with the reason, without a label, and nothing moved after the flag
            self.assertEqual(s["outcome"], "task_failed")
            self.assertIsNone(first["label"], first)
            self.assertTrue(s.get("error") and "classification" in s["error"], s.get("error"))
            self.assertEqual(after, [], self.tags)


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "recovery_faults_test", RecoveryFaultsTest)
