#!/usr/bin/env python3
"""The recovery loop over ROS: flag -> arm holding, flag -> recovery dispatched, and the runs' outcomes.

Launches (private master, a free Redis port) the kitting task with ``recovery:=true`` on the mock
Baxter -- introspection with a trained bundle, the recovery critic, the co-worker of
``config/demo_anomalies.yaml`` inducing accidental anomalies -- ``--runs`` times with seeds
``--seed``, ``--seed + 1``, ..., and reports from each run's summary:

* flag -> hold: from the flag reaching the task node (its ``received`` time) to the mock Baxter
  stopping the arm in its preempt callback (``world.holds_wall``), wall clock;
* flag -> dispatch: from the flag tripping the watch to the machine leaving anomaly handling
  toward the recovery's first motion (``recoveries[].flag_to_dispatch``), ROS time -- it includes
  the classification's wait for the post-window (2 s);
* per run: outcome, objects in the box (ground truth), anomalies, flags, rounds.

    source tools/env.sh
    python3 bench/recovery_latency.py --runs 3 --out /tmp/recovery_latency.json
"""

import argparse
import json
import os
import sys
import tempfile

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def one_run(seed, args, workdir):
    import subprocess

    from smach_recovery.ros.launching import free_port, include_launch, private_roslaunch

    summary = os.path.join(workdir, f"summary_{seed}.json")
    xml = "\n".join([
        "<launch>",
        include_launch("kitting_demo.launch", skills_dir=os.path.abspath(args.skills), seed=seed, vision="false",
                       objects_total=args.objects, recovery="true", models_dir=os.path.abspath(args.models),
                       redis_port=free_port(), world_overlay=os.path.abspath(args.overlay),
                       critic_state_path=os.path.join(workdir, f"critic_{seed}.json"), summary_path=summary,
                       modality=args.modality),
        "</launch>"])
    with private_roslaunch(xml, os.path.join(workdir, f"launch_{seed}.log")) as (proc, _port):
        try:
            proc.wait(args.timeout)         # the task node is required: the launch ends with the task
        except subprocess.TimeoutExpired:
            print(f"seed {seed}: the run did not end within {args.timeout:.0f} s", file=sys.stderr)
    if not os.path.exists(summary):
        raise SystemExit(f"seed {seed}: the task wrote no summary (see the launch log)")
    with open(summary) as f:
        return json.load(f)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default=os.path.join(ROOT, "test", "data", "introspection_bundle"))
    ap.add_argument("--skills", default=os.path.join(ROOT, "test", "data", "skills"))
    ap.add_argument("--overlay", default=os.path.join(ROOT, "config", "demo_anomalies.yaml"))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--objects", type=int, default=6)
    ap.add_argument("--modality", default="imperfect", choices=["imperfect", "perfect"])
    ap.add_argument("--timeout", type=float, default=900.0)
    ap.add_argument("--out", default="/tmp/recovery_latency.json")
    args = ap.parse_args()
    holds, dispatch, runs = [], [], []
    with tempfile.TemporaryDirectory(prefix="recovery_latency_") as workdir:
        for seed in range(args.seed, args.seed + args.runs):
            s = one_run(seed, args, workdir)
            hw = sorted((s.get("world") or {}).get("holds_wall") or [])
            for f in s.get("flags") or []:
                if f.get("tripped"):
                    later = [h - f["received"] for h in hw if h >= f["received"] - 1e-3]
                    if later:
                        holds.append(min(later))
            dispatch += [e["flag_to_dispatch"] for e in s.get("recoveries") or [] if e.get("flag_to_dispatch")]
            runs.append({"seed": seed, "outcome": s["outcome"], "objects_in_box": len(s["world"]["objects_in_box"]),
                         "objects_total": s["objects_total"], "anomalies": [a["label"] for a in s["anomalies"] or []],
                         "flags": len(s["flags"]), "rounds": [(e["node_id"], e.get("true_label"), e.get("label"),
                                                               e.get("decision"), e.get("result"))
                                                              for e in s["recoveries"]], "error": s.get("error")})
            print(json.dumps(runs[-1]), flush=True)

    def q(x):
        return None if not x else {"n": len(x), "median_ms": round(1000 * float(np.median(x)), 1),
                                   "p90_ms": round(1000 * float(np.quantile(x, 0.9)), 1),
                                   "max_ms": round(1000 * float(np.max(x)), 1)}
    out = {"flag_to_hold": q(holds), "flag_to_dispatch": q(dispatch), "runs": runs,
           "packed_all": sum(r["objects_in_box"] == r["objects_total"] for r in runs)}
    print(json.dumps({k: out[k] for k in ("flag_to_hold", "flag_to_dispatch", "packed_all")}, indent=1))
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
