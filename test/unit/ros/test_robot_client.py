"""RosRobot's trajectory wait and skill-tag stamps, with a scripted action client (no master).

The wait is bounded by progress (feedback), not by a fixed wall-clock budget: a slow but
progressing trajectory (a loaded machine) succeeds, a silent one (a hang) is cancelled,
and a shutdown is reported as one.
"""

import threading
import time

import pytest

import rospy                                                    # noqa: E402

from smach_recovery.ros.robot_client import RosRobot            # noqa: E402
from smach_recovery.task.interfaces import ABORTED, SUCCEEDED    # noqa: E402


class _Result:
    error_code = 0
    error_string = ""

    def __init__(self):
        from geometry_msgs.msg import Pose
        self.final_pose = Pose()
        self.final_pose.orientation.w = 1.0


class ScriptedAction:
    """A SimpleActionClient stand-in: feedback every ``feedback_every`` s (None: never) and the
    result after ``finish_after`` s (None: never)."""

    def __init__(self, finish_after, feedback_every):
        self.finish_after, self.feedback_every = finish_after, feedback_every
        self.cancelled = False
        self._t0 = None
        self._cb = None
        self._stop = threading.Event()

    def send_goal(self, goal, feedback_cb=None):
        self._t0 = time.monotonic()
        self._cb = feedback_cb
        if self.feedback_every is not None:
            threading.Thread(target=self._feed, daemon=True).start()

    def _feed(self):
        while not self._stop.wait(self.feedback_every):
            if self._done():
                return
            self._cb(None)

    def _done(self):
        return self.finish_after is not None and time.monotonic() - self._t0 >= self.finish_after

    def wait_for_result(self, duration):
        end = time.monotonic() + duration.to_sec()
        while time.monotonic() < end:
            if self._done():
                return True
            time.sleep(0.002)
        return self._done()

    def cancel_goal(self):
        self.cancelled = True
        self._stop.set()

    def get_result(self):
        return _Result()

    def get_state(self):
        return 3


def _robot(action, stall=0.3, hard=50.0):
    robot = RosRobot.__new__(RosRobot)             # no master: only the parts the wait uses
    robot._lock = threading.Lock()
    robot._pose = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    robot._feedback_at = None
    robot._action = action
    robot.stall_timeout, robot.hard_factor, robot.poll_period = stall, hard, 0.01
    import numpy as np
    robot._pose = np.array(robot._pose)
    return robot


def test_a_slow_but_progressing_trajectory_is_not_cut_off():
    # budget 0.2 s (the old fixed wall-clock rule would abort at 0.2 s); the arm takes 1.0 s
    action = ScriptedAction(finish_after=1.0, feedback_every=0.05)
    res = _robot(action).execute_trajectory([0.1], [[0.5, 0, 0.3, 1, 0, 0, 0]], timeout=0.2)
    assert res.status == SUCCEEDED, res.message
    assert not action.cancelled


def test_a_silent_robot_is_a_hang_and_the_goal_is_cancelled():
    action = ScriptedAction(finish_after=None, feedback_every=None)
    t0 = time.monotonic()
    res = _robot(action, stall=0.3).execute_trajectory([0.1], [[0.5, 0, 0.3, 1, 0, 0, 0]], timeout=30.0)
    assert res.status == ABORTED
    assert "no feedback" in res.message and "not responding" in res.message
    assert action.cancelled
    assert time.monotonic() - t0 < 2.0                # long before the 30 s budget


def test_feedback_that_stops_midway_is_a_hang():
    action = ScriptedAction(finish_after=None, feedback_every=0.05)
    robot = _robot(action, stall=0.3)
    threading.Timer(0.4, action._stop.set).start()   # the robot goes silent after 0.4 s
    res = robot.execute_trajectory([0.1], [[0.5, 0, 0.3, 1, 0, 0, 0]], timeout=30.0)
    assert res.status == ABORTED and "no feedback" in res.message


def test_a_runaway_is_cut_at_the_hard_limit_even_with_feedback():
    action = ScriptedAction(finish_after=None, feedback_every=0.02)
    res = _robot(action, stall=5.0, hard=2.0).execute_trajectory([0.1], [[0.5, 0, 0.3, 1, 0, 0, 0]],
                                                                  timeout=0.2)
    assert res.status == ABORTED and "2 x the 0.2 s budget" in res.message
    assert action.cancelled


def test_a_shutdown_is_reported_as_one(monkeypatch):
    action = ScriptedAction(finish_after=None, feedback_every=0.02)
    monkeypatch.setattr(rospy, "is_shutdown", lambda: True)
    res = _robot(action).execute_trajectory([0.1], [[0.5, 0, 0.3, 1, 0, 0, 0]], timeout=5.0)
    assert res.status == ABORTED and "shutting down" in res.message


def test_skill_tags_carry_the_robots_clock_and_increase(monkeypatch):
    sent = []

    class Pub:
        def publish(self, msg):
            sent.append(msg.header.stamp)

    robot = _robot(ScriptedAction(None, None))
    robot._tag_pub = Pub()
    robot._robot_stamp = rospy.Time(0)
    robot._tag_stamp = rospy.Time(0)
    monkeypatch.setattr(rospy.Time, "now", staticmethod(lambda: rospy.Time(5000.0)))
    robot.set_active_tag(1)                              # no endpoint state yet: ROS time
    assert sent[-1] == rospy.Time(5000.0)

    from smach_recovery.msg import EndpointState
    m = EndpointState()
    m.pose.orientation.w = 1.0
    m.header.stamp = rospy.Time(5010.0)                  # the robot's clock (ahead or behind: its own)
    robot._on_state(m)
    robot.set_active_tag(2)
    assert sent[-1] == rospy.Time(5010.0)
    robot.set_active_tag(0)                              # no newer state: still strictly later
    assert sent[-1] > rospy.Time(5010.0)
    m.header.stamp = rospy.Time(4000.0)                  # an older state never moves the clock back
    robot._on_state(m)
    robot.set_active_tag(3)
    assert sent[-1] > sent[-2]
