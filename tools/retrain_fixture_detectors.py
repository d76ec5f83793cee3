#!/usr/bin/env python3
"""Retrain the node detectors of the fixture bundle (test/data/introspection_bundle) on nominal
batch trials, keeping its class models and calibration.

The nominal trials are those ``evaluate introspection --seed SEED`` plans (the same seeds and
co-worker variants), run on the current mock world — including the batch interface's command
latency (``interface.command_latency`` in config/mock_baxter.yaml), which makes the batch
node executions look like the ROS ones (the arm waits while the task node plans).  The
detectors are trained exactly as ``train`` trains them (``train_bundle``: Algorithm 1, the
paper's threshold rule, the same gradient window), then the bundle's ``nodes/`` and the
manifest's ``nodes`` / ``detector_*`` entries are replaced; the manifest records where the
detectors came from under ``detectors_from``.  The new bundle replaces the old one atomically.

    source tools/env.sh
    python3 tools/retrain_fixture_detectors.py --trials /tmp/fixture_trials      # ~10 min on 2 cores
"""

import argparse
import json
import os
import shutil
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)                 # fixture_runs (which puts src/ on the path too)


def main():
    import fixture_runs
    from smach_recovery.experiments import introspection_eval as ev
    from smach_recovery.introspection.bundle import IntrospectionBundle
    from smach_recovery.io import read_json, write_json

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    fixture_runs.add_arguments(ap)
    args = ap.parse_args()
    cfg = ev.evaluation_config()          # DEFAULTS + config/introspection.yaml
    t0 = time.monotonic()

    def say(msg):
        print(f"[{time.monotonic() - t0:6.1f} s] {msg}", flush=True)

    old = read_json(os.path.join(args.bundle, "manifest.json"), "introspection bundle manifest")
    work = tempfile.mkdtemp(prefix="fixture_detectors.")
    try:
        ds_dir = os.path.join(work, "dataset")
        records, ds = fixture_runs.nominal_dataset(args, cfg, ds_dir, say)
        say("dataset: " + ", ".join(f"{k.split('.')[0]} {v['sequences']}" for k, v in sorted(ds["files"].items())))
        new_dir = os.path.join(work, "detectors")
        man = fixture_runs.train_detectors(ds_dir, new_dir, old, cfg, args.seed, progress=say)
        # the merged bundle (new nodes/, old classes/), checked to load, then swapped in as one unit
        from smach_recovery.io import atomic_directory
        with atomic_directory(os.path.abspath(args.bundle), marker="manifest.json") as merged:
            shutil.copytree(args.bundle, merged, dirs_exist_ok=True)
            shutil.rmtree(os.path.join(merged, "nodes"))
            shutil.copytree(os.path.join(new_dir, "nodes"), os.path.join(merged, "nodes"))
            manifest = dict(old)
            for key in ("nodes", "detector_hmm", "detector_fit", "gradient_window"):
                manifest[key] = man[key]
            manifest["detectors_from"] = {
                "tool": "tools/retrain_fixture_detectors.py", "seed": args.seed, "nominal_trials": len(records),
                "world": "config/mock_baxter.yaml (with interface.command_latency)",
                "runs_per_node": {k: v["runs"] for k, v in man["nodes"].items()}}
            write_json(os.path.join(merged, "manifest.json"), manifest)
            IntrospectionBundle.load(merged)                   # it loads before it replaces anything
    finally:
        shutil.rmtree(work, ignore_errors=True)
    for node, info in sorted(man["nodes"].items(), key=lambda kv: int(kv[0])):
        was = old["nodes"].get(node, {}).get("threshold")
        say(f"node {node}: {info['runs']} runs, {info['states']} states, threshold {info['threshold']:.2f} (was {was:.2f})")
    print(json.dumps(manifest["detectors_from"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
