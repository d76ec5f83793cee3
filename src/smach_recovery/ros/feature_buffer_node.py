"""Online features into the Redis rolling buffer.

Subscribes to the raw sensor topics, aligns them onto one time base with the same
:class:`~smach_recovery.introspection.FeatureStream` the offline dataset code uses,
and writes every feature row (with the active node id) into a Redis Stream that
keeps the last ``~retention`` seconds.

Parameters
----------
Defaults come from the settings file (``features.rate`` and the ``buffer`` section of
``config/introspection.yaml``, which says why each is what it is); a ``~param`` that is set
overrides its value.

~settings : str, default config/introspection.yaml   introspection settings file
~rate : float                          feature rate (Hz)
~redis_host : str, ~redis_port : int, ~redis_key : str   the Redis Stream
~retention : float                     seconds kept in Redis (trimmed continuously)
~max_latency : float                   a sensor that sent nothing for this long (s) is silent: it holds
                                       its last value once the other sensors' stamps are this far past it
~loop_rate : float                     processing loop (Hz)
~max_future : float                    a sample or skill tag stamped more than this (s) after the node's
                                       clock is rejected (it would block its stream until restart)
~max_age : float                       ... and one stamped more than this (s) before it (stamp 0 always)
~models_dir : str, default ""          an introspection bundle: run each node's forward-gradient
                                       detector on the rows and publish flags (none: buffer only)
~store_dir : str, default ""           the learned task graph's store: adaptive nodes taught into it get
                                       their conservative detectors (checked once a second)
~relax_on_false_alarm : bool          a false alarm the task resumed (/smach_recovery/false_alarm) relaxes
                                       its node's detector by the paper's rule until another node runs
                                       (default: detector.relax_on_false_alarm of the settings file)
~own_adaptive_detectors : bool, default false   with ~store_dir: keep adaptive nodes' nominal executions
                                       there and after 7 fit and use the node's own detector (in a
                                       background thread; introspection.adaptive_detectors) -- off: measured
                                       worse than the conservative detector (docs/recovery.md)

Subscribes
----------
/robotiq_force_torque_wrench, /TactileSensor4/StaticData, /robot/limb/right/endpoint_state,
/smach_recovery/skill_tag, /smach_recovery/false_alarm (smach_recovery/AnomalySignal: resumed false alarms)

Publishes
---------
/anomaly_detection_signal (smach_recovery/AnomalySignal) when the active node's detector flags

Provides
--------
~stats (smach_recovery/GetJson): rows written, drops per stream and reason (``stream.<name>.dropped_*``),
    non-finite rows, malformed messages, rejected skill tags, Redis state, loop timing.

Bad input (docs/introspection.md, "Bad input"): every message is either used or rejected with
a reason, counted in ``~stats`` and logged (at most once per 10 s per reason); no single
message can stop a stream or the node.
"""

import collections
import json
import logging
import math
import os
import threading
import time
import traceback

import numpy as np
import rospy
from geometry_msgs.msg import WrenchStamped

from smach_recovery.msg import AnomalySignal, EndpointState, SkillTag, StaticData
from smach_recovery.srv import GetJson, GetJsonResponse

from ..config import check_boolean, check_number, check_string, checked_overrides, positive
from ..errors import SmachRecoveryError
from ..introspection import FeatureStream, RedisFeatureBuffer, default_spec
from ..introspection.settings import load_settings
from ..introspection.online import NodeSwitchingDetector, TagTimeline
from ..introspection.rejects import StampWindow, ThrottledLog
from . import names
from .logbridge import bridge_logging
from .params import private_params

__all__ = ["FeatureBufferNode", "node_options", "OPTION_CHECKS", "main"]

#: the node's overridable ~params and their checks (defaults: the settings file)
OPTION_CHECKS = {
    "rate": positive(), "retention": positive(), "max_latency": positive(), "loop_rate": positive(),
    "max_future": positive(), "max_age": positive(),
    "redis_host": lambda v, k: check_string(v, k, nonempty=True),
    "redis_port": lambda v, k: check_number(v, k, 1, 65535, integer=True),
    "redis_key": lambda v, k: check_string(v, k, nonempty=True),
    "relax_on_false_alarm": lambda v, k: check_boolean(v, k),
}


def node_options(settings, overrides=None):
    """:class:`FeatureBufferNode` options: ``features.rate`` and the ``buffer`` section of ``settings``
    (an :class:`~smach_recovery.introspection.settings.IntrospectionSettings`), overridden by
    ``overrides`` (``{~param name: value}``, each checked; errors name ``~param``)."""
    b = settings.buffer
    opts = {"rate": settings.features.rate, "redis_host": b.redis_host, "redis_port": b.redis_port,
            "redis_key": b.redis_key, "retention": b.retention, "max_latency": b.max_latency,
            "loop_rate": b.loop_rate, "max_future": b.max_future, "max_age": b.max_age,
            "relax_on_false_alarm": settings.detector.relax_on_false_alarm}
    return checked_overrides(opts, overrides, OPTION_CHECKS)


_LOG = logging.getLogger("smach_recovery.ros.feature_buffer")

#: what a malformed message raises when its fields are read (wrong types or sizes)
_MALFORMED = (AttributeError, TypeError, ValueError, IndexError)


class _Inbox:
    """Thread-safe per-stream lists filled by callbacks, drained by the loop (no numpy in callbacks).
    Every item of a stream has the same fixed shape: callbacks reject the rest."""

    def __init__(self):
        self.lock = threading.Lock()
        self.data = {"wrench": [], "tactile": [], "endpoint": []}
        self.malformed = {"wrench": 0, "tactile": 0, "endpoint": 0, "skill_tag": 0}

    def put(self, stream, item):
        with self.lock:
            self.data[stream].append(item)

    def drain(self):
        with self.lock:
            out, self.data = self.data, {k: [] for k in self.data}
        return out


class FeatureBufferNode:
    """``settings`` (default the settings file) gives every option; ``**overrides`` (the names of
    :data:`OPTION_CHECKS`) override them."""

    def __init__(self, bundle=None, min_flag_gap=1.0, clock=None, buffer=None, settings=None, **overrides):
        o = node_options(settings if settings is not None else load_settings(), overrides)
        rate, redis_host, redis_port, redis_key = o["rate"], o["redis_host"], o["redis_port"], o["redis_key"]
        retention, max_latency, loop_rate = o["retention"], o["max_latency"], o["loop_rate"]
        max_future, max_age = o["max_future"], o["max_age"]
        self.relax_on_false_alarm = bool(o["relax_on_false_alarm"])
        self._false_alarms = collections.deque(maxlen=100)   # (node, score) from the callback, for the loop
        self.relaxations = []                # what the resumed false alarms did (last 20)
        self.false_alarms_malformed = 0
        self.clock = clock or rospy.get_time
        self.spec = default_spec(rate)
        window = StampWindow(clock=self.clock, max_future_s=max_future, max_age_s=max_age)
        self.stream = FeatureStream(self.spec, stamps=window,
                                    logger=logging.getLogger("smach_recovery.introspection.features"))
        self.buffer = buffer if buffer is not None else RedisFeatureBuffer(
            self.spec.dim, key=redis_key, host=redis_host, port=redis_port, retention_s=retention,
            feature_names=self.spec.feature_names, logger=logging.getLogger("smach_recovery.introspection.buffer"))
        self.max_latency = float(max_latency)
        self.data_time = -np.inf              # newest sensor stamp accepted (in order)
        self.last_arrival = {}                # stream -> time.monotonic() of its last message
        self._push = {"wrench": self.stream.push_wrench, "tactile": self.stream.push_tactile,
                      "endpoint": self.stream.push_endpoint}
        self.loop_period = 1.0 / float(loop_rate)
        self.inbox = _Inbox()
        self.tags = TagTimeline(window, logger=logging.getLogger("smach_recovery.introspection.tags"))
        self.tag_lock = threading.Lock()
        self.log = ThrottledLog(_LOG)
        self.batches_dropped = {k: 0 for k in self._push}
        self.loop_errors = 0
        self.loop_times = []
        self.rows_total = 0
        self.bundle = bundle
        self.min_flag_gap = float(min_flag_gap)
        self.online = NodeSwitchingDetector(bundle.detectors if bundle is not None else {}, min_flag_gap)
        self.flags = []                      # (stamp, node id, grad)
        self.collector = None                # adaptive nodes' executions (watch_adaptive_executions)
        self.trainer = None
        self.adaptive_ids = set()
        self.filter_times = []
        self.pub_anomaly = rospy.Publisher(names.ANOMALY_SIGNAL, AnomalySignal, queue_size=10)
        rospy.Subscriber(names.WRENCH, WrenchStamped, self._on_wrench, queue_size=2000, tcp_nodelay=True)
        rospy.Subscriber(names.TACTILE_STATIC, StaticData, self._on_tactile, queue_size=2000, tcp_nodelay=True)
        rospy.Subscriber(names.ENDPOINT_STATE, EndpointState, self._on_endpoint, queue_size=500, tcp_nodelay=True)
        rospy.Subscriber(names.SKILL_TAG, SkillTag, self._on_tag, queue_size=50)
        rospy.Subscriber(names.FALSE_ALARM, AnomalySignal, self._on_false_alarm, queue_size=10)
        rospy.Service("~stats", GetJson, lambda _r: GetJsonResponse(json.dumps(self.stats())))

    # callbacks: copy plain numbers only; a message that cannot be read is counted, never raised --
    # values and stamps are judged by the FeatureStream (counted per stream and reason) ---------------
    def _malformed(self, stream, why):
        self.inbox.malformed[stream] += 1
        self.log.warn(("malformed", stream), lambda: (
            f"feature_buffer: dropped a malformed {stream} message ({why}); "
            f"{self.inbox.malformed[stream]} so far"))

    def _on_wrench(self, m):
        try:
            f, t = m.wrench.force, m.wrench.torque
            item = (float(m.header.stamp.to_sec()), (float(f.x), float(f.y), float(f.z),
                                                      float(t.x), float(t.y), float(t.z)))
        except _MALFORMED as exc:
            return self._malformed("wrench", exc)
        self.inbox.put("wrench", item)

    def _on_tactile(self, m):
        try:
            sizes = [len(a.values) for a in m.taxels]
            if sizes != [28, 28]:
                return self._malformed("tactile", f"expected 2 fingers x 28 taxels, got sizes {sizes}")
            item = (float(m.header.stamp.to_sec()), (*m.taxels[0].values, *m.taxels[1].values))
        except _MALFORMED as exc:
            return self._malformed("tactile", exc)
        self.inbox.put("tactile", item)

    def _on_endpoint(self, m):
        try:
            p, q, v, w = m.pose.position, m.pose.orientation, m.twist.linear, m.twist.angular
            item = (float(m.header.stamp.to_sec()),
                    tuple(float(a) for a in (p.x, p.y, p.z, q.w, q.x, q.y, q.z)),
                    tuple(float(a) for a in (v.x, v.y, v.z, w.x, w.y, w.z)))
        except _MALFORMED as exc:
            return self._malformed("endpoint", exc)
        self.inbox.put("endpoint", item)

    def _on_tag(self, m):
        try:
            stamp, tag = float(m.header.stamp.to_sec()), int(m.tag)
        except _MALFORMED as exc:
            return self._malformed("skill_tag", exc)
        with self.tag_lock:
            self.tags.add(stamp, tag)        # in stamp order; bad stamps rejected and counted

    def _on_false_alarm(self, m):
        try:
            node, score = int(m.node_id), float(m.score)
            if node <= 0 or not math.isfinite(score):
                raise ValueError(f"node {node}, score {score!r}")
        except _MALFORMED as exc:
            self.false_alarms_malformed += 1
            self.log.warn(("malformed", "false_alarm"), f"feature_buffer: dropped a malformed false-alarm message ({exc})")
            return
        self._false_alarms.append((node, score))          # applied by the loop thread (it owns the detectors)

    def apply_false_alarms(self):
        """Relax the nodes of the false alarms received since the last loop (loop thread)."""
        while self._false_alarms:
            node, score = self._false_alarms.popleft()
            change = self.online.accept_false_alarm(node, score) if self.relax_on_false_alarm else None
            self.relaxations.append({"node_id": node, "score": round(score, 6),
                                     "threshold": None if change is None else [round(v, 6) for v in change]})
            del self.relaxations[:-20]
            if change is not None:
                rospy.loginfo("introspection: node %d resumed after a false alarm (grad %.1f): watched with threshold "
                              "%.1f instead of %.1f until another node runs", node, score, change[1], change[0])

    # loop ----------------------------------------------------------------------------------
    def node_ids_at(self, stamps):
        with self.tag_lock:
            return self.tags.ids_at(stamps)

    def step(self):
        self.apply_false_alarms()
        data = self.inbox.drain()
        now = time.monotonic()
        for name, push in self._push.items():
            if not data[name]:
                continue
            self.last_arrival[name] = now
            t, *values = zip(*data[name])
            try:
                push(np.array(t), *(np.array(v) for v in values))
            except (SmachRecoveryError, ValueError) as exc:    # cannot happen with checked callbacks
                self.batches_dropped[name] += 1
                self.log.warn(("batch", name), f"feature_buffer: dropped a batch of {len(t)} {name} "
                                               f"messages: {exc}")
        newest = self.stream.newest_stamp       # accepted stamps only: a bogus one cannot move it
        if newest is not None:
            self.data_time = max(self.data_time, newest)
        # Rows normally leave when every stream has passed their time.  A stream that has sent
        # nothing for max_latency (wall clock) is silent: it is held at its last value once the
        # other streams' data is max_latency past it.  A stream that is alive but lagging (a
        # loaded machine) is waited for, so none of its samples is dropped as late.
        silent = any(now - self.last_arrival.get(n, -np.inf) > self.max_latency for n in self._push)
        if silent and np.isfinite(self.data_time):
            self.stream.advance_to(min(self.clock(), self.data_time) - self.max_latency)
        rows = self.stream.poll()
        if len(rows.t):
            nodes = self.node_ids_at(rows.t)
            self.buffer.write(rows.t, rows.X, nodes)
            self.rows_total += len(rows.t)
            if self.bundle is not None:
                self._detect(rows.t, rows.X, nodes)
        return rows

    def _detect(self, stamps, X, nodes):
        for t, x, node in zip(stamps, X, nodes):
            t0 = time.perf_counter()
            flag = self.online.step(float(t), x, int(node))
            if self.online.active is not None:
                self.filter_times.append(time.perf_counter() - t0)
            if self.collector is not None:
                self.collector.push(x, int(node), flag is not None)
            if flag is None:
                continue
            self.flags.append((flag.stamp, flag.node, flag.score))
            del self.flags[:-100]
            msg = AnomalySignal()
            msg.header.stamp = rospy.Time.from_sec(flag.stamp)
            msg.node_id, msg.score, msg.threshold = flag.node, flag.score, flag.threshold
            self.pub_anomaly.publish(msg)
            rospy.logwarn("introspection: anomaly in node %d at %.3f (grad %.1f < %.1f)",
                          flag.node, flag.stamp, flag.score, flag.threshold)
        del self.filter_times[:-5000]

    def follow_store(self, store):
        """Adaptive nodes of the learned graph's current revision get their conservative
        detectors (``NodeSpec.introspection_model``: the nominal root's model, a threshold set
        when the node was taught); called about once a second."""
        from ..task.adaptation import conservative_detectors

        if self.bundle is None:
            return
        changed = store.read_if_changed(getattr(self, "_store_revision", None))
        if changed is None:
            return
        graph, self._store_revision = changed
        self.adaptive_ids = {s.node_id for s in graph.nodes.values() if s.kind == "adaptive"}
        for node_id, det in conservative_detectors(graph, self.bundle.detectors).items():
            if self.trainer is not None and node_id in self.trainer.trained:
                continue
            self.online.detectors[node_id] = det
            rospy.loginfo("introspection: adaptive node %d '%s' watched with threshold %.1f (learned graph "
                          "revision %d)", node_id, graph.node(node_id).name, det.threshold, self._store_revision)

    def watch_adaptive_executions(self, store):
        """Keep the adaptive nodes' nominal executions in ``store`` and give a node its own
        detector after 7 (the fit runs in a thread of its own: the loop goes on meanwhile)."""
        from ..introspection.adaptive_detectors import AdaptiveDetectorTrainer, ExecutionCollector

        self.trainer = AdaptiveDetectorTrainer(store.path, self.bundle, warn=rospy.logwarn)
        for node_id, det in self.trainer.load_trained().items():
            self.online.detectors[node_id] = det
            rospy.loginfo("introspection: adaptive node %d watched by its own detector (threshold %.1f)",
                          node_id, det.threshold)
        fitting = set()

        def fit(node_id):
            try:
                det = self.trainer.train(node_id)
                self.online.detectors[node_id] = det         # one dict assignment: the loop sees old or new
                rospy.logwarn("introspection: adaptive node %d has its own detector now (7 nominal "
                              "executions, threshold %.1f)", node_id, det.threshold)
            except (SmachRecoveryError, ValueError, OSError) as exc:
                rospy.logerr("introspection: adaptive node %d: fitting its own detector failed: %s", node_id, exc)
            finally:
                fitting.discard(node_id)

        def on_execution(node_id, X):
            try:
                self.trainer.store_execution(node_id, X)
            except (SmachRecoveryError, OSError) as exc:
                self.log.warn("adaptive_exec", lambda: f"feature_buffer: an execution of node {node_id} was not kept: {exc}")
                return
            if self.trainer.ready(node_id) and node_id not in fitting:
                fitting.add(node_id)
                threading.Thread(target=fit, args=(node_id,), daemon=True, name=f"fit-node-{node_id}").start()

        self.collector = ExecutionCollector(
            lambda n: n in self.adaptive_ids and n not in self.trainer.trained and n not in fitting, on_execution)

    def spin(self, store=None, own_adaptive_detectors=False):
        if store is not None and self.bundle is not None and own_adaptive_detectors:
            self.watch_adaptive_executions(store)
        next_check = 0.0
        while not rospy.is_shutdown():
            t0 = time.perf_counter()
            if store is not None and t0 >= next_check:
                next_check = t0 + 1.0
                try:
                    self.follow_store(store)
                except SmachRecoveryError as exc:
                    self.log.warn("store", lambda: f"feature_buffer: learned graph store: {exc}")
            try:
                self.step()
            except Exception:     # noqa: BLE001 -- the last guard of a node that must outlive any input
                self.loop_errors += 1
                self.log.warn("loop", lambda: f"feature_buffer: loop iteration failed ({self.loop_errors} "
                                              f"so far):\n{traceback.format_exc()}")
            dt = time.perf_counter() - t0
            self.loop_times.append(dt)
            del self.loop_times[:-2000]
            time.sleep(max(0.0, self.loop_period - dt))

    def stats(self):
        lt = np.array(self.loop_times) if self.loop_times else np.zeros(1)
        return {"rows_written": self.rows_total, "feature_rate": self.spec.rate, "dim": self.spec.dim,
                "feature_names": self.spec.feature_names, "stream": self.stream.stats,
                "malformed": dict(self.inbox.malformed), "batches_dropped": dict(self.batches_dropped),
                "loop_errors": self.loop_errors, "skill_tags": dict(self.tags.stats),
                "redis": dict(self.buffer.stats),
                "redis_connected": self.buffer.connected, "redis_length": self.buffer.length(),
                "flags": self.flags[-20:], "rows_skipped_nonfinite": self.online.skipped_nonfinite,
                "false_alarm_relaxations": list(self.relaxations), "relaxed_node": self.online.relaxed_node,
                "false_alarms_malformed": self.false_alarms_malformed,
                "filter_us_median": round(1e6 * float(np.median(self.filter_times)), 1) if self.filter_times else None,
                "filter_us_p99": round(1e6 * float(np.percentile(self.filter_times, 99)), 1) if self.filter_times else None,
                "loop_ms_median": round(1000 * float(np.median(lt)), 3),
                "loop_ms_p99": round(1000 * float(np.percentile(lt, 99)), 3)}


def main():
    rospy.init_node("feature_buffer")
    bridge_logging()
    try:
        models_dir = rospy.get_param("~models_dir", "")
        bundle = None
        if models_dir:
            from ..introspection.bundle import IntrospectionBundle
            bundle = IntrospectionBundle.load(models_dir)
        node = FeatureBufferNode(bundle=bundle, settings=load_settings(rospy.get_param("~settings", "")),
                                 **private_params(OPTION_CHECKS))
        store_dir = rospy.get_param("~store_dir", "")
        store = None
        if store_dir:
            from ..task.store import GraphStore
            store = GraphStore(os.path.expanduser(str(store_dir)), warn=rospy.logwarn)
    except (SmachRecoveryError, ValueError) as exc:
        rospy.logfatal("feature_buffer: bad configuration: %s", exc)
        raise SystemExit(2)
    node.spin(store, own_adaptive_detectors=bool(rospy.get_param("~own_adaptive_detectors", False)))
