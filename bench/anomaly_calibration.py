"""Calibrate the mock world's anomalies against the real Baxter kitting recordings.

    PYTHONPATH=src .venv/bin/python bench/anomaly_calibration.py [--skills DIR] [--trials 12] [--seed 0]

Runs seeded one-object kitting trials on the batch simulator (``smach_recovery.cli.sim``
helpers, the task runner and a skill library from ``sim teach``; taught into a temporary
directory if ``--skills`` is not given), each with one anomaly planned at a node of the
paper's Exp. 3 lists (+ WC on move-to-box), and computes the statistics of the real
table the same way: every stream resampled to 20 Hz (zero-order hold), a 5-sample
(causal) moving average, ``base`` = mean over the second before the onset, ``rise`` /
``drop`` = the largest increase / decrease over the next 0.75 s.  Signals: |F| and |tau|
of the wrist FT sensor, **tared** (mean of the first 0.5 s of the trial, the arm at home
with an empty hand, subtracted per axis, like zeroing the Robotiq before a trial), the
end-effector |v| and |w|, and the std over each finger's 28 taxels.  Prints our medians
beside the real ones.  ``--json PATH`` writes every event's numbers.
"""

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "src"))

from smach_recovery.config import default_config_path, load_yaml  # noqa: E402
from smach_recovery.sim import AnomalyPlan, PlannedAnomaly, SimConfig  # noqa: E402

RATE, SMOOTH, PRE, POST = 20.0, 5, 1.0, 0.75

#: real medians: force base, force rise, torque rise, |v| rise, |v| drop, |w| rise, tactile L, R change
REAL = {
    "HC": (2.4, 5.0, 0.35, 0.21, -0.02, 0.43, 2.0, 2.0),
    "HC_held": (None, 6.5, None, None, None, 0.78, None, None),
    "TC": (1.8, 14.5, 1.25, 0.01, -0.07, 0.13, 2.0, 2.0),
    "OS": (3.7, 4.9, 0.14, 0.17, 0.0, 0.25, -148.0, -169.0),
    "NO": (2.3, 0.45, 0.01, 0.03, -0.04, 0.05, 2.5, 1.5),
    "WC": (4.6, 11.3, 1.38, -0.02, -0.22, 0.14, 14.0, 19.0),
}
COLUMNS = ("F base", "F rise", "F drop", "T rise", "v rise", "v drop", "w rise", "tacL", "tacR")

#: (kind, node) plans per calibration class: the Exp. 3 lists (+ WC)
PLANS = {
    "HC": [("HC", 1), ("HC", 2), ("HC", 5)],
    "HC_held": [("HC", 3), ("HC", 4)],
    "TC": [("TC", 2)],
    "OS": [("OS", 3), ("OS", 4)],
    "NO": [("NO", 2)],
    "WC": [("WC", 4)],
}


def zoh(t, x, ticks):
    """Zero-order hold of samples (t, x) at ``ticks`` (the last sample at or before each tick)."""
    i = np.searchsorted(t, ticks, side="right") - 1
    return x[np.clip(i, 0, len(t) - 1)]


def smooth(x, n=SMOOTH):
    """Causal n-sample moving average along axis 0."""
    c = np.cumsum(np.vstack([np.zeros((1,) + x.shape[1:]), x]), axis=0)
    out = np.empty_like(x)
    for k in range(len(x)):
        lo = max(0, k + 1 - n)
        out[k] = (c[k + 1] - c[lo]) / (k + 1 - lo)
    return out


def signals(rec):
    """20 Hz smoothed signals (ticks, dict name -> (K,) array) of a recorded SensorBatch."""
    t_end = rec.t_end
    ticks = np.arange(0.0, t_end, 1.0 / RATE)
    tare = rec.wrench[rec.wrench_t < 0.5].mean(axis=0)
    w = rec.wrench - tare
    tac = rec.tactile.astype(float).std(axis=2)                  # (k, 2)
    raw = np.column_stack([
        zoh(rec.wrench_t, np.linalg.norm(w[:, :3], axis=1), ticks),
        zoh(rec.wrench_t, np.linalg.norm(w[:, 3:], axis=1), ticks),
        zoh(rec.endpoint_t, np.linalg.norm(rec.endpoint_twist[:, :3], axis=1), ticks),
        zoh(rec.endpoint_t, np.linalg.norm(rec.endpoint_twist[:, 3:], axis=1), ticks),
        zoh(rec.tactile_t, tac[:, 0], ticks),
        zoh(rec.tactile_t, tac[:, 1], ticks),
    ])
    s = smooth(raw)
    return ticks, dict(zip(("F", "T", "v", "w", "tacL", "tacR"), s.T))


def event_stats(ticks, sig, onset):
    pre = (ticks >= onset - PRE) & (ticks < onset)
    post = (ticks > onset) & (ticks <= onset + POST)
    if pre.sum() < 5 or post.sum() < 5:
        return None
    out = {}
    for k, x in sig.items():
        base = float(x[pre].mean())
        out[k] = (base, float(x[post].max() - base), float(x[post].min() - base))
    tac = lambda k: out[k][1] if abs(out[k][1]) >= abs(out[k][2]) else out[k][2]
    return {"F base": out["F"][0], "F rise": out["F"][1], "F drop": out["F"][2], "T rise": out["T"][1],
            "v rise": out["v"][1], "v drop": out["v"][2], "w rise": out["w"][1],
            "tacL": tac("tacL"), "tacR": tac("tacR")}


def run_trial(seed, kind, node, skills, world, task):
    from smach_recovery.cli.sim import _world
    from smach_recovery.skills import SkillLibrary
    from smach_recovery.task.kitting import kitting_graph
    from smach_recovery.task.runner import run_graph, runtime_from_config

    d = dict(world)
    d["seed"] = int(seed)
    d["anomalies"] = dict(d.get("anomalies") or {}, enabled=True, scenario="none")
    cfg = SimConfig.from_dict(d)
    sim, robot, frames = _world(cfg, keep_batches=True)
    sim.anomalies.plan = AnomalyPlan([PlannedAnomaly(kind, node, 0)])
    runtime, _cell, _ = runtime_from_config(task, robot, frames, SkillLibrary(skills),
                                            clock=lambda: sim.time, sleep=robot.wait)
    outcome, ctx = run_graph(kitting_graph(), runtime, 1)
    robot.wait(1.0)                                  # the post-onset window of a late anomaly
    return sim, robot.recorded(), outcome


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--skills", default=None, help="skill library (default: `sim teach` into a temp dir)")
    ap.add_argument("--trials", type=int, default=12, help="trials per class")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--classes", default=",".join(PLANS))
    ap.add_argument("--json", default=None)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="override a world-config value (YAML value), e.g. arm.effective_inertia=0.3")
    args = ap.parse_args(argv)
    from smach_recovery.task.runner import quiet_smach
    quiet_smach()
    world = load_yaml(default_config_path("mock_baxter.yaml"))
    for item in args.set:
        import yaml
        key, _, val = item.partition("=")
        section, _, name = key.partition(".")
        if not name or section not in world:
            ap.error(f"--set {item!r}: expected SECTION.KEY=VALUE with a known section")
        world[section][name] = yaml.safe_load(val)
    task = load_yaml(default_config_path("task.yaml"))
    skills = args.skills
    if skills is None:
        from smach_recovery.cli.sim import teach
        skills = os.path.join(tempfile.mkdtemp(prefix="anomaly_calib_"), "skills")
        teach(SimConfig.from_dict(world), task, skills)
    wall0 = time.perf_counter()
    rows = {c: [] for c in PLANS}
    events = []
    missed = 0
    for ci, cls in enumerate(args.classes.split(",")):
        for i in range(args.trials):
            kind, node = PLANS[cls][i % len(PLANS[cls])]
            seed = args.seed + 1000 * ci + i
            sim, rec, outcome = run_trial(seed, kind, node, skills, world, task)
            missed += len(sim.anomalies.missed)
            ticks, sig = signals(rec)
            for r in sim.anomaly_log:
                label = r.label
                if label == "HC" and r.params.get("holding"):
                    label = "HC_held"
                st = event_stats(ticks, sig, r.onset)
                if st is None:
                    continue
                events.append({"class": label, "planned": cls, "seed": seed, "node": r.node_id,
                               "onset": r.onset, "outcome": outcome, **st,
                               "params": r.to_dict()["params"]})
                if label in rows:             # by the label that happened (chained OS included)
                    rows[label].append([st[c] for c in COLUMNS])
    wall = time.perf_counter() - wall0
    print(f"# {sum(len(v) for v in rows.values())} events, {missed} missed injections, {wall:.0f} s wall")
    print("| class | n | " + " | ".join(COLUMNS) + " |")
    print("|---|---|" + "---|" * len(COLUMNS))
    for cls, vals in rows.items():
        if not vals:
            continue
        a = np.array(vals)
        med = np.median(a, axis=0)
        q1, q3 = np.percentile(a, 25, axis=0), np.percentile(a, 75, axis=0)
        real = REAL[cls]
        real_cols = (real[0], real[1], None, real[2], real[3], real[4], real[5], real[6], real[7])
        if cls == "OS":
            real_cols = (3.7, 4.9, -1.9, 0.14, 0.17, 0.0, 0.25, -148.0, -169.0)
        cells = []
        for m, lo, hi, rv in zip(med, q1, q3, real_cols):
            rv_s = "–" if rv is None else f"{rv:g}"
            cells.append(f"{m:.2f} [{lo:.2f}, {hi:.2f}] ({rv_s})")
        print(f"| {cls} | {len(vals)} | " + " | ".join(cells) + " |")
    print("cells: our median [quartiles] (real median)")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"schema_version": 1, "events": events}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
