#!/usr/bin/env python3
"""rostest: a pair without a re-enactment policy -- the critic asks, the operator answers over ROS.

1. The answer service refuses an answer when nothing waits (and nothing changes).
2. A push on the gripper during move-to-box is flagged; the critic has no policy for
   (move-to-box, HC) and answers ``ask``; the task holds and publishes its question on
   /smach_recovery/ask/request; the scripted operator answers behaviour 3 (re-enact move-to-box).
3. The critic learned the answer: its policy (stats and file) holds (3, HC) -> {3: 1}; the
   re-enactment resolved the anomaly and the object is packed.
"""

import json
import os
import threading
import time
import unittest

import rospy
import rostest
from std_msgs.msg import String

from smach_recovery.msg import SkillTag
from smach_recovery.ros import names
from smach_recovery.srv import GetJson, InjectAnomaly, OperatorAnswer


class RecoveryAskTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("recovery_ask_test")
        cls.lock = threading.Lock()
        cls.questions, cls.tags = [], []
        cls.summary_path = rospy.get_param("summary_path")
        rospy.Subscriber(names.ASK_REQUEST, String, cls._on_question)
        rospy.Subscriber(names.SKILL_TAG, SkillTag, cls._on_tag)
        for srv in (names.INJECT_ANOMALY, names.ASK_ANSWER, names.RECOVERY_DECIDE, names.RECOVERY_STATS):
            rospy.wait_for_service(srv, 120)
        cls.inject = rospy.ServiceProxy(names.INJECT_ANOMALY, InjectAnomaly)
        cls.answer = rospy.ServiceProxy(names.ASK_ANSWER, OperatorAnswer)

    @classmethod
    def _on_question(cls, m):
        with cls.lock:
            cls.questions.append(json.loads(m.data))

    @classmethod
    def _on_tag(cls, m):
        with cls.lock:
            if not cls.tags or cls.tags[-1] != m.tag:
                cls.tags.append(m.tag)

    def wait_for(self, cond, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not rospy.is_shutdown():
            with self.lock:
                if cond():
                    return
            time.sleep(0.05)
        self.fail(f"timed out after {timeout} s waiting for {what}; tags {self.tags[-12:]}, questions {self.questions}")

    def stats(self):
        return json.loads(rospy.ServiceProxy(names.RECOVERY_STATS, GetJson)().json)

    def test_ask(self):
        # 1. nothing waits: refused -------------------------------------------------------
        reply = self.answer(target_behavior=3, teach=False)
        self.assertFalse(reply.success)
        self.assertIn("nothing waits", reply.message)
        self.assertEqual(self.stats()["answers"], 0)
        # 2. the push, the question, the answer ---------------------------------------------
        self.wait_for(lambda: 4 in self.tags, 150, "the first move-to-box")
        time.sleep(0.5)
        res = self.inject("HC", 0.0, json.dumps({"link": "tool", "force": [0.0, 22.0, 4.0], "duration": 0.4}))
        self.assertTrue(res.ok, res.message)
        self.wait_for(lambda: any(q.get("waiting") for q in self.questions), 60, "the robot's question")
        q = next(q for q in self.questions if q.get("waiting"))
        self.assertEqual((q["node_id"], q["label"], q["behavior"], q["key"]),
                         (4, "HC", 3, "nominal_node_4_anomaly_type_HC"), q)
        self.assertIn("/smach_recovery/ask/answer", q["message"])
        self.wait_for(lambda: any(not q.get("waiting") for q in self.questions), 60, "the question answered")
        # 3. learned, re-enacted, packed ----------------------------------------------------
        self.wait_for(lambda: os.path.exists(self.summary_path), 200, "the task's summary")
        with open(self.summary_path) as f:
            s = json.load(f)
        self.assertEqual(s["outcome"], "task_done", s.get("error"))
        first = s["recoveries"][0]
        self.assertTrue(first.get("asked"), first)
        self.assertEqual(first["answer"], {"teach": False, "target_behavior": 3})
        self.assertEqual((first["decision"], first["target"]), ("reenact", "move_to_box"))
        self.assertTrue(any(r["target"] == "move_to_box" and r["result"] == "resolved" for r in s["recoveries"]),
                        s["recoveries"])
        stats = self.stats()
        self.assertEqual(stats["answers"], 1, stats)
        learned = {(p["behavior"], p["anomaly"]): p["targets"] for p in stats["policy"]["policies"]}
        self.assertEqual(learned[(3, "HC")], {"3": 1})
        with open(stats["policy_path"]) as f:
            saved = json.load(f)
        self.assertIn({"behavior": 3, "anomaly": "HC", "targets": {"3": 1}}, saved["policies"])


if __name__ == "__main__":
    rostest.rosrun("smach_recovery", "recovery_ask_test", RecoveryAskTest)
