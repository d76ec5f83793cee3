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
    from smach_recovery.hmm.synth import random_var_params, sample_switching_var
    rng = np.random.default_rng(args.seed)
    classes = []
    for c in range(args.classes):
        A, S = random_var_params(args.regimes, args.D, rng, radius=0.95, noise=(0.05, 0.3))
        n = int(rng.integers(args.seqs[0], args.seqs[1] + 1))
        seqs = [sample_switching_var(A, S, int(rng.integers(args.length[0], args.length[1] + 1)), rng,
                                     p_stay=0.99)[0] for _ in range(n)]
        classes.append({"train": seqs[2:], "test": seqs[:2]})
    return classes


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
def score_bnpy(arrays, c, train, test):
    from smach_recovery.hmm.forward import log_forward
    from smach_recovery.hmm.obs import PointKernel
    M, Sigma = arrays[f"c{c}_M"], arrays[f"c{c}_Sigma"]
    K = M.shape[0]
    th = arrays[f"c{c}_transTheta"][:, :K]
    P = th / th.sum(axis=1, keepdims=True)
    st = arrays[f"c{c}_startTheta"][:K]
    Xall = np.concatenate(train)
    C = np.cov(Xall.T, bias=True) + 1e-6 * np.eye(Xall.shape[1])
    kern = PointKernel(M, Sigma, C, Xall.mean(axis=0), np.ones(Xall.shape[1]), ar=True)
    # the first step: N(mean, C) in raw units (shift = pooled mean)
    out = []
    for x in test:
        lb = kern.log_b(x)
        # kern standardises by the mean for the AR part too; redo the AR part unshifted
        kern0 = PointKernel(M, Sigma, C, np.zeros(x.shape[1]), np.ones(x.shape[1]), ar=True)
        lb[1:] = kern0.log_b(x)[1:]
        out.append(log_forward(np.log(st / st.sum()), np.log(P), lb)[1][-1])
    return np.array(out)


def filter_speed(D=17, K=10, steps=5000, seed=0):
    from smach_recovery.hmm import IntrospectionHMM
    from smach_recovery.hmm.synth import random_var_params, sample_switching_var
    rng = np.random.default_rng(seed)
    A, S = random_var_params(4, D, rng)
    m = IntrospectionHMM(n_states=K, max_iter=3, moves=(), random_state=0).fit(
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
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--laps", type=int, default=100)
    ap.add_argument("--batches", type=int, default=2)
    ap.add_argument("--out", default="/tmp/hmm_bench.json")
    ap.add_argument("--repeat", type=int, default=3, help="time each fit this often, keep the fastest")
    ap.add_argument("--skip-bnpy", action="store_true")
    ap.add_argument("--bnpy-worker", nargs=2, metavar=("DATA", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.bnpy_worker:
        bnpy_worker(args.bnpy_worker[0], args.bnpy_worker[1], args.laps, args.batches, args.seed,
                    args.repeat)
        return 0

    from smach_recovery.hmm import IntrospectionHMM
    classes = make_data(args)
    summary = {"config": {k: v for k, v in vars(args).items() if k != "bnpy_worker"},
               "loadavg_start": os.getloadavg(),
               "n_train": [len(c["train"]) for c in classes],
               "train_steps": [int(sum(len(s) for s in c["train"])) for c in classes]}
    print(f"data: {args.classes} classes, D={args.D}, train seqs {summary['n_train']}, "
          f"steps {summary['train_steps']}")
    tests = [(c, x) for c, cl in enumerate(classes) for x in cl["test"]]
    n_test_steps = sum(len(x) for _, x in tests)

    def evaluate(score_fn):
        S = np.array([[score_fn(m, x) for m in range(args.classes)] for _, x in tests])
        truth = np.array([c for c, _ in tests])
        acc = float(np.mean(np.argmax(S, axis=1) == truth))
        ll = float(S[np.arange(len(tests)), truth].sum() / n_test_steps)
        return acc, ll

    # ours
    ours = []
    t0 = time.perf_counter()
    models = []
    for c, cl in enumerate(classes):
        times = []
        for _ in range(args.repeat):
            m = IntrospectionHMM(n_states=10, max_iter=args.laps, n_batches=args.batches,
                                 random_state=args.seed + c).fit(cl["train"])
            times.append(m.fit_time_)
        m.fit_time_ = min(times)
        models.append(m)
        ours.append({"class": c, "fit_time": m.fit_time_, "fit_times": times, "K": m.n_states_,
                     "laps": m.n_iter_, "moves_accepted": m.moves_accepted_})
        print(f"ours class {c}: {m.fit_time_:.2f} s, K={m.n_states_}, laps={m.n_iter_}, moves {m.moves_accepted_}")
    t_ours = sum(r["fit_time"] for r in ours)
    acc, ll = evaluate(lambda mi, x: models[mi].score(x))
    summary["ours"] = {"fit_time_total": t_ours, "accuracy": acc, "heldout_loglik_per_step": ll,
                       "per_class": ours}
    print(f"ours: fit {t_ours:.2f} s, held-out loglik/step {ll:.4f}, accuracy {acc:.3f}")

    if not args.skip_bnpy:
        py = os.path.join(BNPY_ROOT, "venv", "bin", "python")
        bpath = os.path.join(BNPY_ROOT, "bnpy-0.1.7")
        if not os.path.exists(py):
            raise SystemExit(f"bnpy venv not found at {py}; run: bash bench/install_bnpy.sh")
        tmp = tempfile.mkdtemp(prefix="hmm_bench_")
        arrays = {"n_classes": np.array(args.classes)}
        for c, cl in enumerate(classes):
            for i, s in enumerate(cl["train"]):
                arrays[f"c{c}_train_{i:03d}"] = s
        np.savez(os.path.join(tmp, "data.npz"), **arrays)
        env = dict(os.environ, PYTHONPATH=bpath + os.pathsep + os.path.join(HERE, "..", "src"),
                   OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "2"))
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
                cache[key] = score_bnpy(barr, mi, classes[mi]["train"], [x])[0]
            return cache[key]
        acc_b, ll_b = evaluate(bscore)
        t_b = sum(r["fit_time"] for r in bres)
        summary["bnpy"] = {"fit_time_total": t_b, "process_time": t_proc, "accuracy": acc_b,
                           "heldout_loglik_per_step": ll_b, "per_class": bres}
        summary["speedup"] = t_b / t_ours
        print(f"bnpy: fit {t_b:.2f} s, held-out loglik/step {ll_b:.4f}, accuracy {acc_b:.3f}, "
              f"K {[r['K'] for r in bres]}")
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
