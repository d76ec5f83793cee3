"""CPU cost of :meth:`Simulator.advance` (``python -m smach_recovery.sim.benchmark``).

Reports CPU seconds per simulated second for three situations -- the arm
holding still, moving in free space, and a full pick-and-place of the heaviest
object (contacts, grasp, carry, release) -- with ``advance`` called in chunks
of 1 s (batch mode) and of 10 ms (a ROS node publishing at 100 Hz).

``--kitting N`` instead runs N seeded 6-object kitting trials on the batch interface with the
random anomaly plan on (the trial of issue 13's speed figure) and reports real-time factors:
of the world alone (sim seconds / CPU seconds inside ``Simulator.advance``) and of the whole
trial (the task's DMP planning, goals and state machine included).
"""

import argparse
import json
import time

import numpy as np

from ..geometry import DOWN_QUAT, quat_multiply
from .batch import SimFrames, SimRobot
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


def measure_kitting(seed, skills=None, chunk=0.05, anomalies=True, world_config=None,
                    task_config=None, physics_dt=None, control_period=None):
    """One 6-object kitting trial (random anomaly plan): dict of sim seconds, CPU seconds in
    ``advance`` and in the whole trial, outcome and the anomalies that happened."""
    from ..config import default_config_path, load_yaml
    from ..skills import SkillLibrary
    from ..task.kitting import kitting_graph
    from ..task.runner import quiet_smach, run_graph, runtime_from_config

    quiet_smach()
    world = load_yaml(world_config or default_config_path("mock_baxter.yaml"))
    world["seed"] = int(seed)
    if physics_dt is not None:
        world["physics_dt"] = float(physics_dt)
    if control_period is not None:
        world.setdefault("arm", {})["control_period"] = float(control_period)
    if anomalies:
        world.setdefault("anomalies", {}).update(enabled=True, scenario="random", max_per_trial=2)
    task = load_yaml(task_config or default_config_path("task.yaml"))
    cfg = SimConfig.from_dict(world)
    sim = Simulator(cfg)
    robot = SimRobot(sim, chunk=chunk)
    spent = [0.0]
    advance = sim.advance

    def timed(duration):
        t0 = time.process_time()
        try:
            return advance(duration)
        finally:
            spent[0] += time.process_time() - t0
    sim.advance = timed
    runtime, _cell, total = runtime_from_config(task, robot, SimFrames(sim, robot), SkillLibrary(skills),
                                                clock=lambda: sim.time, sleep=robot.wait)
    t0 = time.process_time()
    robot.start_up()
    outcome, ctx = run_graph(kitting_graph(), runtime, total)
    cpu = time.process_time() - t0
    return {"seed": int(seed), "outcome": outcome, "packed": ctx.objects_packed,
            "sim_s": round(sim.time, 3), "world_cpu_s": round(spent[0], 3), "trial_cpu_s": round(cpu, 3),
            "anomalies": [r.label for r in sim.anomaly_log]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="sim seconds per measurement")
    parser.add_argument("--kitting", type=int, default=0, metavar="N",
                        help="run N kitting trials with anomalies (seeds 0..N-1) instead")
    parser.add_argument("--skills", default=None, help="skill library for --kitting (default test/data/skills)")
    parser.add_argument("--world-config", default=None, help="mock Baxter YAML for --kitting")
    parser.add_argument("--task-config", default=None, help="task YAML for --kitting")
    parser.add_argument("--physics-dt", type=float, default=None, help="override the world's physics_dt (s)")
    parser.add_argument("--control-period", type=float, default=None, help="override arm.control_period (s)")
    parser.add_argument("--repeat", type=int, default=1, metavar="N",
                        help="--kitting: run every trial N times and keep its least CPU (the trials are "
                             "deterministic; the minimum filters out other load on the machine, as timeit does)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args(argv)
    if args.kitting:
        import os
        skills = args.skills or os.path.join(os.path.dirname(__file__), "..", "..", "..", "test", "data", "skills")
        if args.repeat < 1:
            parser.error(f"--repeat must be >= 1, got {args.repeat}")
        runs = []
        for s in range(args.kitting):
            tries = [measure_kitting(s, skills, world_config=args.world_config, task_config=args.task_config,
                                     physics_dt=args.physics_dt, control_period=args.control_period)
                     for _ in range(args.repeat)]
            if any((t["sim_s"], t["outcome"], t["anomalies"]) != (tries[0]["sim_s"], tries[0]["outcome"],
                                                                 tries[0]["anomalies"]) for t in tries):
                raise RuntimeError(f"seed {s}: repeated trials differ: {tries}")    # a determinism bug
            best = dict(tries[0])
            best["world_cpu_s"] = min(t["world_cpu_s"] for t in tries)
            best["trial_cpu_s"] = min(t["trial_cpu_s"] for t in tries)
            runs.append(best)
        sim_s = sum(r["sim_s"] for r in runs)
        world = sim_s / max(sum(r["world_cpu_s"] for r in runs), 1e-9)
        trial = sim_s / max(sum(r["trial_cpu_s"] for r in runs), 1e-9)
        if args.json:
            print(json.dumps({"runs": runs, "world_x_real_time": round(world, 1), "trial_x_real_time": round(trial, 1)}))
        else:
            for r in runs:
                print(f"seed {r['seed']}: {r['outcome']}, {r['packed']} packed, {r['sim_s']:.1f} sim s, world "
                      f"{r['world_cpu_s']:.1f} CPU s, trial {r['trial_cpu_s']:.1f} CPU s, anomalies {r['anomalies']}")
            best = f", least CPU of {args.repeat} runs per trial" if args.repeat > 1 else ""
            print(f"world: {world:.1f}x real time (sim s / CPU s in advance); whole trial {trial:.1f}x{best}")
        return 0
    rows = [(s, c, measure(s, c, args.duration)) for s in SCENARIOS for c in (1.0, 0.01)]
    if args.json:
        print(json.dumps([{"scenario": s, "chunk_s": c, "cpu_s_per_sim_s": round(v, 4)} for s, c, v in rows]))
    else:
        print(f"{'scenario':16s} {'chunk (s)':>9s} {'CPU s / sim s':>14s}")
        for s, c, v in rows:
            print(f"{s:16s} {c:9.2f} {v:14.3f}")
    return 0


if __name__ == "__main__":
    main()
