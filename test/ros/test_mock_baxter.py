#!/usr/bin/env python3
"""rostest: the mock Baxter speaks the real robot's interface and survives bad input."""

import io
import json
import socket
import threading
import time
import unittest
import xmlrpc.client

import actionlib
import numpy as np
import rospy
import rostest
from geometry_msgs.msg import WrenchStamped

from smach_recovery.msg import (EndpointState, FollowCartesianTrajectoryAction,
                                FollowCartesianTrajectoryGoal, StaticData)
from smach_recovery.srv import GetJson, GripperCommand, InjectAnomaly
from smach_recovery.ros import names
from smach_recovery.ros.convert import msg_to_pose, pose_to_msg
from smach_recovery.ros.tf_frames import TfFrameSource


class Counter:
    def __init__(self, topic, cls):
        self.n = 0
        self.last = None
        self.lock = threading.Lock()
        self.sub = rospy.Subscriber(topic, cls, self.cb, queue_size=2000)

    def cb(self, msg):
        with self.lock:
            self.n += 1
            self.last = msg


class Arrivals:
    """Receive times (monotonic) of a topic's messages."""

    def __init__(self, topic, cls):
        self.times = []
        self.sub = rospy.Subscriber(topic, cls, lambda _m: self.times.append(time.monotonic()), queue_size=5000)


def stalled_subscriber(topic, cls, caller_id="/stalled_probe"):
    """A TCPROS subscriber that connects to ``topic``'s publisher with a 4 kB receive buffer and
    then never reads (a stopped process): the publisher's socket fills within a fraction of a
    second.  Returns the socket."""
    from rosgraph.masterapi import Master
    from rospy.impl.tcpros_base import read_ros_handshake_header, write_ros_handshake_header
    master = Master(caller_id)
    pubs = [nodes for t, nodes in master.getSystemState()[0] if t == topic][0]
    uri = master.lookupNode(pubs[0])
    code, msg, proto = xmlrpc.client.ServerProxy(uri).requestTopic(caller_id, topic, [["TCPROS"]])
    assert code == 1 and proto[0] == "TCPROS", msg
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect((proto[1], proto[2]))
    write_ros_handshake_header(sock, {"callerid": caller_id, "topic": topic, "md5sum": cls._md5sum,
                                      "type": cls._type, "tcp_nodelay": "1"})
    read_ros_handshake_header(sock, io.BytesIO(), 65536)
    return sock


class MockBaxterTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_mock_baxter")
        cls.action = actionlib.SimpleActionClient(names.TRAJECTORY_ACTION, FollowCartesianTrajectoryAction)
        assert cls.action.wait_for_server(rospy.Duration(30)), "no trajectory action server"
        rospy.wait_for_service(names.GRIPPER_COMMAND, 30)
        cls.gripper = rospy.ServiceProxy(names.GRIPPER_COMMAND, GripperCommand)
        cls.summary = rospy.ServiceProxy(names.WORLD_SUMMARY, GetJson)
        cls.state = Counter(names.ENDPOINT_STATE, EndpointState)
        rospy.sleep(1.0)

    def pose(self):
        return msg_to_pose(rospy.wait_for_message(names.ENDPOINT_STATE, EndpointState, 5).pose)

    def send(self, times, poses, timeout=20.0):
        goal = FollowCartesianTrajectoryGoal()
        goal.time_from_start = list(times)
        goal.poses = [pose_to_msg(p) for p in poses]
        self.action.send_goal(goal)
        self.assertTrue(self.action.wait_for_result(rospy.Duration(timeout)), "no action result")
        return self.action.get_result()

    def test_1_sensor_topics_at_their_rates(self):
        wrench = Counter(names.WRENCH, WrenchStamped)
        tactile = Counter(names.TACTILE_STATIC, StaticData)
        n0 = self.state.n
        rospy.sleep(3.0)
        # default rates 1000 / 1000 / 100 Hz; allow for start-up and a loaded CI machine (the rates
        # themselves are measured by bench/mock_baxter_rates.py, not asserted here)
        self.assertGreater(wrench.n, 0.6 * 3000, f"wrench: {wrench.n} msgs in 3 s")
        self.assertGreater(tactile.n, 0.6 * 3000, f"tactile: {tactile.n} msgs in 3 s")
        self.assertGreater(self.state.n - n0, 0.6 * 300)
        taxels = tactile.last.taxels
        self.assertEqual([len(t.values) for t in taxels], [28, 28])
        self.assertEqual(self.state.last.header.frame_id, "base")

    def test_2_tf_frames_of_the_world(self):
        frames = TfFrameSource()
        box = frames.lookup("packaging_box", timeout=5.0)
        np.testing.assert_allclose(box[:2], [0.60, -0.55], atol=1e-6)
        deadline = rospy.get_time() + 20.0
        while not frames.frames("object_") and rospy.get_time() < deadline:
            rospy.sleep(0.2)
        self.assertTrue(frames.frames("object_"), "the co-worker placed no object within 20 s")

    def test_3_trajectory_is_tracked(self):
        start = self.pose()
        goal = start.copy()
        goal[:3] += [0.05, 0.05, -0.05]
        times = np.linspace(0.0, 1.5, 31)
        poses = np.array([start + (goal - start) * s for s in np.linspace(0, 1, 31)])
        result = self.send(times, poses)
        self.assertEqual(result.error_code, 0, result.error_string)
        np.testing.assert_allclose(msg_to_pose(result.final_pose)[:3], goal[:3], atol=0.005)

    def test_4_bad_goals_are_rejected_and_the_node_survives(self):
        here = self.pose()
        far = here.copy()
        far[0] = 3.0
        result = self.send([0.0, 1.0], [here, far])
        self.assertEqual(result.error_code, -2, result.error_string)
        self.assertIn("workspace", result.error_string)
        goal = FollowCartesianTrajectoryGoal()            # 2 times, 1 pose
        goal.time_from_start = [0.0, 1.0]
        goal.poses = [pose_to_msg(here)]
        self.action.send_goal(goal)
        self.action.wait_for_result(rospy.Duration(10))
        result = self.action.get_result()
        self.assertEqual(result.error_code, -1, result.error_string)
        self.assertIn("2 times but 1 poses", result.error_string)
        nan = here.copy()
        nan[1] = float("nan")
        self.assertLess(self.send([0.0, 1.0], [here, nan]).error_code, 0)
        # still alive and publishing
        n0 = self.state.n
        rospy.sleep(0.5)
        self.assertGreater(self.state.n, n0)

    def test_5_gripper_service(self):
        closed = self.gripper(width=0.0, wait=True)
        self.assertTrue(closed.success)
        self.assertLess(closed.width, 0.005)
        self.assertFalse(closed.gripping)                  # nothing between the fingers up here
        opened = self.gripper(width=0.1, wait=True)
        self.assertAlmostEqual(opened.width, 0.1, delta=0.003)
        bad = self.gripper(width=5.0, wait=False)
        self.assertFalse(bad.success)
        self.assertIn("rejected", bad.message)

    def test_6_world_summary(self):
        summary = json.loads(self.summary().json)
        self.assertEqual(summary["objects_total"], 6)
        self.assertEqual(summary["objects_in_box"], [])


    def test_7_injected_anomaly_has_ground_truth(self):
        inject = rospy.ServiceProxy(names.INJECT_ANOMALY, InjectAnomaly)
        truth = rospy.ServiceProxy(names.ANOMALY_GROUND_TRUTH, GetJson)
        bad = inject(kind="XX", delay=0.0, params_json="")
        self.assertFalse(bad.ok)
        self.assertIn("HC", bad.message)                   # names what it accepts
        self.assertFalse(inject(kind="HC", delay=0.0, params_json="[1, 2]").ok)
        t_req = rospy.get_time()
        ok = inject(kind="HC", delay=0.2, params_json='{"force": 25.0, "duration": 0.3, "link": "tool"}')
        self.assertTrue(ok.ok, ok.message)
        rospy.sleep(1.5)
        log = json.loads(truth().json)
        self.assertEqual([r["label"] for r in log], ["HC"])
        self.assertAlmostEqual(log[0]["stamp"], t_req + 0.2, delta=0.5)

    def test_8_a_subscriber_that_stops_reading_holds_up_no_other(self):
        # the sensor topics are published synchronously from one thread (ros/batch_publisher.py):
        # a subscriber whose socket buffers are full must be dropped, not waited for
        from rosgraph.masterapi import Master
        node_api = xmlrpc.client.ServerProxy(Master("/stalled_probe").lookupNode("/mock_baxter"))

        def probe_connected():
            code, _msg, info = node_api.getBusInfo("/stalled_probe")
            return code == 1 and any(c[1] == "/stalled_probe" and c[4] == names.TACTILE_STATIC for c in info)

        wrench = Arrivals(names.WRENCH, WrenchStamped)
        rospy.sleep(1.0)
        probe = stalled_subscriber(names.TACTILE_STATIC, StaticData)
        try:
            t0 = time.monotonic()
            while not probe_connected() and time.monotonic() - t0 < 10.0:   # rospy adds it after the handshake
                rospy.sleep(0.05)
            self.assertTrue(probe_connected(), "the probe subscriber never connected")
            # ~0.5 MB/s of taxels fill the publisher's send buffer (at most 4 MB here) within seconds
            while probe_connected() and time.monotonic() - t0 < 40.0:
                rospy.sleep(0.5)
            dropped = time.monotonic() - t0
            self.assertFalse(probe_connected(), "the stalled subscriber was never dropped")
            rospy.sleep(1.0)
            arrived = [t for t in wrench.times if t >= t0]
            span = time.monotonic() - t0
            self.assertGreater(len(arrived), 0.6 * 1000 * span,
                               f"wrench: {len(arrived)} msgs in {span:.1f} s beside a stalled subscriber")
            gaps = np.diff([t0] + arrived)
            self.assertLess(float(gaps.max()), 1.0, f"the wrench stream stopped for {gaps.max():.2f} s while a "
                                                    f"subscriber was stalled (dropped after {dropped:.1f} s)")
        finally:
            probe.close()
            wrench.sub.unregister()

if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "mock_baxter_interfaces", MockBaxterTest)
