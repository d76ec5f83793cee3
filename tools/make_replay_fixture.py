#!/usr/bin/env python3
"""Re-records test/data/replay_trial: a one-object kitting trial on the mock Baxter with a
human collision (a push on the gripper) injected 2.5 s into the task, recorded by
trial_recorder (record_trial.launch) as experiment_at_<time>/record.bag + anomaly_labels.txt,
then cut to end ``--keep`` s after the injection and bz2-compressed (~1.4 MB).

    source tools/env.sh && python3 tools/make_replay_fixture.py [--out test/data/replay_trial]
"""

import argparse
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
TOPICS = ("/robotiq_force_torque_wrench /TactileSensor4/StaticData /robot/limb/right/endpoint_state "
          "/smach_recovery/skill_tag /anomaly_detection_signal")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(REPO, "test", "data", "replay_trial"))
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--inject-at", type=float, default=2.5, help="s after the task starts")
    ap.add_argument("--keep", type=float, default=4.5, help="s of recording kept after the injection")
    args = ap.parse_args()
    from smach_recovery.ros.launching import include_launch, private_roslaunch

    root = tempfile.mkdtemp(prefix="replay_fixture_")
    xml = "<launch>\n" + include_launch("kitting_demo.launch", skills_dir=f"{REPO}/test/data/skills",
                                         seed=args.seed, objects_total=1, vision="false") + f"""
  <node pkg="smach_recovery" type="trial_recorder" name="trial_recorder" output="screen">
    <param name="root" value="{root}"/>
    <param name="topics" value="{TOPICS}"/>
  </node>
</launch>
"""
    with private_roslaunch(xml) as (proc, _port):
        import rospy
        from smach_recovery.msg import SkillTag
        from smach_recovery.srv import InjectAnomaly
        rospy.init_node("make_replay_fixture", anonymous=True)
        started = []
        rospy.Subscriber("/smach_recovery/skill_tag", SkillTag, lambda m: started.append(m.tag) if m.tag else None)
        rospy.wait_for_service("/mock_baxter/inject_anomaly", 60)
        while not started and proc.poll() is None:
            time.sleep(0.05)
        time.sleep(args.inject_at)
        t_inject = time.time()
        res = rospy.ServiceProxy("/mock_baxter/inject_anomaly", InjectAnomaly)(
            "HC", 0.0, json.dumps({"link": "tool", "force": [0.0, 14.0, 3.0], "duration": 0.4}))
        print("inject:", res.ok, res.message, flush=True)
        proc.wait(180)
    found = sorted(glob.glob(os.path.join(root, "experiment_at_*")))
    if not found:
        sys.exit(f"no experiment folder in {root}")
    bag = os.path.join(found[-1], "record.bag")
    cut = os.path.join(found[-1], "cut.bag")
    subprocess.run(["rosbag", "filter", bag, cut, f"t.to_sec() < {t_inject + args.keep:.3f}"], check=True)
    subprocess.run(["rosbag", "compress", "--bz2", "-q", cut], check=True)
    os.replace(cut, bag)
    for extra in glob.glob(os.path.join(found[-1], "*.orig.bag")):
        os.unlink(extra)
    if os.path.exists(args.out):
        shutil.rmtree(args.out)
    shutil.copytree(found[-1], args.out)
    print("wrote", args.out, sorted(os.listdir(args.out)),
          f"{os.path.getsize(os.path.join(args.out, 'record.bag')) / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
