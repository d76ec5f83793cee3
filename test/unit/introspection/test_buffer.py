"""Rolling Redis buffer against a real throw-away redis-server: exact windows, flat memory
over a long run, reconnection after kill + restart, no exceptions while Redis is away."""

import time

import numpy as np
import pytest

from smach_recovery.errors import DataError
from smach_recovery.introspection import RedisFeatureBuffer


class ListLogger:
    def __init__(self):
        self.warnings, self.infos = [], []

    def warning(self, msg):
        self.warnings.append(msg)

    def info(self, msg):
        self.infos.append(msg)


def make(server, **kw):
    kw.setdefault("logger", ListLogger())
    return RedisFeatureBuffer(kw.pop("dim", 17), host="127.0.0.1", port=server.port, **kw)


def test_window_round_trip_is_exact(redis_server, rng):
    buf = make(redis_server, key="t:exact")
    t = np.arange(400) / 200.0 + 0.0001 * rng.random(400)
    X = rng.normal(size=(400, 17)) * 1e3
    nodes = np.repeat([1, 2, 3, 5], 100)
    for a in range(0, 400, 7):
        assert buf.write(t[a:a + 7], X[a:a + 7], nodes[a:a + 7]) == len(t[a:a + 7])
    assert buf.pending == 0 and buf.stats["rows_written"] == 400
    w = buf.window(t[50], t[349])
    np.testing.assert_array_equal(w.t, t[50:350])
    np.testing.assert_array_equal(w.X, X[50:350])
    np.testing.assert_array_equal(w.node, nodes[50:350])
    assert buf.last_read_complete
    # a second reader (another process in the real system) sees the same rows
    other = make(redis_server, key="t:exact")
    np.testing.assert_array_equal(other.window(-1.0, 10.0).X, X)
    meta = redis_server.client().hgetall("t:exact:meta")
    assert int(meta[b"dim"]) == 17 and meta[b"dtype"] == b"float64"


def test_same_millisecond_rows_and_stamp_zero_get_sequence_ids(redis_server):
    buf = make(redis_server, dim=2, key="t:ms", dtype="float32")
    t = np.array([0.0, 0.0002, 0.0004, 0.0011, 0.0015, 0.0015, 0.0012])   # last two: duplicate, backwards
    X = np.arange(14, dtype=float).reshape(7, 2) + 0.1
    assert buf.write(t, X, 4) == 5
    assert buf.stats["rows_dropped_out_of_order"] == 2
    ids = [e[0] for e in redis_server.client().xrange("t:ms")]
    assert ids == [b"0-1", b"0-2", b"0-3", b"1-0", b"1-1"]
    w = buf.window(0.0, 0.002)
    np.testing.assert_array_equal(w.t, t[:5])
    np.testing.assert_array_equal(w.X, X[:5].astype(np.float32).astype(np.float64))
    with pytest.raises(DataError, match="expected rows"):
        buf.write([1.0], np.zeros((1, 3)), 1)


def test_trimming_keeps_memory_flat_over_a_long_run(redis_server, rng):
    rate, retention = 200.0, 10.0
    buf = make(redis_server, key="t:trim", retention_s=retention)
    lengths, memory = [], []
    row = rng.normal(size=(20, 17))
    for step in range(600):                    # 60 s of 200 Hz in 100 ms chunks
        t = (step * 20 + np.arange(20)) / rate
        buf.write(t, row, 1 + step % 5)
        if step % 50 == 49:
            lengths.append(buf.length())
            memory.append(buf.memory_usage())
    assert buf.stats["rows_written"] == 12000 and buf.stats["write_failures"] == 0
    held = retention * rate
    assert all(held <= n <= held + 150 for n in lengths[2:]), lengths
    assert max(memory[4:]) <= 1.1 * min(memory[4:]), memory
    w = buf.window(60.0 - retention, 60.0)
    assert len(w.t) == int(retention * rate)         # the last 10 s are all there
    np.testing.assert_array_equal(w.X[-20:], row)


def test_reconnects_after_redis_is_killed_and_restarted(redis_server, rng):
    log = ListLogger()
    buf = make(redis_server, key="t:re", logger=log, backoff_initial_s=0.02, backoff_max_s=0.1,
               max_pending_s=1.0)
    rate = 200.0
    X = rng.normal(size=(2000, 17))
    t = np.arange(2000) / rate
    buf.write(t[:200], X[:200], 1)
    redis_server.kill()
    for a in range(200, 600, 2):                  # 2 s of rows while Redis is down: never raises
        buf.write(t[a:a + 2], X[a:a + 2], 2)
    assert not buf.connected and buf.stats["write_failures"] >= 1
    assert len(log.warnings) == 1 and "unreachable" in log.warnings[0]
    assert buf.pending <= 1.0 * rate + 2          # bounded: about max_pending_s of rows
    assert buf.stats["rows_dropped_disconnected"] >= 190
    w = buf.window(0.0, 100.0)                    # reads fall back to the in-memory rows
    assert not buf.last_read_complete and len(w.t) == buf.pending
    redis_server.start()
    time.sleep(0.15)                              # let the backoff expire
    for a in range(600, 800, 2):
        buf.write(t[a:a + 2], X[a:a + 2], 3)
    assert buf.connected and buf.pending == 0
    assert len(log.warnings) == 1 and len(log.infos) == 1 and "reachable again" in log.infos[0]
    w = buf.window(0.0, 100.0)
    assert buf.last_read_complete
    kept_from = 600 - buf.pending - (600 - 200 - buf.stats["rows_dropped_disconnected"])
    np.testing.assert_array_equal(w.t, t[kept_from:800])   # the outage's newest second + what came after
    np.testing.assert_array_equal(w.X, X[kept_from:800])
    assert buf.stats["outages"] == 1
    # a second outage logs once more
    redis_server.kill()
    buf.write(t[800:802], X[800:802], 3)
    buf.write(t[802:804], X[802:804], 3)
    assert len(log.warnings) == 2
    buf.close()


def test_never_raises_without_any_server(rng):
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]              # nothing listens there after the close
    log = ListLogger()
    buf = RedisFeatureBuffer(3, port=port, logger=log, max_pending_s=0.5, backoff_initial_s=0.01)
    t0 = time.perf_counter()
    for k in range(500):
        buf.write([k / 200.0], rng.normal(size=(1, 3)), 1)
    assert time.perf_counter() - t0 < 5.0
    assert len(log.warnings) == 1 and buf.pending <= 0.5 * 200 + 1
    assert buf.length() is None and buf.window(0, 10).X.shape[1] == 3


def test_rows_redis_already_holds_are_counted_not_duplicated(redis_server, rng):
    """Re-sending ids Redis already stored (a reply lost before a reconnect) adds nothing."""
    X = rng.normal(size=(10, 4))
    t = np.arange(10) / 100.0
    first = make(redis_server, dim=4, key="t:dup")
    first.write(t, X, 1)
    again = make(redis_server, dim=4, key="t:dup")   # same ids once more
    again.write(t, X + 1.0, 1)
    assert again.stats["rows_duplicate"] == 10 and again.stats["rows_written"] == 0
    assert again.pending == 0 and not again.log.warnings
    np.testing.assert_array_equal(again.window(0.0, 1.0).X, X)


def test_a_key_of_the_wrong_type_is_counted_and_logged_once(redis_server):
    redis_server.client().set("t:wrong", "not a stream")
    buf = make(redis_server, dim=2, key="t:wrong")
    for k in range(20):
        buf.write([k / 100.0], np.ones((1, 2)), 1)     # never raises
    assert buf.stats["rows_rejected"] == 20 and len(buf.log.warnings) == 1
    assert len(buf.window(0, 1).t) == 0 and buf.stats["read_failures"] >= 1


def test_a_non_finite_row_never_enters_the_buffer(redis_server, rng):
    """An inf feature row once in Redis failed every classification whose window covered it."""
    buf = make(redis_server, dim=3, key="t:inf")
    X = rng.normal(size=(10, 3))
    X[4, 1] = np.inf
    X[7, 0] = np.nan
    t = 100.0 + np.arange(10) / 200.0
    assert buf.write(t, X, 1) == 8
    assert buf.stats["rows_dropped_nonfinite"] == 2
    assert len(buf.log.warnings) == 1 and "100.020000" in buf.log.warnings[0]
    win = buf.window(0, 1e12)
    assert np.isfinite(win.X).all()
    np.testing.assert_array_equal(win.t, np.delete(t, [4, 7]))


def test_span_is_the_oldest_and_newest_row_held(redis_server):
    buf = make(redis_server, dim=2, key="t:span")
    assert buf.span() is None
    t = 50.0 + np.arange(100) / 200.0
    buf.write(t, np.zeros((100, 2)), 1)
    assert buf.span() == (t[0], t[-1])
