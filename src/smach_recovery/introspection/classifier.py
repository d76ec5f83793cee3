"""Anomaly classification by maximum log-likelihood over per-class models, with an
open-set ``unknown`` answer (paper, "Anomaly Classification"; its wished-for novelty
detection).

Each class model scores the ±window; the label is the arg-max.  The confidence is
the posterior of the winner under equal priors, with the log-likelihoods tempered
per step (``loglik / T``) so that a long window does not make every decision look
certain.  A window whose best per-step log-likelihood is below what the winning
class's own training windows reached (its ``floor``) is ``unknown``.
"""

from dataclasses import dataclass
from typing import Dict, List

import numpy as np
from scipy.special import logsumexp

from ..errors import DataError

__all__ = ["Classification", "AnomalyClassifier", "ClassificationSession", "UNKNOWN"]

UNKNOWN = "unknown"


@dataclass
class Classification:
    label: str
    confidence: float
    labels: List[str]
    logliks: List[float]          # total log-likelihood of the window per class
    per_step: List[float]         # the same per step
    best_label: str               # the arg-max even when the answer is unknown


class AnomalyClassifier:
    """``models``: label -> fitted IntrospectionHMM; ``floors``: label -> per-step loglik floor."""

    def __init__(self, models: Dict[str, object], floors: Dict[str, float] = None):
        if not models:
            raise DataError("AnomalyClassifier needs at least one class model")
        self.labels = sorted(models)
        self.models = dict(models)
        self.floors = {k: float(v) for k, v in (floors or {}).items()}

    @staticmethod
    def floor_from_training(model, windows, quantile=0.0, margin=3.0, nats_per_feature=0.5):
        """Per-step loglik floor: the lowest (or ``quantile``) of the class's own training
        windows, minus the larger of ``margin`` × their spread (IQR) and
        ``nats_per_feature`` × D.  Training windows score optimistically under a model fit
        on them, hence the generous, scale-free margin: the floor is meant to catch the
        grossly unfamiliar (on average every feature ``e^0.5`` times less likely than in
        the worst training window), not the merely unusual."""
        windows = [np.asarray(w, float) for w in windows]
        per_step = np.array([model.score(w) / len(w) for w in windows])
        q1, q3 = np.percentile(per_step, [25, 75])
        slack = max(margin * (q3 - q1), nats_per_feature * windows[0].shape[1])
        return float(np.quantile(per_step, quantile) - slack)

    def classify(self, X):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or len(X) < 2:
            raise DataError(f"classification window must be (T >= 2, D), got shape {X.shape}")
        ll = np.array([float(self.models[k].score(X)) for k in self.labels])
        return self._decide(ll, len(X))

    def session(self):
        """An incremental scoring of one window: feed its rows as they arrive, then ask
        :meth:`ClassificationSession.result` (equal to :meth:`classify` on all rows)."""
        return ClassificationSession(self)

    def _decide(self, ll, T):
        ll = np.where(np.isfinite(ll), ll, -1e300)
        per_step = ll / T
        post = np.exp(per_step - logsumexp(per_step))
        i = int(np.argmax(ll))
        best = self.labels[i]
        label = best
        floor = self.floors.get(best)
        if floor is not None and per_step[i] < floor:
            label = UNKNOWN
        return Classification(label, float(post[i]), list(self.labels), ll.tolist(), per_step.tolist(), best)


class ClassificationSession:
    """Scores a window chunk by chunk with every class model (batch emission kernels and a
    continued forward recursion: :class:`~smach_recovery.hmm.forward.ChunkScorer`), so a
    service does the work while it waits for the post-window; the result equals
    :meth:`AnomalyClassifier.classify` on all rows to rounding."""

    def __init__(self, classifier):
        self.classifier = classifier
        self._scorers = [classifier.models[k].chunk_scorer() for k in classifier.labels]
        self.rows = 0

    def feed(self, X):
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2 or len(X) == 0:
            return self
        if not np.all(np.isfinite(X)):
            raise DataError("classification rows must be finite")
        for s in self._scorers:
            s.feed(X)
        self.rows += len(X)
        return self

    def result(self):
        if self.rows < 2:
            raise DataError(f"classification window must have >= 2 rows, got {self.rows}")
        ll = np.array([float(s.L) for s in self._scorers])
        return self.classifier._decide(ll, self.rows)
