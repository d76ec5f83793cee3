#!/usr/bin/env python3
"""rostest: the AprilTag goal node on the mock Baxter's rendered hand camera (vision_goals.test)."""

import json
import math
import time
import unittest

import numpy as np
import rospy
import rostest
from sensor_msgs.msg import CameraInfo, Image

from smach_recovery.geometry import pose_to_matrix
from smach_recovery.ros import names
from smach_recovery.ros.tf_frames import TfFrameSource
from smach_recovery.srv import GetJson, InjectAnomaly
from smach_recovery.task.errors import GoalUnavailable
from smach_recovery.task.goals import GoalProvider
from smach_recovery.task.geometry_config import CellGeometry
from smach_recovery.config import ConfigReader, default_config_path, load_yaml

OBJECTS = ["cracker_box", "juice_bottle", "soap_box", "spray_bottle", "tea_box", "water_bottle"]


def _error(a, b):
    A, B = pose_to_matrix(a), pose_to_matrix(b)
    c = (np.trace(A[:3, :3].T @ B[:3, :3]) - 1) / 2
    return 1000 * float(np.linalg.norm(A[:3, 3] - B[:3, 3])), math.degrees(math.acos(max(-1.0, min(1.0, c))))


class VisionGoalsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_vision_goals")
        rospy.wait_for_service(names.WORLD_SUMMARY, 60)
        rospy.wait_for_service(names.VISION_STATS, 60)
        cls.summary = rospy.ServiceProxy(names.WORLD_SUMMARY, GetJson)
        cls.stats = rospy.ServiceProxy(names.VISION_STATS, GetJson)
        cls.inject = rospy.ServiceProxy(names.INJECT_ANOMALY, InjectAnomaly)
        cls.frames = TfFrameSource(max_age=1.0)
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:           # the co-worker puts all six in the bin
            s = json.loads(cls.summary().json)
            if len(s["objects_in_bin"]) == 6:
                break
            rospy.sleep(0.5)
        rospy.sleep(3.0)                             # at rest, a few frames seen

    def _wait(self, frame, timeout=10.0):
        deadline = time.monotonic() + timeout
        while True:
            try:
                return self.frames.lookup(frame, timeout=0.5)
            except LookupError:
                if time.monotonic() > deadline:
                    raise
                rospy.sleep(0.2)

    def test_1_frames_match_the_true_ones(self):
        for name in ["object_" + o for o in OBJECTS] + ["packaging_box"]:
            seen = self._wait(name)
            true = self.frames.buffer.lookup_transform("base", "truth/" + name, rospy.Time(0), rospy.Duration(2.0))
            from smach_recovery.ros.convert import transform_to_pose
            dp, dr = _error(seen, transform_to_pose(true.transform))
            self.assertLessEqual(dp, 5.0, f"{name}: {dp:.2f} mm from the truth")
            self.assertLessEqual(dr, 2.0, f"{name}: {dr:.2f} deg from the truth")
        st = json.loads(self.stats().json)
        self.assertGreater(st["frames"], 10)
        self.assertEqual(st["internal_errors"], 0)
        self.assertLess(st["cpu_share"], 0.5)

    def test_2_bad_input_is_skipped_and_counted(self):
        pub_img = rospy.Publisher(names.HAND_CAMERA_IMAGE, Image, queue_size=5)
        pub_info = rospy.Publisher(names.HAND_CAMERA_INFO, CameraInfo, queue_size=5)
        rospy.sleep(1.0)
        bad_info = CameraInfo()
        bad_info.header.frame_id = names.HAND_CAMERA_FRAME
        bad_info.width, bad_info.height = 1280, 800
        bad_info.K = [0.0] * 9
        bad_info.D = [0.0] * 5
        pub_info.publish(bad_info)
        for enc, data in (("yuv422", b"\x00" * 100), ("rgb8", b"\x00" * 100)):
            img = Image()
            img.header.stamp = rospy.Time.now()
            img.header.frame_id = names.HAND_CAMERA_FRAME
            img.width, img.height, img.encoding, img.step = 1280, 800, enc, 3840
            img.data = data
            pub_img.publish(img)
            rospy.sleep(0.3)
        rospy.sleep(1.5)
        st = json.loads(self.stats().json)
        skipped = st["skipped"]
        self.assertGreaterEqual(skipped.get("bad_camera_info", 0) + skipped.get("encoding", 0)
                                + skipped.get("short_data", 0), 1, skipped)
        # still serving from the good camera
        frames0 = st["frames"]
        rospy.sleep(2.0)
        self.assertGreater(json.loads(self.stats().json)["frames"], frames0)
        self._wait("packaging_box")

    def test_3_an_object_taken_away_is_no_goal_with_its_reason(self):
        self._wait("object_tea_box")
        r = self.inject("NO", 0.0, json.dumps({"target": "tea_box", "action": "remove"}))
        self.assertTrue(r.ok, r.message)
        rospy.sleep(2.5)
        with self.assertRaises(LookupError) as e:
            self.frames.lookup("object_tea_box", timeout=0.5)
        msg = str(e.exception)
        self.assertIn("last updated", msg)
        self.assertTrue("not seen" in msg or "outside the camera" in msg, msg)
        cfg = load_yaml(default_config_path("task.yaml"))
        cell = CellGeometry.from_reader(ConfigReader(cfg, "task").sub("cell"))
        goals = GoalProvider(self.frames, cell, wait_for_object=1.0)
        with self.assertRaises(GoalUnavailable) as g:
            goals.grasp_pose("tea_box")
        self.assertIn("no goal", str(g.exception))
        # the others are still goals
        self.assertNotIn("tea_box", goals.objects_in_bin())
        self.assertGreaterEqual(len(goals.objects_in_bin()), 4)


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "vision_goals", VisionGoalsTest)
