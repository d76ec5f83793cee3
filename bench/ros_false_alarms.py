#!/usr/bin/env python3
"""False alarms of the deployed detectors on nominal kitting cycles over ROS.

Runs the kitting task on the mock Baxter with online introspection (``kitting_demo.launch``
+ ``introspection.launch`` on a private master) ``--runs`` times, each packing
``--objects`` objects with no anomaly injected, optionally while ``--hogs`` busy-loop
processes load the CPU (a loaded 2-core machine), and counts every
``/anomaly_detection_signal`` per node.  Every flag is a false alarm: nothing is injected
and the co-worker only places objects.

    source tools/env.sh
    python3 bench/ros_false_alarms.py --runs 4 --objects 6 --hogs 1 --out /tmp/fa.json

Reports per run: the outcome, the node executions (from the skill-tag stamps), the flags
(stamp, node, ∇L, threshold), how far the simulation fell behind the wall clock, and the
totals.  Exit code 0 whatever the count (it is a measurement, not a test).
"""

import argparse
import json
import multiprocessing
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def _hog(stop_at):
    x = 0
    while time.time() < stop_at:
        x = (x * 1103515245 + 12345) % 2147483648


def one_run(seed, objects, skills, models, log_path, timeout):
    from smach_recovery.ros.launching import free_port, include_launch, private_roslaunch

    summary = f"/tmp/ros_false_alarms_summary_{os.getpid()}_{seed}.json"
    if os.path.exists(summary):
        os.unlink(summary)
    xml = "\n".join([
        "<launch>",
        include_launch("kitting_demo.launch", skills_dir=skills, seed=seed, objects_total=objects, vision="false",
                       summary_path=summary, required="false"),
        include_launch("introspection.launch", redis_port=free_port(), models_dir=models),
        "</launch>"])
    with private_roslaunch(xml, log_path):
        return _watch(summary, timeout)


def _watch(summary, timeout):
    import rospy

    from smach_recovery.msg import AnomalySignal, SkillTag
    from smach_recovery.ros import names
    from smach_recovery.srv import GetJson

    rospy.init_node("ros_false_alarms_bench", anonymous=True, disable_signals=True)
    flags, tags = [], []
    rospy.Subscriber(names.ANOMALY_SIGNAL, AnomalySignal,
                     lambda m: flags.append((m.header.stamp.to_sec(), m.node_id, m.score, m.threshold)))
    rospy.Subscriber(names.SKILL_TAG, SkillTag, lambda m: tags.append((m.header.stamp.to_sec(), m.tag)))
    deadline = time.monotonic() + timeout
    while not os.path.exists(summary) and time.monotonic() < deadline and not rospy.is_shutdown():
        time.sleep(0.5)
    time.sleep(3.0)                        # flags of the last rows still on their way
    world = {}
    try:
        rospy.wait_for_service(names.WORLD_SUMMARY, 5)
        world = json.loads(rospy.ServiceProxy(names.WORLD_SUMMARY, GetJson)().json)
    except (rospy.ROSException, rospy.ServiceException) as exc:
        world = {"error": str(exc)}
    result = {}
    if os.path.exists(summary):
        with open(summary) as handle:
            result = json.load(handle)
        os.unlink(summary)
    # where each flag fell: the node execution it belongs to and how far into it
    starts = [(stamp, tag) for stamp, tag in tags if tag > 0]
    for i, f in enumerate(flags):
        before = [st for st in starts if st[0] <= f[0]]
        at = before[-1] if before else (float("nan"), 0)
        index = sum(1 for st in starts if st[1] == at[1] and st[0] <= at[0])
        flags[i] = {"stamp": f[0], "node": f[1], "grad": f[2], "threshold": f[3],
                    "execution": index, "into_node_s": round(f[0] - at[0], 3)}
    executions = {}
    prev = None
    for _, tag in tags:
        if tag > 0 and tag != prev:
            executions[tag] = executions.get(tag, 0) + 1
        prev = tag
    return {"outcome": result.get("outcome", "timeout"), "objects_packed": result.get("objects_packed"),
            "node_executions": executions, "cycles": executions.get(1, 0),
            "flags": flags, "sim_lag_max_s": world.get("wall_clock_lag_max_s")}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--objects", type=int, default=6)
    ap.add_argument("--seed", type=int, default=100, help="world seed of the first run (then +1 per run)")
    ap.add_argument("--hogs", type=int, default=0, help="busy-loop processes running alongside")
    ap.add_argument("--skills", default=os.path.join(HERE, "..", "test", "data", "skills"))
    ap.add_argument("--models", default=os.path.join(HERE, "..", "test", "data", "introspection_bundle"))
    ap.add_argument("--timeout", type=float, default=600.0, help="s per run")
    ap.add_argument("--out", default="/tmp/ros_false_alarms.json")
    args = ap.parse_args()
    runs = []
    t0 = time.monotonic()
    for i in range(args.runs):
        seed = args.seed + i
        hogs = [multiprocessing.Process(target=_hog, args=(time.time() + args.timeout,), daemon=True)
                for _ in range(args.hogs)]
        for h in hogs:
            h.start()
        try:
            # one process per run: rospy initialises once per process and stays on its master
            with multiprocessing.get_context("spawn").Pool(1) as pool:
                r = pool.apply(one_run, (seed, args.objects, os.path.abspath(args.skills),
                                         os.path.abspath(args.models), f"/tmp/ros_false_alarms_{seed}.log",
                                         args.timeout))
        finally:
            for h in hogs:
                h.terminate()
                h.join()
        r["seed"] = seed
        runs.append(r)
        print(f"run {i + 1}/{args.runs} seed {seed}: {r['outcome']}, {r['cycles']} cycles, "
              f"{sum(r['node_executions'].values())} node executions, {len(r['flags'])} flags "
              f"{[(f['node'], f['execution'], f['into_node_s'], round(f['grad'], 2), round(f['threshold'], 2)) for f in r['flags']]}"
              f" (node, its n-th execution, s into it, grad, threshold), sim lag max {r['sim_lag_max_s']} s "
              f"[{time.monotonic() - t0:.0f} s]", flush=True)
    out = {"runs": runs, "hogs": args.hogs, "objects": args.objects, "models": os.path.abspath(args.models),
           "cycles": sum(r["cycles"] for r in runs),
           "node_executions": sum(sum(r["node_executions"].values()) for r in runs),
           "flags": sum(len(r["flags"]) for r in runs),
           "runs_with_flags": sum(1 for r in runs if r["flags"]),
           "completed": sum(1 for r in runs if r["outcome"] == "task_done")}
    from smach_recovery.io import write_json
    write_json(args.out, out)
    print(f"{out['flags']} false alarms in {out['cycles']} nominal cycles ({out['node_executions']} node executions, "
          f"{out['completed']}/{args.runs} runs completed, {args.hogs} CPU hogs) -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
