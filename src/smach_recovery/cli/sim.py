"""``python -m smach_recovery sim …``: the kitting task on the batch simulator (no ROS).

``sim teach`` has the scripted teacher demonstrate the five skills on the
simulator and learns the skill library from that recording; ``sim trial`` runs
the nominal kitting task with a skill library, as fast as the CPU allows.
"""

import json
import sys
import time

__all__ = ["add_parser", "run", "teach", "trial"]


def add_parser(sub):
    p = sub.add_parser("sim", help="kitting trials on the batch simulator (no ROS)")
    s = p.add_subparsers(dest="sim_command", metavar="SUBCOMMAND", required=True)
    for name, help_text in (("teach", "teacher demonstrations on the simulator -> skill library"),
                            ("trial", "run the nominal kitting task once")):
        q = s.add_parser(name, help=help_text)
        q.add_argument("--seed", type=int, default=0, help="world seed (object order, placement, noise)")
        q.add_argument("--world-config", default=None, help="mock Baxter YAML (default config/mock_baxter.yaml)")
        q.add_argument("--task-config", default=None, help="task YAML (default config/task.yaml)")
    s.choices["teach"].add_argument("--out", required=True, help="skill library directory")
    s.choices["teach"].add_argument("--teacher-seed", type=int, default=7)
    s.choices["trial"].add_argument("--skills", required=True, help="skill library directory")
    s.choices["trial"].add_argument("--objects", type=int, default=None, help="objects to pack (default: task YAML)")
    s.choices["trial"].add_argument("--out", default=None, help="write the trial summary JSON here")
    return p


def _configs(args):
    from ..config import default_config_path, load_yaml
    from ..sim import SimConfig

    world = load_yaml(args.world_config or default_config_path("mock_baxter.yaml"))
    world["seed"] = int(args.seed)
    task = load_yaml(args.task_config or default_config_path("task.yaml"))
    return SimConfig.from_dict(world), task


def _world(sim_cfg, keep_batches=False):
    from ..sim import SimFrames, SimRobot, Simulator

    sim = Simulator(sim_cfg)
    robot = SimRobot(sim, keep_batches=keep_batches)
    return sim, robot, SimFrames(sim, robot)


def teach(sim_cfg, task_cfg, out, teacher_seed=7):
    """Batch twin of teach.launch + ``skills learn``: returns the learning report."""
    import numpy as np

    from ..skills import ScriptedTeacher, SkillLibrary
    from ..task.graph import TASK_DONE
    from ..task.kitting import kitting_graph
    from ..task.runner import run_graph
    from ..task.teaching import TEACHING_CYCLES, learn_skills_from_recording, teaching_runtime

    sim, robot, frames = _world(sim_cfg, keep_batches=True)
    runtime = teaching_runtime(task_cfg, robot, frames, ScriptedTeacher(np.random.default_rng(teacher_seed)),
                               clock=lambda: sim.time, sleep=robot.wait)
    graph = kitting_graph()
    outcome, ctx = run_graph(graph, runtime, objects_total=TEACHING_CYCLES)
    if outcome != TASK_DONE:
        raise RuntimeError(f"the demonstration failed: {ctx.error}")
    rec = robot.recorded()
    tag_t, tags = zip(*robot.tag_log)
    return learn_skills_from_recording(rec.endpoint_t, rec.endpoint_pose, np.array(tag_t), np.array(tags),
                                       graph, SkillLibrary(out), source="batch-simulator")


def trial(sim_cfg, task_cfg, skills_dir, objects_total=None):
    """One nominal kitting trial on the batch simulator; returns its summary dict."""
    from ..skills import SkillLibrary
    from ..task.kitting import kitting_graph
    from ..task.runner import run_graph, runtime_from_config

    sim, robot, frames = _world(sim_cfg)
    runtime, _cell, total = runtime_from_config(task_cfg, robot, frames, SkillLibrary(skills_dir),
                                                clock=lambda: sim.time, sleep=robot.wait)
    wall0 = time.perf_counter()
    robot.start_up()                         # the task node comes up after the robot (as over ROS)
    outcome, ctx = run_graph(kitting_graph(), runtime, objects_total or total)
    wall = time.perf_counter() - wall0
    summary = ctx.summary()
    summary.update({"outcome": outcome, "seed": sim_cfg.seed, "sim_seconds": round(sim.time, 3),
                    "wall_seconds": round(wall, 3), "speedup": round(sim.time / max(wall, 1e-9), 1),
                    "world": sim.world_summary(), "history": [vars(h) for h in ctx.history]})
    return summary


def run(args):
    from ..errors import SmachRecoveryError
    from ..io import write_json

    from ..task.runner import quiet_smach

    quiet_smach()
    try:
        sim_cfg, task_cfg = _configs(args)
        if args.sim_command == "teach":
            from .skills import print_report
            print_report(teach(sim_cfg, task_cfg, args.out, args.teacher_seed))
            return 0
        summary = trial(sim_cfg, task_cfg, args.skills, args.objects)
    except (SmachRecoveryError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.out:
        write_json(args.out, summary)
    brief = {k: summary[k] for k in ("outcome", "objects_total", "objects_packed", "sim_seconds",
                                     "wall_seconds", "speedup", "error")}
    print(json.dumps(brief))
    return 0 if summary["outcome"] == "task_done" else 1
