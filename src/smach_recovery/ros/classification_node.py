"""The anomaly classification service: ±window from the Redis buffer, scored by every class model.

Parameters
----------
Defaults come from the settings file (``config/introspection.yaml``: ``features.rate``,
``buffer``, ``classification``); a ``~param`` that is set overrides its value.

~models_dir : str (required)      an introspection bundle (smach_recovery.introspection.bundle)
~store_dir : str, default ""      the learned task graph's store: flags of its adaptive nodes are classified too
~settings : str, default config/introspection.yaml   introspection settings file
~rate : float                     feature rate of the buffer (Hz)
~redis_host, ~redis_port, ~redis_key   the feature buffer (as the feature_buffer node)
~pre, ~post : float               window before/after the anomaly time (default: the bundle's)
~max_wait : float                 longest wait for the post-window to arrive (s)
~min_coverage : float             fraction of the expected rows the window must hold

Provides
--------
/anomaly_classification (smach_recovery/AnomalyClassification)
~stats (smach_recovery/GetJson): request count; latency (ms) from the post-window being in the
    buffer to the answer, and end-to-end from the clock passing t + post (adds the feature lag)
"""

import json
import math
import os
import threading
import time

import numpy as np
import rospy

from smach_recovery.srv import (AnomalyClassification, AnomalyClassificationResponse, GetJson,
                                GetJsonResponse)

from ..config import check_number, check_string, checked_overrides, nonneg, positive
from ..errors import SmachRecoveryError
from ..introspection import RedisFeatureBuffer
from ..introspection.bundle import IntrospectionBundle
from ..introspection.settings import load_settings
from . import names
from .params import private_params

__all__ = ["ClassificationService", "service_options", "OPTION_CHECKS", "main"]

#: the node's overridable ~params and their checks (defaults: the settings file, the bundle's window)
OPTION_CHECKS = {
    "rate": positive(), "pre": nonneg(), "post": nonneg(), "max_wait": positive(),
    "min_coverage": lambda v, k: check_number(v, k, 0.0, 1.0),
    "redis_host": lambda v, k: check_string(v, k, nonempty=True),
    "redis_port": lambda v, k: check_number(v, k, 1, 65535, integer=True),
    "redis_key": lambda v, k: check_string(v, k, nonempty=True),
    "false_alarm_min_confidence": lambda v, k: check_number(v, k, 0.0, 1.0),
}


def service_options(settings, window, overrides=None):
    """The node's options: ``window`` (the bundle's (pre, post)), ``features.rate``, ``buffer`` and
    ``classification`` of ``settings``, overridden by ``overrides`` (``{~param name: value}``)."""
    b, c = settings.buffer, settings.classification
    opts = {"pre": float(window[0]), "post": float(window[1]), "rate": settings.features.rate,
            "max_wait": c.max_wait, "min_coverage": c.min_coverage,
            "redis_host": b.redis_host, "redis_port": b.redis_port, "redis_key": b.redis_key,
            "false_alarm_min_confidence": None}       # None: the bundle's learned value
    return checked_overrides(opts, overrides, OPTION_CHECKS)


class ClassificationService:
    """``clock``, ``sleep``, ``is_shutdown``: the node's time (rospy's by default; a test injects its own).
    ``max_wait``, ``min_coverage``: default the settings file's ``classification`` section.
    ``false_alarm_min_confidence``: the FP posterior at which a flag counts as a false alarm (the
    robot resumes); default the bundle's learned one -- an operator lowers it for a robot that
    should re-run less, raises it for one that must never ignore a collision."""

    def __init__(self, bundle, buffer, pre, post, rate, max_wait=None, min_coverage=None,
                 clock=None, sleep=None, is_shutdown=None, return_tail=0.25, false_alarm_min_confidence=None,
                 store=None):
        if max_wait is None or min_coverage is None:
            c = load_settings().classification
            max_wait = c.max_wait if max_wait is None else max_wait
            min_coverage = c.min_coverage if min_coverage is None else min_coverage
        self.clock = clock or rospy.get_time
        self.sleep = sleep or rospy.sleep
        self.is_shutdown = is_shutdown or rospy.is_shutdown
        self.bundle, self.buffer = bundle, buffer
        if false_alarm_min_confidence is not None and bundle.classifier is not None:
            bundle.classifier.false_alarm_min_confidence = false_alarm_min_confidence   # validated there
        self.known_nodes = set(int(n) for n in bundle.detectors)
        self.store = store                  # the learned graph's store: adaptive nodes become known
        self.adaptive = {}                  # adaptive node id -> its conservative (or own) detector
        self._own = {}                      # adaptive node id -> its own detector (adaptive_detectors)
        self._trainer = None
        self._store_revision = None
        self.pre, self.post, self.rate = float(pre), float(post), float(rate)
        self.max_wait, self.min_coverage = float(max_wait), float(min_coverage)
        self.return_tail = float(return_tail)
        self.lock = threading.Lock()        # one Redis client: serialise requests
        self.latencies = []         # ms from the post-window being in the buffer to the answer
        self.end_to_end = []        # ms from the clock passing t + post to the answer (adds the feature lag)
        self.requests = 0
        self.errors = 0

    def _follow_store(self):
        """Adaptive nodes of the learned graph's current revision: classified with the shared class
        models, their end statistic from their conservative detector (the nominal root's model)."""
        if self.store is None:
            return
        from ..task.adaptation import conservative_detectors

        changed = self.store.read_if_changed(self._store_revision)
        if changed is not None:
            graph, self._store_revision = changed
            fresh = conservative_detectors(graph, self.bundle.detectors)
            self.adaptive.update({k: v for k, v in fresh.items() if k not in self._own})
        # an adaptive node's own detector, once the feature node fitted it (7 nominal executions)
        if self._trainer is None:
            from ..introspection.adaptive_detectors import AdaptiveDetectorTrainer
            self._trainer = AdaptiveDetectorTrainer(self.store.path, self.bundle, warn=rospy.logwarn)
        own = self._trainer.load_trained(only_changed=True)
        self._own.update(own)
        self.adaptive.update(own)
        self.known_nodes.update(self.adaptive)

    def handle(self, req):
        self.requests += 1
        try:
            return self._handle(req)
        except (SmachRecoveryError, ValueError) as exc:   # never take the server down
            self.errors += 1
            return AnomalyClassificationResponse(ok=False, message=str(exc))

    def _handle(self, req):
        t = float(req.anomaly_start_time_in_secs)
        if not np.isfinite(t) or t <= 0:
            raise ValueError(f"anomaly_start_time_in_secs must be a positive ROS time, got {t!r}")
        if self.bundle.classifier is None:
            raise ValueError("the introspection bundle has no class models")
        node = int(req.node_id)
        self._follow_store()
        if node < 0 or (node > 0 and self.known_nodes and node not in self.known_nodes):
            raise ValueError(f"unknown node {node}: the bundle has models for nodes {sorted(self.known_nodes)} "
                             f"(0 = not given)")
        t_end = t + self.post
        now = self.clock()
        if t_end - now > self.max_wait:
            raise ValueError(f"anomaly time {t:.3f} is {t - now:.1f} s in the future; the post-window "
                             f"would not be in the buffer within ~max_wait {self.max_wait:.1f} s")
        expected = (self.pre + self.post) * self.rate
        self._check_held(t, self._span())       # a time already gone is answered at once
        # score the window while it arrives: every ~20 ms read the new rows and feed the
        # class filters, so once the post-window is in only its last rows remain
        session = self.bundle.classifier.session()
        tail = _NodeTail(self.bundle.detectors.get(node) or self.adaptive.get(node), node, self.return_tail, self.rate)
        session = _Both(session, tail)
        cursor = t - self.pre            # rows with stamp >= cursor are still to feed
        n_rows = 0
        while self.clock() < t_end + 0.02 and not self.is_shutdown():
            cursor, n = self._feed(session, cursor, min(self.clock(), t_end))
            n_rows += n
            self.sleep(0.02)
        t0 = time.perf_counter()          # the clock has passed t + post
        # rows sit on the absolute grid k / rate: the window's last row is the last grid point <= t + post
        last_row = math.floor(t_end * self.rate + 1e-6) / self.rate
        deadline = time.monotonic() + self.max_wait    # a loaded machine: rows may lag
        while True:            # rows reach Redis a few loop periods after their stamp
            cursor, n = self._feed(session, cursor, t_end)
            n_rows += n
            t_in = time.perf_counter()     # the post-window is in (or we give up waiting)
            if cursor > last_row or time.monotonic() > deadline:
                break
            span = self._span()            # rows arrive in stamp order: once the buffer holds a
            if span is not None and span[1] >= last_row:   # later one, no more can come for the window
                cursor, n = self._feed(session, cursor, t_end)
                n_rows += n
                break
            time.sleep(0.005)
        if n_rows < self.min_coverage * expected:
            span = self._span()
            held = f"[{span[0]:.3f}, {span[1]:.3f}]" if span else "nothing"
            raise ValueError(f"anomaly time {t:.3f}: the buffer holds {n_rows} of ~{expected:.0f} rows for "
                             f"[{t - self.pre:.3f}, {t_end:.3f}] (it holds {held}); the time is outside "
                             f"the buffer or the feature stream stopped")
        res = session.result()
        end_score, returned = tail.result()
        done = time.perf_counter()
        self.latencies.append(1000.0 * (done - t_in))
        self.end_to_end.append(1000.0 * (done - t0))
        del self.latencies[:-1000], self.end_to_end[:-1000]
        return AnomalyClassificationResponse(
            ok=True, message="", predicted_label=res.label, predicted_proba=res.confidence,
            best_label=res.best_label, labels=res.labels, log_likelihoods=res.logliks, window_rows=n_rows,
            signal_returned=bool(returned), end_score=float(end_score))

    def _span(self):
        with self.lock:
            return self.buffer.span()

    def _check_held(self, t, span):
        """Raise at once if the rows the window needs are already trimmed: the buffer only grows
        at its newest end, so rows before its oldest will never come back."""
        if span is None:
            return                           # nothing held yet (or Redis away): wait and see
        lo, hi = t - self.pre, t + self.post
        coverable = hi - max(lo, span[0])      # seconds of the window the buffer can still hold
        if coverable < self.min_coverage * (self.pre + self.post):
            raise ValueError(f"anomaly time {t:.3f} is outside the buffer: its window [{lo:.3f}, {hi:.3f}] "
                             f"needs {self.min_coverage:.0%} coverage, the buffer holds [{span[0]:.3f}, "
                             f"{span[1]:.3f}] ({span[0] - t:.1f} s to {span[1] - t:.1f} s from the time)")

    def _feed(self, session, cursor, t_hi):
        """Feed the rows with ``cursor <= stamp <= t_hi``; returns (new cursor, rows fed)."""
        if t_hi < cursor:
            return cursor, 0
        with self.lock:
            win = self.buffer.window(cursor, t_hi)
        keep = win.t >= cursor
        if not keep.any():
            return cursor, 0
        session.feed(win.X[keep], win.t[keep], win.node[keep])
        return float(win.t[keep][-1]) + 0.5 / self.rate, int(keep.sum())

    def stats(self):
        lat = np.array(self.latencies) if self.latencies else np.full(1, np.nan)
        e2e = np.array(self.end_to_end) if self.end_to_end else np.full(1, np.nan)
        return {"requests": self.requests, "errors": self.errors,
                "latency_ms_median": float(np.nanmedian(lat)), "latency_ms_p95": float(np.nanpercentile(lat, 95)),
                "end_to_end_ms_median": float(np.nanmedian(e2e)),
                "end_to_end_ms_p95": float(np.nanpercentile(e2e, 95))}


class _NodeTail:
    """The flagged node's detector run over the window as it arrives, from the node's first row
    on (a fresh filter): whether its statistic is back above the threshold at the end of the
    post-window (:func:`~smach_recovery.introspection.inprocess.end_statistic`, incrementally)."""

    def __init__(self, det, node, tail_s, rate):
        from ..introspection.detector import ForwardGradientDetector
        self.det = None if det is None else ForwardGradientDetector(det.model, det.threshold, det.warmup, det.window)
        self.node = int(node)
        self.tail = max(1, int(round(tail_s * rate)))
        self.grads = []

    def feed(self, X, t=None, nodes=None):
        if self.det is None:
            return
        X = np.asarray(X, float)
        if not self.grads:
            own = np.flatnonzero(np.asarray(nodes) == self.node) if nodes is not None else np.arange(len(X))
            if not len(own):
                return
            X = X[own[0]:]
        for x in X:
            self.grads.append(self.det.step(x)[0])

    def result(self):
        blind = 0 if self.det is None else self.det.warmup + self.det.window
        if self.det is None or len(self.grads) <= blind + self.tail:
            return float("nan"), False
        value = float(np.mean(self.grads[-self.tail:]))
        return value, value >= self.det.threshold


class _Both:
    """Feeds the class models' session and the node tail together."""

    def __init__(self, session, tail):
        self.session, self.tail = session, tail

    def feed(self, X, t=None, nodes=None):
        self.session.feed(X, t)
        self.tail.feed(X, t, nodes)

    def result(self):
        return self.session.result()


def main():
    rospy.init_node("anomaly_classification")
    try:
        models_dir = rospy.get_param("~models_dir")
        bundle = IntrospectionBundle.load(models_dir)
        o = service_options(load_settings(rospy.get_param("~settings", "")), bundle.window,
                            private_params(OPTION_CHECKS))
        pre, post = o["pre"], o["post"]
        buffer = RedisFeatureBuffer(int(bundle.manifest["dim"]), key=o["redis_key"], host=o["redis_host"],
                                    port=o["redis_port"])
        store_dir = rospy.get_param("~store_dir", "")
        store = None
        if store_dir:
            from ..task.store import GraphStore
            store = GraphStore(os.path.expanduser(str(store_dir)), warn=rospy.logwarn)
        service = ClassificationService(bundle, buffer, pre, post, rate=o["rate"], max_wait=o["max_wait"],
                                        min_coverage=o["min_coverage"],
                                        false_alarm_min_confidence=o["false_alarm_min_confidence"], store=store)
    except KeyError as exc:
        rospy.logfatal("anomaly_classification: missing required parameter %s", exc)
        raise SystemExit(2)
    except (SmachRecoveryError, ValueError, TypeError) as exc:
        rospy.logfatal("anomaly_classification: %s", exc)
        raise SystemExit(2)
    rospy.Service(names.ANOMALY_CLASSIFICATION, AnomalyClassification, service.handle)
    rospy.Service("~stats", GetJson, lambda _r: GetJsonResponse(json.dumps(service.stats())))
    rospy.loginfo("anomaly_classification: classes %s, window -%.1f/+%.1f s", bundle.classifier.labels
                  if bundle.classifier else [], pre, post)
    rospy.spin()
