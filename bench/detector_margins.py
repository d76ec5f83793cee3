#!/usr/bin/env python3
"""Offline: how close each nominal node execution of recorded trials comes to its detector's
threshold, under one or more introspection bundles.

For every node execution (a run of one skill tag) of every trial, the windowed forward
gradient of the bundle's node model is computed exactly as the online detector does
(``windowed_gradient`` after the blind steps) and the margin ``min ∇L − threshold`` is
reported (< 0: the execution would be flagged), with where the minimum falls and how long the
arm stood still after the tag (the first row with linear speed > 2 cm/s).  Trials are ROS
recordings (``experiment_at_*/`` folders with ``record.bag``, e.g. from
``record_trial.launch`` or ``bench/ros_false_alarms.py``) or batch trial records
(``trial_<name>.npz`` of ``evaluate introspection``); both must be nominal.

    source tools/env.sh
    python3 bench/detector_margins.py --bundle test/data/introspection_bundle /tmp/rostrials/experiment_at_*
"""

import argparse
import collections
import glob
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))

SPEED_FEATURE = "linear_velocity_norm"


def node_runs(tags):
    """(node, start, end) of every run of one tag > 0."""
    out, i, n = [], 0, len(tags)
    while i < n:
        j = i
        while j < n and tags[j] == tags[i]:
            j += 1
        if tags[i] > 0:
            out.append((int(tags[i]), i, j))
        i = j
    return out


def load_trial(path):
    """(t, X, tags, feature names) of a ROS trial folder or a batch trial record."""
    from smach_recovery.introspection import default_spec
    from smach_recovery.introspection.dataset import align_tags

    if os.path.isdir(path):
        from smach_recovery.ros.bag_dataset import features_from_streams, open_bag, read_trial_streams, trial_bag_path
        with open_bag(trial_bag_path(path)) as (bag, _note):
            streams = read_trial_streams(bag)
        spec = default_spec()           # the rate of config/introspection.yaml
        (t, X), _stats = features_from_streams(spec, streams)
        return t, X, align_tags(*streams["tag"], t), spec.feature_names
    from smach_recovery.experiments.trials import TrialRecord
    name = os.path.basename(path)[len("trial_"):-len(".npz")]
    rec = TrialRecord.load(os.path.dirname(path), name)
    return rec.t, rec.X, rec.tags, rec.feature_names


def margins(bundle, t, X, tags, names, rate=None):
    """``rate`` (Hz) of the rows: default the bundle's training rate."""
    from smach_recovery.introspection.detector import blind_steps, windowed_gradient

    if rate is None:
        rate = float(bundle.manifest["gradient_window"]["rate"])

    speed = names.index(SPEED_FEATURE)
    out = []
    for node, a, b in node_runs(tags):
        det = bundle.detectors.get(node)
        skip = blind_steps(det.warmup, det.window) if det is not None else 0
        if det is None or b - a <= skip + 1:
            continue
        g = windowed_gradient(det.model.forward_gradient(X[a:b])[0], det.window)[skip:]
        k = int(np.argmin(g)) + skip
        moving = np.flatnonzero(X[a:b, speed] > 0.02)
        out.append({"node": node, "rows": b - a, "margin": float(g.min() - det.threshold),
                    "min_at_s": k / rate, "still_s": moving[0] / rate if len(moving) else float("nan")})
    return out


def main():
    from smach_recovery.introspection.bundle import IntrospectionBundle

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bundle", action="append", required=True, help="bundle directory (repeatable)")
    ap.add_argument("--verbose", action="store_true", help="one line per node execution")
    ap.add_argument("trials", nargs="+")
    args = ap.parse_args()
    paths = [p for pat in args.trials for p in sorted(glob.glob(pat))]
    trials = [(p, load_trial(p)) for p in paths]
    for bpath in args.bundle:
        bundle = IntrospectionBundle.load(bpath)
        by_node = collections.defaultdict(list)
        for p, (t, X, tags, names) in trials:
            for r in margins(bundle, t, X, tags, names):
                by_node[r["node"]].append(r)
                if args.verbose:
                    print(f"  {os.path.basename(p)[-24:]:>24} node {r['node']} rows {r['rows']:5d} margin "
                          f"{r['margin']:9.2f} (min at {r['min_at_s']:.2f} s) still {r['still_s']:.2f} s")
        total = sum(len(v) for v in by_node.values())
        flagged = sum(1 for v in by_node.values() for r in v if r["margin"] < 0)
        print(f"{bpath}: {flagged} of {total} node executions flagged in {len(trials)} trials")
        for node, rs in sorted(by_node.items()):
            m = np.array([r["margin"] for r in rs])
            s = np.array([r["still_s"] for r in rs])
            thr = bundle.detectors[node].threshold
            print(f"  node {node}: {len(rs):3d} executions, {int(np.sum(m < 0))} flagged, threshold {thr:8.2f}, "
                  f"margin min {m.min():8.2f} / median {np.median(m):7.2f}, arm still after the tag "
                  f"median {np.nanmedian(s):.2f} s (max {np.nanmax(s):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
