#!/usr/bin/env python3
"""Online introspection over ROS while the kitting task runs on the mock Baxter.

Launches (private master) the mock Baxter, the kitting task, the rate monitor and
``introspection.launch`` with a trained bundle; makes the simulated co-worker cause
human collisions at random moments through /mock_baxter/inject_anomaly; and reports:

* rates received (raw wrench / tactile, endpoint) and feature rows written per second;
* the forward filter's per-step time (median, p99) inside the feature node;
* the delay from each ground-truth onset (/mock_baxter/anomaly_log) to the first
  /anomaly_detection_signal within [onset - 0.25 s, onset + 2 s];
* /anomaly_classification latency once the post-window is in (median, p95) and labels.

    source tools/env.sh
    python3 -m smach_recovery sim teach --out /tmp/skills     # (or use test/data/skills)
    python3 -m smach_recovery evaluate introspection --seed 0 --out /tmp/ev   # trains a bundle
    python3 bench/introspection_latency.py --models /tmp/ev/work/shdp-gauss/bundle --injections 8
"""

import argparse
import json
import os
import sys
import time

import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", required=True, help="introspection bundle directory")
    ap.add_argument("--skills", default=os.path.join(os.path.dirname(__file__), "..", "test", "data", "skills"))
    ap.add_argument("--injections", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="/tmp/introspection_latency.json")
    args = ap.parse_args()
    from smach_recovery.ros.launching import free_port, include_launch, private_roslaunch

    redis_port = free_port()
    xml = "\n".join([
        "<launch>",
        include_launch("kitting_demo.launch", skills_dir=os.path.abspath(args.skills), seed=args.seed, vision="false",
                       required="false"),
        include_launch("introspection.launch", redis_port=redis_port, models_dir=os.path.abspath(args.models)),
        "</launch>"])
    with private_roslaunch(xml, "/tmp/introspection_latency_launch.log"):
        return run(args)


def run(args):
    import rospy

    from smach_recovery.msg import AnomalySignal
    from smach_recovery.ros import names
    from smach_recovery.srv import AnomalyClassification, GetJson, InjectAnomaly

    rospy.init_node("introspection_latency_bench", anonymous=True)
    flags = []
    rospy.Subscriber(names.ANOMALY_SIGNAL, AnomalySignal,
                     lambda m: flags.append((m.header.stamp.to_sec(), m.node_id, rospy.get_time())))
    for srv in (names.INJECT_ANOMALY, names.ANOMALY_CLASSIFICATION, "/feature_buffer/stats"):
        rospy.wait_for_service(srv, 60)
    inject = rospy.ServiceProxy(names.INJECT_ANOMALY, InjectAnomaly)
    truth = rospy.ServiceProxy(names.ANOMALY_GROUND_TRUTH, GetJson)
    classify = rospy.ServiceProxy(names.ANOMALY_CLASSIFICATION, AnomalyClassification)
    fstats = rospy.ServiceProxy("/feature_buffer/stats", GetJson)
    rng = np.random.default_rng(args.seed)
    rospy.sleep(8.0)                                     # the task gets going
    t0, rows0 = rospy.get_time(), json.loads(fstats().json)["rows_written"]
    delays, classes, cls_lat, matched = [], [], [], set()
    for _ in range(args.injections):
        rospy.sleep(float(rng.uniform(4.0, 8.0)))
        r = inject(kind="HC", delay=0.0, params_json=json.dumps({"force": float(rng.uniform(20, 40)),
                                                                  "duration": float(rng.uniform(0.2, 0.4)),
                                                                  "link": "tool"}))
        if not r.ok:
            print("inject failed:", r.message, file=sys.stderr)
        rospy.sleep(2.5)                                 # the post-window of the classifier
        for a in json.loads(truth().json):
            if a["stamp"] in matched:
                continue
            hits = [f for f in flags if a["stamp"] - 0.25 <= f[0] <= a["stamp"] + 2.0]
            if not hits:
                continue
            matched.add(a["stamp"])
            f = min(hits)
            delays.append(f[2] - a["stamp"])             # onset -> flag received here (ROS clock)
            t_call = time.perf_counter()
            res = classify(anomaly_start_time_in_secs=f[0], happen_in_state="", node_id=f[1])
            cls_lat.append(1000 * (time.perf_counter() - t_call))
            classes.append((a["label"], res.predicted_label if res.ok else f"error: {res.message}"))
    wall = rospy.get_time() - t0
    gt = json.loads(truth().json)
    fb = json.loads(fstats().json)
    cstats = json.loads(rospy.ServiceProxy("/anomaly_classification/stats", GetJson)().json)
    rates = json.loads(rospy.ServiceProxy(names.RATE_MONITOR_RATES, GetJson)().json)
    out = {"injected": len(gt), "detected": len(delays), "flags_total": len(flags),
           "false_flags": len([f for f in flags if not any(a["stamp"] - 0.25 <= f[0] <= a["stamp"] + 2.0 for a in gt)]),
           "delay_s_median": float(np.median(delays)) if delays else None,
           "delay_s_max": float(np.max(delays)) if delays else None,
           "classification_service_ms_median": cstats["latency_ms_median"],
           "classification_service_ms_p95": cstats["latency_ms_p95"],
           "classification_end_to_end_ms_median": cstats.get("end_to_end_ms_median"),
           "classification_end_to_end_ms_p95": cstats.get("end_to_end_ms_p95"),
           "classification_call_ms_median": float(np.median(cls_lat)) if cls_lat else None,
           "labels": classes,
           "feature_rows_per_s": round((fb["rows_written"] - rows0) / max(wall, 1e-9), 1),
           "filter_us_median": fb["filter_us_median"], "filter_us_p99": fb["filter_us_p99"],
           "feature_loop_ms_p99": fb["loop_ms_p99"], "malformed": fb["malformed"],
           "rates_hz": {t: r["hz"] for t, r in rates.items()}}
    with open(args.out, "w") as handle:
        json.dump(out, handle, indent=2)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
