#!/usr/bin/env python3
"""Which nominal runs set each node's threshold: per node of an introspection bundle, the lowest
windowed ∇L of every nominal training run (the paper's rule, min ∇L - range/2, is set by the
worst one), the node's range and threshold.

The runs are the fixture's nominal training runs (``tools/fixture_runs.py``: the seeded trials
of ``evaluate introspection --seed SEED`` on the current mock world, or a ``--trials`` cache).

    PYTHONPATH=src .venv/bin/python bench/detector_run_minima.py --trials /tmp/fixture_trials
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
    from smach_recovery.introspection.bundle import IntrospectionBundle
    from smach_recovery.introspection.detector import nominal_gradients

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    fixture_runs.add_arguments(ap)
    ap.add_argument("--worst", type=int, default=6, help="lowest run minima printed per node")
    args = ap.parse_args()
    cfg = ev.evaluation_config()
    bundle = IntrospectionBundle.load(args.bundle)
    work = tempfile.mkdtemp(prefix="run_minima.")
    try:
        fixture_runs.nominal_dataset(args, cfg, work)
        for node, keys, seqs in fixture_runs.nominal_runs(work):
            det = bundle.detectors.get(node)
            if det is None:
                continue
            grads = nominal_gradients(det.model, seqs, det.warmup, det.window)
            run_min = np.array([float(g.min()) for g in grads])
            order = np.argsort(run_min)
            mins = run_min[order]
            hi = max(float(g.max()) for g in grads)
            print(f"node {node}: threshold {det.threshold:.1f}, range [{mins[0]:.1f}, {hi:.1f}], {len(mins)} runs; "
                  f"lowest run minima {np.round(mins[:args.worst], 1).tolist()}, median {float(np.median(mins)):.1f}")
            print("    lowest runs: " + ", ".join(f"{keys[i]} {run_min[i]:.1f}" for i in order[:args.worst]))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
