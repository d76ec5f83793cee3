"""CPU cost of :meth:`Simulator.advance` (``python -m smach_recovery.sim.benchmark``).

Reports CPU seconds per simulated second for three situations -- the arm
holding still, moving in free space, and a full pick-and-place of the heaviest
object (contacts, grasp, carry, release) -- with ``advance`` called in chunks
of 1 s (batch mode) and of 10 ms (a ROS node publishing at 100 Hz).
"""

import argparse
import json
import time

import numpy as np

from ..geometry import DOWN_QUAT, quat_multiply
from .batch import SimRobot
from .config import CoworkerConfig, SimConfig
from .simulator import Simulator
from .world import quat_yaw, yaw_quat

__all__ = ["measure", "main"]


def _idle(sim, chunk, duration):
    t = 0.0
    while t < duration - 1e-9:
        sim.advance(chunk)
        t += chunk


def _free_motion(sim, chunk, duration):
    start = sim.endpoint_pose()
    goal = start.copy()
    goal[:3] += [0.15, 0.30, -0.10]
    t, k = 0.0, 0
    while t < duration - 1e-9:
        if k % int(round(1.0 / chunk)) == 0:
            sim.command_trajectory([1.0], [goal if (k // int(round(1.0 / chunk))) % 2 == 0 else start])
        sim.advance(chunk)
        t += chunk
        k += 1


def _pick_and_place(sim, chunk, duration):
    robot = SimRobot(sim, chunk=chunk)
    name = "juice_bottle"
    spec = sim.object_info(name)
    table = sim.cfg.world.table_z
    sim.place_object(name, np.concatenate([[0.70, 0.10, table + spec.size[2] / 2], yaw_quat(0.3)]))
    while sim.time < duration:
        pose = sim.object_poses()[name]
        q = quat_multiply(yaw_quat(quat_yaw(pose[3:])), DOWN_QUAT)
        grasp = np.concatenate([[pose[0], pose[1], pose[2] + spec.size[2] / 2 - 0.03], q])
        high = grasp.copy()
        high[2] += 0.15
        robot.set_gripper(sim.cfg.gripper.max_width)
        robot.execute_trajectory([1.0], [high])
        robot.execute_trajectory([0.8], [grasp])
        robot.set_gripper(0.0)
        robot.execute_trajectory([0.8], [high])
        box = sim.box_pose()
        over = high.copy()
        over[:2] = box[:2]
        robot.execute_trajectory([1.5], [over])
        down = over.copy()
        down[2] = grasp[2] - table + box[2] + 0.01
        robot.execute_trajectory([0.8], [down])
        robot.set_gripper(sim.cfg.gripper.max_width)
        robot.execute_trajectory([0.8], [over])
        sim.place_object(name, np.concatenate([[0.70, 0.10, table + spec.size[2] / 2], yaw_quat(0.3)]))


SCENARIOS = {"idle": _idle, "free_motion": _free_motion, "pick_and_place": _pick_and_place}


def measure(scenario, chunk, duration=5.0, seed=0):
    """CPU seconds per simulated second of ``scenario`` with ``advance(chunk)`` calls."""
    sim = Simulator(SimConfig(seed=seed, coworker=CoworkerConfig(enabled=False)))
    t0 = time.process_time()
    SCENARIOS[scenario](sim, chunk, duration)
    return (time.process_time() - t0) / sim.time


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="sim seconds per measurement")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args(argv)
    rows = [(s, c, measure(s, c, args.duration)) for s in SCENARIOS for c in (1.0, 0.01)]
    if args.json:
        print(json.dumps([{"scenario": s, "chunk_s": c, "cpu_s_per_sim_s": round(v, 4)} for s, c, v in rows]))
    else:
        print(f"{'scenario':16s} {'chunk (s)':>9s} {'CPU s / sim s':>14s}")
        for s, c, v in rows:
            print(f"{s:16s} {c:9.2f} {v:14.3f}")


if __name__ == "__main__":
    main()
