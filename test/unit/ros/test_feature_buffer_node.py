"""The feature node fed plain messages through its callbacks (no roscore, a stand-in buffer): no
single message -- stamped ahead, malformed, NaN, a bad skill tag -- stops a stream or the node."""

import logging

import numpy as np
import pytest

pytest.importorskip("smach_recovery.msg")

import rospy  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402

from smach_recovery.msg import EndpointState, SkillTag, StaticData, TaxelArray  # noqa: E402
from smach_recovery.ros import feature_buffer_node as fbn  # noqa: E402

EPOCH = 1.7e9


class Stub:
    def __init__(self, *a, **kw):
        pass

    def publish(self, msg):
        pass


class Buffer:
    """Stands in for the Redis buffer: keeps what is written."""

    def __init__(self):
        self.t, self.X, self.node = [], [], []
        self.stats, self.connected = {}, True

    def write(self, t, X, node):
        self.t.extend(t)
        self.X.extend(X)
        self.node.extend(node)

    def length(self):
        return len(self.t)


class Clock:
    def __init__(self, now):
        self.now = now

    def __call__(self):
        return self.now


@pytest.fixture
def make_node(monkeypatch):
    for name in ("Publisher", "Subscriber", "Service"):
        monkeypatch.setattr(rospy, name, Stub)

    def make(clock):
        return fbn.FeatureBufferNode(clock=clock, buffer=Buffer(), max_latency=1e9)
    return make


def wrench(t, values):
    m = WrenchStamped()
    m.header.stamp = rospy.Time.from_sec(t) if t >= 0 else rospy.Time(0)
    f, tq = m.wrench.force, m.wrench.torque
    f.x, f.y, f.z, tq.x, tq.y, tq.z = (float(v) for v in values)
    return m


def tactile(t, values, sizes=(28, 28)):
    m = StaticData()
    m.header.stamp = rospy.Time.from_sec(t)
    m.taxels = [TaxelArray(values=list(values[:n])) for n in sizes]
    return m


def endpoint(t, twist):
    m = EndpointState()
    m.header.stamp = rospy.Time.from_sec(t)
    m.pose.orientation.w = 1.0
    v, w = m.twist.linear, m.twist.angular
    v.x, v.y, v.z, w.x, w.y, w.z = (float(a) for a in twist)
    return m


def tag(t, value):
    m = SkillTag()
    m.header.stamp = rospy.Time.from_sec(t)
    m.tag = value
    return m


def run(node, clock, seconds=2.0, extra=(), seed=3):
    """1 kHz wrench and tactile, 100 Hz endpoint for ``seconds`` from EPOCH, stepped every 10 ms;
    ``extra``: (time, callback name, message) delivered once the clock passes time."""
    rng = np.random.default_rng(seed)
    extra = sorted(extra, key=lambda e: e[0])
    for k in range(int(seconds * 100)):
        t0 = EPOCH + k * 0.01
        clock.now = t0 + 0.012
        while extra and extra[0][0] <= t0:
            _, cb, msg = extra.pop(0)
            getattr(node, cb)(msg)
        node._on_endpoint(endpoint(t0, rng.normal(size=6)))
        for j in range(10):
            t = t0 + j * 0.001
            node._on_wrench(wrench(t, rng.normal(size=6)))
            node._on_tactile(tactile(t, rng.gamma(2.0, 1.0, size=56)))
        node.step()
    return np.array(node.buffer.t), np.array(node.buffer.X), np.array(node.buffer.node)


def test_a_wrench_stamped_1000_s_ahead_does_not_freeze_the_wrench_features(make_node, caplog):
    clock = Clock(EPOCH)
    clean_t, clean_X, _ = run(make_node(clock), clock)
    node = make_node(clock)
    with caplog.at_level(logging.WARNING, logger="smach_recovery"):
        t, X, _ = run(node, clock, extra=[(EPOCH + 1.0, "_on_wrench", wrench(EPOCH + 1000.0, np.ones(6)))])
    np.testing.assert_array_equal(t, clean_t)
    np.testing.assert_array_equal(X, clean_X)
    late = t > EPOCH + 1.1
    assert np.ptp(X[late, 0]) > 0                            # force_x still moves
    stats = node.stats()
    assert stats["stream"]["wrench"]["dropped_future"] == 1
    assert stats["stream"]["wrench"]["dropped_out_of_order"] == 0
    assert any("after the clock" in r.getMessage() for r in caplog.records)


def test_malformed_and_nan_messages_are_counted_and_the_streams_go_on(make_node, caplog):
    clock = Clock(EPOCH)
    clean_t, _, _ = run(make_node(clock), clock)
    node = make_node(clock)
    bad = [(EPOCH + 0.5, "_on_tactile", tactile(EPOCH + 0.5005, np.ones(56), sizes=(28, 27))),
           (EPOCH + 0.6, "_on_tactile", tactile(EPOCH + 0.6005, np.ones(56), sizes=(28,))),
           (EPOCH + 0.7, "_on_wrench", wrench(EPOCH + 0.7005, [np.nan, 0, 0, 0, 0, 0])),
           (EPOCH + 0.8, "_on_endpoint", endpoint(EPOCH + 0.8005, [1e200, 0, 0, 0, 0, 0])),
           (EPOCH + 0.9, "_on_wrench", object())]                    # not even a message
    with caplog.at_level(logging.WARNING, logger="smach_recovery"):
        t, X, _ = run(node, clock, extra=bad)
    np.testing.assert_array_equal(t, clean_t)
    assert np.isfinite(X).all()
    stats = node.stats()
    assert stats["malformed"]["tactile"] == 2 and stats["malformed"]["wrench"] == 1
    assert stats["stream"]["wrench"]["dropped_nonfinite"] == 1
    assert stats["stream"]["endpoint"]["dropped_implausible"] == 1
    text = " ".join(r.getMessage() for r in caplog.records)
    assert "malformed tactile" in text and "malformed wrench" in text


def test_skill_tags_label_rows_by_stamp_and_bad_ones_are_rejected(make_node):
    clock = Clock(EPOCH)
    node = make_node(clock)
    tags = [(EPOCH + 0.3, "_on_tag", tag(EPOCH + 0.3, 1)),
            (EPOCH + 0.4, "_on_tag", tag(0.0, 9)),                     # no stamp
            (EPOCH + 0.5, "_on_tag", tag(EPOCH + 1000.0, 9)),          # far ahead
            (EPOCH + 1.0, "_on_tag", tag(EPOCH + 1.0, 2)),
            (EPOCH + 1.2, "_on_tag", tag(EPOCH + 0.9, 3))]             # arrives 0.3 s late
    t, X, nodes = run(node, clock, extra=tags)
    stats = node.stats()["skill_tags"]
    assert stats["rejected_unstamped"] == 1 and stats["rejected_future"] == 1 and stats["late"] == 1
    assert 9 not in nodes
    assert (nodes[(t >= EPOCH + 0.3) & (t < EPOCH + 0.9)] == 1).all()
    assert (nodes[t >= EPOCH + 1.3] == 2).all()                  # the late tag relabels nothing after 1.0


def test_the_loop_survives_an_exception(make_node, monkeypatch):
    clock = Clock(EPOCH)
    node = make_node(clock)
    node.loop_period = 0.0
    calls = []

    def step():
        calls.append(1)
        raise IndexError("boom")

    monkeypatch.setattr(node, "step", step)
    monkeypatch.setattr(rospy, "is_shutdown", lambda: len(calls) >= 3)
    node.spin()
    assert node.loop_errors == 3


def test_an_adaptive_nodes_nominal_executions_give_it_its_own_detector(make_node, tmp_path):
    import os
    import time

    from smach_recovery.introspection.bundle import IntrospectionBundle
    from smach_recovery.task.store import GraphStore

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    bundle = IntrospectionBundle.load(os.path.join(root, "test", "data", "introspection_bundle"))
    node = make_node(Clock(EPOCH))
    node.bundle = bundle
    node.online.detectors = dict(bundle.detectors)
    node.watch_adaptive_executions(GraphStore(tmp_path))
    node.trainer.n_required = 2
    node.adaptive_ids = {6}                       # as follow_store sets it from the learned graph
    rng = np.random.default_rng(0)
    dim = int(bundle.manifest["dim"])
    t = EPOCH
    for _ in range(2):                            # node 6 runs to its end, then place (node 5)
        X = rng.normal(0.0, 0.05, size=(80, dim)) + np.linspace(0, 1, 80)[:, None]
        nodes = [6] * 70 + [5] * 10
        stamps = t + 0.05 * np.arange(80)
        t = float(stamps[-1]) + 0.05
        node._detect(stamps, X, nodes)
    deadline = time.monotonic() + 60
    while 6 not in node.trainer.trained and time.monotonic() < deadline:
        time.sleep(0.1)
    assert 6 in node.trainer.trained, "the own detector was not fitted"
    assert node.online.detectors[6] is node.trainer.trained[6]
    assert len(node.trainer.runs(6)) == 2 and (tmp_path / "detectors" / "node_6.json").exists()


def test_a_resumed_false_alarm_relaxes_its_node_and_a_malformed_one_is_counted(make_node):
    import os

    from smach_recovery.introspection.bundle import IntrospectionBundle
    from smach_recovery.msg import AnomalySignal

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    bundle = IntrospectionBundle.load(os.path.join(root, "test", "data", "introspection_bundle"))
    node = make_node(Clock(EPOCH))
    assert node.relax_on_false_alarm                  # config/introspection.yaml
    node.bundle = bundle
    node.online.detectors = dict(bundle.detectors)
    own = bundle.detectors[5]
    m = AnomalySignal()
    m.node_id, m.score, m.threshold = 5, own.threshold - 1.0, own.threshold
    node._on_false_alarm(m)
    bad = AnomalySignal()
    bad.node_id, bad.score = 5, float("nan")
    node._on_false_alarm(bad)                         # dropped and counted: the node goes on
    assert node.online.detectors[5] is own            # nothing happens in the callback thread
    node.step()
    lo, hi = own.nominal_range
    new = node.online.detectors[5].threshold
    assert new == pytest.approx(m.score - (hi - m.score) / 2) and new < own.threshold
    stats = node.stats()
    assert stats["relaxed_node"] == 5 and stats["false_alarms_malformed"] == 1
    assert stats["false_alarm_relaxations"] == [{"node_id": 5, "score": round(m.score, 6),
                                                 "threshold": [round(own.threshold, 6), round(new, 6)]}]
    assert bundle.detectors[5] is own and own.threshold == bundle.manifest["nodes"]["5"]["threshold"]
    # switched off by ~relax_on_false_alarm: the message is recorded, nothing relaxed
    off = fbn.FeatureBufferNode(clock=Clock(EPOCH), buffer=Buffer(), max_latency=1e9, relax_on_false_alarm=False)
    off.bundle, off.online.detectors = bundle, dict(bundle.detectors)
    off._on_false_alarm(m)
    off.step()
    assert off.online.detectors[5] is own and off.relaxations[0]["threshold"] is None
