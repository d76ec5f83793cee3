"""Shared helpers of the sim tests: a scripted pick-and-place on the mock Baxter."""


import numpy as np

from smach_recovery.geometry import DOWN_QUAT, quat_multiply
from smach_recovery.sim import SimConfig, Simulator, SimRobot
from smach_recovery.sim.config import CoworkerConfig, InterfaceConfig, TactileConfig
from smach_recovery.sim.world import quat_yaw, yaw_quat

__all__ = ["quiet_config", "sim_with_object", "grasp_pose", "above", "wait_for_object", "pick",
           "move_over_box_and_release"]


def quiet_config(seed=0, **overrides):
    """Default config without the co-worker (tests place objects themselves), without the
    batch interface's command latency (these tests time their commands themselves) and without
    a dead tactile pad (these tests read both pads)."""
    overrides.setdefault("interface", InterfaceConfig(command_latency=(0.0, 0.0)))
    overrides.setdefault("tactile", TactileConfig(dead_pad_probability=0.0))
    return SimConfig(seed=seed, coworker=CoworkerConfig(enabled=False), **overrides)


def sim_with_object(name, xy=(0.70, 0.10), yaw=0.3, seed=0, **overrides):
    """A quiet simulator with ``name`` standing in the bin, and a recording SimRobot."""
    sim = Simulator(quiet_config(seed, **overrides))
    spec = sim.object_info(name)
    sim.place_object(name, np.concatenate([[xy[0], xy[1], sim.cfg.world.table_z + spec.size[2] / 2],
                                           yaw_quat(yaw)]))
    return sim, SimRobot(sim, keep_batches=True)


def grasp_pose(sim, name, depth=0.03):
    """Gripper pose to grasp ``name`` across its y side: pads ``depth`` below its top."""
    pose = sim.object_poses()[name]
    spec = sim.object_info(name)
    q = quat_multiply(yaw_quat(quat_yaw(pose[3:])), DOWN_QUAT)
    g = sim.cfg.gripper
    top = pose[2] + spec.size[2] / 2
    z = max(top - depth, sim.cfg.world.table_z + g.pad_length / 2 + g.tip_extension + 0.008)
    return np.concatenate([[pose[0], pose[1], z], q])


def above(pose, dz):
    out = np.array(pose, dtype=float)
    out[2] += dz
    return out


def wait_for_object(robot, timeout=20.0):
    """Wait until the co-worker has put something in the bin; returns its name."""
    sim = robot.sim
    end = sim.time + timeout
    while sim.time < end:
        bin_objects = sim.world_summary()["objects_in_bin"]
        if bin_objects:
            return bin_objects[0]
        robot.wait(0.1)
    raise AssertionError("no object placed in the bin")


def pick(robot, name, lift=0.15, clearance=0.30):
    """Open, go above, descend, close, lift (the object's bottom ``clearance`` above the table,
    to clear the tallest objects).  Returns the TrajectoryResults and GripperResult."""
    sim = robot.sim
    g = grasp_pose(sim, name)
    robot.set_gripper(sim.cfg.gripper.max_width)
    r1 = robot.execute_trajectory([1.5], [above(g, lift)])
    r2 = robot.execute_trajectory([1.0], [g])
    gr = robot.set_gripper(0.0)
    bottom = sim.object_poses()[name][2] - sim.object_info(name).size[2] / 2
    up = above(g, max(lift, sim.cfg.world.table_z + clearance - bottom))
    r3 = robot.execute_trajectory([1.0], [up])
    return (r1, r2, r3), gr


def carry_over_slot(robot, slot=0, height=0.02, keep_higher=True):
    """Carry the held object over box slot ``slot``, its bottom 0.05 m above the wall top (or as
    high as it is, with ``keep_higher``): returns (TrajectoryResult, the placing pose -- the held
    object's bottom ``height`` above the floor --, the pose over it)."""
    sim = robot.sim
    held = sim.gripper.held
    box = sim.box_pose()
    xyz = box[:3] + sim.box_slots()[slot]
    ee = sim.endpoint_pose()
    bottom_below_ee = ee[2] - (sim.object_poses()[held.name][2] - held.spec.size[2] / 2)
    target = np.concatenate([[xyz[0], xyz[1], box[2] + height + bottom_below_ee], ee[3:]])
    high = above(target, 0.0)
    high[2] = box[2] + sim.cfg.world.box.wall_height + bottom_below_ee + 0.05
    if keep_higher:
        high[2] = max(ee[2], high[2])
    return robot.execute_trajectory([2.0], [high]), target, high


def move_over_box_and_release(robot, slot=0, height=0.02):
    """Carry the held object over box slot ``slot`` (object bottom ``height`` above the floor) and open."""
    sim = robot.sim
    r1, target, _high = carry_over_slot(robot, slot, height)
    r2 = robot.execute_trajectory([1.0], [target])
    gr = robot.set_gripper(sim.cfg.gripper.max_width)
    robot.wait(0.5)
    return (r1, r2), gr
