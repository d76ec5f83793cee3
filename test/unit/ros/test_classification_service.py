"""The classification service on a stand-in buffer and clock (no roscore): a time already outside
the buffer is answered at once, a future one is waited for, a bad row is named by its stamp."""

import time
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("smach_recovery.srv")

from smach_recovery.introspection.buffer import Window  # noqa: E402
from smach_recovery.introspection.classifier import AnomalyClassifier  # noqa: E402
from smach_recovery.ros.classification_node import ClassificationService  # noqa: E402

RATE = 200.0


class Scorer:
    def __init__(self, mean):
        self.mean, self.L = mean, 0.0

    def feed(self, X):
        self.L += float(-0.5 * np.sum((X - self.mean) ** 2))


class Model:
    def __init__(self, mean):
        self.mean = mean

    def chunk_scorer(self):
        return Scorer(self.mean)


class Clock:
    """Simulated ROS time; ``sleep`` advances it."""

    def __init__(self, now):
        self.now = now

    def __call__(self):
        return self.now

    def sleep(self, dt):
        self.now += dt


class Buffer:
    """Rows on the 200 Hz grid from ``start`` up to the clock (minus ``lag``), at most to ``stop``;
    ``bad``: stamps whose row is NaN (a row written by a writer without the finite check)."""

    def __init__(self, clock, start, stop=np.inf, lag=0.01, bad=()):
        self.clock, self.start, self.stop, self.lag, self.bad = clock, start, stop, lag, set(bad)
        self.reads = 0

    def _t(self):
        hi = min(self.clock() - self.lag, self.stop)
        k0, k1 = int(np.ceil(self.start * RATE)), int(np.floor(hi * RATE))
        return np.arange(k0, k1 + 1) / RATE

    def window(self, t0, t1):
        self.reads += 1
        t = self._t()
        t = t[(t >= t0) & (t <= t1)]
        X = np.zeros((len(t), 2))
        X[np.isin(t, list(self.bad))] = np.nan
        return Window(t, X, np.ones(len(t), dtype=np.int64))

    def span(self):
        t = self._t()
        return (float(t[0]), float(t[-1])) if len(t) else None


def service(clock, buffer, max_wait=5.0):
    bundle = SimpleNamespace(detectors={1: None},
                             classifier=AnomalyClassifier({"HC": Model(0.0), "TC": Model(1.0)}))
    return ClassificationService(bundle, buffer, pre=2.0, post=2.0, rate=RATE, max_wait=max_wait,
                                 clock=clock, sleep=clock.sleep, is_shutdown=lambda: False)


def request(t):
    return SimpleNamespace(anomaly_start_time_in_secs=t, node_id=1)


def test_a_time_already_outside_the_buffer_is_answered_at_once():
    clock = Clock(1000.0)
    srv = service(clock, Buffer(clock, start=990.0))        # holds the last 10 s
    t0 = time.monotonic()
    res = srv.handle(request(900.0))
    assert time.monotonic() - t0 < 1.0                      # not max_wait (5 s)
    assert not res.ok
    assert "900.000" in res.message and "990.000" in res.message and "outside the buffer" in res.message


def test_a_window_half_trimmed_below_the_coverage_is_answered_at_once():
    clock = Clock(1000.0)
    srv = service(clock, Buffer(clock, start=990.0))
    t0 = time.monotonic()
    res = srv.handle(request(989.5))                        # [987.5, 991.5]: 1.5 of 4 s still held
    assert time.monotonic() - t0 < 1.0 and not res.ok and "989.500" in res.message


def test_a_past_window_fully_held_is_answered_without_waiting():
    clock = Clock(1000.0)
    srv = service(clock, Buffer(clock, start=990.0))
    res = srv.handle(request(995.0))
    assert res.ok and res.window_rows == 801


def test_a_past_window_whose_last_row_is_missing_does_not_wait_max_wait():
    """The feature stage drops a bad row: the buffer has passed the window's end, nothing more comes."""
    clock = Clock(1000.0)
    buf = Buffer(clock, start=990.0)
    buf.stop = 996.995                     # the row at 997.000 never came; then the stream went on
    buf.span = lambda: (990.0, 999.99)
    t0 = time.monotonic()
    res = srv_handle(clock, buf, 995.0)
    assert time.monotonic() - t0 < 1.0
    assert res.ok and res.window_rows == 800


def srv_handle(clock, buf, t, **kw):
    return service(clock, buf, **kw).handle(request(t))


def test_a_future_time_still_waits_for_its_post_window():
    clock = Clock(1000.0)
    buf = Buffer(clock, start=990.0)
    res = srv_handle(clock, buf, 1001.0)          # post-window ends at 1003: 3 s of simulated waiting
    assert res.ok and res.window_rows == 801
    assert clock.now >= 1003.0


def test_a_stopped_stream_is_waited_for_up_to_max_wait():
    clock = Clock(1000.0)
    buf = Buffer(clock, start=990.0, stop=997.5)   # the feature stream stopped at 997.5
    t0 = time.monotonic()
    res = srv_handle(clock, buf, 999.0, max_wait=1.5)
    assert time.monotonic() - t0 >= 1.5
    assert not res.ok and "stopped" in res.message


def test_a_bad_row_is_named_by_its_stamp():
    clock = Clock(1000.0)
    buf = Buffer(clock, start=990.0, bad=[995.5])
    res = srv_handle(clock, buf, 995.0)
    assert not res.ok and "995.500000" in res.message


def test_the_node_tail_fed_in_chunks_equals_the_batch_end_statistic():
    """signal_returned: the flagged node's detector over the window from the node's first row,
    fed chunk by chunk as the window arrives, gives the batch runner's end_statistic."""
    import os

    from smach_recovery.introspection.bundle import IntrospectionBundle
    from smach_recovery.introspection.inprocess import end_statistic
    from smach_recovery.ros.classification_node import _NodeTail

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    det = IntrospectionBundle.load(os.path.join(root, "test", "data", "introspection_bundle")).detectors[4]
    rng = np.random.default_rng(3)
    X = rng.normal(0.0, 0.05, size=(800, 17))
    X[:, 12:16] = np.abs(X[:, 12:16])
    nodes = np.r_[np.full(150, 3), np.full(450, 4), np.full(200, -1)]     # previous node, flagged node, handling
    tail = _NodeTail(det, 4, 0.25, RATE)
    for a in range(0, 800, 37):
        tail.feed(X[a:a + 37], None, nodes[a:a + 37])
    value, returned = tail.result()
    expected, exp_returned = end_statistic(det, X[150:], 50)
    assert value == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert returned == exp_returned == (expected >= det.threshold)
    short = _NodeTail(det, 4, 0.25, RATE)
    short.feed(X[:10], None, np.full(10, 4))
    assert np.isnan(short.result()[0]) and short.result()[1] is False


def test_an_operator_can_set_how_sure_a_false_alarm_must_be():
    bundle = SimpleNamespace(detectors={1: None},
                             classifier=AnomalyClassifier({"HC": Model(0.0), "TC": Model(1.0)}))
    assert bundle.classifier.false_alarm_min_confidence == 0.7                  # no learned value: the constant
    ClassificationService(bundle, None, pre=2.0, post=2.0, rate=RATE, max_wait=1.0, min_coverage=0.5,
                          false_alarm_min_confidence=0.55)
    assert bundle.classifier.false_alarm_min_confidence == 0.55
    with pytest.raises(ValueError, match="false_alarm_min_confidence"):
        ClassificationService(bundle, None, pre=2.0, post=2.0, rate=RATE, max_wait=1.0, min_coverage=0.5,
                              false_alarm_min_confidence=2.0)


def test_flags_of_an_adaptive_node_are_classified_once_the_store_has_it(tmp_path):
    from smach_recovery.task.adaptation import conservative_reference
    from smach_recovery.task.kitting import kitting_graph
    from smach_recovery.task.store import GraphStore

    class Det:
        threshold = -80.0

        def with_threshold(self, threshold):
            out = Det()
            out.threshold = threshold
            return out

    store = GraphStore(tmp_path / "learned")
    clock = Clock(100.0)
    bundle = SimpleNamespace(detectors={4: Det()},
                             classifier=AnomalyClassifier({"HC": Model(0.0), "TC": Model(1.0)}))
    svc = ClassificationService(bundle, Buffer(clock, start=90.0), pre=2.0, post=2.0, rate=RATE, max_wait=1.0,
                                clock=clock, sleep=clock.sleep, is_shutdown=lambda: False, store=store)
    answer = svc.handle(SimpleNamespace(anomaly_start_time_in_secs=97.0, node_id=6))
    assert not answer.ok and "unknown node 6" in answer.message            # not taught yet
    g = kitting_graph()
    spec = g.add_adaptive("move_to_box", "WC", "over_the_flap", [0, 0, 0, 1, 0, 0, 0])
    spec.introspection_model = conservative_reference(4, -413.5)
    store.save(g)
    svc._follow_store()
    assert 6 in svc.known_nodes and svc.adaptive[6].threshold == -413.5   # node 4's model, its own threshold
