"""Introspection inside the batch runner's process: the feature node and the classification
service of the ROS graph, as one object fed with the simulator's sensor batches.

The same code paths as over ROS: :class:`~.features.FeatureStream` turns batches into rows,
rows are labelled with the node active at their stamp (:func:`~.online.node_ids_at` on the
robot's tag log, the feature node's rule), :class:`~.online.NodeSwitchingDetector` scores them
and every flag goes to a :class:`~smach_recovery.task.anomaly.FlagWatch` (which makes the robot
hold at once).  :meth:`InProcessIntrospection.classify` waits -- in simulated time, the robot
holding -- until the post-window is in, then scores the ±window with the class models
(:meth:`~.classifier.AnomalyClassifier.classify`, the service's scoring) and checks whether the
node's detector statistic has returned above its threshold (:func:`end_statistic`).

No ROS.
"""

import numpy as np

from ..task.anomaly import AnomalyFlag, ClassificationError, ClassifiedAnomaly
from .features import FeatureStream, default_spec
from .online import NodeSwitchingDetector, node_ids_at

__all__ = ["InProcessIntrospection", "end_statistic"]


def end_statistic(detector, X, tail):
    """The detector statistic at the end of ``X`` (rows of one node, filter started fresh at the
    first row) and whether it is at or above the threshold: the mean windowed ∇L over the last
    ``tail`` rows.  ``(value, returned)``; ``(nan, False)`` when ``X`` is too short for the
    detector's warm-up."""
    X = np.asarray(X, dtype=float)
    if len(X) <= detector.warmup + detector.window + tail:
        return float("nan"), False
    grads, _ = detector.run(X)
    value = float(np.mean(grads[-int(tail):]))
    return value, bool(value >= detector.threshold)


class InProcessIntrospection:
    """Feature rows, flags and classification for one batch trial.

    Parameters
    ----------
    bundle : IntrospectionBundle
    robot : SimRobot
        Its ``tag_log`` labels the rows; its ``wait`` lets sim time pass while classifying.
    watch : FlagWatch or None
        Receives every flag.
    rate : float or None
        Feature rate (default: the settings file's).
    min_flag_gap : float
        s between reported flags (the feature node's default).
    return_tail : float
        s at the end of the post-window over which :func:`end_statistic` averages.
    max_wait : float
        Longest sim time a classification waits for its post-window.
    """

    def __init__(self, bundle, robot, watch=None, rate=None, min_flag_gap=1.0, return_tail=0.25, max_wait=10.0):
        self.bundle = bundle
        self.robot = robot
        self.watch = watch
        self.spec = default_spec(rate)
        self.stream = FeatureStream(self.spec)
        self.detector = NodeSwitchingDetector(bundle.detectors, min_flag_gap)
        self.pre, self.post = bundle.window
        self.return_tail = float(return_tail)
        self.max_wait = float(max_wait)
        self._t, self._X, self._n = [], [], []
        self.flags = []                    # every AnomalyFlag raised, in order
        self.classified = []               # (flag, ClassifiedAnomaly) of every classification, in order
        self._tags_len, self._tag_t, self._tag_v = -1, None, None
        self.collector = None              # an adaptive_detectors.ExecutionCollector, or None

    # ------------------------------------------------------------------ the feature node's part
    def on_batch(self, batch, _tag=None):
        self.stream.push_batch(batch)
        rows = self.stream.poll()
        if not len(rows.t):
            return
        log = self.robot.tag_log
        if len(log) != self._tags_len:            # the tag log only grows: rebuild on a change only
            self._tags_len = len(log)
            self._tag_t = np.array([c[0] for c in log], float)
            self._tag_v = np.array([c[1] for c in log], np.int64)
        nodes = node_ids_at(self._tag_t, self._tag_v, rows.t)
        self._t.append(rows.t)
        self._X.append(rows.X)
        self._n.append(nodes)
        for t, x, n in zip(rows.t, rows.X, nodes):
            f = self.detector.step(float(t), x, int(n))
            if self.collector is not None:
                self.collector.push(x, int(n), f is not None)
            if f is not None:
                flag = AnomalyFlag(f.stamp, f.node, f.score, f.threshold)
                self.flags.append(flag)
                if self.watch is not None:
                    self.watch.post(flag)

    def rows(self):
        """``(t, X, node)`` of every row so far."""
        if not self._t:
            return np.empty(0), np.empty((0, self.spec.dim)), np.empty(0, dtype=np.int64)
        if len(self._t) > 1:
            self._t, self._X, self._n = [np.concatenate(self._t)], [np.concatenate(self._X)], [np.concatenate(self._n)]
        return self._t[0], self._X[0], self._n[0]

    def newest_stamp(self):
        return float(self._t[-1][-1]) if self._t else -np.inf

    def adopt(self, node_id, parent_id, factor=0.5, threshold=None, demonstration=None):
        """Watch adaptive node ``node_id`` with node ``parent_id``'s model and a conservative
        threshold: ``threshold`` if given (a stored one), else
        :meth:`~.detector.ForwardGradientDetector.conservative` of the parent's detector on the
        ``demonstration`` rows.  Returns the threshold, or None when the parent has no detector
        either (the node then runs unwatched) or the node has its own."""
        parent = self.bundle.detectors.get(int(parent_id))
        if parent is None or int(node_id) in self.bundle.detectors:
            return None
        det = parent.with_threshold(threshold) if threshold is not None else parent.conservative(factor, demonstration)
        self.detector.detectors[int(node_id)] = det
        return det.threshold

    def learn_adaptive_detectors(self, trainer, is_adaptive):
        """Give adaptive nodes (``is_adaptive(node_id)``) their own detector once ``trainer``
        (:class:`~.adaptive_detectors.AdaptiveDetectorTrainer`) has enough nominal executions of
        them; the ones already in its store are used at once."""
        from .adaptive_detectors import ExecutionCollector

        self.detector.detectors.update(trainer.load_trained())

        def on_execution(node_id, X):
            det = trainer.add_execution(node_id, X)
            if det is not None:
                self.detector.detectors[int(node_id)] = det
        self.collector = ExecutionCollector(lambda n: n not in trainer.trained and is_adaptive(n), on_execution)

    def accept_false_alarm(self, flag):
        """``flag`` was a false alarm (the critic resumed it): its node's detector re-applies the
        paper's rule with that execution as one more nominal run
        (:meth:`~.online.NodeSwitchingDetector.accept_false_alarm`).  Returns ``(old, new)``
        threshold or None (no detector for the node, or no nominal range in the bundle)."""
        return self.detector.accept_false_alarm(int(flag.node_id), float(flag.score))

    def rows_of(self, node_id):
        """Feature rows (X) of the last contiguous run of ``node_id`` (e.g. the teaching tag)."""
        _t, X, nodes = self.rows()
        idx = np.flatnonzero(nodes == int(node_id))
        if not len(idx):
            return X[:0]
        gaps = np.flatnonzero(np.diff(idx) > 1)
        start = idx[gaps[-1] + 1] if len(gaps) else idx[0]
        return X[start:idx[-1] + 1]

    # ------------------------------------------------------------------ the classification service's part
    def classify(self, flag: AnomalyFlag) -> ClassifiedAnomaly:
        if self.bundle.classifier is None:
            raise ClassificationError("the introspection bundle has no class models")
        t0 = float(flag.stamp)
        end = t0 + self.post
        waited = 0.0
        while self.newest_stamp() < end - 1e-9:
            if waited >= self.max_wait:
                raise ClassificationError(f"the post-window of the flag at {t0:.3f} s did not arrive within "
                                          f"{self.max_wait:.1f} s")
            self.robot.wait(0.05)
            waited += 0.05
        t, X, nodes = self.rows()
        sel = (t >= t0 - self.pre - 1e-9) & (t <= end + 1e-9)
        if sel.sum() < 2:
            raise ClassificationError(f"the window [{t0 - self.pre:.3f}, {end:.3f}] s holds {int(sel.sum())} rows")
        c = self.bundle.classifier.classify(X[sel])
        # the node's statistic, its filter started where the node's rows start inside the window
        value, returned = float("nan"), False
        # the live detector (a node relaxed after a false alarm judges the return by its threshold now)
        det = self.detector.detectors.get(int(flag.node_id)) or self.bundle.detectors.get(int(flag.node_id))
        if det is not None:
            own = np.flatnonzero(sel & (nodes == int(flag.node_id)))
            if len(own):
                first = own[0]
                rows = X[first:np.flatnonzero(sel)[-1] + 1]
                value, returned = end_statistic(det, rows, max(1, int(round(self.return_tail * self.spec.rate))))
        result = ClassifiedAnomaly(label=c.label, confidence=float(c.confidence), best_label=c.best_label,
                                   signal_returned=returned, end_score=None if not np.isfinite(value) else value,
                                   window_rows=int(sel.sum()), window=(t[sel].copy(), X[sel].copy()),
                                   latency=float(self.robot.sim.time - t0))
        self.classified.append((flag, result))
        return result
