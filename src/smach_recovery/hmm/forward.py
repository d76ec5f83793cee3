r"""Forward, forward-backward and Viterbi recursions, and the online filter.

Notation (used throughout :mod:`smach_recovery.hmm`): a sequence
:math:`x_{1:T}`, states :math:`k = 1..K`, initial distribution :math:`\pi_0`,
transition matrix :math:`\pi_{jk}`, per-step log emission :math:`\log b_k(x_t)`.

The forward variables are kept in log space,

.. math::

    \log\alpha_1(k) = \log\pi_{0k} + \log b_k(x_1), \qquad
    \log\alpha_t(k) = \log b_k(x_t) + \operatorname{logsumexp}_j
                      \bigl(\log\alpha_{t-1}(j) + \log\pi_{jk}\bigr),

and the per-step curve of the forward-gradient detector is
:math:`L_t = \operatorname{logsumexp}_k \log\alpha_t(k) = \log p(x_{1:t})`,
:math:`\nabla L_t = L_t - L_{t-1}` (Luo et al. 2018).

Training uses :func:`forward_backward`, the equivalent *scaled* recursion
(normalised :math:`\hat\alpha_t`, scale factors accumulated in log space,
emissions shifted by their per-step maximum), run on all sequences of a batch
at once so that the loop is over time steps only (that loop in C when a compiler is there:
:mod:`.cfb`; the numpy loop otherwise, the same numbers to rounding).  Transition and
initial probabilities are floored at ``exp(LOG_FLOOR)`` so that a scaled step
can never underflow to an all-zero vector.
"""

import numpy as np

from . import cfb

__all__ = [
    "ChunkScorer",
    "loglik_after",
    "LOG_FLOOR",
    "log_forward",
    "forward_curve",
    "forward_backward",
    "viterbi",
    "OnlineFilter",
]

#: log-probability floor for transition / initial probabilities (≈ 1e-278)
LOG_FLOOR = -640.0
#: posterior probabilities below this are set to 0 (changes nothing measurable)
TINY = 1e-150
#: run the forward-backward loops in C when :func:`.cfb.functions` has them (tests switch it off)
_USE_C = True


def _lse_rows(a, axis):
    m = np.max(a, axis=axis, keepdims=True)
    out = np.log(np.sum(np.exp(a - m), axis=axis, keepdims=True)) + m
    return np.squeeze(out, axis=axis)


def log_forward(log_startprob, log_transmat, log_b):
    """Log-space forward pass of one sequence.

    Parameters
    ----------
    log_startprob : ndarray, shape (K,)
    log_transmat : ndarray, shape (K, K)
        ``log_transmat[j, k] = log p(z_t = k | z_{t-1} = j)``.
    log_b : ndarray, shape (T, K)
        Log emission densities.

    Returns
    -------
    log_alpha : ndarray, shape (T, K)
        ``log p(x_{1:t}, z_t = k)``.
    L : ndarray, shape (T,)
        ``L_t = log p(x_{1:t})``; ``L[-1]`` is the sequence log-likelihood.
    """
    log_b = np.asarray(log_b, dtype=float)
    T, K = log_b.shape
    lP = np.maximum(log_transmat, LOG_FLOOR)
    la = np.empty((T, K))
    la[0] = np.maximum(log_startprob, LOG_FLOOR) + log_b[0]
    for t in range(1, T):
        la[t] = log_b[t] + _lse_rows(la[t - 1][:, None] + lP, axis=0)
    return la, _lse_rows(la, axis=1)


def forward_curve(log_startprob, log_transmat, log_b):
    """``L_t = log p(x_{1:t})`` alone, by the scaled forward recursion.

    The same recursion as :class:`OnlineFilter` (probability space, normalised each
    step, emission densities shifted by their per-step maximum), so batch curves and
    the online filter agree to rounding; several times faster than :func:`log_forward`
    when the log-alphas are not needed (scoring, the detector's curve).  Transition and
    initial probabilities are floored at ``exp(LOG_FLOOR)`` > 0, so every step's
    normaliser is positive and the curve finite.
    """
    log_b = np.asarray(log_b, dtype=float)
    T, K = log_b.shape
    P = np.exp(np.maximum(np.asarray(log_transmat, float), LOG_FLOOR))
    pi0 = np.exp(np.maximum(np.asarray(log_startprob, float), LOG_FLOOR))
    m = log_b.max(axis=1)
    B = np.exp(log_b - m[:, None])
    g = np.empty(T)
    a = pi0 * B[0]
    s = a.sum()
    a /= s
    g[0] = np.log(s)
    for t in range(1, T):
        a = np.dot(a, P)
        a *= B[t]
        s = a.sum()
        a /= s
        g[t] = np.log(s)
    return np.cumsum(g + m)


def loglik_after(L, start):
    """``log p(x_{start:T} | x_{0:start})`` from a curve ``L_t = log p(x_{0:t})`` (``L[-1] -
    L[start - 1]``; ``start = 0``: ``L[-1]``)."""
    return float(L[-1] - (L[start - 1] if start > 0 else 0.0))


class ChunkScorer:
    """``L = log p(x_{1:t})`` of a sequence that arrives in chunks, at the batch speed.

    Each :meth:`feed` computes the emission densities of the new rows with the batch
    kernel over the new rows plus the last ``context`` rows (enough for the causal
    stuck-sensor rule and the VAR(1) lag, so the densities equal the whole-sequence
    ones) and continues the scaled forward recursion of :func:`forward_curve` from the
    saved filtered state.  ``L`` equals ``forward_curve(...)[-1]`` on all rows to rounding.
    """

    def __init__(self, log_startprob, log_transmat, kernel, context):
        self._P = np.exp(np.maximum(np.asarray(log_transmat, float), LOG_FLOOR))
        self._pi0 = np.exp(np.maximum(np.asarray(log_startprob, float), LOG_FLOOR))
        self._kernel = kernel
        self.context = int(context)
        self._tail = None            # the last `context` raw rows
        self._a = None               # filtered state after the last row
        self.L = 0.0
        self.rows = 0
        self._curve = [0.0]          # L after 0, 1, ..., rows rows

    def L_after(self, rows):
        """``L`` after the first ``rows`` rows fed (0 <= rows <= :attr:`rows`)."""
        rows = int(rows)
        if not 0 <= rows <= self.rows:
            raise IndexError(f"L_after({rows}): {self.rows} rows fed")
        return self._curve[rows]

    def feed(self, X):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or len(X) == 0:
            return self.L
        n = len(X)
        full = X if self._tail is None else np.concatenate([self._tail, X])
        log_b = np.asarray(self._kernel.log_b(full), dtype=float)[-n:]
        m = log_b.max(axis=1)
        B = np.exp(log_b - m[:, None])
        P, a = self._P, self._a
        g = np.empty(n)
        for t in range(n):
            a = self._pi0 * B[t] if a is None else np.dot(a, P) * B[t]
            s = a.sum()
            a /= s
            g[t] = s
        self._a = a
        self._curve.extend((self.L + np.cumsum(np.log(g) + m)).tolist())
        self.L = self._curve[-1]
        self.rows += n
        self._tail = full[-self.context:].copy()
        return self.L


def viterbi(log_startprob, log_transmat, log_b):
    """Most probable state path (log space).

    Returns
    -------
    logprob : float
    path : ndarray of int, shape (T,)
    """
    log_b = np.asarray(log_b, dtype=float)
    T, K = log_b.shape
    lP = np.maximum(log_transmat, LOG_FLOOR)
    delta = np.maximum(log_startprob, LOG_FLOOR) + log_b[0]
    back = np.zeros((T, K), dtype=int)
    for t in range(1, T):
        cand = delta[:, None] + lP
        back[t] = np.argmax(cand, axis=0)
        delta = cand[back[t], np.arange(K)] + log_b[t]
    path = np.empty(T, dtype=int)
    path[-1] = int(np.argmax(delta))
    for t in range(T - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return float(delta[path[-1]]), path


def forward_backward(log_startprob, log_transmat, log_b, lengths):
    """Scaled forward-backward on a padded batch of sequences.

    Parameters
    ----------
    log_startprob : ndarray, shape (K,)
    log_transmat : ndarray, shape (K, K)
    log_b : ndarray, shape (N, Tmax, K)
        Log emissions; entries at ``t >= lengths[n]`` are ignored.
    lengths : ndarray of int, shape (N,)

    Returns
    -------
    resp : ndarray, shape (N, Tmax, K)
        ``q(z_t = k)`` (zero on padding).
    trans : ndarray, shape (K, K)
        Expected transition counts summed over the batch.
    logZ : ndarray, shape (N,)
        ``log p(x_{1:T_n})`` under the given potentials.
    entropy : float
        Entropy of ``q(z)`` summed over the batch, from the identity
        :math:`H[q] = \\log Z - E_q[\\text{log potentials}]`.

    Notes
    -----
    Internally time-major and sorted by decreasing length, so step ``t``
    touches only the ``n_t`` sequences still running (a prefix): a handful
    of numpy calls per time step for the whole batch.
    """
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        return _forward_backward(log_startprob, log_transmat, log_b, lengths)


def _logsumexp(a, axis):
    m = np.max(a, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    return np.squeeze(m, axis=axis) + np.log(np.sum(np.exp(a - m), axis=axis))


def _log_space_posteriors(lpi, lP, lb):
    """Forward-backward of one sequence in log space (``lb`` (T, K)): ``(resp (T, K), expected
    transition counts (K, K), log Z)``.  The slow, overflow-free path for a sequence on which the
    scaled recursion over- or underflows (a step whose best-explaining state the transitions
    make ~impossible, several steps in a row: the scaled betas pass 1e308)."""
    T, K = lb.shape
    la = np.empty((T, K))
    la[0] = lpi + lb[0]
    for t in range(1, T):
        la[t] = _logsumexp(la[t - 1][:, None] + lP, axis=0) + lb[t]
    lbeta = np.zeros((T, K))
    for t in range(T - 2, -1, -1):
        lbeta[t] = _logsumexp(lP + (lb[t + 1] + lbeta[t + 1])[None, :], axis=1)
    logZ = float(_logsumexp(la[-1], axis=0))
    resp = np.exp(la + lbeta - logZ)
    resp /= resp.sum(axis=1, keepdims=True)
    trans = np.zeros((K, K))
    for t in range(T - 1):
        trans += np.exp(la[t][:, None] + lP + (lb[t + 1] + lbeta[t + 1])[None, :] - logZ)
    return resp, trans, logZ


def _forward_backward(log_startprob, log_transmat, log_b, lengths):
    lengths = np.asarray(lengths, dtype=int)
    N, Tmax, K = log_b.shape
    order = np.argsort(-lengths, kind="stable")
    Ls = lengths[order]
    valid = np.arange(Tmax)[:, None] < Ls[None, :]                  # (Tmax, N)
    lb = np.where(valid[:, :, None], np.swapaxes(log_b[order], 0, 1), 0.0)
    lP = np.maximum(log_transmat, LOG_FLOOR)
    lpi = np.maximum(log_startprob, LOG_FLOOR)
    P = np.exp(lP)
    PT = np.ascontiguousarray(P.T)
    m = lb.max(axis=2)                                               # (Tmax, N)
    b = np.exp(lb - m[:, :, None])
    n_run = valid.sum(axis=1)                                        # sequences alive at t
    alpha = np.zeros((Tmax, N, K))
    c = np.ones((Tmax, N))
    a0 = np.exp(lpi)[None, :] * b[0]
    c[0] = a0.sum(axis=1)
    alpha[0] = a0 / c[0][:, None]
    n_back = (np.arange(Tmax)[:, None] < (Ls - 1)[None, :]).sum(axis=1)
    cfns = cfb.functions() if _USE_C else None
    matmul, multiply, add_reduce = np.matmul, np.multiply, np.add.reduce
    if cfns is not None:                      # the same two loops in C (hmm/cfb.py)
        P = np.ascontiguousarray(P)
        b = np.ascontiguousarray(b)
        cfns["smr_fb_forward"](Tmax, N, K, P.ctypes.data, b.ctypes.data,
                               np.ascontiguousarray(n_run, dtype=np.int64).ctypes.data,
                               alpha.ctypes.data, c.ctypes.data)
    else:
        for t in range(1, Tmax):
            n = n_run[t]
            at = alpha[t, :n]
            matmul(alpha[t - 1, :n], P, out=at)
            multiply(at, b[t, :n], out=at)
            ct = c[t, :n]
            add_reduce(at, 1, out=ct)
            at /= ct[:, None]
    cinv = 1.0 / c
    beta = np.ones((Tmax, N, K))
    bc = b * cinv[:, :, None]                                        # b_t beta_t / c_t, beta = 1
    if cfns is not None:
        cfns["smr_fb_backward"](Tmax, N, K, P.ctypes.data, b.ctypes.data, cinv.ctypes.data,
                                np.ascontiguousarray(n_back, dtype=np.int64).ctypes.data,
                                beta.ctypes.data, bc.ctypes.data)
    else:
        for t in range(Tmax - 2, -1, -1):
            n = n_back[t]
            if n == 0:
                continue
            bt = beta[t, :n]
            matmul(bc[t + 1, :n], PT, out=bt)
            bct = bc[t, :n]
            multiply(b[t, :n], bt, out=bct)
            bct *= cinv[t, :n, None]
    resp = alpha * beta
    resp[~valid] = 0.0
    logZs = np.where(valid, np.log(c) + m, 0.0).sum(axis=0)
    # a sequence on which the scaled recursion overflowed takes the log-space path (a non-finite
    # bc[t], t >= 1, reaches beta[t-1] through the positive transitions, so resp shows it)
    bad = ~(np.isfinite(resp).all(axis=(0, 2)) & np.isfinite(logZs))
    trans_bad = np.zeros((K, K))
    for n in np.flatnonzero(bad):
        T_n = int(Ls[n])
        r, tr, lz = _log_space_posteriors(lpi, lP, lb[:T_n, n])
        resp[:T_n, n], resp[T_n:, n] = r, 0.0
        trans_bad += tr
        logZs[n] = lz
    resp[resp < TINY] = 0.0                   # no denormals downstream (they are ~100x slower)
    tv = valid[1:] & ~bad[None, :]
    A = alpha[:-1][tv]                                               # (M, K)
    B = bc[1:][tv]
    trans = P * (A.T @ B) + trans_bad
    trans[trans < TINY] = 0.0
    expected = np.sum(resp * lb) + np.sum(trans * lP) + np.sum(resp[0] @ lpi)
    entropy = float(np.sum(logZs) - expected)
    inv = np.empty_like(order)
    inv[order] = np.arange(N)
    resp = np.swapaxes(resp, 0, 1)[inv]
    logZ = logZs[inv]
    return resp, trans, logZ, entropy


class OnlineFilter:
    """Forward filter that takes one observation at a time.

    Constant memory, ``O(K^2 + K D^2)`` per step.  It gives the same ``L_t``
    as :func:`log_forward` on the same point parameters (it runs the scaled
    recursion: normalised belief, log scale factors accumulated in ``L``).

    Parameters
    ----------
    log_startprob : ndarray, shape (K,)
    transmat : ndarray, shape (K, K)
    kernel : object
        Point emission kernel with ``step_log_b(x, out)`` writing the K log
        densities of the next observation (it keeps its own ``x_{t-1}``),
        and ``reset()``.

    Attributes
    ----------
    L : float
        ``log p(x_{1:t})`` so far (``nan`` before the first step).
    grad : float
        ``L_t - L_{t-1}`` of the last step (``L_1`` after the first).
    belief : ndarray, shape (K,)
        Filtered ``p(z_t | x_{1:t})``.
    t : int
        Number of observations consumed.
    """

    def __init__(self, log_startprob, transmat, kernel):
        self._pi0 = np.exp(np.maximum(np.asarray(log_startprob, float), LOG_FLOOR))
        with np.errstate(divide="ignore"):
            self._P = np.exp(np.maximum(np.log(np.asarray(transmat, float)), LOG_FLOOR))
        self._kernel = kernel
        K = self._pi0.shape[0]
        self._lb = np.empty(K)
        self._pred = np.empty(K)
        self.belief = np.empty(K)
        self.reset()

    def reset(self):
        """Forget the past; the next observation is ``x_1``."""
        self._kernel.reset()
        self.t = 0
        self.L = float("nan")
        self.grad = float("nan")
        self.belief[:] = self._pi0

    def step(self, x):
        """Consume one observation; returns ``L_t``."""
        lb = self._kernel.step_log_b(x, self._lb)
        if self.t == 0:
            pred = self._pi0
        else:
            pred = np.dot(self.belief, self._P, out=self._pred)
        m = lb.max()
        np.subtract(lb, m, out=lb)
        np.exp(lb, out=lb)
        np.multiply(lb, pred, out=self.belief)
        s = self.belief.sum()
        self.belief /= s
        g = float(np.log(s) + m)
        self.L = g if self.t == 0 else self.L + g
        self.grad = g
        self.t += 1
        return self.L
