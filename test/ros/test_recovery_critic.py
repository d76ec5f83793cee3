#!/usr/bin/env python3
"""rostest: the recovery critic answers over ROS, refuses bad requests, and its counts survive a respawn."""

import json
import math
import os
import signal
import unittest
import xmlrpc.client

import rosgraph
import rospy
import rostest

from smach_recovery.ros import names
from smach_recovery.srv import GetJson, RecoveryDecision, RecoveryOutcome

NODE = "/recovery_critic"


def wait_for(predicate, timeout, period=0.2):
    deadline = rospy.get_time() + timeout
    while rospy.get_time() < deadline and not rospy.is_shutdown():
        if predicate():
            return True
        rospy.sleep(period)
    return predicate()


def critic_pid():
    """The critic process's pid, or None while it is down."""
    try:
        uri = rosgraph.Master("/test_recovery_critic").lookupNode(NODE)
        code, _msg, pid = xmlrpc.client.ServerProxy(uri).getPid("/test_recovery_critic")
        return pid if code == 1 else None
    except (OSError, xmlrpc.client.Error, rosgraph.MasterError) as exc:
        rospy.logdebug("critic pid: %s", exc)
        return None


class RecoveryCriticTest(unittest.TestCase):
    def setUp(self):
        rospy.init_node("test_recovery_critic")
        self.state_path = rospy.get_param("/state_path")
        rospy.wait_for_service(names.RECOVERY_DECIDE, 20)
        rospy.wait_for_service(names.RECOVERY_STATS, 20)

    def tearDown(self):
        for name in os.listdir(os.path.dirname(self.state_path)):
            if name.startswith(os.path.basename(self.state_path)):
                os.unlink(os.path.join(os.path.dirname(self.state_path), name))

    def call(self, name, srv, *args):
        rospy.wait_for_service(name, 20)
        return rospy.ServiceProxy(name, srv)(*args)

    def decide(self, node_id, label, confidence=0.9, stamp=None, signal_returned=True):
        return self.call(names.RECOVERY_DECIDE, RecoveryDecision, node_id, label, confidence,
                         rospy.get_time() if stamp is None else stamp, signal_returned)

    def stats(self):
        return json.loads(self.call(names.RECOVERY_STATS, GetJson).json)

    def test_decisions_outcomes_bad_requests_and_a_respawn(self):
        # a human collision during move-to-box: re-enact it from the node itself
        d = self.decide(4, "HC")
        self.assertTrue(d.ok, d.message)
        self.assertEqual((d.decision, d.target, d.target_node_id, d.key, d.failures),
                         ("reenact", "move_to_box", 4, "nominal_node_4_anomaly_type_HC", 0))
        out = self.call(names.RECOVERY_OUTCOME, RecoveryOutcome, 4, "HC", False)
        self.assertTrue(out.ok, out.message)
        self.assertEqual((out.failures, out.rounds), (1, 1))
        expected = [{"node": "move_to_box", "label": "HC", "failures": 1, "pending": False, "rounds": 1}]
        self.assertEqual(self.stats()["counts"], expected)
        with open(self.state_path) as handle:
            self.assertEqual(json.load(handle)["pairs"], expected)
        f = self.decide(2, "unknown", 0.2)
        self.assertEqual((f.decision, f.target, f.target_node_id), ("resume", "pre_pick_to_pick", 2))

        # kill the critic (a crash: SIGKILL) and wait for roslaunch to respawn it
        pid = critic_pid()
        self.assertIsNotNone(pid, "the critic's pid is not reachable")
        os.kill(pid, signal.SIGKILL)
        self.assertTrue(wait_for(lambda: critic_pid() not in (None, pid), 20), "the critic was not respawned")
        respawned = critic_pid()
        stats = self.stats()
        self.assertEqual((stats["restored_pairs"], stats["counts"], stats["requests"]), (1, expected, 0))

        # it continues where it was: one more re-enactment, then teach, then halt
        d = self.decide(4, "HC")
        self.assertEqual((d.decision, d.failures), ("reenact", 1))
        d = self.decide(4, "HC")
        self.assertEqual((d.decision, d.target, d.failures), ("teach", "", 2))
        d = self.decide(4, "HC")
        self.assertEqual(d.decision, "halt")
        self.assertIn("max_rounds 3", d.reason)

        # bad requests: ok false with the cause, nothing counted, the node stays up
        for args, cause in [((99, "HC"), "no node with id 99"), ((4, "XX"), "unknown anomaly label 'XX'"),
                            ((4, "HC", math.nan), "confidence must be a finite number"),
                            ((4, "HC", 1.5), "confidence must be in [0.0, 1.0]"),
                            ((4, "HC", 0.9, math.inf), "stamp must be a finite number")]:
            bad = self.decide(*args)
            self.assertFalse(bad.ok, args)
            self.assertIn(cause, bad.message)
        bad = self.call(names.RECOVERY_OUTCOME, RecoveryOutcome, 4, "XX", True)
        self.assertFalse(bad.ok)
        self.assertIn("unknown anomaly label 'XX'", bad.message)
        stats = self.stats()
        self.assertEqual((stats["errors"], stats["decisions"]["halt"], stats["counts"][0]["rounds"]), (6, 1, 3))
        self.assertEqual(critic_pid(), respawned)              # still up: the same process answered them all

        # the milestone is reached: the node's counts clear, on disk too
        out = self.call(names.RECOVERY_OUTCOME, RecoveryOutcome, 4, "HC", True)
        self.assertTrue(out.ok and (out.failures, out.rounds) == (0, 0), out.message)
        self.assertEqual(self.stats()["counts"], [])
        with open(self.state_path) as handle:
            self.assertEqual(json.load(handle)["pairs"], [])


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "recovery_critic_service", RecoveryCriticTest)
