"""Benchmark: smach_recovery.hmm vs bnpy 0.1.7 (HDPHMM + AutoRegGauss, memoVB + merges).

Usage (bnpy installed by ``bash bench/install_bnpy.sh`` into ~/.cache, never a runtime dependency)::

    PYTHONPATH=src /usr/bin/python3 bench/hmm_vs_bnpy.py [--classes 3] [--seqs 7 10]
        [--length 200 1000] [--D 17] [--seed 0] [--out /tmp/hmm_bench.json] [--skip-bnpy]

Identical generated data for both: several classes of switching VAR(1)
processes; per class, two sequences are held out.  Reported per library: fit
wall time (all class models), held-out log-likelihood per time step under the
true class model, number of states, classification accuracy by maximum
log-likelihood.  Both libraries' fitted models are scored by the same code
(point parameters, forward algorithm; bnpy conditions on x_1, so its first
step is scored by the same pooled Gaussian of the class's training data).
Also reported: the online filter's per-step time (K = 10, D = 17).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
BNPY_ROOT = os.environ.get("BNPY_BENCH_DIR", os.path.expanduser("~/.cache/smach_recovery_bench"))


# ----------------------------------------------------------------------------- data
def make_data(args):
    """Classes of switching VAR(1) processes that share structure: class c's regime k is
    ``(1 - mix) * A_base[k] + mix * A_c[k]`` (stable: a convex mix of symmetric matrices
    with spectra in [-0.95, 0.95]), so that classification is not trivial."""
    from smach_recovery.hmm.synth import random_var_params, sample_switching_var
    rng = np.random.default_rng(args.seed)
    A0, S0 = random_var_params(args.regimes, args.D, rng, radius=0.95, noise=(0.05, 0.3))
    classes = []
    for c in range(args.classes):
        Ac, Sc = random_var_params(args.regimes, args.D, rng, radius=0.95, noise=(0.05, 0.3))
        A = (1.0 - args.mix) * A0 + args.mix * Ac
        S = (1.0 - args.mix) * S0 + args.mix * Sc
        n = int(rng.integers(args.seqs[0], args.seqs[1] + 1))
        seqs = [sample_switching_var(A, S, int(rng.integers(args.length[0], args.length[1] + 1)), rng,
                                     p_stay=0.99)[0] for _ in range(n)]
        classes.append({"train": seqs[2:], "test": seqs[:2]})
    return classes


def windows(x, w):
    """Non-overlapping windows of w steps (the classification units, like anomaly windows)."""
    return [x[i:i + w] for i in range(0, len(x) - w + 1, w)]


# --------------------------------------------------------------------------- bnpy worker
def _bnpy_shims():
    import inspect
    if not hasattr(np, "float"):
        np.float = float
    if not hasattr(np, "int"):
        np.int = int
    if not hasattr(np, "unicode_"):
        np.unicode_ = np.str_
    if not hasattr(inspect, "getargspec"):
        def getargspec(f):
            s = inspect.getfullargspec(f)
            return s.args, s.varargs, s.varkw, s.defaults
        inspect.getargspec = getargspec


def bnpy_worker(data_path, out_path, n_lap, n_batch, seed, repeat=1):
    _bnpy_shims()
    import bnpy
    z = np.load(data_path, allow_pickle=False)
    n_classes = int(z["n_classes"])
    res, arrays = [], {}
    for c in range(n_classes):
        keys = sorted(k for k in z.files if k.startswith(f"c{c}_train_"))
        seqs = [z[k] for k in keys]
        X = np.concatenate([s[1:] for s in seqs])
        Xprev = np.concatenate([s[:-1] for s in seqs])
        doc_range = np.concatenate([[0], np.cumsum([s.shape[0] - 1 for s in seqs])])
        Data = bnpy.data.GroupXData(X=X, Xprev=Xprev, doc_range=doc_range)
        D = X.shape[1]
        times = []
        for _ in range(repeat):
          t0 = time.perf_counter()
          hmodel, info = bnpy.run(
            Data, "HDPHMM", "AutoRegGauss", "memoVB",
            nLap=n_lap, nBatch=n_batch, K=10, initname="randcontigblocks",
            transAlpha=0.1, gamma=10.0, hmmKappa=50.0, startAlpha=1.0,
            nu=D + 2, ECovMat="covdata", sF=1.0, MMat="zero", VMat="eye", sV=1.0,
            moves="merge", m_startLap=2, doWriteStdOut=False, doSaveToDisk=False,
            output_path=tempfile.mkdtemp(prefix="bnpy_"), taskID=1, jobname="bench",
            dataorderseed=seed, seed=seed + c, printEvery=0, saveEvery=0, traceEvery=1,
            convergeThrELBO=1e-5)
          times.append(time.perf_counter() - t0)
        t = min(times)
        post = hmodel.obsModel.Post
        am = hmodel.allocModel
        K = int(post.K)
        arrays[f"c{c}_M"] = np.asarray(post.M)
        arrays[f"c{c}_Sigma"] = np.asarray(post.B) / (np.asarray(post.nu) - D - 1.0)[:, None, None]
        arrays[f"c{c}_transTheta"] = np.asarray(am.transTheta)
        arrays[f"c{c}_startTheta"] = np.asarray(am.startTheta)
        res.append({"class": c, "fit_time": t, "fit_times": times, "K": K,
                    "laps": float(np.asarray(info.get("lap_history", [np.nan]))[-1]),
                    "elbo_per_step": -float(np.asarray(info.get("loss_history", [np.nan]))[-1]),
                    "status": str(info.get("status", ""))})
        print(f"bnpy class {c}: {t:.1f} s, K={K}", file=sys.stderr)
    np.savez(out_path, **arrays)
    with open(out_path + ".json", "w") as f:
        json.dump(res, f)


# ------------------------------------------------------------------------------- main
def score_bnpy(arrays, c, train, test, shift_scale):
    """Log-likelihoods of raw test sequences under bnpy's fitted class-c model (point
    parameters, our forward code).  bnpy saw ``(x - shift) / scale``; the kernel applies the
    same transform and its log-Jacobian.  bnpy conditions on x_1, so the first step is scored
    by the pooled Gaussian N(0, C) of the transformed training data, as in our model."""
    shift, scale = shift_scale
    from smach_recovery.hmm.forward import log_forward
    from smach_recovery.hmm.obs import PointKernel
    M, Sigma = arrays[f"c{c}_M"], arrays[f"c{c}_Sigma"]
    K = M.shape[0]
    th = arrays[f"c{c}_transTheta"][:, :K]
    P = th / th.sum(axis=1, keepdims=True)
    st = arrays[f"c{c}_startTheta"][:K]
    Xs = (np.concatenate(train) - shift) / scale
    C = np.cov(Xs.T, bias=True) + 1e-6 * np.eye(Xs.shape[1])
    kern = PointKernel(M, Sigma, C, shift, scale, ar=True)
    return np.array([log_forward(np.log(st / st.sum()), np.log(P), kern.log_b(x))[1][-1] for x in test])


def robot_sim(seed, n_train=12, n_test=10, T=80, n_classes=4):
    """Robot-like windows: 12 features with units 0.05..1000 and offsets up to 3000 (wrench,
    velocities, positions, taxels), smooth class-specific oscillations + drift + noise, and in
    30 % of the windows one sensor dies to exactly 0.  Returns (train per class, [(class, x)])."""
    D = 12
    scales = np.array([10, 10, 10, 1, 1, 1, 0.05, 0.05, 0.05, 1000, 1000, 0.2])
    offsets = np.array([0, 5, -20, 0, 0, 0, 0.6, 0.1, 1.0, 3000, 2500, 0])
    rng = np.random.default_rng(seed)

    def make_class():
        f = rng.uniform(0.2, 1.5, size=(3, D))
        ph = rng.uniform(0, 2 * np.pi, size=(3, D))
        amp = rng.uniform(0.3, 1, size=(3, D))

        def sample():
            t = np.arange(T) / 20.0 + rng.uniform(0, 3)
            x = sum(amp[i] * np.sin(2 * np.pi * f[i] * t[:, None] + ph[i]) for i in range(3))
            x = x + 0.01 * np.cumsum(rng.normal(size=(T, D)), axis=0) + 0.05 * rng.normal(size=(T, D))
            x = x * scales + offsets
            if rng.random() < 0.3:
                x[rng.integers(T):, rng.integers(D)] = 0.0
            return x
        return sample
    cls = [make_class() for _ in range(n_classes)]
    return ([[g() for _ in range(n_train)] for g in cls],
            [(c, g()) for c, g in enumerate(cls) for _ in range(n_test)])


def robot_sim_check(seeds=(0, 1, 2), folds=3):
    """Classification accuracy on :func:`robot_sim` for several model choices (Algorithm 1)."""
    from smach_recovery.hmm import AR1Obs, fit_algorithm1
    configs = {
        "shdp/ar1 (default, centred)": {},
        "shdp/ar1 center=False": {"obs": AR1Obs(center=False)},
        "shdp/gauss": {"obs": "gauss"},
        "finite hmm/gauss K=3": {"alloc": "hmm", "obs": "gauss", "n_states": 3},
    }
    out = {}
    for name, params in configs.items():
        accs = []
        for sd in seeds:
            train, test = robot_sim(sd)
            models = [fit_algorithm1(tr, params, k_splits=folds, n_restarts=1, seed=0)[0] for tr in train]
            S = np.array([[m.score(x) for m in models] for _, x in test])
            assert np.all(np.isfinite(S))
            accs.append(float(np.mean(np.argmax(S, axis=1) == np.array([c for c, _ in test]))))
        out[name] = {"per_seed": accs, "mean": float(np.mean(accs))}
        print(f"robot-like sim, {name}: accuracy {np.mean(accs):.3f} {accs}")
    return out


def filter_speed(D=17, K=10, steps=5000, seed=0):
    from smach_recovery.hmm import IntrospectionHMM
    from smach_recovery.hmm.synth import random_var_params, sample_switching_var
    rng = np.random.default_rng(seed)
    A, S = random_var_params(4, D, rng)
    m = IntrospectionHMM(alloc="hmm", n_states=K, algo="vb", max_iter=3, random_state=0).fit(
        [sample_switching_var(A, S, 300, rng)[0] for _ in range(4)])
    f = m.online_filter()
    X = sample_switching_var(A, S, steps, rng)[0]
    ts = np.empty(steps)
    for i, x in enumerate(X):
        t0 = time.perf_counter()
        f.step(x)
        ts[i] = time.perf_counter() - t0
    L = m.loglik_curve(X)[0]
    f.reset()
    diff = np.max(np.abs(np.array([f.step(x) for x in X]) - L))
    return {"K": int(m.transmat_.shape[0]), "D": D, "median_us": float(np.median(ts) * 1e6),
            "p90_us": float(np.percentile(ts, 90) * 1e6), "max_abs_diff_vs_batch": float(diff)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--classes", type=int, default=3)
    ap.add_argument("--regimes", type=int, default=3)
    ap.add_argument("--seqs", type=int, nargs=2, default=(7, 10))
    ap.add_argument("--length", type=int, nargs=2, default=(200, 1000))
    ap.add_argument("--D", type=int, default=17)
    ap.add_argument("--mix", type=float, default=0.1, help="how different the classes are (0..1)")
    ap.add_argument("--window", type=int, default=80, help="classification window (steps)")
    ap.add_argument("--bnpy-input", choices=("scaled", "raw"), default="scaled",
                    help="scaled: bnpy gets each class's training data preprocessed as our model "
                         "does internally ((x - mean) / max|x - mean|, the paper's [-1, 1] scaling "
                         "after centring), so both fit the same model; raw: as generated")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--laps", type=int, default=100)
    ap.add_argument("--batches", type=int, default=2)
    ap.add_argument("--out", default="/tmp/hmm_bench.json")
    ap.add_argument("--repeat", type=int, default=3, help="time each fit this often, keep the fastest")
    ap.add_argument("--bnpy-threads", type=int, default=1,
                    help="BLAS threads for bnpy (ours uses 1 inside fit; 1 is also bnpy's fastest here)")
    ap.add_argument("--no-center", action="store_true",
                    help="ours with AR1Obs(center=False): the paper's no-intercept VAR(1) in max-abs units")
    ap.add_argument("--skip-bnpy", action="store_true")
    ap.add_argument("--alg1-folds", type=int, default=0,
                    help="also fit ours by Algorithm 1 with this many folds (k > 1) and report its held-out loglik")
    ap.add_argument("--bnpy-worker", nargs=2, metavar=("DATA", "OUT"), help=argparse.SUPPRESS)
    ap.add_argument("--robot-sim", action="store_true",
                    help="only the robot-like classification check (no bnpy)")
    args = ap.parse_args(argv)
    if args.robot_sim:
        res = robot_sim_check()
        with open(args.out, "w") as f:
            json.dump({"robot_sim": res}, f, indent=2)
        return 0
    if args.bnpy_worker:
        bnpy_worker(args.bnpy_worker[0], args.bnpy_worker[1], args.laps, args.batches, args.seed,
                    args.repeat)
        return 0

    from smach_recovery.hmm import AR1Obs, IntrospectionHMM
    classes = make_data(args)
    summary = {"config": {k: v for k, v in vars(args).items() if k != "bnpy_worker"},
               "loadavg_start": os.getloadavg(),
               "n_train": [len(c["train"]) for c in classes],
               "train_steps": [int(sum(len(s) for s in c["train"])) for c in classes]}
    print(f"data: {args.classes} classes, D={args.D}, train seqs {summary['n_train']}, "
          f"steps {summary['train_steps']}")
    tests = [(c, x) for c, cl in enumerate(classes) for x in cl["test"]]
    wins = [(c, w) for c, x in tests for w in windows(x, args.window)]
    n_test_steps = sum(len(x) for _, x in tests)
    summary["n_test_sequences"] = len(tests)
    summary["n_test_windows"] = len(wins)

    def evaluate(score_fn):
        truth = np.array([c for c, _ in tests])
        S = np.array([[score_fn(m, x) for m in range(args.classes)] for _, x in tests])
        ll = float(S[np.arange(len(tests)), truth].sum() / n_test_steps)
        acc_seq = float(np.mean(np.argmax(S, axis=1) == truth))
        W = np.array([[score_fn(m, x) for m in range(args.classes)] for _, x in wins])
        acc_win = float(np.mean(np.argmax(W, axis=1) == np.array([c for c, _ in wins])))
        return acc_win, acc_seq, ll

    # ours
    ours = []
    t0 = time.perf_counter()
    models = []
    for c, cl in enumerate(classes):
        times = []
        for _ in range(args.repeat):
            m = IntrospectionHMM(obs=AR1Obs(center=not args.no_center), n_states=10,
                                 max_iter=args.laps, n_batches=args.batches,
                                 random_state=args.seed + c).fit(cl["train"])
            times.append(m.fit_time_)
        m.fit_time_ = min(times)
        models.append(m)
        ours.append({"class": c, "fit_time": m.fit_time_, "fit_times": times, "K": m.n_states_,
                     "laps": m.n_iter_, "moves_accepted": m.moves_accepted_})
        print(f"ours class {c}: {m.fit_time_:.2f} s, K={m.n_states_}, laps={m.n_iter_}, moves {m.moves_accepted_}")
    t_ours = sum(r["fit_time"] for r in ours)
    acc, acc_seq, ll = evaluate(lambda mi, x: models[mi].score(x))
    summary["ours"] = {"fit_time_total": t_ours, "accuracy_windows": acc, "accuracy_sequences": acc_seq,
                       "heldout_loglik_per_step": ll, "per_class": ours}
    print(f"ours: fit {t_ours:.2f} s, held-out loglik/step {ll:.4f}, accuracy {acc:.3f} "
          f"({len(wins)} windows of {args.window}), {acc_seq:.3f} (whole sequences)")

    if args.alg1_folds > 1:
        # the paper's Algorithm 1 (the CLI's former default): the fold winner saw (k-1)/k of the data
        from smach_recovery.hmm import fit_algorithm1
        alg1 = [fit_algorithm1(cl["train"], {"obs": AR1Obs(center=not args.no_center), "n_states": 10,
                                             "max_iter": args.laps, "n_batches": args.batches},
                               k_splits=args.alg1_folds, seed=args.seed + c)[0] for c, cl in enumerate(classes)]
        acc1, acc1_seq, ll1 = evaluate(lambda mi, x: alg1[mi].score(x))
        summary["ours_algorithm1"] = {"folds": args.alg1_folds, "accuracy_windows": acc1,
                                      "accuracy_sequences": acc1_seq, "heldout_loglik_per_step": ll1}
        print(f"ours, Algorithm 1 with {args.alg1_folds} folds: held-out loglik/step {ll1:.4f} "
              f"({ll1 - ll:+.4f} against the all-data fit), accuracy {acc1:.3f}")

    if not args.skip_bnpy:
        py = os.path.join(BNPY_ROOT, "venv", "bin", "python")
        bpath = os.path.join(BNPY_ROOT, "bnpy-0.1.7")
        if not os.path.exists(py):
            raise SystemExit(f"bnpy venv not found at {py}; run: bash bench/install_bnpy.sh")
        tmp = tempfile.mkdtemp(prefix="hmm_bench_")
        arrays = {"n_classes": np.array(args.classes)}
        scales = []
        for c, cl in enumerate(classes):
            Xc = np.concatenate(cl["train"])
            if args.bnpy_input == "scaled":
                mu = np.zeros(args.D) if args.no_center else Xc.mean(axis=0)
                sc = np.max(np.abs(Xc - mu), axis=0)
            else:
                mu, sc = np.zeros(args.D), np.ones(args.D)
            scales.append((mu, sc))
            for i, x in enumerate(cl["train"]):
                arrays[f"c{c}_train_{i:03d}"] = (x - mu) / sc
        np.savez(os.path.join(tmp, "data.npz"), **arrays)
        env = dict(os.environ, PYTHONPATH=bpath + os.pathsep + os.path.join(HERE, "..", "src"),
                   OMP_NUM_THREADS=str(args.bnpy_threads), OPENBLAS_NUM_THREADS=str(args.bnpy_threads))
        t0 = time.perf_counter()
        subprocess.run([py, os.path.abspath(__file__), "--laps", str(args.laps), "--repeat",
                        str(args.repeat), "--batches",
                        str(args.batches), "--seed", str(args.seed), "--bnpy-worker",
                        os.path.join(tmp, "data.npz"), os.path.join(tmp, "bnpy.npz")],
                       env=env, check=True)
        t_proc = time.perf_counter() - t0
        with np.load(os.path.join(tmp, "bnpy.npz"), allow_pickle=False) as z:
            barr = {k: z[k] for k in z.files}
        with open(os.path.join(tmp, "bnpy.npz.json")) as f:
            bres = json.load(f)
        cache = {}

        def bscore(mi, x):
            key = (mi, id(x))
            if key not in cache:
                cache[key] = score_bnpy(barr, mi, classes[mi]["train"], [x], scales[mi])[0]
            return cache[key]
        acc_b, acc_seq_b, ll_b = evaluate(bscore)
        t_b = sum(r["fit_time"] for r in bres)
        summary["bnpy"] = {"fit_time_total": t_b, "process_time": t_proc, "accuracy_windows": acc_b,
                           "accuracy_sequences": acc_seq_b, "heldout_loglik_per_step": ll_b,
                           "input": args.bnpy_input, "per_class": bres}
        summary["speedup"] = t_b / t_ours
        print(f"bnpy ({args.bnpy_input} input): fit {t_b:.2f} s, held-out loglik/step {ll_b:.4f}, "
              f"accuracy {acc_b:.3f} (windows), {acc_seq_b:.3f} (sequences), K {[r['K'] for r in bres]}")
        print(f"speed-up (bnpy fit time / ours): {t_b / t_ours:.1f}x")

    summary["filter"] = filter_speed(D=args.D)
    summary["loadavg_end"] = os.getloadavg()
    print(f"online filter K={summary['filter']['K']} D={args.D}: median "
          f"{summary['filter']['median_us']:.1f} us/step (p90 {summary['filter']['p90_us']:.1f}), "
          f"max |L_online - L_batch| = {summary['filter']['max_abs_diff_vs_batch']:.2e}")
    with open(args.out, "w") as f:
        json.dump(summary, f, indent=2)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, os.path.join(HERE, "..", "src"))
    sys.exit(main())
