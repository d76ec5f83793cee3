"""``python -m smach_recovery hmm …``: fit and score introspection HMMs (numpy/scipy only).

* ``hmm fit --data TRAIN.npz --out MODEL_DIR [--alloc shdp|hmm] [--obs ar1|gauss]
  [--algo memovb|vb] [--K 10] [--restarts N] [--folds 1] [--seed S] [--no-robust] [--outlier-rate EPS] [--increments]`` — fit on all
  sequences, best restart by ELBO (``--folds k``: the paper's Algorithm 1, k-fold × restarts, the
  fold model with the best held-out log-likelihood -- trained on (k-1)/k of the data); writes the model
  (``model.npz`` + ``model.json``) and ``fit.json`` (wall time, final ELBO,
  iterations, active states, per-fold report).
* ``hmm score --model MODEL_DIR --data TEST.npz [--per-step] [--context ROWS]`` — one JSON
  object per line and sequence: ``key``, ``T``, ``loglik`` (and ``L``, the list of
  ``L_t = log p(x_1:t)``, with ``--per-step``; ``loglik_given_context``, the rows after the
  first ``ROWS`` given them, with ``--context``).

An .npz holds one 2-D float array (T_i × D) per key; sequences are taken in
sorted key order.  Bad input (wrong shapes, NaN, mismatched D, corrupt model)
prints ``error: …`` and exits with code 2.
"""

import json
import os
import sys

__all__ = ["add_parser", "run", "load_sequences"]


def add_parser(sub):
    p = sub.add_parser("hmm", help="fit and score sticky HDP-HMM / HMM models")
    s = p.add_subparsers(dest="hmm_command", metavar="SUBCOMMAND", required=True)
    f = s.add_parser("fit", help="fit a model to the sequences of an .npz (Algorithm 1)")
    f.add_argument("--data", required=True, help=".npz with one (T_i, D) float array per key")
    f.add_argument("--out", required=True, help="model directory (created if missing)")
    f.add_argument("--alloc", choices=("shdp", "hmm"), default="shdp")
    f.add_argument("--obs", choices=("ar1", "gauss"), default="ar1")
    f.add_argument("--algo", choices=("memovb", "vb"), default="memovb")
    f.add_argument("--K", type=int, default=10, help="initial/truncation number of states (default 10)")
    f.add_argument("--restarts", type=int, default=1, help="restarts per fold (default 1)")
    f.add_argument("--folds", type=int, default=1,
                   help="1 (default): fit on all sequences; k > 1: the paper's Algorithm 1 with a k-fold split "
                        "(the returned model saw (k-1)/k of the data: measured 0.10-0.19 nats/step lower held-out "
                        "log-likelihood at k = 3, docs/hmm.md)")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--max-iter", type=int, default=100, help="laps / iterations per fit (default 100)")
    f.add_argument("--no-robust", action="store_true",
                   help="turn off dead-sensor handling (stuck values as data, no outlier density); "
                        "see docs/hmm.md")
    f.add_argument("--outlier-rate", type=float, default=None, metavar="EPS",
                   help="robust scoring's outlier contamination per step (default: the model's, 0 = none; e.g. 1e-4 caps one "
                        "bad reading's cost near log(1/EPS); docs/hmm.md, \"Dead sensors\")")
    f.add_argument("--prior-cov", choices=("covdata", "firstdiff"), default=None,
                   help="the prior's scatter: of the levels (covdata) or of one step's change (firstdiff); "
                        "default: the observation model's (ar1 firstdiff, gauss covdata)")
    f.add_argument("--increments", action="store_true",
                   help="model the one-step increments x_t - x_{t-1} instead of the levels (with ar1: a VAR(1) "
                        "of the increments; docs/realdata.md, \"Where the false alarms come from\")")
    f.add_argument("--verbose", action="store_true")
    c = s.add_parser("score", help="log-likelihood of each sequence of an .npz")
    c.add_argument("--model", required=True, help="model directory written by `hmm fit`")
    c.add_argument("--data", required=True)
    c.add_argument("--per-step", action="store_true", help="also output L_t for t = 1..T")
    c.add_argument("--context", type=int, default=None, metavar="ROWS",
                   help="also output loglik_given_context = log p(x_ROWS: | x_:ROWS), the rows after the "
                        "first ROWS given them (a classification window scored from its onset: docs/realdata.md)")
    return p


def load_sequences(path):
    """(keys, arrays) of an .npz in sorted key order, validated (DataError otherwise)."""
    import numpy as np

    from ..errors import DataError, ModelFileError
    from ..io import read_npz

    try:
        data = read_npz(path, what="data file")
    except ModelFileError as exc:
        raise DataError(str(exc)) from None
    if not data:
        raise DataError(f"data file {path} holds no arrays")
    keys = sorted(data)
    seqs, D = [], None
    for k in keys:
        a = data[k]
        if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
            raise DataError(f"data file {path}: {k!r} must be a non-empty 2-D array (T, D), got shape {a.shape}")
        if a.dtype.kind not in "fiu":
            raise DataError(f"data file {path}: {k!r} must be numeric, got dtype {a.dtype}")
        a = a.astype(float)
        if not np.all(np.isfinite(a)):
            r, col = np.argwhere(~np.isfinite(a))[0]
            raise DataError(f"data file {path}: {k!r} has a non-finite value at row {r}, column {col}")
        if D is None:
            D = a.shape[1]
        elif a.shape[1] != D:
            raise DataError(f"data file {path}: {k!r} has {a.shape[1]} features, {keys[0]!r} has {D}")
        seqs.append(a)
    return keys, seqs


def run(args):
    from ..errors import SmachRecoveryError
    try:
        if args.hmm_command == "fit":
            return _fit(args)
        return _score(args)
    except SmachRecoveryError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _fit(args):
    import time

    from ..errors import ConfigError, ModelFileError
    from ..hmm.params import MAX_STATES, check_n_states_for_data
    from ..hmm.train import fit_algorithm1
    from ..io import atomic_directory, write_json

    if args.K < 1 or args.restarts < 1 or args.folds < 1:
        raise ConfigError(f"--K, --restarts and --folds must be >= 1 (got {args.K}, {args.restarts}, {args.folds})")
    if args.K > MAX_STATES:
        raise ConfigError(f"--K {args.K} is too large: at most {MAX_STATES} states (the forward pass stores "
                          f"a T x K and a K x K array)")
    if os.path.lexists(args.out) and not os.path.isdir(args.out):
        raise ModelFileError(f"--out {args.out} exists and is not a directory (expected a model directory "
                             f"or a new path)")
    keys, seqs = load_sequences(args.data)
    check_n_states_for_data(args.K, sum(s.shape[0] for s in seqs), source=f"--K for {args.data}")
    t0 = time.perf_counter()
    params = {"alloc": args.alloc, "obs": args.obs, "algo": args.algo, "n_states": args.K,
              "max_iter": args.max_iter, "robust": not args.no_robust, "prior_cov": args.prior_cov}
    if args.outlier_rate is not None:
        params["outlier_rate"] = args.outlier_rate
    if args.increments:
        params["increments"] = True
    log = (lambda m: print(m, file=sys.stderr)) if args.verbose else None
    model, report = fit_algorithm1(seqs, params, k_splits=args.folds, n_restarts=args.restarts,
                                   seed=args.seed, log=log)
    wall = time.perf_counter() - t0
    summary = {
        "schema_version": 1,
        "data": os.path.abspath(args.data),
        "n_sequences": len(seqs),
        "n_features": int(seqs[0].shape[1]),
        "alloc": args.alloc, "obs": args.obs, "algo": args.algo, "K": args.K,
        "restarts": args.restarts, "folds": report["k_splits"], "seed": args.seed,
        "robust": not args.no_robust, "prior_cov": model.observation_.prior_cov,
        "outlier_rate": float(model.outlier_rate),
        "increments": bool(model.increments),
        "wall_time": wall,
        "final_elbo": float(model.elbo_),
        "iterations": int(model.n_iter_),
        "n_states": int(model.n_states_),
        "chosen_fit_time": float(model.fit_time_),
        "heldout_loglik_per_step": report["best_heldout_loglik_per_step"],
        "moves_accepted": getattr(model, "moves_accepted_", {}),
        "folds_report": report["folds"],
    }
    with atomic_directory(args.out, marker="model.json") as tmp:   # model and fit.json: one unit
        model.save(tmp, atomic=False)
        write_json(os.path.join(tmp, "fit.json"), summary)
    print(f"fitted {args.alloc}/{args.obs}/{args.algo} on {len(seqs)} sequences in {wall:.2f} s: "
          f"{model.n_states_} active states, ELBO {model.elbo_:.3f}; model in {args.out}")
    return 0


def _score(args):
    from ..hmm.forward import loglik_after
    from ..hmm.model import IntrospectionHMM

    model = IntrospectionHMM.load(args.model)
    keys, seqs = load_sequences(args.data)
    if seqs[0].shape[1] != model.n_features_in_:
        from ..errors import DataError
        raise DataError(f"data file {args.data}: {seqs[0].shape[1]} features per step, "
                        f"model {args.model} expects {model.n_features_in_}")
    if args.context is not None:
        from ..errors import DataError
        short = [k for k, s in zip(keys, seqs) if not 0 <= args.context < len(s)]
        if short:
            raise DataError(f"--context {args.context} must be >= 0 and leave a row to score; "
                            f"{short[0]!r} has {len(seqs[keys.index(short[0])])} rows")
    curves = model.loglik_curve(seqs)
    out = sys.stdout
    for k, s, L in zip(keys, seqs, curves):
        rec = {"key": k, "T": int(s.shape[0]), "loglik": float(L[-1])}
        if args.context is not None:
            rec["loglik_given_context"] = loglik_after(L, args.context)
        if args.per_step:
            rec["L"] = [float(v) for v in L]
        out.write(json.dumps(rec) + "\n")
    return 0
