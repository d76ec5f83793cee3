"""Which class models classify held-out anomaly windows best -- measured on training data only.

    PYTHONPATH=src .venv/bin/python bench/class_model_crossfit.py DATASET_DIR [DATASET_DIR ...] \
        [--fold-seeds 11 12] [--models shdp10 shdp20 hmm5] [--score-leads none 0.5] [--group REGEX]

For every dataset directory (``anomaly_<LABEL>.npz`` files as ``DatasetWriter`` writes
them, e.g. ``OUT/work/shdp-gauss/dataset`` of ``evaluate introspection``) and every fold
seed, the class windows are cross-fitted (``classifier.cross_fit_scores``, 3 folds: each
window scored by class models that did not see it) with each candidate class model, and
the calibration is fitted on those scores (``classifier.fit_calibration``).  Prints the
held-out accuracy, plain arg-max and calibrated (the calibration's own training accuracy
on the held-out scores), per run and averaged, with the wall time.  Nothing from any
evaluation's *test* trials is used: the choice of the class models' truncation
(``bundle.CLASS_OVERRIDES``) rests on this.  ``--score-leads``: the windows scored whole
(``none``) and/or from LEAD s before the stamp on, given the rows before (``window.score_lead``:
the last ``(post + LEAD) * rate + 1`` rows, the rate from the dataset's manifest).
"""

import argparse
import glob
import os
import re
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "src"))

from smach_recovery.hmm import fit_algorithm1  # noqa: E402
from smach_recovery.introspection.classifier import cross_fit_scores, fit_calibration  # noqa: E402
from smach_recovery.introspection.settings import IntrospectionSettings  # noqa: E402
from smach_recovery.io import read_json, read_npz  # noqa: E402

CANDIDATES = {
    "shdp10": {"alloc": "shdp", "obs": "gauss", "algo": "memovb", "n_states": 10},
    "shdp20": {"alloc": "shdp", "obs": "gauss", "algo": "memovb", "n_states": 20},
    "shdp30": {"alloc": "shdp", "obs": "gauss", "algo": "memovb", "n_states": 30},
    "hmm5": {"alloc": "hmm", "obs": "gauss", "algo": "vb", "n_states": 5},
    "ar1_10": {"alloc": "shdp", "obs": "ar1", "algo": "memovb", "n_states": 10},     # first-difference prior
    "ar1_20": {"alloc": "shdp", "obs": "ar1", "algo": "memovb", "n_states": 20},
    "ar1_10_covdata": {"alloc": "shdp", "obs": "ar1", "algo": "memovb", "n_states": 10, "prior_cov": "covdata"},
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--fold-seeds", type=int, nargs="+", default=[11, 12])
    ap.add_argument("--models", nargs="+", default=["shdp10", "shdp20", "hmm5"], choices=sorted(CANDIDATES))
    ap.add_argument("--k-splits", type=int, nargs="+", default=[1],
                    help="Algorithm 1 splits inside each fold fit (1: one fit on the fold's windows; 3: the "
                         "best of 3 inner splits by held-out likelihood, as train_bundle fits class models)")
    ap.add_argument("--score-leads", nargs="+", default=["none"],
                    help="none (the whole window) and/or LEAD seconds (default: none)")
    ap.add_argument("--group", default=None, metavar="REGEX",
                    help="folds by recording: the first group of REGEX in a window's key names its recording "
                         "(e.g. '^(seed_[0-9]+)_' for the loop datasets: one fold per world seed); the "
                         "recordings are dealt to the folds in sorted order, --fold-seeds then unused")
    args = ap.parse_args(argv)
    try:
        group = re.compile(args.group) if args.group else None
    except re.error as exc:
        ap.error(f"--group: not a regular expression: {exc}")
    try:
        leads = [None if v.lower() in ("none", "null") else float(v) for v in args.score_leads]
    except ValueError:
        ap.error(f"--score-leads: 'none' or seconds, got {args.score_leads}")
    post = IntrospectionSettings.load_default().window.post
    runs = [(m, k, lead) for m in args.models for k in args.k_splits for lead in leads]
    rows = {r: [] for r in runs}
    print("| dataset | model | k_splits | score lead | fold seed | held-out plain | held-out calibrated | s |")
    print("|---|---|---|---|---|---|---|---|")
    for ds in args.datasets:
        paths = sorted(glob.glob(os.path.join(ds, "anomaly_*.npz")))
        if not paths:
            print(f"error: {ds}: no anomaly_*.npz", file=sys.stderr)
            return 2
        arrays = {re.search(r"anomaly_(.+)\.npz$", p).group(1): read_npz(p, "dataset file") for p in paths}
        keys = {label: sorted(a) for label, a in arrays.items()}           # sequences in sorted key order
        windows = {label: [np.asarray(arrays[label][k], dtype=float) for k in ks] for label, ks in keys.items()}
        assign, n_folds, fold_seeds = None, 3, args.fold_seeds
        if group is not None:
            rec = {}
            for label, ks in keys.items():
                for k in ks:
                    m = group.search(k)
                    if not m or not m.groups():
                        print(f"error: {ds}: --group {args.group!r} names no recording in key {k!r}", file=sys.stderr)
                        return 2
                    rec[(label, k)] = m.group(1)
            names = sorted(set(rec.values()))
            n_folds = min(3, len(names))
            if n_folds < 2:
                print(f"error: {ds}: --group finds one recording ({names}); folds need >= 2", file=sys.stderr)
                return 2
            assign = {label: [names.index(rec[(label, k)]) % n_folds for k in ks] for label, ks in keys.items()}
            fold_seeds = [0]
        man = os.path.join(ds, "manifest.json")
        rate = float(read_json(man, "dataset manifest").get("rate", 0.0)) if os.path.exists(man) else 0.0
        if rate <= 0 and any(lead is not None for lead in leads):
            print(f"error: {ds}: a score lead needs the dataset's rate (manifest.json)", file=sys.stderr)
            return 2
        for m, ks, lead in runs:
            scored = None if lead is None else int(round((post + lead) * rate)) + 1
            for fs in fold_seeds:
                t0 = time.perf_counter()

                def fit(seqs, label, fold, p=CANDIDATES[m], fs=fs, ks=ks):
                    return fit_algorithm1(seqs, p, k_splits=min(ks, len(seqs)), n_restarts=1, seed=fs * 10 + fold)[0]

                S, y, labels, _ = cross_fit_scores(windows, fit, folds=n_folds, seed=fs, scored_rows=scored,
                                                   assign=assign)
                cal = fit_calibration(S, y, labels)
                raw, acc = cal.info["heldout_accuracy_raw"], cal.info["heldout_accuracy"]
                rows[(m, ks, lead)].append((raw, acc))
                print(f"| {ds} | {m} | {ks} | {lead} | {fs if assign is None else 'by recording'} | "
                      f"{100 * raw:.1f} % | {100 * acc:.1f} % | "
                      f"{time.perf_counter() - t0:.0f} |", flush=True)
    print()
    print("| model | k_splits | score lead | runs | mean held-out plain | mean held-out calibrated |")
    print("|---|---|---|---|---|---|")
    for (m, ks, lead), r in rows.items():
        a = np.array(r)
        print(f"| {m} | {ks} | {lead} | {len(a)} | {100 * a[:, 0].mean():.1f} % | {100 * a[:, 1].mean():.1f} % |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
