"""RobotInterface over ROS: the Cartesian trajectory action, the gripper service,
the endpoint-state topic and the skill-tag topic."""

import threading
import time

import actionlib
import rospy

from smach_recovery.msg import (EndpointState, FollowCartesianTrajectoryAction,
                                FollowCartesianTrajectoryGoal, GripperState, SkillTag)
from smach_recovery.srv import GripperCommand

from ..task.interfaces import ABORTED, PREEMPTED, SUCCEEDED, GripperResult, TrajectoryResult
from . import names
from .convert import msg_to_pose, pose_to_msg

__all__ = ["RosRobot"]


class RosRobot:
    """Implements :class:`smach_recovery.task.interfaces.RobotInterface` with ROS I/O."""

    #: s without feedback or result before a trajectory counts as hung
    stall_timeout = 5.0
    #: a trajectory is cancelled after this multiple of its budget whatever its progress
    hard_factor = 4.0
    #: s between checks while waiting for a result
    poll_period = 0.05

    def __init__(self, connect_timeout=30.0):
        self._lock = threading.Lock()
        self.hold_requested = None
        self._pose = None
        self._feedback_at = None
        self._robot_stamp = rospy.Time(0)     # newest endpoint_state stamp: the robot's clock
        self._tag_stamp = rospy.Time(0)
        self._tag_pub = rospy.Publisher(names.SKILL_TAG, SkillTag, queue_size=10, latch=True)
        self._sub = rospy.Subscriber(names.ENDPOINT_STATE, EndpointState, self._on_state, queue_size=1)
        self._grip = None                      # the newest GripperState: (stamp s, width, gripping)
        self._grip_sub = rospy.Subscriber(names.GRIPPER_STATE, GripperState, self._on_grip, queue_size=1)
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
            self._robot_stamp = max(self._robot_stamp, msg.header.stamp)

    def _on_grip(self, msg):
        with self._lock:
            self._grip = (msg.header.stamp.to_sec(), float(msg.width), bool(msg.gripping))

    def gripper_state(self, max_age=1.0):
        """The newest gripper state as ``GripperResult(width, gripping)``, or None when none
        arrived within ``max_age`` s of the robot's clock (the empty-hand check then skips)."""
        with self._lock:
            grip, now = self._grip, self._robot_stamp.to_sec()
        if grip is None or (now > 0 and now - grip[0] > max_age):
            return None
        return GripperResult(grip[1], grip[2], "")

    def current_pose(self):
        with self._lock:
            return self._pose.copy()

    def hold(self):
        """Stop the arm where it is now: cancel the running trajectory goal (called from the
        flag subscriber's thread the moment a flag trips the watch)."""
        with self._lock:
            self.hold_requested = rospy.get_time()
        self._action.cancel_all_goals()

    def execute_trajectory(self, times, poses, timeout=None, preempt=None):
        """Send the trajectory and wait for its result.

        The wait is bounded by *progress*, not by a fixed wall-clock budget: on a loaded
        machine the simulated (or real) arm may run slower than wall time, but it keeps
        sending feedback.  The goal is cancelled (the arm holds) when

        * no feedback or result arrives for ``stall_timeout`` s (a real hang: the robot's
          side stopped answering), or
        * the wall time exceeds ``hard_factor`` × ``timeout`` (a runaway; the robot's own
          controller aborts an obstructed trajectory long before, in its own time).

        A shutdown of ROS while waiting is reported as such, not as a timeout.
        """
        goal = FollowCartesianTrajectoryGoal()
        goal.time_from_start = [float(t) for t in times]
        goal.poses = [pose_to_msg(p) for p in poses]
        budget = float(timeout) if timeout else float(times[-1]) + 10.0
        with self._lock:
            self._feedback_at = None
        start = time.monotonic()
        self._action.send_goal(goal, feedback_cb=self._on_feedback)
        reason = None
        preempted = False
        while True:
            if self._action.wait_for_result(rospy.Duration(0.01 if preempted else self.poll_period)):
                break
            if preempt is not None and preempt() and not preempted:
                preempted = True                   # hold() cancelled it already; make sure, then wait
                self._action.cancel_goal()
                start_hold = time.monotonic()
            if preempted and time.monotonic() - start_hold > self.stall_timeout:
                reason = f"the preempted goal did not end within {self.stall_timeout:.1f} s"
                break
            if rospy.is_shutdown():
                reason = "interrupted: ROS is shutting down"
                break
            now = time.monotonic()
            with self._lock:
                last = self._feedback_at if self._feedback_at is not None else start
            stalled = now - last
            if stalled > self.stall_timeout:
                reason = (f"no feedback from {names.TRAJECTORY_ACTION} for {stalled:.1f} s "
                          f"(robot not responding)")
                break
            if now - start > self.hard_factor * budget:
                reason = f"no result within {now - start:.1f} s ({self.hard_factor:g} x the {budget:.1f} s budget)"
                break
        if reason is not None:
            self._action.cancel_goal()
            return TrajectoryResult(ABORTED, self.current_pose(), reason)
        result = self._action.get_result()
        state = self._action.get_state()
        if preempted or (preempt is not None and preempt()):
            final = msg_to_pose(result.final_pose) if result is not None else self.current_pose()
            return TrajectoryResult(PREEMPTED, final, "preempted by an anomaly flag")
        if result is None:
            return TrajectoryResult(ABORTED, self.current_pose(), f"action ended in state {state} without result")
        if result.error_code == 0:
            status = SUCCEEDED
        elif result.error_code == -3:
            status = PREEMPTED
        else:
            status = ABORTED
        return TrajectoryResult(status, msg_to_pose(result.final_pose), result.error_string)

    def _on_feedback(self, _feedback):
        with self._lock:
            self._feedback_at = time.monotonic()

    def set_gripper(self, width, timeout=None):
        resp = self._gripper(width=float(width), wait=True)
        return GripperResult(resp.width, resp.gripping, resp.message)

    def robot_time(self):
        """The robot's clock now: the newest endpoint-state stamp (ROS time before any arrived)."""
        with self._lock:
            stamp = self._robot_stamp if self._robot_stamp > rospy.Time(0) else rospy.Time.now()
        return stamp.to_sec()

    def tag_listeners(self):
        """How many subscribers (e.g. a rosbag recorder) listen to the skill-tag topic."""
        return self._tag_pub.get_num_connections()

    def set_active_tag(self, tag, name=""):
        """Publish the skill tag stamped on the **robot's** clock.

        Feature rows are labelled by comparing their sensor stamps with the tag stamps, so
        both must share one time base.  A robot (the mock Baxter on a loaded machine, or a
        real one whose clock is offset) can stamp its sensors behind this node's wall clock
        by seconds; a wall-clock tag would then label the rows of the previous skill with the
        new one.  The tag therefore carries the newest endpoint-state stamp received (the
        robot's "now"; the motion the node commands starts after it), kept strictly
        increasing.  Before any endpoint state arrived, ROS time is used.
        """
        with self._lock:
            stamp = self._robot_stamp if self._robot_stamp > rospy.Time(0) else rospy.Time.now()
            if stamp <= self._tag_stamp:
                stamp = self._tag_stamp + rospy.Duration(0, 1000)
            self._tag_stamp = stamp
        msg = SkillTag()
        msg.header.stamp = stamp
        msg.tag = int(tag)
        msg.node_name = name
        self._tag_pub.publish(msg)
