#!/usr/bin/env python3
"""rostest: the feature buffer node keeps ~the last 10 s of 200 Hz feature rows in Redis."""

import json
import subprocess
import time
import unittest

import numpy as np
import rospy
import rostest

from smach_recovery.introspection import RedisFeatureBuffer, default_spec
from smach_recovery.srv import GetJson


class FeatureBufferTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_feature_buffer")

    def test_rows_rate_retention_and_values(self):
        port = rospy.get_param("/redis_port")
        rospy.wait_for_service("/feature_buffer/stats", 30)
        stats = rospy.ServiceProxy("/feature_buffer/stats", GetJson)
        spec = default_spec()
        buf = RedisFeatureBuffer(spec.dim, port=port)
        rospy.sleep(14.0)                                   # longer than the retention
        now = rospy.get_time()
        win = buf.window(now - 5.0, now)
        self.assertTrue(buf.last_read_complete)
        span = win.t[-1] - win.t[0]
        rate = (len(win.t) - 1) / span
        self.assertGreater(rate, 195.0, f"{len(win.t)} rows over {span:.2f} s")
        np.testing.assert_allclose(np.diff(win.t), 1.0 / spec.rate, atol=1e-6)   # one time base
        # rows follow the robot's clock, which a loaded machine puts behind the wall clock: the
        # bound catches a stalled pipeline, not a slow one (latency is measured by bench/)
        self.assertLess(now - win.t[-1], 2.0, "rows lag the clock by more than 2 s")
        everything = buf.window(0.0, now + 1.0)
        held = everything.t[-1] - everything.t[0]
        self.assertGreater(held, 9.5)
        self.assertLess(held, 13.0, f"the buffer holds {held:.1f} s: it is not trimmed")
        names = spec.feature_names
        force_norm = win.X[:, names.index("force_norm")]
        # the FT is tared on its first 0.5 s: an empty hand at rest reads only sensor noise
        self.assertLess(float(np.median(force_norm)), 1.5, "the wrist FT was not tared")
        self.assertGreater(float(np.median(force_norm)), 0.0)
        self.assertLess(float(np.max(win.X[:, names.index("linear_velocity_norm")])), 0.05, "the arm is at rest")
        tactile = win.X[:, names.index("tactile_std_max")]
        # empty hand: the no-contact level (~17), apart from the sensor's false-contact bursts
        self.assertLess(float(np.median(tactile)), 30.0)
        self.assertGreater(float(np.median(tactile)), 5.0)
        s = json.loads(stats().json)
        self.assertEqual(set(s["malformed"].values()), {0}, s["malformed"])      # per stream + skill_tag
        self.assertTrue(s["redis_connected"])
        self.assertLess(s["loop_ms_p99"], 100.0)          # a pathology, not a slow machine (bench/ measures it)

    def test_z_redis_killed_and_respawned_the_node_reconnects_by_itself(self):
        port = rospy.get_param("/redis_port")
        stats = rospy.ServiceProxy("/feature_buffer/stats", GetJson)
        rospy.wait_for_service("/feature_buffer/stats", 30)
        before = json.loads(stats().json)
        self.assertTrue(before["redis_connected"])
        # SIGKILL the server (roslaunch respawns it after 1 s, empty: no persistence)
        killed = subprocess.run(["pkill", "-KILL", "-f", f"redis-server 127.0.0.1:{port}"])
        self.assertEqual(killed.returncode, 0, "no redis-server process to kill")
        t_kill = rospy.get_time()
        deadline = time.monotonic() + 30.0
        s = before
        while time.monotonic() < deadline:
            rospy.sleep(0.5)
            s = json.loads(stats().json)
            if s["redis"].get("outages", 0) > before["redis"].get("outages", 0) and s["redis_connected"] \
                    and (s["redis_length"] or 0) > 200:
                break
        self.assertGreater(s["redis"].get("outages", 0), before["redis"].get("outages", 0), s["redis"])
        self.assertTrue(s["redis_connected"], s["redis"])
        # rows flow again: the newest are fresh and on the one time base
        buf = RedisFeatureBuffer(default_spec().dim, port=port)
        now = rospy.get_time()
        win = buf.window(now - 1.0, now)
        self.assertTrue(buf.last_read_complete)
        self.assertGreater(len(win.t), 150, f"{len(win.t)} rows in the last second after the restart")
        self.assertGreater(win.t[0], t_kill)
        np.testing.assert_allclose(np.diff(win.t), 1.0 / default_spec().rate, atol=1e-6)


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "feature_buffer_rows", FeatureBufferTest)
