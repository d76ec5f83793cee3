"""Inputs that cannot poison a running stream (issue 10): each single bad sample is rejected,
counted and reported, and what follows is exactly what it would have been without it."""

import logging

import numpy as np
import pytest

from smach_recovery.errors import ConfigError
from smach_recovery.introspection import FeatureSpec, FeatureStream, compute_features
from smach_recovery.introspection.rejects import StampWindow, ThrottledLog

from .test_features import synthetic

EPOCH = 1.7e9


class Clock:
    """The node's clock, set by the test (ROS time in seconds)."""

    def __init__(self, now=0.0):
        self.now = now

    def __call__(self):
        return self.now


def replay(data, fs, clock, step=0.01, inject=(), order=("endpoint", "wrench", "tactile")):
    """Feed ``data`` in ``step``-second chunks with the clock at the chunk's end (sensor data a
    few ms behind the clock, as on the robot); ``inject``: (before_time, stream, arrays) pushed
    once the clock passes ``before_time``.  Returns the rows polled after every chunk."""
    t_all = np.concatenate([data[s][0] for s in data])
    t0, t1 = np.nanmin(t_all), np.nanmax(t_all)
    pending = sorted(inject, key=lambda x: x[0])
    out = []
    edges = np.arange(t0, t1 + step, step)
    for lo, hi in zip(edges[:-1], edges[1:]):
        clock.now = hi + 0.002
        while pending and pending[0][0] <= hi:
            _, stream, arrays = pending.pop(0)
            getattr(fs, f"push_{stream}")(*arrays)
        for name in order:
            t, *vals = data[name]
            sel = (t >= lo) & (t < hi)
            getattr(fs, f"push_{name}")(t[sel], *(v[sel] for v in vals))
        out.append(fs.poll())
    return np.concatenate([o.t for o in out]), np.concatenate([o.X for o in out], axis=0)


def online(clock, **kw):
    return FeatureStream(FeatureSpec(), stamps=StampWindow(clock=clock, **kw))


@pytest.fixture
def data(rng):
    d = synthetic(rng, duration=2.0)
    return {k: (v[0] + EPOCH, *v[1:]) for k, v in d.items()}


def test_one_wrench_stamped_1000_s_ahead_is_rejected_and_the_stream_goes_on(data, caplog):
    clock = Clock()
    clean_t, clean_X = replay(data, online(clock), clock)
    fs = online(clock)
    bad = (np.array([EPOCH + 1000.0]), np.ones((1, 6)))
    with caplog.at_level(logging.WARNING, logger="smach_recovery.introspection"):
        t, X = replay(data, fs, clock, inject=[(EPOCH + 1.0, "wrench", bad)])
    np.testing.assert_array_equal(t, clean_t)
    np.testing.assert_array_equal(X, clean_X)            # nothing frozen after the bad sample
    assert fs.stats["wrench"]["dropped_future"] == 1
    assert fs.stats["wrench"]["dropped_out_of_order"] == 0
    assert any("wrench" in r.getMessage() and "after the clock" in r.getMessage() for r in caplog.records)


def test_the_future_tolerance_is_a_parameter(data):
    clock = Clock()
    ahead = (np.array([EPOCH + 1.0 + 0.3]), np.ones((1, 6)))
    fs = online(clock, max_future_s=0.2)
    replay(data, fs, clock, inject=[(EPOCH + 1.0, "wrench", ahead)])
    assert fs.stats["wrench"]["dropped_future"] == 1
    fs = online(clock)                     # default 2 s: 0.3 s ahead is within the tolerance
    replay(data, fs, clock, inject=[(EPOCH + 1.0, "wrench", ahead)])
    assert fs.stats["wrench"]["dropped_future"] == 0
    with pytest.raises(ConfigError, match="max_future_s"):
        StampWindow(max_future_s=0)


@pytest.mark.parametrize("stamp,reason", [(0.0, "unstamped"), (-3.0, "unstamped"), (np.nan, "nonfinite"),
                                          (np.inf, "nonfinite"), (EPOCH - 3600.0, "stale")])
def test_a_bad_first_stamp_neither_blocks_the_stream_nor_becomes_the_tare(data, stamp, reason):
    """Stamp 0 (ROS: none), negative, NaN, inf or an hour old, arriving first with a wild value:
    before, it became the wrench stream's first sample -- and the tare of the whole run."""
    clock = Clock()
    clean = online(clock)
    clean_t, clean_X = replay(data, clean, clock)
    fs = online(clock)
    t, X = replay(data, fs, clock, inject=[(-np.inf, "wrench", (np.array([stamp]), np.full((1, 6), 500.0)))])
    np.testing.assert_array_equal(t, clean_t)
    np.testing.assert_array_equal(X, clean_X)
    assert fs.stats["wrench"]["dropped_" + reason] == 1
    np.testing.assert_array_equal(fs.tare, clean.tare)


def test_a_sample_far_in_the_past_mid_stream_is_only_out_of_order(data):
    clock = Clock()
    clean_t, clean_X = replay(data, online(clock), clock)
    fs = online(clock)
    old = (np.array([EPOCH + 0.2]), np.full((1, 2, 28), 1e3))
    t, X = replay(data, fs, clock, inject=[(EPOCH + 1.5, "tactile", old)])
    np.testing.assert_array_equal(X, clean_X)
    assert fs.stats["tactile"]["dropped_out_of_order"] == 1


def test_without_a_clock_recordings_may_start_at_zero(rng):
    d = synthetic(rng, duration=1.0)
    assert d["wrench"][0][0] == 0.0
    rows = compute_features(**d)
    assert len(rows.t) > 150


def test_a_twist_of_1e200_never_becomes_an_inf_row(data):
    """Finite but absurd: its square overflows the norm (an inf row in Redis before)."""
    clock = Clock()
    clean_t, clean_X = replay(data, online(clock), clock)
    te, pose, twist, ew = data["endpoint"]
    twist = twist.copy()
    twist[60, 0] = 1e200
    bad = dict(data, endpoint=(te, pose, twist, ew))
    fs = online(clock)
    t, X = replay(bad, fs, clock)
    assert np.isfinite(X).all()
    assert fs.stats["endpoint"]["dropped_implausible"] == 1
    # the sample before it is held one period longer; every other row is unchanged
    same = np.isin(t, clean_t)
    assert same.all() and len(t) == len(clean_t)
    held = (t >= te[60]) & (t < te[61])
    np.testing.assert_array_equal(X[~held], clean_X[~held])
    # with the magnitude check off, the overflowing rows themselves are dropped and counted
    fs = FeatureStream(FeatureSpec(), stamps=StampWindow(clock=clock), max_abs=np.inf)
    with np.errstate(over="ignore"):
        t, X = replay(bad, fs, clock)
    assert np.isfinite(X).all()
    assert fs.stats["rows_dropped_nonfinite"] == np.count_nonzero(held)
    np.testing.assert_array_equal(t, clean_t[~held])


def test_nan_in_a_wrench_is_dropped_and_counted(data):
    clock = Clock()
    tw, W = data["wrench"]
    W = W.copy()
    W[1200, 3] = np.nan
    fs = online(clock)
    t, X = replay(dict(data, wrench=(tw, W)), fs, clock)
    assert np.isfinite(X).all()
    assert fs.stats["wrench"]["dropped_nonfinite"] == 1


def test_reports_are_rate_limited():
    lines = []

    class Log:
        def warning(self, msg):
            lines.append(msg)

    now = [0.0]
    log = ThrottledLog(Log(), interval_s=10.0, clock=lambda: now[0])
    for i in range(100):
        now[0] = i * 0.5
        log.warn("k", f"bad {i}")
    assert len(lines) == 5                         # t = 0, 10, 20, 30, 40
    assert "suppressed" in lines[1] and lines[0] == "bad 0"


# ---------------------------------------------------------------- skill tags
def test_a_late_tag_labels_rows_by_stamp():
    """Tags were appended in arrival order and searched as if sorted: a tag arriving 3 s late
    relabelled every later row with its node."""
    from smach_recovery.introspection.online import TagTimeline
    tags = TagTimeline()
    tags.add(10.0, 1)
    tags.add(20.0, 2)
    assert tags.ids_at([21.0]).tolist() == [2]
    tags.add(17.0, 5)                        # stamped 17, arrives after the one stamped 20
    assert tags.ids_at([5.0, 15.0, 18.0, 21.0, 30.0]).tolist() == [0, 1, 5, 2, 2]
    assert tags.stats["late"] == 1           # rows up to 21 were already labelled
    assert tags.changes == [(10.0, 1), (17.0, 5), (20.0, 2)]


@pytest.mark.parametrize("stamp,reason", [(0.0, "unstamped"), (-1.0, "unstamped"), (np.nan, "nonfinite"),
                                          (EPOCH + 1000.0, "future"), (EPOCH - 3600.0, "stale")])
def test_a_tag_with_a_bad_stamp_is_rejected(stamp, reason, caplog):
    from smach_recovery.introspection.online import TagTimeline
    tags = TagTimeline(StampWindow(clock=Clock(EPOCH + 5.0)))
    tags.add(EPOCH + 1.0, 1)
    with caplog.at_level(logging.WARNING, logger="smach_recovery.introspection"):
        assert not tags.add(stamp, 7)
    assert tags.stats["rejected_" + reason] == 1
    assert tags.ids_at([EPOCH + 2.0, EPOCH + 2000.0]).tolist() == [1, 1]
    assert any("skill tag 7" in r.getMessage() for r in caplog.records)


def test_only_the_newest_tags_are_kept():
    from smach_recovery.introspection.online import TagTimeline
    tags = TagTimeline(keep=3)
    for k in range(1, 10):
        tags.add(float(k), k)
    tags.add(0.5, 99)                        # older than everything kept: trimmed at once
    assert [n for _, n in tags.changes] == [7, 8, 9]
    assert tags.ids_at([8.5]).tolist() == [8]
