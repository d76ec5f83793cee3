"""Building a runtime from the task config and running a graph to its end.

Shared by the ROS kitting node and the batch simulator, so both execute the
same machine with the same settings.
"""

import time

import numpy as np
import smach

from ..config import ConfigReader
from .context import TaskContext
from .geometry_config import CellGeometry
from .goals import GoalProvider
from .machine import NodeRuntime, build_state_machine

__all__ = ["runtime_from_config", "run_graph", "quiet_smach", "recovery_options"]


def runtime_from_config(task_cfg, robot, frames, skills, clock=time.monotonic, sleep=time.sleep,
                        shutdown_requested=lambda: False, source="task config", vision=False):
    """(NodeRuntime, CellGeometry, objects_total) from the task YAML dict.  ``vision``: the frames
    come from the camera (the AprilTag goal node), so a missing frame is re-scanned for from the
    YAML's ``vision.look_pose`` (with ground truth a missing frame is gone: no re-scan)."""
    r = ConfigReader(task_cfg, source)
    cell = CellGeometry.from_reader(r.sub("cell"))
    goals = GoalProvider(frames, cell, wait_for_object=r.float("wait_for_object", 60.0, min=0.0),
                         clock=clock, sleep=sleep)
    runtime = NodeRuntime(
        robot=robot, goals=goals, skills=skills,
        gripper_open_width=r.float("gripper.open_width", 0.1, min=0.0),
        gripper_close_width=r.float("gripper.close_width", 0.0, min=0.0),
        verify_grasp=r.bool("gripper.verify_grasp", True),
        max_linear_speed=r.float("trajectory.max_linear_speed", 0.5, min=0.01),
        dt=r.float("trajectory.dt", 0.01, min=0.001),
        clock=clock, shutdown_requested=shutdown_requested, sleep=sleep)
    if vision and r.get("vision.look_pose") is not None:
        from ..geometry import quat_normalize
        look = np.array(r.vector("vision.look_pose", 7), dtype=float)
        look[3:] = quat_normalize(look[3:])
        cell.workspace.check(look, f"{source}: vision.look_pose")
        runtime.look_pose = look
        runtime.rescan_settle = r.float("vision.rescan_settle", 1.0, min=0.0)
        goals.rescan = runtime.look
        goals.rescan_after = r.float("vision.rescan_after", 2.0, min=0.0)
        goals.rescan_wait = r.float("vision.rescan_wait", 5.0, min=0.0)
    return runtime, cell, r.int("objects_total", 6, min=1)


def recovery_options(task_cfg, enabled=None, modality=None, source="task config"):
    """The recovery loop's settings (task YAML ``recovery``), ``enabled`` / ``modality`` overriding."""
    from ..config import check_boolean, check_choice
    from .recovery_state import MODALITIES

    r = ConfigReader(task_cfg, source).sub("recovery")
    opts = {"enabled": r.bool("enabled", False), "modality": r.str("modality", "imperfect", choices=MODALITIES),
            "max_rounds_per_object": r.int("max_rounds_per_object", 4, min=1),
            "max_resumes_in_a_row": r.int("max_resumes_in_a_row", 5, min=1),
            "reenact_after_false_alarms": r.int("reenact_after_false_alarms", 2, min=0),
            "hold_timeout": r.float("hold_timeout", 30.0, min=0.0), "retry_period": r.float("retry_period", 1.0, min=0.01),
            "flag_grace": r.float("flag_grace", 0.5, min=0.0)}
    if enabled is not None:
        opts["enabled"] = check_boolean(enabled, "~recovery")
    if modality is not None:
        opts["modality"] = check_choice(modality, "~modality", set(MODALITIES))
    return opts


def run_graph(graph, runtime, objects_total):
    """Execute ``graph`` once; returns (outcome, TaskContext).

    When teaching grows the graph (outcome ``graph_grown``) the machine is rebuilt from the
    grown graph and goes on at ``ctx.restart_at`` with the same context -- the robot holds
    meanwhile, nothing else restarts."""
    from .recovery_state import GRAPH_GROWN

    ctx = TaskContext(objects_total=objects_total)
    ud = smach.UserData()
    ud.context = ctx
    initial = None
    while True:
        sm = build_state_machine(graph, runtime, initial=initial)
        outcome = sm.execute(ud)
        if outcome != GRAPH_GROWN:
            return outcome, ctx
        initial, ctx.restart_at = ctx.restart_at, None
        ctx.graph_revisions += 1


def quiet_smach(logger=None):
    """Route SMACH's messages to Python logging (its debug chatter dropped)."""
    import logging

    log = logger or logging.getLogger("smach_recovery.smach")
    smach.set_loggers(log.info, log.warning, lambda *_a, **_k: None, log.error)
