"""Model selection as in the paper's Algorithm 1.

For each of ``k_splits`` folds of the sequences (shuffled with the seed): fit
``n_restarts`` models on the training part from different seeds, keep the one
with the highest ELBO (the paper's "minimum loss"), and score it on the
held-out part; return the fold winner with the highest held-out
log-likelihood per time step (total held-out log-likelihood / held-out steps,
so sequences of different lengths weigh by their length).

With fewer sequences than folds the number of folds is reduced; with one
sequence (or ``k_splits <= 1``) all data are used for training and the
restart with the best ELBO is returned.
"""

import time

import numpy as np

from ..errors import ConfigError
from .model import IntrospectionHMM, check_sequences

__all__ = ["kfold_indices", "fit_algorithm1"]


def kfold_indices(n, k, rng):
    """``k`` (train, test) index pairs of a shuffled K-fold split of ``n`` items."""
    perm = rng.permutation(n)
    folds = np.array_split(perm, k)
    return [(np.sort(np.concatenate([f for j, f in enumerate(folds) if j != i])), np.sort(folds[i]))
            for i in range(k)]


def fit_algorithm1(seqs, params=None, k_splits=3, n_restarts=1, seed=0, log=None):
    """Algorithm 1: K-fold split × restarts, best held-out log-likelihood.

    Parameters
    ----------
    seqs : list of ndarray (T_n, D)
    params : dict
        Keyword arguments of :class:`IntrospectionHMM` (``random_state`` is set here).
    k_splits, n_restarts : int
    seed : int
    log : callable or None

    Returns
    -------
    model : IntrospectionHMM
    report : dict
        Per fold: restarts' ELBOs, chosen restart, held-out loglik per step;
        and totals (wall time, fits).
    """
    if n_restarts < 1:
        raise ConfigError(f"restarts must be >= 1, got {n_restarts}")
    seqs = check_sequences(seqs)
    params = dict(params or {})
    rng = np.random.default_rng(seed)
    n = len(seqs)
    k = max(1, min(int(k_splits), n))
    splits = kfold_indices(n, k, rng) if k > 1 else [(np.arange(n), np.arange(0))]
    t0 = time.perf_counter()
    best, best_score, folds = None, -np.inf, []
    for f, (tr, te) in enumerate(splits):
        train = [seqs[i] for i in tr]
        fits = []
        for r in range(n_restarts):
            s = int(rng.integers(2 ** 31 - 1))
            m = IntrospectionHMM(**params, random_state=s).fit(train)
            fits.append(m)
            if log:
                log(f"fold {f} restart {r}: ELBO {m.elbo_:.3f}, K {m.n_states_}, {m.fit_time_:.2f} s")
        m = max(fits, key=lambda x: x.elbo_)
        if te.size:
            test = [seqs[i] for i in te]
            heldout = m.score(test) / sum(x.shape[0] for x in test)
        else:
            heldout = m.elbo_ / sum(x.shape[0] for x in train)
        folds.append({"fold": f, "n_train": int(tr.size), "n_test": int(te.size),
                      "restart_elbos": [float(x.elbo_) for x in fits],
                      "chosen_restart": int(np.argmax([x.elbo_ for x in fits])),
                      "heldout_loglik_per_step": float(heldout),
                      "n_states": int(m.n_states_), "n_iter": int(m.n_iter_),
                      "fit_time": float(m.fit_time_)})
        if heldout > best_score:
            best, best_score = m, heldout
    report = {"folds": folds, "k_splits": k, "n_restarts": int(n_restarts), "seed": int(seed),
              "wall_time": time.perf_counter() - t0,
              "best_heldout_loglik_per_step": float(best_score)}
    return best, report
