#!/usr/bin/env python3
"""Anomaly identification on an adaptive node: its conservative detector, then its own.

One robot, one learned-graph store, ``--trials`` Exp. 6 ROA trials in a row (batch world,
perfect classification): the first trial teaches the lift over the raised flap (adaptive node
6), in every later one both objects meet the flap on their first move-to-box and go to node 6 at
once; in every trial a person pushes the held object while node 6 carries the second object.  Node 6 is watched by its nominal root's model with a conservative
threshold until it has 7 nominal executions (introspection.adaptive_detectors), then by its
own model.  Per phase (conservative / own detector): node-6 executions, flags there, false
alarms (no true anomaly), the pushes that happened during node 6 and how many were flagged,
task success.

    PYTHONPATH=src .venv/bin/python bench/adaptive_detector.py --seed 2 --trials 14 --out /tmp/addet
"""

import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "src"))


def main():
    from smach_recovery.experiments.adaptation_eval import plan_adaptation_trials, run_adaptation_spec
    from smach_recovery.io import write_json

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--trials", type=int, default=14)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    skills = os.path.join(ROOT, "test", "data", "skills")
    bundle = os.path.join(ROOT, "test", "data", "introspection_bundle")
    store = os.path.join(a.out, "store")
    os.makedirs(a.out, exist_ok=True)
    import shutil
    shutil.rmtree(store, ignore_errors=True)
    rows = []
    push = ("HC", 6, 1, {"link": "held_object", "force": 30.0, "duration": 0.3})
    for spec in plan_adaptation_trials("6roa", a.seed, a.trials, modalities=("perfect",)):
        if spec["index"] > 0:
            # the robot knows node 6: both objects meet the flap on their first move-to-box
            # (visits 0 and 1) and go to node 6 at once; the push comes in node 6's second run
            spec = dict(spec, entries=[["WC", 4, 0], ["WC", 4, 1], list(push)])
        t0 = time.perf_counter()
        own_before = os.path.exists(os.path.join(store, "detectors", "node_6.json"))
        rec = run_adaptation_spec(spec, skills, bundle, store, critic_seed=spec["index"], keep_store=True,
                                  adaptive_own_detectors=True)
        adaptive = {6}
        execs = sum(1 for e in rec["executions"] if e[0] in adaptive)
        flags = [f for f in rec["flags"] if int(f["node_id"]) in adaptive]
        pushes = [x for x in rec["anomalies"] if int(x["node_id"]) in adaptive]
        flagged = sum(1 for x in pushes if any(f.get("true_label") and abs(f["stamp"] - x["onset"]) < 2.0 for f in flags))
        row = {"trial": spec["name"], "detector": "own" if own_before else "conservative", "success": rec["success"],
               "node6_executions": execs, "node6_flags": len(flags),
               "node6_false_alarms": sum(1 for f in flags if f.get("true_label") is None),
               "pushes_in_node6": len(pushes), "pushes_flagged": flagged,
               "fits": rec.get("adaptive_detectors", []), "seconds": round(time.perf_counter() - t0, 1),
               "error": rec["error"]}
        rows.append(row)
        print(json.dumps({k: v for k, v in row.items() if k != "fits"}), flush=True)
    summary = {}
    for phase in ("conservative", "own"):
        rs = [r for r in rows if r["detector"] == phase]
        summary[phase] = {k: sum(r[k] for r in rs) for k in ("node6_executions", "node6_flags", "node6_false_alarms",
                                                             "pushes_in_node6", "pushes_flagged")}
        summary[phase].update(trials=len(rs), succeeded=sum(r["success"] for r in rs))
    out = {"seed": a.seed, "trials": a.trials, "world": "mock world (MuJoCo batch simulator)", "rows": rows,
           "summary": summary}
    write_json(os.path.join(a.out, "adaptive_detector.json"), out)
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
