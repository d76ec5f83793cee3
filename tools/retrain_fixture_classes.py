#!/usr/bin/env python3
"""Retrain the class models of an introspection bundle on windows recorded inside the recovery
loop (flag -> hold -> ±window), with the false-alarm class FP; keep its node detectors.

Runs the recording trials of ``experiments/loop_dataset.py`` for every ``--seeds`` (anomaly trials
of every exp3_wc cell under the perfect modality, nominal trials with false-alarm bait) with the
bundle's own detectors, writes the class dataset, fits the class models, the calibration and
the open-set floors exactly as ``train`` does (``train_bundle``), then swaps the bundle's
``classes/`` and the manifest's class entries in atomically; the manifest records where the
classes came from under ``classes_from``.

    source tools/env.sh
    python3 tools/retrain_fixture_classes.py --trials /tmp/loop_trials        # ~30 min on 2 cores
"""

import argparse
import json
import os
import shutil
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))


def main():
    from smach_recovery.experiments.loop_dataset import (DEFAULT_BAIT, plan_loop_trials, record_loop_trials,
                                                         write_loop_dataset)
    from smach_recovery.introspection.bundle import IntrospectionBundle, train_bundle
    from smach_recovery.io import atomic_directory, read_json, write_json

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bundle", default=os.path.join(HERE, "..", "test", "data", "introspection_bundle"),
                    help="the bundle whose detectors record the windows and whose classes are replaced")
    ap.add_argument("--out", default=None, help="write the new bundle here (default: replace --bundle)")
    ap.add_argument("--skills", default=os.path.join(HERE, "..", "test", "data", "skills"))
    ap.add_argument("--trials", required=True, help="trial cache directory (reused when the specs match)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--per-cell", type=int, default=12)
    ap.add_argument("--nominal", type=int, default=24)
    ap.add_argument("--bait", type=float, default=DEFAULT_BAIT)
    ap.add_argument("--max-per-class", type=int, default=60)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--class-hmm", default=None, metavar="JSON",
                    help="the class models' HMM settings instead of config/introspection.yaml's class_overrides, "
                         "e.g. '{\"obs\": \"ar1\", \"n_states\": 10, \"outlier_rate\": 1e-4}'")
    ap.add_argument("--keep-dataset", default=None, metavar="DIR",
                    help="also write the class dataset here (anomaly_<LABEL>.npz + manifest.json, e.g. for "
                         "bench/class_model_crossfit.py)")
    args = ap.parse_args()
    class_hmm = None
    if args.class_hmm is not None:
        try:
            class_hmm = json.loads(args.class_hmm)
        except ValueError as e:
            ap.error(f"--class-hmm: not JSON ({e})")
        if not isinstance(class_hmm, dict):
            ap.error(f"--class-hmm: expected a JSON object of HMM settings, got {args.class_hmm!r}")
    bundle = os.path.abspath(args.bundle)
    out = os.path.abspath(args.out or args.bundle)
    t0 = time.monotonic()

    def say(msg):
        print(f"[{time.monotonic() - t0:6.1f} s] {msg}", flush=True)

    dirs = []
    for seed in args.seeds:
        d = os.path.join(args.trials, f"seed_{seed}")
        record_loop_trials(plan_loop_trials(seed, args.per_cell, args.nominal, args.bait), d, args.skills, bundle,
                           jobs=args.jobs, say=say)
        dirs.append(d)
    old = read_json(os.path.join(bundle, "manifest.json"), "introspection bundle manifest")
    work = tempfile.mkdtemp(prefix="fixture_classes.")
    try:
        ds_dir = os.path.join(work, "dataset")
        ds = write_loop_dataset(dirs, ds_dir, max_per_class=args.max_per_class, seed=args.seeds[0])
        say("dataset: " + ", ".join(f"{v['label']} {v['sequences']}" for _, v in sorted(ds["files"].items()))
            + f" (recorded {ds['recorded']}, left out {ds['left_out']})")
        if args.keep_dataset:
            with atomic_directory(os.path.abspath(args.keep_dataset), marker="manifest.json") as kept:
                shutil.copytree(ds_dir, kept, dirs_exist_ok=True)
        new_dir = os.path.join(work, "classes")
        man = train_bundle(ds_dir, new_dir, seed=args.seeds[0], progress=say, class_hmm_params=class_hmm,
                           window=(old["window"]["pre"], old["window"]["post"]))
        with atomic_directory(out, marker="manifest.json") as merged:
            shutil.copytree(bundle, merged, dirs_exist_ok=True)
            shutil.rmtree(os.path.join(merged, "classes"), ignore_errors=True)
            shutil.copytree(os.path.join(new_dir, "classes"), os.path.join(merged, "classes"))
            manifest = dict(old)
            for key in ("classes", "calibration", "class_hmm", "class_fit"):
                manifest[key] = man[key]
            manifest["window"] = man["window"]               # the scored rows the classes were fitted for
            manifest["classes_from"] = {
                "tool": "tools/retrain_fixture_classes.py", "seeds": list(args.seeds), "per_cell": args.per_cell,
                "nominal_trials": args.nominal, "bait": args.bait, "max_per_class": args.max_per_class,
                "recorded": ds["recorded"], "left_out": ds["left_out"],
                "windows": "recorded inside the recovery loop: flag-centred, the arm holding after the flag",
                "world": "config/mock_baxter.yaml"}
            manifest["dataset"] = man["dataset"]
            write_json(os.path.join(merged, "manifest.json"), manifest)
            IntrospectionBundle.load(merged)                   # it loads before it replaces anything
    finally:
        shutil.rmtree(work, ignore_errors=True)
    cal = manifest["calibration"]
    sizes = ", ".join(f"{k} {v['windows']}" for k, v in sorted(manifest["classes"].items()))
    say(f"classes: {sizes}; "
        f"held-out accuracy {100 * cal.get('heldout_accuracy', float('nan')):.1f} % calibrated")
    print(json.dumps(manifest["classes_from"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
