"""Anomaly classification by maximum log-likelihood over per-class models, with an
open-set ``unknown`` answer (paper, "Anomaly Classification"; its wished-for novelty
detection).

Each class model scores the ±window; the score of class ``k`` is its per-step
log-likelihood ``s_k = loglik_k / T``.  Without a calibration the label is the
arg-max of ``s_k`` (the paper's rule).  With a :class:`Calibration` -- a scale
``beta`` and one offset per class, fitted on *cross-fitted* scores (every training
window scored by class models that did not see it, :func:`cross_fit_scores`) -- the
decision is the arg-max of ``beta * s_k + b_k`` and the confidence is its softmax.
The offsets correct what a plain arg-max gets wrong systematically on held-out
windows: a class fitted on few, similar windows (an empty grasp) scores every window
of its node well, while a broad class (a human collision during any skill) scores
its own windows lower per step.

Open set: a class *explains* a window when the window's per-step score reaches the
class's ``floor`` (the lowest score of the class's own held-out windows minus a
scale-free slack, :meth:`AnomalyClassifier.floor_from_scores`).  The label is the best
class among those that explain the window; a window no class explains is ``unknown``.

Scored rows: with ``scored_rows`` a window's score is ``log p(x_{s:T} | x_{0:s})`` of its last
``scored_rows`` rows given the rows before them (the post-window and ``window.score_lead`` s
before the stamp; the forward filter still runs over the whole window), per step over the scored
rows: the classes are told apart by the anomaly, not by the skill that ran before it
(docs/realdata.md, "Scoring the anomaly, not the skill").  ``None``: the whole window.

False alarms: a bundle may hold the class ``FP`` (:data:`FALSE_POSITIVE`, the real recordings'
``false_positive``): windows of flags raised in nominal executions, where nothing happened.
When it wins with at least :data:`FALSE_ALARM_MIN_CONFIDENCE` of the posterior, the answer is
``unknown`` too (``best_label`` says ``FP``): the flag was a false alarm, not an anomaly of any
class, and the robot resumes.  Below that, the label is the best anomaly class that explains
the window: the costs are not symmetric -- re-enacting after a false alarm costs a few seconds,
resuming after a real collision ignores it.
"""

from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np
from scipy.special import logsumexp

from ..errors import DataError

__all__ = ["Classification", "Calibration", "AnomalyClassifier", "ClassificationSession", "UNKNOWN", "FALSE_POSITIVE",
           "cross_fit_scores", "fit_calibration", "fit_false_alarm_confidence", "CALIBRATION_PRIOR_SD",
           "MAX_FALSE_RESUME_RATE", "window_loglik", "scored_start", "score_from"]

UNKNOWN = "unknown"
#: the class of windows of flags in nominal executions (a false alarm): its win answers UNKNOWN
FALSE_POSITIVE = "FP"
#: the FP class's posterior below which its win is not trusted (the best anomaly class answers),
#: for a bundle whose calibration did not learn its own (:func:`fit_false_alarm_confidence`): on
#: the hand-written world's fixture windows the HC windows FP won had 0.42-0.78 (13 of 14 below
#: 0.7), the false alarms it won a median of 0.75 (docs/recovery.md)
FALSE_ALARM_MIN_CONFIDENCE = 0.7
#: the share of held-out real anomaly windows a bundle's learned FP confidence may resume (a
#: resumed collision is ignored; a re-enacted false alarm costs a re-run of the node)
MAX_FALSE_RESUME_RATE = 0.02


@dataclass
class Classification:
    label: str
    confidence: float
    labels: List[str]
    logliks: List[float]          # total log-likelihood of the window per class
    per_step: List[float]         # the same per step
    best_label: str               # the arg-max even when the answer is unknown
    scores: List[float] = field(default_factory=list)    # the decision scores (calibrated if any)
    explained_by: List[str] = field(default_factory=list)  # classes whose floor the window reaches


#: prior standard deviation (nats per step) of the calibration offsets: weak -- a
#: systematic per-step bias of a few nats is what is being corrected
CALIBRATION_PRIOR_SD = 2.0


@dataclass
class Calibration:
    """``beta * per_step_loglik + offsets[label]`` -> decision score (softmax -> confidence)."""

    scale: float
    offsets: Dict[str, float]
    info: dict = field(default_factory=dict)

    def to_dict(self):
        return {"scale": float(self.scale), "offsets": {k: float(v) for k, v in sorted(self.offsets.items())},
                **self.info}

    @classmethod
    def from_dict(cls, d):
        if not isinstance(d, dict) or "scale" not in d or "offsets" not in d:
            raise DataError(f"calibration must be a dict with 'scale' and 'offsets', got {d!r}")
        try:
            scale = float(d["scale"])
            offsets = {str(k): float(v) for k, v in dict(d["offsets"]).items()}
        except (TypeError, ValueError) as exc:
            raise DataError(f"calibration scale and offsets must be numbers, got {d!r} ({exc})") from None
        if not (np.isfinite(scale) and scale > 0) or not all(np.isfinite(v) for v in offsets.values()):
            raise DataError(f"calibration scale must be > 0 and offsets finite, got {d!r}")
        return cls(scale, offsets, {k: v for k, v in d.items() if k not in ("scale", "offsets")})


class AnomalyClassifier:
    """``models``: label -> fitted IntrospectionHMM; ``floors``: label -> per-step loglik
    floor; ``calibration``: a :class:`Calibration` (or its dict) or None."""

    def __init__(self, models: Dict[str, object], floors: Dict[str, float] = None,
                 calibration: Optional[Calibration] = None, false_alarm_min_confidence=None,
                 scored_rows: Optional[int] = None):
        if not models:
            raise DataError("AnomalyClassifier needs at least one class model")
        if scored_rows is not None and (isinstance(scored_rows, bool) or int(scored_rows) != scored_rows
                                        or int(scored_rows) < 2):
            raise DataError(f"scored_rows must be an integer >= 2 or None (the whole window), got {scored_rows!r}")
        self.scored_rows = None if scored_rows is None else int(scored_rows)
        self.labels = sorted(models)
        self.models = dict(models)
        self.floors = {k: float(v) for k, v in (floors or {}).items()}
        if isinstance(calibration, dict):
            calibration = Calibration.from_dict(calibration)
        if calibration is not None and sorted(calibration.offsets) != self.labels:
            raise DataError(f"calibration offsets are for {sorted(calibration.offsets)}, the models for {self.labels}")
        self.calibration = calibration
        if false_alarm_min_confidence is None:     # the bundle's learned one, else the constant
            false_alarm_min_confidence = (calibration.info.get("false_alarm_min_confidence", FALSE_ALARM_MIN_CONFIDENCE)
                                          if calibration is not None else FALSE_ALARM_MIN_CONFIDENCE)
        self.false_alarm_min_confidence = false_alarm_min_confidence

    @property
    def false_alarm_min_confidence(self):
        """The FP posterior at which a flag is answered as a false alarm (``unknown``)."""
        return self._false_alarm_min_confidence

    @false_alarm_min_confidence.setter
    def false_alarm_min_confidence(self, value):
        tau = float(value)
        if not 0.0 <= tau <= 1.0:
            raise DataError(f"false_alarm_min_confidence must be in [0, 1], got {value!r}")
        self._false_alarm_min_confidence = tau

    @staticmethod
    def floor_from_scores(per_step, dim, quantile=0.0, margin=3.0, nats_per_feature=0.5):
        """Per-step loglik floor from the class's own windows' per-step scores: their lowest
        (or ``quantile``) minus the larger of ``margin`` × their spread (IQR) and
        ``nats_per_feature`` × D.  The slack is generous and scale-free: the floor is meant to
        catch the grossly unfamiliar (on average every feature ``e^0.5`` times less likely
        than in the worst of the class's windows), not the merely unusual."""
        per_step = np.asarray(per_step, float)
        per_step = per_step[np.isfinite(per_step)]
        if per_step.size == 0:
            raise DataError("a floor needs at least one finite window score")
        q1, q3 = np.percentile(per_step, [25, 75])
        slack = max(margin * (q3 - q1), nats_per_feature * int(dim))
        return float(np.quantile(per_step, quantile) - slack)

    @classmethod
    def floor_from_training(cls, model, windows, scored_rows=None, **kw):
        """:meth:`floor_from_scores` of the windows scored by ``model`` (scores of windows the
        model was fitted on are optimistic; prefer held-out scores, :func:`cross_fit_scores`)."""
        windows = [np.asarray(w, float) for w in windows]
        per_step = np.array([ll / n for ll, n in (window_loglik(model, w, scored_rows) for w in windows)])
        return cls.floor_from_scores(per_step, windows[0].shape[1], **kw)

    def classify(self, X):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or len(X) < 2:
            raise DataError(f"classification window must be (T >= 2, D), got shape {X.shape}")
        scored = [window_loglik(self.models[k], X, self.scored_rows) for k in self.labels]
        return self._decide(np.array([ll for ll, _ in scored]), scored[0][1])

    def session(self):
        """An incremental scoring of one window: feed its rows as they arrive, then ask
        :meth:`ClassificationSession.result` (equal to :meth:`classify` on all rows)."""
        return ClassificationSession(self)

    def decision_scores(self, per_step):
        per_step = np.asarray(per_step, float)
        if self.calibration is None:
            return per_step.copy()
        b = np.array([self.calibration.offsets[k] for k in self.labels])
        return self.calibration.scale * per_step + b

    def _decide(self, ll, T):
        ll = np.where(np.isfinite(ll), ll, -1e300)
        per_step = ll / T
        z = self.decision_scores(per_step)
        post = np.exp(z - logsumexp(z))
        explained = np.array([per_step[i] >= self.floors.get(k, -np.inf) for i, k in enumerate(self.labels)])
        best_i = int(np.argmax(z))
        if explained.any():
            i = int(np.flatnonzero(explained)[np.argmax(z[explained])])
            label = self.labels[i]
            if label == FALSE_POSITIVE:
                others = explained & (np.array(self.labels) != FALSE_POSITIVE)
                if post[i] >= self.false_alarm_min_confidence or not others.any():
                    label = UNKNOWN            # a false alarm (or, unsure and no anomaly class fits: unknown)
                else:                          # not sure enough to ignore it: the best anomaly class
                    i = int(np.flatnonzero(others)[np.argmax(z[others])])
                    label = self.labels[i]
        else:
            i, label = best_i, UNKNOWN
        return Classification(label, float(post[i]), list(self.labels), ll.tolist(), per_step.tolist(),
                              self.labels[best_i], z.tolist(), [k for k, e in zip(self.labels, explained) if e])


class ClassificationSession:
    """Scores a window chunk by chunk with every class model (batch emission kernels and a
    continued forward recursion: :class:`~smach_recovery.hmm.forward.ChunkScorer`), so a
    service does the work while it waits for the post-window; the result equals
    :meth:`AnomalyClassifier.classify` on all rows to rounding."""

    def __init__(self, classifier):
        self.classifier = classifier
        self._scorers = [classifier.models[k].chunk_scorer() for k in classifier.labels]
        self.rows = 0

    def feed(self, X, t=None):
        """Score rows ``X (n, D)``; ``t (n,)``: their stamps, named in the error about a bad row."""
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2 or len(X) == 0:
            return self
        finite = np.isfinite(X)
        if not finite.all():
            i = int(np.flatnonzero(~finite.all(axis=1))[0])
            where = (f"the row stamped {float(np.asarray(t, float).reshape(-1)[i]):.6f}" if t is not None
                     else f"row {self.rows + i} of the window")
            raise DataError(f"classification rows must be finite: {where} has "
                            f"{X[i][~finite[i]].tolist()} in columns {np.flatnonzero(~finite[i]).tolist()}")
        for s in self._scorers:
            s.feed(X)
        self.rows += len(X)
        return self

    def result(self):
        if self.rows < 2:
            raise DataError(f"classification window must have >= 2 rows, got {self.rows}")
        start = scored_start(self.rows, self.classifier.scored_rows)
        ll = np.array([float(s.L) - (float(s.L_after(start)) if start else 0.0) for s in self._scorers])
        return self.classifier._decide(ll, self.rows - start)


# ---------------------------------------------------------------------------- calibration
def scored_start(T, scored_rows):
    """The first scored row of a ``T``-row window that scores its last ``scored_rows`` rows
    (``None``: row 0)."""
    return 0 if scored_rows is None else max(0, int(T) - int(scored_rows))


def score_from(model, X, start):
    """A model's ``log p(x_{start:} | x_{:start})`` of a window: its forward filter runs over all
    rows, the rows before ``start`` are context (``start = 0``: ``score(X)``).  A model without
    ``score_after`` (a peer's) is scored as ``score(X) - score(X[:start])``, exact for a forward
    filter."""
    if start <= 0:
        return float(model.score(X))
    if hasattr(model, "score_after"):
        return float(model.score_after(X, start))
    return float(model.score(X)) - float(model.score(X[:start]))


def window_loglik(model, X, scored_rows=None):
    """``(log p(x_{s:T} | x_{0:s}), T - s)``: a class model's score of a window and the number of
    rows it scores (:func:`scored_start`)."""
    start = scored_start(len(X), scored_rows)
    return score_from(model, X, start), len(X) - start


def cross_fit_scores(windows, fit, folds=3, seed=0, scored_rows=None, assign=None):
    """Held-out per-step scores of every window under every class.

    ``windows``: label -> list of (T, D); ``fit(seqs, label, fold)`` -> a model with
    ``score(X)``.  The windows of each class are dealt (seeded permutation) into
    ``folds`` folds; for each fold every class model is fitted on the class's windows
    outside it and scores the fold's windows of all classes.  Returns ``(S, y, labels,
    fold_of)``: ``S[i, k]`` the per-step log-likelihood of window ``i`` under class
    ``k``'s model that did not see it, ``y[i]`` its class index, ``fold_of[i]`` its fold.
    Needs every class to have at least ``folds`` windows (``folds >= 2``).  ``scored_rows``: as
    the classifier scores (:func:`window_loglik`).  ``assign``: label -> fold index (0 ..
    ``folds - 1``) of each of its windows, the folds chosen by the caller (e.g. by recording, so
    that windows of one world never fall on both sides); ``seed`` is then unused, and a fold
    without training windows of a class is an error naming it.
    """
    labels = sorted(windows)
    folds = int(folds)
    if folds < 2:
        raise DataError(f"cross-fitting needs folds >= 2, got {folds}")
    few = {k: len(v) for k, v in windows.items() if len(v) < max(folds, 2)}
    if few:
        raise DataError(f"cross-fitting with {folds} folds needs >= {folds} windows per class, got {few}")
    if assign is None:
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(7,)))
        assign = {k: rng.permutation(len(windows[k])) % folds for k in labels}
    else:
        assign = {k: np.asarray(assign.get(k, ()), dtype=int) for k in labels}
        for k in labels:
            if assign[k].shape != (len(windows[k]),) or np.any((assign[k] < 0) | (assign[k] >= folds)):
                raise DataError(f"cross-fitting: class {k!r} needs one fold index in 0..{folds - 1} per window "
                                f"({len(windows[k])}), got {assign[k].tolist()}")
            empty = [f for f in range(folds) if np.all(assign[k] == f)]
            if empty:
                raise DataError(f"cross-fitting: class {k!r} has no training window outside fold {empty[0]}")
    rows, y, fold_of = [], [], []
    for f in range(folds):
        models = {k: fit([w for w, a in zip(windows[k], assign[k]) if a != f], k, f) for k in labels}
        for yi, k in enumerate(labels):
            for w, a in zip(windows[k], assign[k]):
                if a == f:
                    w = np.asarray(w, float)
                    rows.append([ll / n for ll, n in (window_loglik(models[m], w, scored_rows) for m in labels)])
                    y.append(yi)
                    fold_of.append(f)
    S = np.array(rows, float)
    return S, np.array(y, int), labels, np.array(fold_of, int)


def _finite_scores(S):
    """A copy of the scores (n, C) with non-finite ones 1000 nats per step below the window's
    worst finite one (a window with none: all 0)."""
    S = np.array(S, float)
    if S.ndim != 2:
        raise DataError(f"scores must be (n windows, C classes), got shape {S.shape}")
    for i in range(len(S)):
        bad = ~np.isfinite(S[i])
        if bad.all():
            S[i] = 0.0
        elif bad.any():
            S[i, bad] = S[i, ~bad].min() - 1000.0
    return S


def fit_calibration(S, y, labels, prior_sd=CALIBRATION_PRIOR_SD):
    """Scale and offsets maximising the held-out conditional log-likelihood
    ``sum_i log softmax(beta * S_i + b)[y_i]`` with a Gaussian prior N(0, prior_sd²) on
    every offset (the scale is free, ``beta > 0``).  Non-finite scores count as 1000 nats
    per step below the window's worst finite one."""
    from scipy.optimize import minimize

    S = _finite_scores(S)
    y = np.asarray(y, int)
    n, C = S.shape
    if n == 0 or C != len(labels) or len(y) != n:
        raise DataError(f"calibration needs scores (n, {len(labels)}) and n labels, got {S.shape}, {len(y)}")
    lam = 1.0 / (2.0 * float(prior_sd) ** 2)
    idx = np.arange(n)

    def nll(theta):
        beta, b = np.exp(theta[0]), theta[1:]
        Z = beta * S + b
        lse = logsumexp(Z, axis=1)
        P = np.exp(Z - lse[:, None])
        f = -(Z[idx, y] - lse).sum() + lam * np.sum(b ** 2)
        G = P.copy()
        G[idx, y] -= 1.0                              # d(-loglik)/dZ
        g_b = G.sum(0) + 2 * lam * b
        g_t = beta * np.sum(G * S)
        return f, np.concatenate([[g_t], g_b])

    res = minimize(nll, np.zeros(C + 1), jac=True, method="L-BFGS-B",
                   bounds=[(-10.0, 5.0)] + [(None, None)] * C)
    beta, b = float(np.exp(res.x[0])), res.x[1:] - res.x[1:].mean()
    Z = beta * S + b
    info = {"windows": int(n), "prior_sd": float(prior_sd),
            "heldout_accuracy_raw": float(np.mean(S.argmax(1) == y)),
            "heldout_accuracy": float(np.mean(Z.argmax(1) == y)),
            "heldout_nll": float(res.fun / n), "converged": bool(res.success)}
    return Calibration(beta, {k: float(v) for k, v in zip(labels, b)}, info)


def fit_false_alarm_confidence(S, y, labels, calibration, max_false_resume=MAX_FALSE_RESUME_RATE):
    """The FP posterior a bundle needs before it resumes: the smallest ``tau`` (0.50-0.99 in 0.01
    steps) at which at most ``max_false_resume`` of the held-out anomaly windows (true label not
    FP) have FP winning with a calibrated posterior >= ``tau``.  ``S`` (n, C): cross-fitted
    per-step scores, ``y``: true label indices.  Returns ``(tau, info)``; ``info`` gives the
    false-resume rate and the share of held-out false alarms resumed at ``tau``."""
    if FALSE_POSITIVE not in labels:
        raise DataError(f"no {FALSE_POSITIVE} class among {list(labels)}")
    if not 0.0 <= float(max_false_resume) < 1.0:
        raise DataError(f"max_false_resume must be in [0, 1), got {max_false_resume!r}")
    S = _finite_scores(S)
    y = np.asarray(y, int)
    b = np.array([calibration.offsets[k] for k in labels])
    Z = calibration.scale * S + b
    P = np.exp(Z - logsumexp(Z, axis=1, keepdims=True))
    fp = list(labels).index(FALSE_POSITIVE)
    wins = Z.argmax(axis=1) == fp
    anomaly, alarm = y != fp, y == fp
    if not anomaly.any() or not alarm.any():
        raise DataError("the false-alarm confidence needs held-out windows of FP and of an anomaly class")
    grid = np.round(np.arange(0.50, 0.995, 0.01), 2)
    rate = np.array([np.mean(wins[anomaly] & (P[anomaly, fp] >= t)) for t in grid])
    ok = np.flatnonzero(rate <= max_false_resume)
    i = int(ok[0]) if len(ok) else len(grid) - 1
    tau = float(grid[i])
    info = {"false_alarm_min_confidence": tau, "false_alarm_rule": {
        "max_false_resume": float(max_false_resume), "false_resume_rate": float(rate[i]),
        "false_alarms_resumed": float(np.mean(wins[alarm] & (P[alarm, fp] >= tau))),
        "anomaly_windows": int(anomaly.sum()), "false_alarm_windows": int(alarm.sum())}}
    return tau, info

