#!/usr/bin/env python3
"""Which sensor rates does the mock Baxter sustain over ROS on this machine?

For each requested rate, launches ``mock_baxter.launch`` (wrench and both tactile
topics at that rate, endpoint state at 100 Hz) plus ``topic_rate_monitor`` on a
private master, lets them run, and reports the received rates and the CPU share
of the mock_baxter and monitor processes (from /proc).

    source tools/env.sh && python3 bench/mock_baxter_rates.py --rates 500 1000 2000 --seconds 15

``--camera``: the mock also renders its hand camera (5 fps) and the AprilTag goal node reads it,
so the 1 kHz streams' rates can be compared with the camera off and on (docs/vision.md); the
goal node's CPU share and the mock's worst lag behind the wall clock are reported too.
"""

import argparse
import json
import os
import subprocess
import sys
import time

import yaml


def cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as handle:
        fields = handle.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def pids_of(pattern):
    out = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out]


def measure(rate, seconds, overlay=None, camera=False):
    from smach_recovery.ros.launching import include_launch, private_roslaunch

    extra = {"overlay": os.path.abspath(overlay)} if overlay else {}
    if camera:
        extra.update(camera="true", ground_truth_tf="false")
    xml = "\n".join([
        "<launch>",
        include_launch("mock_baxter.launch", wrench_rate=rate, tactile_rate=rate, **extra),
        '  <node pkg="smach_recovery" type="topic_rate_monitor" name="topic_rate_monitor"/>',
        ('  <node pkg="smach_recovery" type="apriltag_goals" name="apriltag_goals">'
         '<env name="OPENBLAS_NUM_THREADS" value="1"/></node>') if camera else "",
        "</launch>"])
    with private_roslaunch(xml, f"/tmp/mock_rates_{rate}.log", timeout=30) as (_proc, port):
        time.sleep(6.0)                                 # start-up
        pids = {"mock_baxter": pids_of(f"__name:=mock_baxter.*{port}|mock_baxter.*__log") ,
                "monitor": pids_of("__name:=topic_rate_monitor")}
        if camera:
            pids["apriltag_goals"] = pids_of("__name:=apriltag_goals")
        pids = {k: [p for p in v if p != os.getpid()] for k, v in pids.items()}
        c0 = {k: sum(cpu_seconds(p) for p in v) for k, v in pids.items()}
        t0 = time.monotonic()
        time.sleep(seconds)
        c1 = {k: sum(cpu_seconds(p) for p in v) for k, v in pids.items()}
        wall = time.monotonic() - t0
        reply = subprocess.run(["rosservice", "call", "/topic_rate_monitor/rates"],
                               capture_output=True, text=True)
        if reply.returncode != 0:
            raise RuntimeError(f"rosservice failed: {reply.stderr.strip()}")
        reply = reply.stdout
        rates = json.loads(yaml.safe_load(reply)["json"])
        world = subprocess.run(["rosservice", "call", "/mock_baxter/world_summary"], capture_output=True, text=True)
        summary = json.loads(yaml.safe_load(world.stdout)["json"]) if world.returncode == 0 else {}
        vision = {}
        if camera:
            v = subprocess.run(["rosservice", "call", "/apriltag_goals/stats"], capture_output=True, text=True)
            vision = json.loads(yaml.safe_load(v.stdout)["json"]) if v.returncode == 0 else {}
    out = {"requested_hz": rate, "camera": bool(camera), "received": {t: r["hz"] for t, r in rates.items()},
           "cpu_percent": {k: round(100 * (c1[k] - c0[k]) / wall, 1) for k in c0},
           "mock_lag_max_s": summary.get("wall_clock_lag_max_s")}
    if camera:
        out["camera_frames"] = (summary.get("camera") or {}).get("frames_published")
        out["goal_node_callback_cpu_share"] = vision.get("cpu_share")     # the image callbacks only
        out["goal_node_frames"] = vision.get("frames")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rates", type=int, nargs="+", default=[500, 1000, 2000])
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--camera", action="store_true", help="render the hand camera and run the AprilTag goal node")
    ap.add_argument("--overlay", default=None,
                    help="a world YAML deep-merged over config/mock_baxter.yaml (e.g. one with engine: mujoco)")
    args = ap.parse_args()
    for rate in args.rates:
        print(json.dumps(measure(rate, args.seconds, args.overlay, args.camera)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
