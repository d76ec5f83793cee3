"""Anomaly identification by the forward gradient (paper, "Anomaly Identification").

For a node's nominal model ``Π_s`` and ``n`` nominal executions, the
log-likelihood gradient of every execution gives ``∇L_min``, ``∇L_max`` and
``∇L_range``; an execution is flagged at the first ``t`` (after a short warm-up)
with ``∇L_t < threshold``.

The gradient is taken over a short window of ``w`` steps,
``∇L_t = (L_t − L_{t−w}) / w`` (the mean per-step log-likelihood of the last ``w``
rows; ``w = 1`` is the paper's one-step difference).  At 200 Hz a one-step gradient
is dominated by single noisy readings, so the paper's ``min − range/2`` rule is set
by the worst nominal spike and misses sustained but moderate anomalies; a window of
0.1 s (``w = 20``) keeps the onset delay below the window length while averaging
those spikes away (measured in docs/introspection.md).  Threshold rules are
objects (:class:`PaperRule` — ``∇L_min − ∇L_range / 2`` — and
:class:`QuantileRule` — a calibrated per-step false-alarm rate), so others can be
plugged in.
"""

import numpy as np

from ..errors import ConfigError, DataError

__all__ = ["ThresholdRule", "PaperRule", "QuantileRule", "rule_from_dict", "nominal_gradients", "windowed_gradient", "blind_steps",
           "ForwardGradientDetector", "MIN_NOMINAL_RUNS"]

MIN_NOMINAL_RUNS = 7   # the paper trains every nominal model from >= 7 executions


class ThresholdRule:
    name = "rule"

    def threshold(self, gradients):
        """Threshold from a list of nominal ∇L arrays (warm-up steps already removed)."""
        raise NotImplementedError

    def to_dict(self):
        return {"name": self.name}


class PaperRule(ThresholdRule):
    """``∇L_min − ∇L_range / 2`` over all nominal steps (the paper's rule)."""

    name = "paper"

    def threshold(self, gradients):
        g = np.concatenate(gradients)
        lo, hi = float(g.min()), float(g.max())
        return lo - (hi - lo) / 2.0


class QuantileRule(ThresholdRule):
    """The ``q``-quantile of nominal per-step gradients minus ``margin`` × their IQR."""

    name = "quantile"

    def __init__(self, q=1e-3, margin=1.0):
        if not 0.0 <= q < 0.5:
            raise ConfigError(f"QuantileRule: q must be in [0, 0.5), got {q!r}")
        self.q, self.margin = float(q), float(margin)

    def threshold(self, gradients):
        g = np.concatenate(gradients)
        q1, q3 = np.percentile(g, [25, 75])
        return float(np.quantile(g, self.q) - self.margin * (q3 - q1))

    def to_dict(self):
        return {"name": self.name, "q": self.q, "margin": self.margin}


def rule_from_dict(d):
    d = dict(d or {"name": "paper"})
    name = d.pop("name", "paper")
    if name == "paper":
        return PaperRule()
    if name == "quantile":
        return QuantileRule(**d)
    raise ConfigError(f"unknown threshold rule {name!r}; known: 'paper', 'quantile'")


#: floor for a non-finite one-step gradient inside the window (a reading no state explains)
_GRAD_FLOOR = -1e12


def _finite(grad):
    """One-step gradients with NaN / -inf (a reading no state explains) at the floor."""
    return np.nan_to_num(np.asarray(grad, dtype=float), nan=_GRAD_FLOOR, neginf=_GRAD_FLOOR, posinf=-_GRAD_FLOOR)


def windowed_gradient(grad, window):
    """``(L_t − L_{t−w}) / w`` from one-step gradients (shorter windows at the start)."""
    g = _finite(grad)
    w = int(window)
    if w <= 1:
        return g
    c = np.concatenate([[0.0], np.cumsum(g)])
    idx = np.arange(1, len(g) + 1)
    lo = np.maximum(idx - w, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def blind_steps(warmup, window):
    """Rows of a node execution that are never flagged: the warm-up, then a full window
    (a window that still holds start-up steps is not the statistic the threshold is for)."""
    return int(warmup) + int(window) - 1


def nominal_gradients(model, sequences, warmup, window=1):
    """Windowed ∇L_t of each nominal sequence (steps ``blind_steps..T-1``) under ``model``."""
    out = []
    skip = blind_steps(warmup, window)
    for i, seq in enumerate(sequences):
        seq = np.asarray(seq, dtype=float)
        if len(seq) <= skip + 1:
            raise DataError(f"nominal sequence {i} has {len(seq)} steps; needs more than warm-up {warmup} "
                            f"+ gradient window {window}")
        g = windowed_gradient(model.forward_gradient(seq)[0], window)
        out.append(g[skip:])
    return out


class ForwardGradientDetector:
    """Online detector for one node: feed feature rows, get the first flag.

    Parameters
    ----------
    model : IntrospectionHMM (fitted)
    threshold : float
    warmup : int
        Steps ignored after (re)start: ``∇L_1 = L_1`` is not a gradient and the
        first steps carry the start-up transient.  The first flag can come at
        ``warmup + window`` steps (:func:`blind_steps`).
    window : int
        Steps ``w`` of the gradient window (1 = the paper's one-step gradient).
    nominal_range : (float, float) or None
        ``(∇L_min, ∇L_max)`` of the nominal runs the paper's rule set ``threshold`` from (None:
        unknown, e.g. another rule or an old bundle): what :meth:`relaxed` needs.
    """

    def __init__(self, model, threshold, warmup=5, window=1, nominal_range=None):
        if int(window) < 1:
            raise ConfigError(f"gradient window must be >= 1 step, got {window!r}")
        if nominal_range is not None:
            lo, hi = (float(v) for v in nominal_range)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ConfigError(f"nominal gradient range must be two finite numbers lo <= hi, got {nominal_range!r}")
            nominal_range = (lo, hi)
        self.nominal_range = nominal_range
        self.model = model
        self.threshold = float(threshold)
        self.warmup = int(warmup)
        self.window = int(window)
        self._blind = blind_steps(warmup, window)
        self._filter = model.online_filter()
        self._ring = np.zeros(self.window)
        self.t = 0
        self.flagged_at = None          # step index of the first flag since reset

    @classmethod
    def fit(cls, model, nominal_sequences, rule=None, warmup=5, min_runs=MIN_NOMINAL_RUNS, window=1):
        if len(nominal_sequences) < min_runs:
            raise DataError(f"a nominal model needs >= {min_runs} nominal runs (the paper's rule), "
                            f"got {len(nominal_sequences)}")
        grads = nominal_gradients(model, nominal_sequences, warmup, window)
        rule = rule or PaperRule()
        span = None
        if isinstance(rule, PaperRule):           # what relaxed() needs to re-apply the rule
            g = np.concatenate(grads)
            span = (float(g.min()), float(g.max()))
        return cls(model, rule.threshold(grads), warmup, window, nominal_range=span)

    def conservative(self, factor=0.5, demonstration=None):
        """A fresh detector on the same model for an adaptive node without a nominal model of
        its own (docs/recovery.md, "Introspection of an adaptive node"): the paper's rule, min ∇L
        minus ``factor`` (1/2) of the range, applied to the one ``demonstration`` (the feature
        rows recorded while the operator demonstrated the node -- its motion is not this
        node's, and the model must not flag the difference), never above this node's own
        threshold and at least ``factor * |threshold|`` below the lower of the two.  Without a
        demonstration: ``threshold - factor * |threshold|``.  Only a much larger drop -- a
        collision, a slip -- still flags."""
        if not (factor >= 0.0 and np.isfinite(factor)):
            raise ConfigError(f"conservative factor must be a finite number >= 0, got {factor!r}")
        base, margin = self.threshold, float(factor) * abs(self.threshold)
        if demonstration is not None and len(demonstration) > blind_steps(self.warmup, self.window) + 1:
            grads = nominal_gradients(self.model, [demonstration], self.warmup, self.window)[0]
            grads = grads[np.isfinite(grads)]
            if len(grads):
                base = min(base, float(grads.min()))
                margin = max(margin, float(factor) * float(grads.max() - grads.min()))
        return self.with_threshold(base - margin)

    def with_threshold(self, threshold):
        """A fresh detector on the same model with another threshold (an adaptive node's
        conservative one).  With a nominal range it keeps ``∇L_max`` and takes the ``∇L_min``
        for which the paper's rule gives ``threshold`` (``(2 threshold + ∇L_max) / 3``), so that
        :meth:`relaxed` works on it the same way."""
        span = None
        if self.nominal_range is not None and float(threshold) <= self.nominal_range[1]:
            hi = self.nominal_range[1]
            span = ((2.0 * float(threshold) + hi) / 3.0, hi)
        return ForwardGradientDetector(self.model, float(threshold), self.warmup, self.window, nominal_range=span)

    def relaxed(self, score):
        """The detector after a flag at statistic ``score`` was judged a false alarm (the
        classifier's false-alarm class, the critic resumed it): the paper's rule re-applied with
        that execution as one more nominal run -- ``∇L_min`` becomes ``min(∇L_min, score)``, so
        the threshold is ``min(threshold, ∇L_min' - (∇L_max - ∇L_min') / 2)`` (the execution's
        own maximum is not known; it is taken as not above ``∇L_max``, the smaller step).
        Returns a new detector (its running state carried over) or None when the rule cannot be
        re-applied: no nominal range (another rule, an old bundle) or a non-finite score."""
        if self.nominal_range is None or not np.isfinite(score):
            return None
        lo, hi = self.nominal_range
        lo = min(lo, float(score))
        new = ForwardGradientDetector(self.model, min(self.threshold, lo - (hi - lo) / 2.0), self.warmup,
                                      self.window, nominal_range=(lo, hi))
        new._filter, new._ring, new.t, new.flagged_at = self._filter, self._ring, self.t, self.flagged_at
        return new

    def reset(self):
        self._filter.reset()
        self._ring[:] = 0.0
        self.t = 0
        self.flagged_at = None

    def step(self, x):
        """Consume one row; returns (windowed ∇L_t, flagged_now)."""
        self._filter.step(np.asarray(x, dtype=float))
        g1 = self._filter.grad
        if not np.isfinite(g1):
            g1 = float(_finite(g1))
        self._ring[self.t % self.window] = g1
        self.t += 1
        g = float(self._ring.sum() / min(self.t, self.window))     # unfilled slots are still 0
        flag = self.t > self._blind and self.flagged_at is None and g < self.threshold
        if flag:
            self.flagged_at = self.t - 1
        return g, bool(flag)

    def run(self, X):
        """Batch twin of :meth:`step` over a whole sequence: (gradients, first flag index or None)."""
        self.reset()
        grads = np.empty(len(X))
        for i, x in enumerate(np.asarray(X, dtype=float)):
            grads[i], _ = self.step(x)
        return grads, self.flagged_at
