#!/usr/bin/env python3
"""rostest: a recorded trial bag replayed through the ROS nodes gives the batch code's flags.

``rosbag play --clock`` replays test/data/replay_trial/record.bag (a mock-Baxter trial
with an injected human collision, recorded by trial_recorder) into the feature buffer
node running the fixture bundle's detectors.  The same bag read offline (bag_dataset:
the batch feature code, then the same node-switching detector) must give the same
/anomaly_detection_signal flags -- stamps and nodes -- and the same feature rows in Redis.
"""

import threading
import time
import unittest

import numpy as np
import rospy
import rostest

from smach_recovery.introspection import RedisFeatureBuffer, default_spec
from smach_recovery.introspection.bundle import IntrospectionBundle
from smach_recovery.introspection.online import NodeSwitchingDetector, node_ids_at
from smach_recovery.msg import AnomalySignal
from std_srvs.srv import SetBool
from smach_recovery.ros import names
from smach_recovery.ros.bag_dataset import features_from_streams, open_bag, read_trial_streams


class BagReplayTest(unittest.TestCase):
    def test_replayed_flags_equal_the_batch_flags(self):
        rospy.init_node("test_bag_replay")
        bag_path = rospy.get_param("/replay_bag")
        bundle_dir = rospy.get_param("/replay_bundle")
        port = int(rospy.get_param("/redis_port"))
        lock = threading.Lock()
        online = []
        rospy.Subscriber(names.ANOMALY_SIGNAL, AnomalySignal,
                         lambda m: online.append((m.header.stamp.to_sec(), m.node_id)))

        # ---- batch: the recording through the offline code
        with open_bag(bag_path) as (bag, _note):
            streams = read_trial_streams(bag)
        spec = default_spec()
        (t, X), _ = features_from_streams(spec, streams)
        nodes = node_ids_at(streams["tag"][0], streams["tag"][1], t)
        bundle = IntrospectionBundle.load(bundle_dir)
        batch = NodeSwitchingDetector(bundle.detectors).run(t, X, nodes)
        self.assertGreaterEqual(len(batch), 1, "the recording's collision is not flagged by the batch code")
        # the first flag is the collision: the wrist force rises past 5 N within 0.3 s of it
        f0 = batch[0]
        near = (t >= f0.stamp) & (t <= f0.stamp + 0.3)
        self.assertEqual(f0.node, 1)
        self.assertGreater(float(X[near, spec.feature_names.index("force_norm")].max()), 5.0)
        t_end = float(max(streams["wrench"][0].max(), streams["endpoint"][0].max()))

        # ---- online: start the (paused) replay now that the batch reference is done
        rospy.wait_for_service("/replay/pause_playback", 60)
        res = rospy.ServiceProxy("/replay/pause_playback", SetBool)(False)
        self.assertTrue(res.success, res.message)
        # ---- wait for the replay to pass the end of the recording
        deadline = time.monotonic() + 240.0            # wall clock: sim time starts at 0
        while not rospy.is_shutdown() and rospy.get_time() < t_end - 0.05:   # /clock stops with the bag
            self.assertLess(time.monotonic(), deadline, f"the replay did not reach {t_end:.3f}")
            time.sleep(0.1)
        time.sleep(2.0)                                 # the last rows: max_latency + loop
        with lock:
            got = sorted(online)
        want = [(f.stamp, f.node) for f in batch]
        self.assertEqual([n for _, n in got], [n for _, n in want], f"online {got} vs batch {want}")
        np.testing.assert_allclose([s for s, _ in got], [s for s, _ in want], atol=1e-6)

        # ---- the rows in Redis are the batch rows (the last ~10 s kept)
        buf = RedisFeatureBuffer(spec.dim, port=port)
        win = buf.window(t[0], t[-1])
        self.assertGreater(len(win.t), 1000)
        idx = np.searchsorted(t, win.t)
        np.testing.assert_allclose(t[idx], win.t, atol=1e-6)
        np.testing.assert_allclose(win.X, X[idx], rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(win.node, nodes[idx])


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "bag_replay", BagReplayTest)
