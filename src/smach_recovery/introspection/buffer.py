"""Rolling buffer of aligned feature rows in a local Redis Stream.

Key layout (``key`` defaults to ``introspection:features``)
----------------------------------------------------------
* ``<key>``  a Stream; one entry per feature row, entry id ``<ms>-<seq>`` where
  ``ms = floor(stamp * 1000)`` and ``seq`` counts rows of the same millisecond
  (0, 1, ...; from 1 when ``ms == 0`` because Redis forbids id ``0-0``).  Fields:
  ``t`` the exact stamp (8 bytes little-endian float64), ``x`` the row
  (``D`` little-endian float64 or float32), ``node`` the active node id (ASCII int).
* ``<key>:meta``  a Hash: ``schema_version``, ``dim``, ``dtype``, ``feature_names``
  (JSON list), ``retention_s``; rewritten after every (re)connection.

Trimming: every flush ends with ``XADD ... MINID ~ <newest_ms - retention_ms>``, so
the stream always holds at least the last ``retention_s`` seconds and at most that
plus one radix-tree node (``stream-node-max-entries``, 100 by default): memory is
flat however long the robot runs.

Failures: every Redis call is guarded.  While Redis is unreachable rows wait in
memory (at most ``max_pending_s`` seconds of feature time; older ones are
dropped and counted), reconnection is retried with exponential backoff
(``backoff_initial_s`` doubling up to ``backoff_max_s``) from inside
:meth:`write` / :meth:`window` calls, one warning is logged per outage and one
info line when it ends.  Nothing here raises into the caller's loop except
:class:`~smach_recovery.errors.DataError` for rows of the wrong shape.  Rows with a
non-finite value or stamp are dropped and counted (``rows_dropped_nonfinite``,
``rows_dropped_out_of_order``), so every row a window reads back is finite.
"""

import json
import logging
import math
import time
from collections import deque
from typing import NamedTuple

import numpy as np

from ..errors import ConfigError, DataError
from .rejects import ThrottledLog

__all__ = ["RedisFeatureBuffer", "Window", "stream_id", "BUFFER_SCHEMA_VERSION"]

BUFFER_SCHEMA_VERSION = 1
_SEQ_MAX = "18446744073709551615"


def stream_id(ms, seq):
    return f"{int(ms)}-{int(seq)}"


class Window(NamedTuple):
    """Rows read back: ``t (T,)`` stamps, ``X (T, D)`` rows, ``node (T,)`` int node ids."""
    t: np.ndarray
    X: np.ndarray
    node: np.ndarray


def _default_client_factory(host, port, db, timeout):
    import redis  # local import: the package must import without redis installed
    return redis.Redis(host=host, port=port, db=db, socket_timeout=timeout,
                       socket_connect_timeout=timeout, retry_on_timeout=False)


def _redis_errors():
    try:
        import redis
        # RedisError covers connection loss, timeouts and server-side errors (e.g. WRONGTYPE):
        # all of them are counted and retried, none reaches the caller's loop
        return (redis.exceptions.RedisError, OSError)
    except ImportError:  # pragma: no cover - only with an injected fake client
        return (ConnectionError, TimeoutError, OSError)


class RedisFeatureBuffer:
    """Write feature rows into a Redis Stream and read time windows back.

    Parameters
    ----------
    dim : int, row width D
    key : str, stream key (``<key>:meta`` holds the metadata)
    host, port, db : Redis address
    retention_s : float, keep at least this many seconds (default 10)
    dtype : 'float64' (exact round trip, default) or 'float32'
    feature_names : optional list of D names stored in the metadata
    max_pending_s : float, seconds of rows kept in memory while Redis is down (default 5)
    backoff_initial_s, backoff_max_s : reconnection backoff bounds
    timeout_s : socket connect/read timeout of each Redis call
    logger : object with ``warning`` and ``info`` (``logging.Logger`` or an adapter
        over ``rospy.logwarn``/``rospy.loginfo``); default: this module's logger
    clock : callable returning seconds (monotonic) for the backoff; injectable for tests
    client_factory : callable ``(host, port, db, timeout) -> redis.Redis``
    """

    def __init__(self, dim, key="introspection:features", host="127.0.0.1", port=6379, db=0,
                 retention_s=10.0, dtype="float64", feature_names=None, max_pending_s=5.0,
                 backoff_initial_s=0.05, backoff_max_s=2.0, timeout_s=0.25, logger=None,
                 clock=time.monotonic, client_factory=_default_client_factory):
        if isinstance(dim, bool) or not isinstance(dim, int) or dim < 1:
            raise ConfigError(f"RedisFeatureBuffer: dim must be a positive integer, got {dim!r}")
        if dtype not in ("float64", "float32"):
            raise ConfigError(f"RedisFeatureBuffer: dtype must be 'float64' or 'float32', got {dtype!r}")
        for name, v in (("retention_s", retention_s), ("max_pending_s", max_pending_s),
                        ("backoff_initial_s", backoff_initial_s), ("backoff_max_s", backoff_max_s),
                        ("timeout_s", timeout_s)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise ConfigError(f"RedisFeatureBuffer: {name} must be a number > 0, got {v!r}")
        if feature_names is not None and len(feature_names) != dim:
            raise ConfigError(f"RedisFeatureBuffer: {len(feature_names)} feature names for dim {dim}")
        self.dim = dim
        self.key = key
        self.meta_key = key + ":meta"
        self.address = f"{host}:{port}/{db}"
        self.retention_s = float(retention_s)
        self.dtype = np.dtype("<f8" if dtype == "float64" else "<f4")
        self.feature_names = None if feature_names is None else list(feature_names)
        self.max_pending_s = float(max_pending_s)
        self.backoff_initial_s = float(backoff_initial_s)
        self.backoff_max_s = float(backoff_max_s)
        self.log = logger if logger is not None else logging.getLogger(__name__)
        self._clock = clock
        self._errors = _redis_errors()
        self._client = client_factory(host, port, db, timeout_s)
        self._pending = deque()        # (stamp, id, fields) not yet acknowledged by Redis
        self._last_ms = -1
        self._last_seq = -1
        self._newest_stamp = -math.inf
        self._down_since = None        # clock time the current outage started (None = up)
        self._backoff = 0.0
        self._next_try = -math.inf
        self._meta_written = False
        self.last_read_complete = True
        self._throttled = ThrottledLog(self.log, 10.0, clock)
        self.stats = {"rows_written": 0, "rows_dropped_out_of_order": 0, "rows_dropped_nonfinite": 0,
                      "rows_dropped_disconnected": 0,
                      "rows_duplicate": 0, "rows_rejected": 0, "write_failures": 0, "read_failures": 0,
                      "outages": 0}

    # ---------------------------------------------------------------- writing
    def write(self, stamps, rows, node_id):
        """Queue rows ``(T, D)`` stamped ``(T,)`` with node id(s) (int or ``(T,)`` ints) and
        flush to Redis when it is reachable.  Returns the number of rows accepted."""
        stamps = np.asarray(stamps, dtype=np.float64).reshape(-1)
        rows = np.asarray(rows, dtype=np.float64)
        if rows.ndim != 2 or rows.shape != (len(stamps), self.dim):
            raise DataError(f"RedisFeatureBuffer.write: expected rows ({len(stamps)}, {self.dim}), got {rows.shape}")
        try:
            nodes = np.broadcast_to(np.asarray(node_id, dtype=np.int64), stamps.shape)
        except ValueError:
            raise DataError(f"RedisFeatureBuffer.write: node_id must be an int or {len(stamps)} ints, "
                            f"got {node_id!r}") from None
        keep = range(len(stamps))
        if not np.isfinite(rows).all():       # a non-finite row would fail every window that covers it
            finite = np.isfinite(rows).all(axis=1)
            keep = np.flatnonzero(finite)
            bad = stamps[~finite]
            self.stats["rows_dropped_nonfinite"] += len(bad)
            self._throttled.warn("nonfinite", lambda: (
                f"feature buffer {self.address} key {self.key!r}: dropped {len(bad)} non-finite row(s) "
                f"stamped {bad[0]:.6f}..{bad[-1]:.6f}; {self.stats['rows_dropped_nonfinite']} so far"))
        packed = rows.astype(self.dtype)
        accepted = 0
        for i in keep:
            s = float(stamps[i])
            if not (math.isfinite(s) and s >= 0.0):
                self.stats["rows_dropped_out_of_order"] += 1
                continue
            ms = int(math.floor(s * 1000.0))
            if ms > self._last_ms:
                seq = 1 if ms == 0 else 0
            elif ms == self._last_ms and s > self._newest_stamp:
                seq = self._last_seq + 1
            else:
                self.stats["rows_dropped_out_of_order"] += 1
                continue
            self._last_ms, self._last_seq, self._newest_stamp = ms, seq, s
            fields = {"t": np.float64(s).astype("<f8").tobytes(), "x": packed[i].tobytes(),
                      "node": str(int(nodes[i]))}
            self._pending.append((s, stream_id(ms, seq), fields))
            accepted += 1
        self.flush()
        return accepted

    def flush(self):
        """Send queued rows now (if Redis is reachable or the backoff has expired)."""
        if not self._pending:
            return
        if self._down_since is not None and self._clock() < self._next_try:
            self._bound_pending()
            return
        try:
            if not self._meta_written:
                self._write_meta()
            pipe = self._client.pipeline(transaction=False)
            entries = list(self._pending)
            minid = stream_id(max(int(math.floor(self._newest_stamp * 1000.0 - self.retention_s * 1000.0)), 0), 0)
            for k, (_, sid, fields) in enumerate(entries):
                if k == len(entries) - 1:
                    pipe.xadd(self.key, fields, id=sid, minid=minid, approximate=True)
                else:
                    pipe.xadd(self.key, fields, id=sid)
            results = pipe.execute(raise_on_error=False)
        except self._errors as exc:
            self._failed("write", exc)
            self._bound_pending()
            return
        for res in results:
            if isinstance(res, Exception):
                if "equal or smaller" in str(res):   # already written before a lost reply
                    self.stats["rows_duplicate"] += 1
                else:
                    if self.stats["rows_rejected"] == 0:   # logged once; then only counted
                        self.log.warning(f"feature buffer {self.address} key {self.key!r}: Redis rejected "
                                         f"a row ({res}); further rejections are only counted")
                    self.stats["rows_rejected"] += 1
            else:
                self.stats["rows_written"] += 1
        self._pending.clear()
        self._recovered()

    def _write_meta(self):
        self._client.hset(self.meta_key, mapping={
            "schema_version": BUFFER_SCHEMA_VERSION, "dim": self.dim, "dtype": self.dtype.name,
            "feature_names": json.dumps(self.feature_names), "retention_s": self.retention_s})
        self._meta_written = True

    def _bound_pending(self):
        cutoff = self._newest_stamp - self.max_pending_s
        while self._pending and self._pending[0][0] < cutoff:
            self._pending.popleft()
            self.stats["rows_dropped_disconnected"] += 1

    # ----------------------------------------------------------- connection
    def _failed(self, what, exc):
        self.stats[f"{what}_failures"] += 1
        now = self._clock()
        self._meta_written = False
        if self._down_since is None:
            self._down_since = now
            self.stats["outages"] += 1
            self._backoff = self.backoff_initial_s
            self.log.warning(f"feature buffer: Redis at {self.address} unreachable or failing ({type(exc).__name__}: {exc}); "
                             f"keeping up to {self.max_pending_s:g} s of rows in memory and retrying")
        else:
            self._backoff = min(2.0 * self._backoff, self.backoff_max_s)
        self._next_try = now + self._backoff

    def _recovered(self):
        if self._down_since is not None:
            self.log.info(f"feature buffer: Redis at {self.address} reachable again after "
                          f"{self._clock() - self._down_since:.2f} s (rows dropped so far: "
                          f"{self.stats['rows_dropped_disconnected']})")
            self._down_since = None
            self._backoff = 0.0

    @property
    def connected(self):
        """False during an outage (between a failed call and the next successful one)."""
        return self._down_since is None

    # ---------------------------------------------------------------- reading
    def window(self, t_start, t_end):
        """Rows with ``t_start <= stamp <= t_end`` (Redis plus rows still queued in memory).

        During an outage only the queued rows are returned and
        :attr:`last_read_complete` is False.
        """
        self.flush()
        t_start, t_end = float(t_start), float(t_end)
        got = {}
        self.last_read_complete = False
        if t_end >= t_start and (self._down_since is None or self._clock() >= self._next_try):
            lo = stream_id(max(int(math.floor(t_start * 1000.0)), 0), 0)
            hi = f"{max(int(math.floor(t_end * 1000.0)), 0)}-{_SEQ_MAX}"
            try:
                entries = self._client.xrange(self.key, min=lo, max=hi)
                self.last_read_complete = True
                self._recovered()
            except self._errors as exc:
                self._failed("read", exc)
                entries = []
            for sid, fields in entries:
                got[sid.decode() if isinstance(sid, bytes) else sid] = fields
        for _, sid, fields in self._pending:
            got.setdefault(sid, {k.encode(): (v.encode() if isinstance(v, str) else v) for k, v in fields.items()})
        return self._decode(got, t_start, t_end)

    def span(self):
        """``(oldest, newest)`` stamps of the rows held (Redis plus the queue), or None if it holds
        none or Redis cannot be read.  Two one-entry reads, so a caller can tell at once whether
        a time is still held."""
        self.flush()
        got = {}
        if self._down_since is not None and self._clock() < self._next_try:
            return None                  # Redis may hold rows we cannot see: unknown
        try:
            for sid, fields in (list(self._client.xrange(self.key, count=1)) +
                                list(self._client.xrevrange(self.key, count=1))):
                got[sid.decode() if isinstance(sid, bytes) else sid] = fields
            self._recovered()
        except self._errors as exc:
            self._failed("read", exc)
            return None
        for _, sid, fields in (self._pending[0], self._pending[-1]) if self._pending else ():
            got.setdefault(sid, {k.encode(): (v.encode() if isinstance(v, str) else v) for k, v in fields.items()})
        t = self._decode(got, -math.inf, math.inf).t
        return (float(t[0]), float(t[-1])) if len(t) else None

    def _decode(self, got, t_start, t_end):
        order = sorted(got, key=lambda s: tuple(int(p) for p in s.split("-")))
        t, X, node = [], [], []
        for sid in order:
            f = got[sid]
            try:
                s = float(np.frombuffer(f[b"t"], dtype="<f8")[0])
                x = np.frombuffer(f[b"x"], dtype=self.dtype)
                n = int(f[b"node"])
            except (KeyError, IndexError, ValueError):
                self.stats["rows_rejected"] += 1
                continue
            if x.shape != (self.dim,) or not (t_start <= s <= t_end):
                continue
            t.append(s)
            X.append(x)
            node.append(n)
        if not t:
            return Window(np.empty(0), np.empty((0, self.dim)), np.empty(0, dtype=np.int64))
        return Window(np.asarray(t), np.asarray(X, dtype=np.float64), np.asarray(node, dtype=np.int64))

    # -------------------------------------------------------------- utilities
    @property
    def newest_stamp(self):
        return None if self._newest_stamp == -math.inf else self._newest_stamp

    @property
    def pending(self):
        """Rows queued in memory (not yet acknowledged by Redis)."""
        return len(self._pending)

    def length(self):
        """XLEN of the stream, or None if Redis is unreachable."""
        try:
            return int(self._client.xlen(self.key))
        except self._errors as exc:
            self._failed("read", exc)
            return None

    def memory_usage(self):
        """``MEMORY USAGE`` of the stream key in bytes, or None."""
        try:
            return self._client.memory_usage(self.key)
        except self._errors as exc:
            self._failed("read", exc)
            return None

    def close(self):
        """Try a last flush, then release the connection pool."""
        self._next_try = -math.inf
        self.flush()
        try:
            self._client.close()
        except self._errors:
            pass
