"""Compare detector settings on the *training* trials of an evaluation (inner split; no test trial used).

    PYTHONPATH=src .venv/bin/python bench/detector_inner_cv.py --eval-out /tmp/f0 --seed 0 \
        [--K 10 20] [--max-nominal-runs 60 120] [--detector-splits 3 1] [--inner-test-fraction 0.5]

Reads the trial records an ``evaluate introspection`` run cached in ``EVAL_OUT/trials`` and the
train/test split it wrote (``metrics_shdp-gauss.json`` or ``metrics.json``), splits its
*training* trials again (seeded, stratified like the outer split), builds the dataset from the
inner-training trials, trains the per-node detectors only (sHDP-HMM, Gaussian emissions, each
``--K``), and scores identification on the inner-test trials with the evaluation's own rules.
Prints AD accuracy / precision / recall / counts per setting.
"""

import argparse
import glob
import json
import os
import shutil
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "src"))

from smach_recovery.experiments import introspection_eval as ev  # noqa: E402  (evaluation_config, scoring)
from smach_recovery.experiments.datasets import build_dataset  # noqa: E402
from smach_recovery.experiments.plan import plan_trials, split_trials  # noqa: E402
from smach_recovery.experiments.trials import TrialRecord  # noqa: E402
from smach_recovery.introspection.bundle import IntrospectionBundle, train_bundle  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--eval-out", required=True)
    ap.add_argument("--seed", type=int, required=True, help="the evaluation's seed")
    ap.add_argument("--K", type=int, nargs="+", default=[10, 20])
    ap.add_argument("--inner-test-fraction", type=float, default=0.5)
    ap.add_argument("--max-nominal-runs", type=int, nargs="+", default=None,
                    help="nominal runs per node to train on (default: the evaluation's)")
    ap.add_argument("--detector-splits", type=int, nargs="+", default=[3],
                    help="Algorithm 1 splits of the node-model fits (3: the paper's best of 3; 1: all runs)")
    args = ap.parse_args(argv)
    for name in ("metrics_shdp-gauss.json", "metrics.json"):
        path = os.path.join(args.eval_out, name)
        if os.path.exists(path):
            break
    else:
        print(f"error: no metrics json in {args.eval_out}", file=sys.stderr)
        return 2
    with open(path) as f:
        m = json.load(f)
    train = m["trials"]["train"]
    specs = [s for s in plan_trials(args.seed, m["settings"]["n_anomaly"], m["settings"]["n_nominal"],
                                        m["settings"]["objects"], m["settings"]["anomaly_objects"],
                                        m["settings"]["stop_after"]) if s["name"] in set(train)]
    inner_train, inner_test = split_trials(specs, args.seed + 1000, args.inner_test_fraction)
    trials = os.path.join(args.eval_out, "trials")
    recs = {n: TrialRecord.load(trials, n) for n in inner_train + inner_test}
    work = tempfile.mkdtemp(prefix="detcv_")
    caps = args.max_nominal_runs or [m["settings"]["max_nominal_runs"]]
    window = m["settings"].get("window") or ev.evaluation_config()["window"]   # the evaluation's window
    print(f"# seed {args.seed}: {len(inner_train)} inner-train, {len(inner_test)} inner-test trials")
    print("| K | nominal runs/node | splits | AD accuracy | precision | recall | TP FP FN TN | train s |")
    print("|---|---|---|---|---|---|---|---|")
    try:
        for cap in caps:
            ds = os.path.join(work, f"dataset_{cap}")
            build_dataset([recs[n] for n in inner_train], ds, window, cap, args.seed)
            for p in glob.glob(os.path.join(ds, "anomaly_*.npz")):
                os.remove(p)                               # detectors only
            for K, splits in [(K, sp) for K in args.K for sp in args.detector_splits]:
                t0 = time.perf_counter()
                bdir = os.path.join(work, f"bundle_{cap}_{K}_{splits}")
                # rule, warm-up, folds, restarts, gradient window: config/introspection.yaml
                train_bundle(ds, bdir, hmm_params={"alloc": "shdp", "obs": "gauss", "algo": "memovb",
                                                   "n_states": K},
                             seed=args.seed, detector_fit_splits=splits)
                t_train = time.perf_counter() - t0
                det = ev._Detectors(bundle=IntrospectionBundle.load(bdir))
                counts, *_ = ev.test_records([recs[n] for n in inner_test], det, window)
                s = counts.summary()
                c = s["counts"]
                print(f"| {K} | {cap} | {splits} | {100 * s['accuracy']:.2f} % | {100 * s['precision']:.2f} % | "
                      f"{100 * s['recall']:.2f} % | {c['TP']} {c['FP']} {c['FN']} {c['TN']} | {t_train:.0f} |",
                      flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
