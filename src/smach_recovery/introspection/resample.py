"""Resampling primitives shared by the batch and the streaming feature paths.

Alignment rule (zero-order hold)
--------------------------------
Output ticks lie on the absolute grid :math:`t_k = k / r` (``k`` integer, ``r``
the output rate).  The value of a stream at tick :math:`t_k` is the latest
accepted sample with stamp :math:`\\le t_k`, optionally averaged with the
``w - 1`` accepted samples before it (a causal moving average over raw samples;
fewer at the very start of the stream).

Every function here is chunk-invariant: it gives bit-identical numbers whether
the data arrives in one array or in many pieces, because (a) the drop decision
of a sample depends only on the samples before it, (b) moving averages are sums
of a fixed number of terms in a fixed order (no ``cumsum`` whose round-off
depends on where the chunk started), and (c) reductions run only over fixed-size
axes.
"""

import math

import numpy as np

__all__ = [
    "accept_mask",
    "first_tick_at_or_after",
    "last_tick_at_or_before",
    "tick_times",
    "windowed_mean",
    "StreamBuffer",
]


def accept_mask(stamps, values, last_stamp):
    """Which samples of a chunk are accepted, given the previous accepted stamp.

    A sample is dropped if its stamp or any of its values is non-finite, or if its
    stamp is not strictly greater than every accepted stamp before it (out of
    order or duplicate).  Returns ``(keep, n_nonfinite, n_out_of_order)``.
    """
    finite = np.isfinite(stamps)
    if values.ndim > 1:
        finite &= np.isfinite(values).all(axis=tuple(range(1, values.ndim)))
    else:
        finite &= np.isfinite(values)
    # The max of the accepted stamps before i equals the max of all finite stamps
    # before i (a finite stamp that was dropped never exceeded that max).
    s = np.where(finite, stamps, -np.inf)
    prior = np.empty_like(s)
    prior[0] = last_stamp
    if len(s) > 1:
        np.maximum.accumulate(s[:-1], out=prior[1:])
        np.maximum(prior[1:], last_stamp, out=prior[1:])
    keep = finite & (stamps > prior)
    n_nonfinite = int(len(s) - np.count_nonzero(finite))
    return keep, n_nonfinite, int(np.count_nonzero(finite) - np.count_nonzero(keep))


def first_tick_at_or_after(t, rate):
    """Smallest integer k with ``k / rate >= t``."""
    k = math.ceil(t * rate)
    while (k - 1) / rate >= t:
        k -= 1
    while k / rate < t:
        k += 1
    return int(k)


def last_tick_at_or_before(t, rate):
    """Largest integer k with ``k / rate <= t``."""
    k = math.floor(t * rate)
    while (k + 1) / rate <= t:
        k += 1
    while k / rate > t:
        k -= 1
    return int(k)


def tick_times(k0, k1, rate):
    """Tick stamps ``k / rate`` for k in ``[k0, k1]`` (inclusive), as float64."""
    return np.arange(k0, k1 + 1, dtype=np.int64) / float(rate)


def windowed_mean(values, local_idx, abs_idx, width):
    """Causal mean of ``values`` rows ``idx - width + 1 .. idx`` for each index.

    ``local_idx`` indexes ``values``; ``abs_idx`` is the same position counted from
    the first sample ever accepted (so the window is truncated identically at the
    start of a stream in batch and streaming use).  Rows before ``abs == 0`` do
    not exist and are left out of the mean.
    """
    if width == 1:
        return values[local_idx]
    total = values[local_idx].copy()
    for j in range(1, width):
        valid = (abs_idx - j) >= 0
        rows = values[np.maximum(local_idx - j, 0)]
        rows[~valid] = 0.0
        total += rows
    count = np.minimum(abs_idx + 1, width).astype(np.float64)
    return total / count.reshape((-1,) + (1,) * (values.ndim - 1))


class StreamBuffer:
    """Accepted raw samples of one stream that future ticks may still need.

    Holds ``stamps (n,)`` and ``values (n, width)`` in a growable array; ``offset``
    is the absolute index (since the first accepted sample) of row 0.
    """

    def __init__(self, name, width, max_samples=100000):
        self.name = name
        self.width = int(width)
        self.max_samples = int(max_samples)
        self._stamps = np.empty(64)
        self._values = np.empty((64, self.width))
        self.n = 0
        self.offset = 0
        self.last_stamp = -np.inf
        self.first_stamp = None
        self.stats = {"accepted": 0, "dropped_nonfinite": 0, "dropped_implausible": 0,
                      "dropped_unstamped": 0, "dropped_stale": 0, "dropped_future": 0,
                      "dropped_out_of_order": 0, "dropped_late": 0, "overflow": 0}

    @property
    def stamps(self):
        return self._stamps[:self.n]

    @property
    def values(self):
        return self._values[:self.n]

    def push(self, stamps, values, horizon=-np.inf):
        """Append the acceptable samples of a chunk; returns how many were accepted.

        Samples at or before ``horizon`` (ticks already emitted by ``advance_to``)
        are dropped as late.
        """
        if len(stamps) == 0:
            return 0
        keep, n_nan, n_order = accept_mask(stamps, values, self.last_stamp)
        self.stats["dropped_nonfinite"] += n_nan
        self.stats["dropped_out_of_order"] += n_order
        if horizon > -np.inf:
            late = keep & (stamps <= horizon)
            n_late = int(np.count_nonzero(late))
            if n_late:
                # a late sample still advances the order watermark (it was seen in order)
                self.stats["dropped_late"] += n_late
                self.last_stamp = max(self.last_stamp, float(stamps[late].max()))
                keep &= ~late
        m = int(np.count_nonzero(keep))
        if m == 0:
            return 0
        if m == len(stamps):
            s, v = stamps, values
        else:
            s, v = stamps[keep], values[keep]
        need = self.n + m
        if need > len(self._stamps):
            cap = max(need, 2 * len(self._stamps))
            ns = np.empty(cap)
            nv = np.empty((cap, self.width))
            ns[:self.n] = self._stamps[:self.n]
            nv[:self.n] = self._values[:self.n]
            self._stamps, self._values = ns, nv
        self._stamps[self.n:need] = s
        self._values[self.n:need] = v.reshape(m, self.width)
        self.n = need
        if self.first_stamp is None:
            self.first_stamp = float(s[0])
        self.last_stamp = float(s[-1])
        self.stats["accepted"] += m
        if self.n > self.max_samples:
            self.discard_before(self.n - self.max_samples, overflow=True)
        return m

    def discard_before(self, local_index, overflow=False):
        """Forget rows ``[0, local_index)`` (they are no longer needed)."""
        k = int(min(max(local_index, 0), self.n))
        if k == 0:
            return
        rest = self.n - k
        self._stamps[:rest] = self._stamps[k:self.n].copy()
        self._values[:rest] = self._values[k:self.n].copy()
        self.n = rest
        self.offset += k
        if overflow:
            self.stats["overflow"] += k

    def sample(self, ticks, average):
        """Zero-order-hold (optionally averaged) values at ``ticks``; also returns the
        local index of the sample held at the last tick."""
        idx = np.searchsorted(self.stamps, ticks, side="right") - 1
        idx = np.maximum(idx, 0)  # only reachable after an overflow discard
        return windowed_mean(self.values, idx, idx + self.offset, average), int(idx[-1])
