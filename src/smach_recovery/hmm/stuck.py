"""Dead sensors: stuck values (exact repeats) and the standardisation of the live values.

See docs/hmm.md, "Dead sensors": in training (:func:`dead_sensor_rule`) a feature flat in every
sequence is dead (missing data, unknown to the model) and every other feature's values are data;
the standardisation uses live values only; in scoring (:class:`~smach_recovery.hmm.kernel.PointKernel`)
the causal :func:`stuck_mask` with the learnt run length decides which values are marginalised out.
"""

import numpy as np

__all__ = ["run_lengths", "stuck_min_run", "longest_runs", "dead_sensor_rule", "stuck_mask", "robust_standardizer", "live_mean", "safe_scale"]


def run_lengths(X):
    """Per feature, the lengths of the runs of bitwise-equal consecutive values of X (T, D)."""
    X = np.asarray(X)
    out = []
    for d in range(X.shape[1]):
        change = np.flatnonzero(X[1:, d] != X[:-1, d]) + 1
        edges = np.concatenate([[0], change, [X.shape[0]]])
        out.append(np.diff(edges))
    return out


def stuck_min_run(seqs, factor=3, floor=3):
    """How long a value must repeat before it counts as stuck, per feature (D,) ints.

    A resampled stream repeats values by construction (a 100 Hz sensor held onto a
    200 Hz time base repeats every value once), so "stuck" means: repeated for at least
    ``factor`` times the feature's typical run length in the training data (the median
    over its runs in the sequences where it varies: a dead sensor adds one long run,
    which does not move the median), and never fewer than ``floor`` samples.  A feature
    constant in every training sequence gets ``floor``.
    """
    seqs = [np.asarray(s) for s in seqs]
    D = seqs[0].shape[1]
    runs = [[] for _ in range(D)]
    for s in seqs:
        for d, r in enumerate(run_lengths(s)):
            if len(r) > 1:                        # the feature varies in this sequence
                runs[d].append(r)
    med = np.array([np.median(np.concatenate(r)) if r else 1.0 for r in runs])
    return np.maximum(floor, np.ceil(factor * med)).astype(np.int64)


def longest_runs(seqs):
    """Per feature, the longest run of bitwise-equal consecutive values over ``seqs`` (D,) ints."""
    return np.max([[int(r.max()) for r in run_lengths(np.asarray(s))] for s in seqs], axis=0).astype(np.int64)


def dead_sensor_rule(seqs, factor=3, floor=3):
    """``(stuck_run (D,), [training missing mask (T_n, D)])`` of a robust fit (docs/hmm.md, "Dead sensors").

    * A feature without a single live value in the training data (every value in a run of at
      least :func:`stuck_min_run`: constant in every sequence) is *dead*: all its training values
      are missing, the model does not know it, and its stuck run is :func:`stuck_min_run`.
    * Every other feature is live: its training values are all data -- a flat stretch of a live
      channel (a tactile pad that reads an exact 0 through a whole recording, a quantized or slow
      stream) is something the sensor does while the robot works, and the states learn it.  Such a
      feature counts as stuck at scoring time only once it has been flat for longer than it ever
      was in training: ``max(stuck_min_run, longest training run + 1)``.
    """
    seqs = [np.asarray(s) for s in seqs]
    base = stuck_min_run(seqs, factor, floor)
    masks = [stuck_mask(s, causal=False, min_run=base) for s in seqs]
    dead = np.all(np.concatenate(masks, axis=0), axis=0)
    run = np.where(dead, base, np.maximum(base, longest_runs(seqs) + 1)).astype(np.int64)
    return run, [m & dead[None, :] for m in masks]


def stuck_mask(X, causal=True, min_run=2):
    """Which values of one raw sequence X (T, D) are *stuck* (dead-sensor readings).

    A value is stuck when it belongs to a run of at least ``min_run`` (scalar or (D,))
    bitwise-equal consecutive values of its feature.  ``causal=True`` (scoring and the
    online filter: no look-ahead) marks a value once the run has reached ``min_run``
    at or before it; ``causal=False`` (training data) marks the whole run, so that the
    first values of a constant run -- the step of a sensor death -- are stuck too.
    Live floating-point sensor readings carry noise and practically never repeat for
    long; a dead or frozen sensor repeats its last value (often 0).  ``min_run=2`` is
    the strictest rule (any exact repeat).
    """
    X = np.asarray(X)
    T, D = X.shape
    if T < 2:
        return np.zeros(X.shape, dtype=bool)
    need = np.broadcast_to(np.asarray(min_run, dtype=np.int64), (D,))
    new = np.ones(X.shape, dtype=bool)
    new[1:] = X[1:] != X[:-1]
    idx = np.arange(T)[:, None]
    start = np.maximum.accumulate(np.where(new, idx, 0), axis=0)
    run = idx - start + 1                         # length of the run so far, at each value
    if causal:
        return run >= need[None, :]
    st = np.empty(X.shape, dtype=bool)
    for d in range(D):
        gid = np.cumsum(new[:, d]) - 1
        total = np.bincount(gid)                  # full length of each run
        st[:, d] = total[gid] >= need[d]
    return st


def robust_standardizer(obs, seqs, stuck):
    """(shift, scale, known) of ``obs.standardizer`` computed on the live values only.

    ``known[d]`` is False for a feature without a single live training value (constant in
    the whole training set: a dead sensor, or one the skill never moves); such a feature
    keeps shift = its mean, scale = 1, and is never scored by the learnt Gaussians.
    """
    X = np.concatenate(seqs, axis=0)
    S = np.concatenate(stuck, axis=0)
    known = ~np.all(S, axis=0)
    shift, scale = obs.standardizer(X, live=~S)
    scale = np.where(known, scale, 1.0)
    return shift, scale, known


def live_mean(X, live):
    """``(mean, weights, counts)``: per feature of X (T, D), the mean over the values where
    ``live`` (T, D) is True (the plain mean for a feature without a live value), the 0/1
    weights (T, D) and the number of live values (D,)."""
    w = live.astype(float)
    n = w.sum(axis=0)
    return np.where(n > 0, (w * X).sum(axis=0) / np.maximum(n, 1), X.mean(axis=0)), w, n


def safe_scale(spread, level):
    """Per-dimension scale; a dimension without spread (constant, e.g. a dead sensor) keeps 1."""
    thresh = 1e-9 * (level + np.max(spread) + 1e-300)
    return np.where(spread > thresh, spread, 1.0)
