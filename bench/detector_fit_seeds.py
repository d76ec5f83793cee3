#!/usr/bin/env python3
"""How much a node detector's threshold depends on the fit's seed: the fixture's node detectors
trained again (``train_bundle``, as ``tools/retrain_fixture_detectors.py`` trains them) on the same
nominal runs with other fit seeds, printing each node's threshold and its states per seed.

The runs are the fixture's nominal training runs (``tools/fixture_runs.py``: the seeded trials of
``evaluate introspection --seed SEED`` on the current mock world, or a ``--trials`` cache); the
``--bundle``'s HMM settings, threshold rule and gradient window are used.  Nothing is written
but a temporary directory.

    PYTHONPATH=src .venv/bin/python bench/detector_fit_seeds.py --trials /tmp/fixture_trials --fit-seeds 0 1 2 3
"""

import argparse
import os
import shutil
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tools"))   # fixture_runs (which puts src/ on the path too)


def main():
    import numpy as np

    import fixture_runs
    from smach_recovery.experiments import introspection_eval as ev
    from smach_recovery.io import read_json

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    fixture_runs.add_arguments(ap)
    ap.add_argument("--fit-seeds", type=int, nargs="+", default=[0, 1, 2, 3], help="seeds of the detector fits")
    ap.add_argument("--restarts", type=int, default=None, help="fits per split (default: the settings file's)")
    args = ap.parse_args()
    cfg = ev.evaluation_config()
    old = read_json(os.path.join(args.bundle, "manifest.json"), "introspection bundle manifest")
    work = tempfile.mkdtemp(prefix="fit_seeds.")
    per_node = {}
    try:
        ds_dir = os.path.join(work, "dataset")
        fixture_runs.nominal_dataset(args, cfg, ds_dir)
        for fit_seed in args.fit_seeds:
            man = fixture_runs.train_detectors(ds_dir, os.path.join(work, f"fit_{fit_seed}"), old, cfg, fit_seed,
                                               restarts=args.restarts)
            nodes = sorted(man["nodes"].items(), key=lambda kv: int(kv[0]))
            for node, info in nodes:
                per_node.setdefault(node, []).append(info["threshold"])
            print(f"fit seed {fit_seed}: " + ", ".join(f"node {n} {i['threshold']:.1f} ({i['states']} states)"
                                                       for n, i in nodes), flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    for node, thresholds in sorted(per_node.items(), key=lambda kv: int(kv[0])):
        t = np.array(thresholds)
        print(f"node {node}: thresholds {np.round(t, 1).tolist()}, median {float(np.median(t)):.1f}, "
              f"range {float(t.min()):.1f} .. {float(t.max()):.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
