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
~status_path : str, default ""                 write {"outcome", "error", "nodes"} JSON here when done
"""

import numpy as np
import rospy

from ..errors import SmachRecoveryError
from ..io import write_json
from ..skills import ScriptedTeacher
from ..task.graph import TASK_DONE
from ..task.kitting import kitting_graph
from ..task.runner import run_graph
from ..task.teaching import TEACHING_CYCLES, teaching_runtime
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
        seed = rospy.get_param("~seed", 7)
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise SmachRecoveryError(f"~seed must be an integer, got {seed!r}")
        robot = RosRobot(connect_timeout=30.0)
        frames = TfFrameSource()
        runtime = teaching_runtime(cfg, robot, frames, ScriptedTeacher(np.random.default_rng(seed)),
                                   clock=rospy.get_time, sleep=rospy.sleep, shutdown_requested=rospy.is_shutdown)
    except (SmachRecoveryError, RuntimeError, LookupError) as exc:
        rospy.logfatal("teacher: %s", exc)
        raise SystemExit(2)
    # wait until the recorder listens, or the first demonstration would be lost
    deadline = rospy.get_time() + float(rospy.get_param("~recorder_wait", 10.0))
    while robot.tag_listeners() == 0 and rospy.get_time() < deadline and not rospy.is_shutdown():
        rospy.sleep(0.1)
    rospy.sleep(1.0)
    outcome, ctx = run_graph(kitting_graph(), runtime, objects_total=TEACHING_CYCLES)
    rospy.sleep(1.0)   # let the recorder flush the last messages
    status_path = rospy.get_param("~status_path", "")
    if status_path:
        write_json(status_path, {"outcome": outcome, "error": ctx.error,
                                 "nodes": [h.name for h in ctx.history]})
    if outcome != TASK_DONE:
        rospy.logfatal("teacher: demonstration failed: %s", ctx.error)
        raise SystemExit(1)
    rospy.loginfo("teacher: demonstrated %d nodes: %s", len(ctx.history), [h.name for h in ctx.history])
