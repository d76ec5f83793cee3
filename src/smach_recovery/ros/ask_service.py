"""The robot's question to its operator over ROS: which behaviour to re-enact for an anomaly
without a re-enactment policy (the critic's ``ask``).

:class:`RosAskOperator` is :class:`~smach_recovery.task.recovery_state.RecoveryRuntime`'s
``asking`` in the kitting node.  While the task holds it

* publishes the question on ``/smach_recovery/ask/request`` (std_msgs/String, JSON, latched):
  node, anomaly, compound key, the behaviour it happened in, the behaviours one can name, the
  object, and a ``message`` saying how to answer; ``waiting: false`` once answered;
* offers ``/smach_recovery/ask/answer`` (smach_recovery/OperatorAnswer: ``target_behavior`` or
  ``teach``); an answer when nothing waits, or naming a behaviour the graph does not have, is
  refused (``success: false`` with the reason) and the question stays open;
* waits until answered, or ``timeout`` s (then the task halts with the reason).

For example::

    rosservice call /smach_recovery/ask/answer "{target_behavior: 2, teach: false}"
"""

import json
import threading
import time

import rospy
from std_msgs.msg import String

from smach_recovery.srv import OperatorAnswer, OperatorAnswerResponse

from ..errors import SmachRecoveryError
from . import names

__all__ = ["RosAskOperator", "NotAnswered"]


class NotAnswered(SmachRecoveryError):
    """Nobody answered the robot's question in time (or ROS shut down)."""


class RosAskOperator:
    """The question topic and the answer service (see the module docs)."""

    def __init__(self, timeout=600.0):
        self.timeout = float(timeout)
        self._lock = threading.Lock()
        self._question = None
        self._answer = None
        self._done = threading.Event()
        self._asked = 0
        self.pub = rospy.Publisher(names.ASK_REQUEST, String, queue_size=1, latch=True)
        rospy.Service(names.ASK_ANSWER, OperatorAnswer, self._on_answer)

    def __call__(self, question):
        with self._lock:
            self._asked += 1
            self._question = dict(question, request_id=self._asked)
            self._answer = None
            self._done.clear()
        names_ = ", ".join(f"{b} {n}" for b, n in sorted(question["behaviors"].items()))
        message = (f"no re-enactment policy for {question['label']} at node {question['node_id']} "
                   f"'{question['node']}': which behaviour should the robot re-enact? ({names_}); call "
                   f"{names.ASK_ANSWER} with target_behavior, or teach: true to demonstrate an adaptive node")
        self.pub.publish(String(json.dumps(dict(self._question, waiting=True, message=message))))
        rospy.logwarn("recovery: %s", message)
        deadline = time.monotonic() + self.timeout
        try:
            while not self._done.wait(0.2):
                if rospy.is_shutdown():
                    raise NotAnswered("ROS is shutting down")
                if time.monotonic() > deadline:
                    raise NotAnswered(f"no answer on {names.ASK_ANSWER} within {self.timeout:.0f} s")
            return dict(self._answer)
        finally:
            with self._lock:
                self._question = None
            self.pub.publish(String(json.dumps({"waiting": False, "key": question["key"]})))

    def _on_answer(self, req):
        with self._lock:
            q = self._question
            if q is None:
                return OperatorAnswerResponse(False, "nothing waits for an answer")
            if self._done.is_set():
                return OperatorAnswerResponse(False, "already answered")
            if not req.teach and str(req.target_behavior) not in q["behaviors"]:
                return OperatorAnswerResponse(False, f"behaviour {req.target_behavior} is not one of "
                                                     f"{sorted(int(b) for b in q['behaviors'])}; or answer teach: true")
            self._answer = {"teach": bool(req.teach), "target_behavior": None if req.teach else int(req.target_behavior)}
            self._done.set()
        what = "teach" if req.teach else f"re-enact behaviour {req.target_behavior}"
        rospy.loginfo("recovery: the operator answered (%s, %s): %s", q["node"], q["label"], what)
        return OperatorAnswerResponse(True, f"{what} for {q['label']} at '{q['node']}'")
