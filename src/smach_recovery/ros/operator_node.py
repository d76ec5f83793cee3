"""The mock world's scripted operator over ROS: the person who answers the robot's call for a
demonstration (the batch world's :class:`~smach_recovery.sim.operator.ScriptedOperator`).

On a waiting request on ``/smach_recovery/teaching/request`` it presses start, looks at the
scene (the mock Baxter's world summary: the box wall, the flaps standing on it, what hangs below
the tool), guides the arm along a human-like path
(:func:`~smach_recovery.sim.operator.plan_demonstration`) through the trajectory action -- on
the real robot the person moves the arm in zero-g mode -- and presses finish; if it sees nothing
to show it presses cancel.

It also answers the robot's questions on ``/smach_recovery/ask/request`` (a pair without a
re-enactment policy) through ``/smach_recovery/ask/answer``, by the scene
(:func:`~smach_recovery.sim.operator.choose_reenactment`).

Parameters
----------
~seed : int, default 11     the operator's random seed (the human-like variation)
~clearance : float, default 0.05   m kept above an obstacle
"""

import json
import threading

import numpy as np
import rospy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from smach_recovery.srv import GetJson, OperatorAnswer

from ..errors import SmachRecoveryError
from ..skills.teacher import ScriptedTeacher
from ..task.adaptation import TeachRequest, TeachingCancelled
from . import names
from .logbridge import bridge_logging
from .robot_client import RosRobot

__all__ = ["main", "OperatorNode"]


class OperatorNode:
    def __init__(self, seed=11, clearance=0.05):
        self.teacher = ScriptedTeacher(np.random.default_rng(int(seed)))
        self.clearance = float(clearance)
        self.robot = RosRobot()
        self._cond = threading.Condition()
        self._pending = None               # the newest waiting request not yet answered
        self._answered = None              # request_id of the last one answered
        self.shown = 0
        self.answered = 0
        self._question = None
        rospy.Subscriber(names.TEACHING_REQUEST, String, self._on_request, queue_size=1)
        rospy.Subscriber(names.ASK_REQUEST, String, self._on_question, queue_size=1)
        threading.Thread(target=self._work, daemon=True).start()

    def _button(self, service):
        rospy.wait_for_service(service, timeout=10.0)
        return rospy.ServiceProxy(service, Trigger)()

    def _scene(self):
        rospy.wait_for_service(names.WORLD_SUMMARY, timeout=10.0)
        return json.loads(rospy.ServiceProxy(names.WORLD_SUMMARY, GetJson)().json).get("scene") or {}

    def _on_request(self, msg):
        try:
            data = json.loads(msg.data)
        except ValueError:
            rospy.logwarn("operator: a teaching request that is not JSON: %r", msg.data[:200])
            return
        with self._cond:
            self._pending = data if data.get("waiting") else None
            self._cond.notify()

    def _on_question(self, msg):
        try:
            data = json.loads(msg.data)
        except ValueError:
            rospy.logwarn("operator: a question that is not JSON: %r", msg.data[:200])
            return
        if data.get("waiting"):
            threading.Thread(target=self._answer, args=(data,), daemon=True).start()

    def _answer(self, question):
        from ..sim.operator import choose_reenactment
        try:
            rospy.sleep(1.0)                       # a person walks up and looks
            choice = choose_reenactment(question, self._scene())
            rospy.wait_for_service(names.ASK_ANSWER, timeout=10.0)
            reply = rospy.ServiceProxy(names.ASK_ANSWER, OperatorAnswer)(
                target_behavior=int(choice["target_behavior"]), teach=False)
            self.answered += 1
            rospy.loginfo("operator: answered (%s, %s) with behaviour %d: %s", question.get("node"),
                          question.get("label"), choice["target_behavior"], reply.message)
        except (SmachRecoveryError, rospy.ROSException, rospy.ServiceException, KeyError, ValueError, TypeError) as exc:
            rospy.logerr("operator: could not answer the robot's question: %s", exc)

    def _work(self):
        """One request at a time; a request published while one is being answered (the robot
        refused the demonstration and asks again) is answered next."""
        while not rospy.is_shutdown():
            with self._cond:
                while self._pending is None or self._pending.get("request_id") == self._answered:
                    self._cond.wait(0.5)
                    if rospy.is_shutdown():
                        return
                data = self._pending
                self._answered = data.get("request_id")
            self._demonstrate(data)

    def _demonstrate(self, data):
        from ..sim.operator import plan_demonstration
        try:
            rospy.sleep(1.0)                       # a person walks up to the robot
            request = TeachRequest(data["node"], int(data["node_id"]), data["label"], data["key"],
                                   np.asarray(data["parent_goal"], float), np.asarray(self.robot.current_pose(), float),
                                   data["skill"], data["goal_rule"], data.get("reason", ""))
            try:
                (times, poses), width = plan_demonstration(request, self._scene(), self.teacher, self.clearance)
            except TeachingCancelled as exc:
                rospy.logwarn("operator: %s: cancelling", exc)
                self._button(names.TEACHING_CANCEL)
                return
            answer = self._button(names.TEACHING_START)
            if not answer.success:
                rospy.logwarn("operator: start refused: %s", answer.message)
                return
            if width is not None:              # the cuff's grip buttons, recorded with the rest
                self.robot.set_gripper(float(width), timeout=3.0)
            rospy.loginfo("operator: demonstrating '%s' (%.1f s)", request.key, float(times[-1]))
            self.robot.execute_trajectory(times[1:] - times[0], poses[1:], timeout=float(times[-1]) + 10.0)
            rospy.sleep(0.3)                       # lets go
            answer = self._button(names.TEACHING_FINISH)
            self.shown += 1
            rospy.loginfo("operator: finish: %s", answer.message)
        except (SmachRecoveryError, rospy.ROSException, rospy.ServiceException, KeyError, ValueError) as exc:
            rospy.logerr("operator: the demonstration failed: %s", exc)


def main():
    rospy.init_node("scripted_operator")
    bridge_logging()
    OperatorNode(seed=rospy.get_param("~seed", 11), clearance=rospy.get_param("~clearance", 0.05))
    rospy.loginfo("scripted_operator: waiting for teaching requests on %s", names.TEACHING_REQUEST)
    rospy.spin()
