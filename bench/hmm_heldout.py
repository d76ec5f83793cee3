"""Held-out, robot-like classification benchmark for ``python3 -m smach_recovery hmm``.

Usage::

    PYTHONPATH=src /usr/bin/python3 bench/hmm_heldout.py [--seeds 3] [--families all]
        [--configs default,default-norobust,shdp-gauss,hmm-gauss-3,hmm-gauss-4,hmm-gauss-5]
        [--hmmlearn-path DIR] [--out /tmp/hmm_heldout.json]

Every model is fitted and scored **through the CLI** (``hmm fit`` / ``hmm score``, in
process, via ``smach_recovery.cli.main``, with a model directory on disk), so the
defaults measured are the CLI's defaults; each config only adds CLI flags.

Data: several generator families (not one recipe), each with fresh random parameters per
seed.  Common to all: 5 classes with overlapping dynamics (class = shared base + a
class-specific perturbation), D in 8..14 features in raw units spanning 1e-2..1e3 with
offsets, 20 Hz, +-2 s windows (76..84 steps), 10..20 training and 8 test windows per
class; in 30 % of the windows (train and test) one or two sensors die at a random time
(possibly before the window starts): exactly 0 in 3/4 of the deaths, frozen at the last
value otherwise; in 30 % of the classes one feature is constant in all of that class's
windows (a sensor that skill never moves or an unplugged one).

Families:

* ``svar``    switching VAR(1) regimes in latent units (bench/hmm_vs_bnpy.py style).
* ``osc``     sums of sinusoids + random-walk drift + white noise (periodic motions).
* ``phases``  skill executions: min-jerk moves between class waypoints, contact forces
              that switch on in contact phases with spikes; windows cut at random times.
* ``latent``  a 3-d damped-oscillator latent state seen through a random mixing matrix
              and tanh, Student-t(3) noise, two features quantised (encoders: exact
              repeats while alive).

Classification: maximum log-likelihood over the 5 class models.  Reported: accuracy per
family (mean over seeds, and the worst seed), NaN/inf count and fit failures.
"""

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time

import numpy as np

FAMILIES = ("svar", "osc", "phases", "latent")
N_CLASSES = 5
CONFIGS = {
    "default": [],                                   # sHDP-VAR(1), memoVB, K=10, all data (--folds 1)
    "alg1-3fold": ["--folds", "3"],                  # the paper's Algorithm 1
    "default-norobust": ["--no-robust"],
    "default-covdata": ["--prior-cov", "covdata"],
    "shdp-gauss": ["--obs", "gauss"],
    "hmm-gauss-3": ["--alloc", "hmm", "--obs", "gauss", "--K", "3"],
    "hmm-gauss-4": ["--alloc", "hmm", "--obs", "gauss", "--K", "4"],
    "hmm-gauss-5": ["--alloc", "hmm", "--obs", "gauss", "--K", "5"],
    "hmm-gauss-4-norobust": ["--alloc", "hmm", "--obs", "gauss", "--K", "4", "--no-robust"],
}


# ------------------------------------------------------------------------ generators
def _latent_svar(rng, D):
    from smach_recovery.hmm.synth import random_var_params
    A0, S0 = random_var_params(3, D, rng, radius=0.97, noise=(0.03, 0.2))

    def make_class():
        Ac, Sc = random_var_params(3, D, rng, radius=0.97, noise=(0.03, 0.2))
        mix = rng.uniform(0.05, 0.15)
        A = (1 - mix) * A0 + mix * Ac
        S = (1 - mix) * S0 + mix * Sc
        L = np.linalg.cholesky(S)
        mean = 0.15 * rng.normal(size=D)

        def sample(T):
            x = np.zeros((T + 40, D))
            z = rng.integers(3)
            for t in range(1, T + 40):
                if rng.random() < 0.03:
                    z = rng.integers(3)
                x[t] = A[z] @ x[t - 1] + L[z] @ rng.normal(size=D)
            return x[40:] + mean
        return sample
    return make_class


def _latent_osc(rng, D):
    f0 = rng.uniform(0.2, 1.5, size=(3, D))
    ph0 = rng.uniform(0, 2 * np.pi, size=(3, D))
    amp0 = rng.uniform(0.3, 1.0, size=(3, D))

    def make_class():
        mix = rng.uniform(0.05, 0.2)
        f = (1 - mix) * f0 + mix * rng.uniform(0.2, 1.5, size=(3, D))
        ph = ph0 + mix * rng.uniform(-np.pi, np.pi, size=(3, D))
        amp = (1 - mix) * amp0 + mix * rng.uniform(0.3, 1.0, size=(3, D))
        noise = rng.uniform(0.02, 0.1, size=D)

        def sample(T):
            t = np.arange(T) / 20.0 + rng.uniform(0, 5)
            x = sum(amp[i] * np.sin(2 * np.pi * f[i] * t[:, None] + ph[i]) for i in range(3))
            return x + 0.02 * np.cumsum(rng.normal(size=(T, D)), axis=0) + noise * rng.normal(size=(T, D))
        return sample
    return make_class


def _minjerk(p0, p1, n):
    s = np.linspace(0, 1, n)[:, None]
    return p0 + (p1 - p0) * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)


def _latent_phases(rng, D):
    n_pos = D // 2
    W0 = rng.normal(size=(5, n_pos))
    contact0 = rng.random(5) < 0.5

    def make_class():
        mix = rng.uniform(0.1, 0.25)
        W = (1 - mix) * W0 + mix * rng.normal(size=(5, n_pos))
        contact = contact0.copy()
        contact[rng.integers(5)] ^= True
        fgain = rng.uniform(0.5, 2.0, size=D - n_pos)
        dur = rng.integers(25, 60, size=5)

        def sample(T):
            segs, cons = [], []
            for i in range(5):
                n = int(dur[i] * rng.uniform(0.8, 1.2))
                segs.append(_minjerk(W[i], W[(i + 1) % 5], n))
                cons.append(np.full(n, contact[i]))
            pos = np.concatenate(segs)
            con = np.concatenate(cons).astype(float)
            full = pos.shape[0]
            start = int(rng.integers(0, max(full - T, 1)))
            idx = (start + np.arange(T)) % full
            pos = pos[idx] + 0.01 * rng.normal(size=(T, n_pos))
            vel = np.gradient(pos, axis=0) * 20.0
            c = con[idx][:, None]
            force = c * (fgain + 0.3 * np.abs(vel[:, :D - n_pos] if n_pos >= D - n_pos
                                              else np.resize(vel, (T, D - n_pos))))
            spikes = (rng.random((T, D - n_pos)) < 0.03) * rng.normal(0, 2, size=(T, D - n_pos))
            force = force + c * spikes + 0.05 * rng.normal(size=(T, D - n_pos))
            return np.concatenate([pos, force], axis=1)
        return sample
    return make_class


def _latent_latent(rng, D):
    M0 = rng.normal(size=(D, 3))

    def osc(w, r):
        c, s = np.cos(w), np.sin(w)
        return r * np.array([[c, -s], [s, c]])

    def make_class():
        mix = rng.uniform(0.05, 0.2)
        M = (1 - mix) * M0 + mix * rng.normal(size=(D, 3))
        A = np.zeros((3, 3))
        A[:2, :2] = osc(rng.uniform(0.1, 0.5), rng.uniform(0.9, 0.99))
        A[2, 2] = rng.uniform(0.8, 0.99)
        noise = rng.uniform(0.02, 0.1, size=D)

        def sample(T):
            h = np.zeros((T + 30, 3))
            h[0] = rng.normal(size=3)
            for t in range(1, T + 30):
                h[t] = A @ h[t - 1] + 0.2 * rng.normal(size=3)
            x = np.tanh(h[30:] @ M.T / 2.0) * 2.0
            return x + noise * rng.standard_t(3, size=(T, D))
        return sample
    return make_class


LATENT = {"svar": _latent_svar, "osc": _latent_osc, "phases": _latent_phases, "latent": _latent_latent}


def make_dataset(family, seed, p_dead=0.3, p_const=0.3):
    """(train per class, [(class, window)], info) for one family and seed."""
    rng = np.random.default_rng([FAMILIES.index(family), seed])
    D = int(rng.integers(8, 15))
    units = 10.0 ** rng.uniform(-2, 3, size=D)
    offsets = np.where(rng.random(D) < 0.5, units * rng.normal(0, 5, size=D), 0.0)
    quant = np.zeros(D)
    if family == "latent":
        q = rng.choice(D, 2, replace=False)
        quant[q] = 0.25 * units[q]
    maker = LATENT[family](rng, D)
    classes = [maker() for _ in range(N_CLASSES)]
    const_dim = [int(rng.integers(D)) if rng.random() < p_const else None for _ in range(N_CLASSES)]
    const_val = [0.0 if rng.random() < 0.5 else float(offsets[d] if d is not None else 0.0)
                 for d in const_dim]

    def window(c):
        T = int(rng.integers(76, 85))
        x = classes[c](T) * units + offsets
        qd = quant > 0
        x[:, qd] = np.round(x[:, qd] / quant[qd]) * quant[qd]
        if const_dim[c] is not None:
            x[:, const_dim[c]] = const_val[c]
        if rng.random() < p_dead:
            for d in rng.choice(D, 1 + int(rng.random() < 0.3), replace=False):
                t0 = int(rng.integers(-T // 3, T))
                t0 = max(t0, 0)
                x[t0:, d] = 0.0 if (rng.random() < 0.75 or t0 == 0) else x[t0 - 1, d]
        return x

    train = [[window(c) for _ in range(int(rng.integers(10, 21)))] for c in range(N_CLASSES)]
    test = [(c, window(c)) for c in range(N_CLASSES) for _ in range(8)]
    info = {"D": D, "units_min": float(units.min()), "units_max": float(units.max()),
            "const_dims": const_dim}
    return train, test, info


# ------------------------------------------------------------------------ models
def _cli(argv):
    from smach_recovery.cli import main
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        rc = main(argv)
    if rc != 0:
        raise RuntimeError(f"CLI {' '.join(argv)} failed ({rc}): {err.getvalue().strip()}")
    return buf.getvalue()


def _save_npz(path, seqs):
    np.savez(path, **{f"s{i:03d}": s for i, s in enumerate(seqs)})


def scores_cli(train, test, flags, tmp):
    test_path = os.path.join(tmp, "test.npz")
    _save_npz(test_path, [x for _, x in test])
    S = np.empty((len(test), len(train)))
    for c, tr in enumerate(train):
        data = os.path.join(tmp, f"train{c}.npz")
        _save_npz(data, tr)
        mdir = os.path.join(tmp, f"model{c}")
        _cli(["hmm", "fit", "--data", data, "--out", mdir] + flags)
        out = _cli(["hmm", "score", "--model", mdir, "--data", test_path])
        S[:, c] = [json.loads(line)["loglik"] for line in out.strip().splitlines()]
    return S


def scores_hmmlearn(train, test, K):
    """Classical baseline: hmmlearn GaussianHMM (full covariance, EM) on per-class z-scored
    features (log-Jacobian added, so class scores are comparable)."""
    from hmmlearn.hmm import GaussianHMM
    S = np.empty((len(test), len(train)))
    for c, tr in enumerate(train):
        X = np.concatenate(tr)
        mu, sd = X.mean(0), X.std(0)
        sd = np.where(sd > 1e-12 * (np.abs(mu) + 1), sd, 1.0)
        m = GaussianHMM(n_components=K, covariance_type="full", n_iter=50, random_state=0,
                        min_covar=1e-3)
        with contextlib.redirect_stderr(io.StringIO()):
            m.fit((X - mu) / sd, [len(s) for s in tr])
        for i, (_, x) in enumerate(test):
            try:
                S[i, c] = m.score((x - mu) / sd) - x.shape[0] * np.sum(np.log(sd))
            except Exception:                                   # noqa: BLE001
                S[i, c] = -np.inf
    return S


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--families", default="all")
    ap.add_argument("--configs", default=",".join(CONFIGS))
    ap.add_argument("--hmmlearn-path", default=None,
                    help="directory with hmmlearn (appended to sys.path); adds hmmlearn-3..5")
    ap.add_argument("--out", default="/tmp/hmm_heldout.json")
    args = ap.parse_args(argv)
    fams = FAMILIES if args.families == "all" else tuple(args.families.split(","))
    configs = args.configs.split(",")
    learn = []
    if args.hmmlearn_path:
        sys.path.append(args.hmmlearn_path)
        learn = [f"hmmlearn-{k}" for k in (3, 4, 5)]
    res = {}
    t_start = time.perf_counter()
    for fam in fams:
        for seed in range(args.seed0, args.seed0 + args.seeds):
            train, test, info = make_dataset(fam, seed)
            y = np.array([c for c, _ in test])
            for name in configs + learn:
                t0 = time.perf_counter()
                with tempfile.TemporaryDirectory() as tmp:
                    try:
                        if name.startswith("hmmlearn-"):
                            S = scores_hmmlearn(train, test, int(name.split("-")[1]))
                        else:
                            S = scores_cli(train, test, CONFIGS[name], tmp)
                        fail = 0
                    except Exception as exc:                     # noqa: BLE001
                        print(f"  {fam} seed {seed} {name}: FAILED {exc}")
                        S, fail = np.full((len(test), N_CLASSES), np.nan), 1
                bad = int(np.sum(~np.isfinite(S)))
                acc = float(np.mean(np.argmax(np.nan_to_num(S, nan=-np.inf), axis=1) == y))
                r = res.setdefault(fam, {}).setdefault(name, {"acc": [], "nonfinite": 0, "failed": 0,
                                                             "time": 0.0})
                r["acc"].append(acc)
                r["nonfinite"] += bad
                r["failed"] += fail
                r["time"] += time.perf_counter() - t0
                print(f"{fam:7s} seed {seed} D={info['D']:2d} {name:22s} acc {acc:.3f} "
                      f"nonfinite {bad} ({time.perf_counter() - t0:.1f} s)", flush=True)
    names = configs + learn
    print(f"\naccuracy (mean over {args.seeds} seeds / worst seed), {N_CLASSES} classes, "
          f"{time.perf_counter() - t_start:.0f} s")
    print("| config | " + " | ".join(fams) + " | all |")
    print("|---|" + "---|" * (len(fams) + 1))
    for n in names:
        cells, allacc = [], []
        for f in fams:
            a = res[f][n]["acc"]
            allacc += a
            cells.append(f"{np.mean(a):.3f} / {np.min(a):.3f}")
        bad = sum(res[f][n]["nonfinite"] + res[f][n]["failed"] for f in fams)
        print(f"| {n} | " + " | ".join(cells) + f" | **{np.mean(allacc):.3f}**"
              + (f" ({bad} non-finite/failed)" if bad else "") + " |")
    with open(args.out, "w") as fh:
        json.dump({"config": vars(args), "results": res}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
