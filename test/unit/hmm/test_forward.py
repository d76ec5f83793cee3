"""Forward / forward-backward / Viterbi / online filter against brute-force enumeration."""

import itertools

import numpy as np
import pytest
from scipy.special import logsumexp

from smach_recovery.errors import DataError
from smach_recovery.hmm.forward import OnlineFilter, forward_backward, log_forward, viterbi


def _tiny(rng, K=3, T=5):
    pi0 = rng.dirichlet(np.ones(K))
    P = rng.dirichlet(np.ones(K), size=K)
    lb = rng.normal(size=(T, K)) * 3.0
    return np.log(pi0), np.log(P), lb


def _enumerate(lpi, lP, lb):
    T, K = lb.shape
    paths, scores = [], []
    for z in itertools.product(range(K), repeat=T):
        s = lpi[z[0]] + lb[0, z[0]] + sum(lP[z[t - 1], z[t]] + lb[t, z[t]] for t in range(1, T))
        paths.append(z)
        scores.append(s)
    return np.array(paths), np.array(scores)


def test_log_forward_equals_enumeration():
    rng = np.random.default_rng(0)
    lpi, lP, lb = _tiny(rng)
    paths, scores = _enumerate(lpi, lP, lb)
    _, L = log_forward(lpi, lP, lb)
    assert np.isclose(L[-1], logsumexp(scores), rtol=0, atol=1e-10)
    for t in range(lb.shape[0]):          # L_t = log p(x_1:t): enumerate prefixes
        _, s = _enumerate(lpi, lP, lb[: t + 1])
        assert np.isclose(L[t], logsumexp(s), atol=1e-10)


def test_forward_backward_marginals_counts_entropy():
    rng = np.random.default_rng(1)
    lpi, lP, lb = _tiny(rng, K=2, T=6)
    paths, scores = _enumerate(lpi, lP, lb)
    w = np.exp(scores - logsumexp(scores))
    resp, trans, logZ, H = forward_backward(lpi, lP, lb[None], np.array([6]))
    for t in range(6):
        for k in range(2):
            assert np.isclose(resp[0, t, k], w[paths[:, t] == k].sum(), atol=1e-12)
    ref = np.zeros((2, 2))
    for z, wi in zip(paths, w):
        for t in range(1, 6):
            ref[z[t - 1], z[t]] += wi
    assert np.allclose(trans, ref, atol=1e-12)
    assert np.isclose(logZ[0], logsumexp(scores), atol=1e-10)
    assert np.isclose(H, -np.sum(w * np.log(w)), atol=1e-10)


def _overflow_case(seed):
    """Sparse transitions (floored at exp(-640)) and emissions 1e3 nats apart: the scaled
    backward pass of the fast path overflows on these (found by search, seeds 270, 369, 379)."""
    rng = np.random.default_rng(seed)
    K, T = int(rng.integers(2, 5)), int(rng.integers(3, 9))
    lP = np.where(rng.uniform(size=(K, K)) < 0.5, -1000.0, 0.0)
    np.fill_diagonal(lP, 0.0)
    lP = lP - np.log(np.exp(lP).sum(1, keepdims=True))
    lb = -rng.uniform(0, 1, size=(T, K)) * float(rng.choice([700, 1500, 3000]))
    return np.log(np.ones(K) / K), lP, lb


def test_forward_backward_survives_steps_the_transitions_make_impossible():
    """Such a sequence takes the log-space path: marginals, counts, log Z and the entropy still
    equal enumeration (under the floored transitions), and a normal sequence in the same batch
    keeps the fast path."""
    for seed in (270, 369, 379):
        lpi, lP, lb = _overflow_case(seed)
        T, K = lb.shape
        normal = np.random.default_rng(seed).normal(size=(T, K))
        resp, trans, logZ, H = forward_backward(lpi, lP, np.stack([lb, normal]), np.array([T, T]))
        assert np.all(np.isfinite(resp)) and np.all(np.isfinite(trans)) and np.isfinite(H)
        lPf = np.maximum(lP, -640.0)
        ref_trans, H_ref = np.zeros((K, K)), 0.0
        for n, x in enumerate((lb, normal)):
            paths, scores = _enumerate(lpi, lPf, x)
            w = np.exp(scores - logsumexp(scores))
            for t in range(T):
                for k in range(K):
                    assert np.isclose(resp[n, t, k], w[paths[:, t] == k].sum(), atol=1e-9)
            for z, wi in zip(paths, w):
                for t in range(1, T):
                    ref_trans[z[t - 1], z[t]] += wi
            assert np.isclose(logZ[n], logsumexp(scores), rtol=1e-12, atol=1e-9)
            nz = w[w > 1e-300]
            H_ref += -np.sum(nz * np.log(nz))
        assert np.allclose(trans, ref_trans, atol=1e-9)
        assert np.isclose(H, H_ref, atol=1e-6)


def test_forward_backward_padded_batch_equals_single():
    rng = np.random.default_rng(2)
    lpi, lP, _ = _tiny(rng)
    seqs = [rng.normal(size=(T, 3)) * 4 for T in (7, 3, 1)]
    Tmax = 7
    pad = np.zeros((3, Tmax, 3))
    for i, s in enumerate(seqs):
        pad[i, : len(s)] = s
    resp, trans, logZ, H = forward_backward(lpi, lP, pad, np.array([7, 3, 1]))
    tsum, hsum = 0.0, 0.0
    for i, s in enumerate(seqs):
        r1, t1, z1, h1 = forward_backward(lpi, lP, s[None], np.array([len(s)]))
        assert np.allclose(resp[i, : len(s)], r1[0])
        assert np.isclose(logZ[i], z1[0])
        assert np.isclose(logZ[i], log_forward(lpi, lP, s)[1][-1])
        tsum = tsum + t1
        hsum += h1
    assert np.allclose(trans, tsum)
    assert np.isclose(H, hsum)


def test_viterbi_equals_enumeration():
    rng = np.random.default_rng(3)
    lpi, lP, lb = _tiny(rng, K=3, T=5)
    paths, scores = _enumerate(lpi, lP, lb)
    v, path = viterbi(lpi, lP, lb)
    assert np.isclose(v, scores.max())
    assert tuple(path) == tuple(paths[np.argmax(scores)])


def test_online_filter_equals_batch(fitted, switching_var):
    X = switching_var["test"][0]
    L_batch = fitted.loglik_curve(X)[0]
    f = fitted.online_filter()
    L_online = np.array([f.step(x) for x in X])
    assert np.allclose(L_online, L_batch, rtol=1e-12, atol=1e-9)
    # gradient and reset
    assert np.isclose(f.grad, L_batch[-1] - L_batch[-2], atol=1e-9)
    f.reset()
    assert np.isclose(f.step(X[0]), L_batch[0], atol=1e-9)
    assert np.isclose(f.belief.sum(), 1.0)


def test_filter_raw_kernel_independent_of_state():
    """A tiny hand-built model: filter equals log_forward on the same log_b."""
    class Kernel:
        def __init__(self, lb):
            self.lb, self.t = lb, 0

        def reset(self):
            self.t = 0

        def step_log_b(self, x, out):
            out[:] = self.lb[self.t]
            self.t += 1
            return out

    rng = np.random.default_rng(4)
    lpi, lP, lb = _tiny(rng, K=4, T=30)
    f = OnlineFilter(lpi, np.exp(lP), Kernel(lb))
    L = [f.step(None) for _ in range(30)]
    assert np.allclose(L, log_forward(lpi, lP, lb)[1], atol=1e-9)


def test_scaled_forward_curve_equals_the_log_space_pass():
    from smach_recovery.hmm.forward import forward_curve, log_forward
    rng = np.random.default_rng(11)
    K, T = 4, 300
    P = rng.dirichlet(np.ones(K), size=K)
    P[0, 1] = 0.0                                   # a forbidden transition is floored, not -inf
    P /= P.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore"):
        lP, lpi = np.log(P), np.log(rng.dirichlet(np.ones(K)))
    lb = rng.normal(-20.0, 30.0, size=(T, K))      # wildly different emission scales
    np.testing.assert_allclose(forward_curve(lpi, lP, lb), log_forward(lpi, lP, lb)[1], rtol=1e-10, atol=1e-8)


def test_score_after_is_the_curve_from_the_start_row_on(fitted, switching_var):
    X = switching_var["test"][0]
    L = fitted.loglik_curve(X)[0]
    assert np.isclose(fitted.score_after(X, 0), fitted.score(X))
    assert np.isclose(fitted.score_after(X, 30), L[-1] - L[29])
    # the context conditions the filter: not the score of the rows alone
    assert not np.isclose(fitted.score_after(X, 30), fitted.score(X[30:]))
    with pytest.raises(DataError, match="leaves no row"):
        fitted.score_after(X, len(X))
    with pytest.raises(DataError, match=">= 0"):
        fitted.score_after(X, -1)
