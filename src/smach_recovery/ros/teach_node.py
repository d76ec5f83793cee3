"""Scripted kinesthetic teaching on the (mock) Baxter.

Runs the kitting graph once (one object) with a :class:`ScriptedTeacher`
moving the arm: every node's motion is a human-like demonstration, announced on
/smach_recovery/skill_tag, so a rosbag recorder captures segmentable
demonstrations of all five skills.

Parameters
----------
~config : str, default ``config/task.yaml``  (cell geometry, gripper widths)
~seed : int, default 7                         the teacher's random seed
~recorder_wait : float, default 10             seconds to wait for a recorder on the tag topic
"""

import numpy as np
import rospy
import smach

from ..config import ConfigReader
from ..errors import SmachRecoveryError
from ..skills import ScriptedTeacher
from ..task.context import TaskContext
from ..task.geometry_config import CellGeometry
from ..task.goals import GoalProvider
from ..task.graph import TASK_DONE
from ..task.kitting import KITTING_SKILLS, kitting_graph
from ..task.machine import NodeRuntime, build_state_machine
from ..task.teaching import TeacherSkills
from . import names
from .logbridge import bridge_logging
from .params import load_node_config
from .robot_client import RosRobot
from .tf_frames import TfFrameSource

__all__ = ["main"]


def main():
    rospy.init_node("teacher")
    bridge_logging()
    try:
        cfg, _ = load_node_config("task.yaml")
        r = ConfigReader(cfg, "task config")
        cell = CellGeometry.from_reader(r.sub("cell"))
        seed = rospy.get_param("~seed", 7)
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise SmachRecoveryError(f"~seed must be an integer, got {seed!r}")
        robot = RosRobot(connect_timeout=30.0)
        frames = TfFrameSource()
        goals = GoalProvider(frames, cell, wait_for_object=r.float("wait_for_object", 60.0),
                             clock=rospy.get_time, sleep=rospy.sleep)
        teacher = ScriptedTeacher(np.random.default_rng(seed))
        context = {"wall_height": cell.box_wall_height}
        runtime = NodeRuntime(robot=robot, goals=goals, skills=TeacherSkills(teacher, KITTING_SKILLS, context),
                              gripper_open_width=r.float("gripper.open_width", 0.1),
                              gripper_close_width=r.float("gripper.close_width", 0.0),
                              max_linear_speed=10.0, clock=rospy.get_time,
                              shutdown_requested=rospy.is_shutdown)
        sm = build_state_machine(kitting_graph(), runtime)
    except SmachRecoveryError as exc:
        rospy.logfatal("teacher: %s", exc)
        raise SystemExit(2)
    # wait until the recorder listens, or the first demonstration would be lost
    deadline = rospy.get_time() + float(rospy.get_param("~recorder_wait", 10.0))
    while robot.tag_listeners() == 0 and rospy.get_time() < deadline and not rospy.is_shutdown():
        rospy.sleep(0.1)
    rospy.sleep(1.0)
    ctx = TaskContext(objects_total=1)
    ud = smach.UserData()
    ud.context = ctx
    outcome = sm.execute(ud)
    rospy.sleep(1.0)   # let the recorder flush the last messages
    if outcome != TASK_DONE:
        rospy.logfatal("teacher: demonstration failed: %s", ctx.error)
        raise SystemExit(1)
    rospy.loginfo("teacher: demonstrated %d nodes: %s", len(ctx.history), [h.name for h in ctx.history])
