"""RobotInterface over ROS: the Cartesian trajectory action, the gripper service,
the endpoint-state topic and the skill-tag topic."""

import threading

import actionlib
import rospy

from smach_recovery.msg import (EndpointState, FollowCartesianTrajectoryAction,
                                FollowCartesianTrajectoryGoal, SkillTag)
from smach_recovery.srv import GripperCommand

from ..task.interfaces import ABORTED, PREEMPTED, SUCCEEDED, GripperResult, TrajectoryResult
from . import names
from .convert import msg_to_pose, pose_to_msg

__all__ = ["RosRobot"]


class RosRobot:
    """Implements :class:`smach_recovery.task.interfaces.RobotInterface` with ROS I/O."""

    def __init__(self, connect_timeout=30.0):
        self._lock = threading.Lock()
        self._pose = None
        self._tag_pub = rospy.Publisher(names.SKILL_TAG, SkillTag, queue_size=10, latch=True)
        self._sub = rospy.Subscriber(names.ENDPOINT_STATE, EndpointState, self._on_state, queue_size=1)
        self._action = actionlib.SimpleActionClient(names.TRAJECTORY_ACTION, FollowCartesianTrajectoryAction)
        if not self._action.wait_for_server(rospy.Duration(connect_timeout)):
            raise RuntimeError(f"trajectory action {names.TRAJECTORY_ACTION} not available after {connect_timeout} s")
        rospy.wait_for_service(names.GRIPPER_COMMAND, timeout=connect_timeout)
        self._gripper = rospy.ServiceProxy(names.GRIPPER_COMMAND, GripperCommand, persistent=False)
        deadline = rospy.get_time() + connect_timeout
        while self._pose is None and not rospy.is_shutdown():
            if rospy.get_time() > deadline:
                raise RuntimeError(f"no message on {names.ENDPOINT_STATE} within {connect_timeout} s")
            rospy.sleep(0.05)

    def _on_state(self, msg):
        pose = msg_to_pose(msg.pose)
        with self._lock:
            self._pose = pose

    def current_pose(self):
        with self._lock:
            return self._pose.copy()

    def execute_trajectory(self, times, poses, timeout=None):
        goal = FollowCartesianTrajectoryGoal()
        goal.time_from_start = [float(t) for t in times]
        goal.poses = [pose_to_msg(p) for p in poses]
        self._action.send_goal(goal)
        finished = self._action.wait_for_result(rospy.Duration(timeout or 0.0))
        if not finished:
            self._action.cancel_goal()
            return TrajectoryResult(ABORTED, self.current_pose(), f"no result within {timeout:.1f} s")
        result = self._action.get_result()
        state = self._action.get_state()
        if result is None:
            return TrajectoryResult(ABORTED, self.current_pose(), f"action ended in state {state} without result")
        if result.error_code == 0:
            status = SUCCEEDED
        elif result.error_code == -3:
            status = PREEMPTED
        else:
            status = ABORTED
        return TrajectoryResult(status, msg_to_pose(result.final_pose), result.error_string)

    def set_gripper(self, width, timeout=None):
        resp = self._gripper(width=float(width), wait=True)
        return GripperResult(resp.width, resp.gripping, resp.message)

    def tag_listeners(self):
        """How many subscribers (e.g. a rosbag recorder) listen to the skill-tag topic."""
        return self._tag_pub.get_num_connections()

    def set_active_tag(self, tag, name=""):
        msg = SkillTag()
        msg.header.stamp = rospy.Time.now()
        msg.tag = int(tag)
        msg.node_name = name
        self._tag_pub.publish(msg)
