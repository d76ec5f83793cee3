"""The introspection feature vector, one library for the offline dataset code and the online node.

Pipeline (identical in batch and streaming use)::

    raw samples --accept--> per-stream buffer --ZOH (+ causal raw average)--> sampled
    streams at each tick t_k = k / rate --feature blocks--> row --causal output average--> row

The default feature set is the paper's (Exp. 1), D = 17::

    force (3), torque (3)            wrist FT sensor  (/robotiq_force_torque_wrench)
    linear, angular velocity (3+3)   endpoint twist   (/robot/limb/right/endpoint_state)
    |force| |torque| |v| |w| (4)     l2 norms of the above
    max(sigma_l, sigma_r) (1)        per-finger std over the 28 taxels, max over the fingers

:func:`compute_features` (whole arrays) is :class:`FeatureStream` fed once, so the
two cannot drift apart; the code is written so that chunking does not change a
single bit of the result (see :mod:`.resample`).
"""

from dataclasses import dataclass
from typing import NamedTuple

import logging

import numpy as np

from ..errors import ConfigError, DataError
from .rejects import StampWindow, ThrottledLog
from .resample import StreamBuffer, first_tick_at_or_after, last_tick_at_or_before, tick_times

__all__ = [
    "STREAMS",
    "SOURCES",
    "Components",
    "Norm",
    "TactileStd",
    "FeatureSpec",
    "FeatureRows",
    "FeatureStream",
    "compute_features",
    "features_from_batch",
    "default_spec",
    "default_blocks",
]

#: raw streams and the width of one sample (endpoint = pose 7 + twist 6 + wrench 6)
STREAMS = {"endpoint": 19, "wrench": 6, "tactile": 56, "dynamic": 2}

#: named signals: (stream, first column, last column + 1, component labels)
SOURCES = {
    "force": ("wrench", 0, 3, ("x", "y", "z")),
    "torque": ("wrench", 3, 6, ("x", "y", "z")),
    "position": ("endpoint", 0, 3, ("x", "y", "z")),
    "orientation": ("endpoint", 3, 7, ("qw", "qx", "qy", "qz")),
    "linear_velocity": ("endpoint", 7, 10, ("x", "y", "z")),
    "angular_velocity": ("endpoint", 10, 13, ("x", "y", "z")),
    "endpoint_force": ("endpoint", 13, 16, ("x", "y", "z")),
    "endpoint_torque": ("endpoint", 16, 19, ("x", "y", "z")),
    "tactile": ("tactile", 0, 56, tuple(f"f{f}_{i}" for f in range(2) for i in range(28))),
    "dynamic": ("dynamic", 0, 2, ("f0", "f1")),
}


def _source(name):
    if name not in SOURCES:
        raise ConfigError(f"unknown feature source {name!r}; expected one of {sorted(SOURCES)}")
    return SOURCES[name]


@dataclass(frozen=True)
class Components:
    """The components of a source signal as they are (e.g. force -> 3 dims)."""
    source: str
    name: str = ""

    kind = "components"

    def __post_init__(self):
        _source(self.source)
        if not self.name:
            object.__setattr__(self, "name", self.source)

    @property
    def stream(self):
        return SOURCES[self.source][0]

    @property
    def names(self):
        return [f"{self.name}_{c}" for c in SOURCES[self.source][3]]

    def compute(self, sampled):
        _, a, b, _ = SOURCES[self.source]
        return sampled[self.stream][:, a:b]


@dataclass(frozen=True)
class Norm:
    """The l2 norm of a source signal (1 dim)."""
    source: str
    name: str = ""

    kind = "norm"

    def __post_init__(self):
        _source(self.source)
        if not self.name:
            object.__setattr__(self, "name", f"{self.source}_norm")

    @property
    def stream(self):
        return SOURCES[self.source][0]

    @property
    def names(self):
        return [self.name]

    def compute(self, sampled):
        _, a, b, _ = SOURCES[self.source]
        x = sampled[self.stream]
        total = x[:, a] * x[:, a]
        for c in range(a + 1, b):  # explicit fixed-order sum: chunk-invariant
            total = total + x[:, c] * x[:, c]
        return np.sqrt(total)[:, None]


@dataclass(frozen=True)
class TactileStd:
    """Per-finger population std over the 28 taxels; ``reduce='max'`` keeps the larger (1 dim,
    the paper's ``max_sigma[sigma_l, sigma_r]``), ``reduce='none'`` keeps both (2 dims)."""
    reduce: str = "max"
    name: str = ""

    kind = "tactile_std"
    stream = "tactile"

    def __post_init__(self):
        if self.reduce not in ("max", "none"):
            raise ConfigError(f"tactile_std.reduce must be 'max' or 'none', got {self.reduce!r}")
        if not self.name:
            object.__setattr__(self, "name", "tactile_std_max" if self.reduce == "max" else "tactile_std")

    @property
    def names(self):
        return [self.name] if self.reduce == "max" else [f"{self.name}_f0", f"{self.name}_f1"]

    def compute(self, sampled):
        taxels = sampled["tactile"].reshape(-1, 2, 28)
        sigma = taxels.std(axis=2)
        return sigma.max(axis=1)[:, None] if self.reduce == "max" else sigma


_BLOCK_KINDS = {cls.kind: cls for cls in (Components, Norm, TactileStd)}


def default_blocks():
    """The paper's D = 17 feature set (Exp. 1)."""
    sig = ("force", "torque", "linear_velocity", "angular_velocity")
    return tuple([Components(s) for s in sig] + [Norm(s) for s in sig] + [TactileStd("max")])


@dataclass(frozen=True)
class FeatureSpec:
    """What to compute: blocks, output rate and the two optional causal smoothers.

    Parameters
    ----------
    blocks : sequence of Components / Norm / TactileStd
    rate : float, output ticks per second (default ``None``: ``features.rate`` of
        ``config/introspection.yaml``)
    raw_average : dict stream -> int, causal moving average over that many raw
        samples before zero-order hold (1 = none; e.g. ``{"wrench": 5}``)
    output_average : int, causal moving average over that many output rows (1 = none;
        the original kitting data used 5)
    max_buffer_seconds : float, a stream whose samples pile up this long ahead of the
        slowest stream starts losing its oldest samples (counted as ``overflow``); converted
        to a sample count with the mock Baxter's nominal rates (100 Hz endpoint, 1 kHz others)
    """
    blocks: tuple = None
    rate: float = None
    raw_average: tuple = ()
    output_average: int = 1
    max_buffer_seconds: float = 30.0
    tare_seconds: float = 0.5   # zero the wrist FT on the mean of its first seconds (0: raw)

    def __post_init__(self):
        blocks = default_blocks() if self.blocks is None else tuple(self.blocks)
        if not blocks:
            raise ConfigError("FeatureSpec needs at least one feature block")
        for b in blocks:
            if not isinstance(b, tuple(_BLOCK_KINDS.values())):
                raise ConfigError(f"feature block must be Components, Norm or TactileStd, got {b!r}")
        object.__setattr__(self, "blocks", blocks)
        names = self.feature_names
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"feature names must be unique, got duplicates {dup}")
        if self.rate is None:
            from .settings import IntrospectionSettings
            object.__setattr__(self, "rate", IntrospectionSettings.load_default().features.rate)
        if isinstance(self.rate, bool) or not isinstance(self.rate, (int, float)) or not self.rate > 0:
            raise ConfigError(f"feature rate must be a positive number (Hz), got {self.rate!r}")
        object.__setattr__(self, "rate", float(self.rate))
        raw = dict(self.raw_average)
        for s, w in raw.items():
            if s not in STREAMS:
                raise ConfigError(f"raw_average: unknown stream {s!r}; expected one of {sorted(STREAMS)}")
            if isinstance(w, bool) or not isinstance(w, int) or w < 1:
                raise ConfigError(f"raw_average[{s!r}] must be an integer >= 1, got {w!r}")
        object.__setattr__(self, "raw_average", tuple(sorted(raw.items())))
        w = self.output_average
        if isinstance(w, bool) or not isinstance(w, int) or w < 1:
            raise ConfigError(f"output_average must be an integer >= 1, got {w!r}")
        if not self.max_buffer_seconds > 0:
            raise ConfigError(f"max_buffer_seconds must be > 0, got {self.max_buffer_seconds!r}")
        t = self.tare_seconds
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 <= t <= 10:
            raise ConfigError(f"tare_seconds must be a number of seconds in [0, 10], got {t!r}")
        object.__setattr__(self, "tare_seconds", float(t))

    @property
    def feature_names(self):
        return [n for b in self.blocks for n in b.names]

    @property
    def dim(self):
        return len(self.feature_names)

    @property
    def streams(self):
        """The raw streams this spec needs, in a fixed order."""
        used = {b.stream for b in self.blocks}
        return tuple(s for s in STREAMS if s in used)

    def average_of(self, stream):
        return dict(self.raw_average).get(stream, 1)

    def to_dict(self):
        blocks = []
        for b in self.blocks:
            d = {"kind": b.kind, "name": b.name}
            d.update({"source": b.source} if hasattr(b, "source") else {"reduce": b.reduce})
            blocks.append(d)
        return {"rate": self.rate, "alignment": "zero_order_hold", "blocks": blocks,
                "raw_average": dict(self.raw_average), "output_average": self.output_average,
                "max_buffer_seconds": self.max_buffer_seconds, "tare_seconds": self.tare_seconds,
                "feature_names": self.feature_names}

    @classmethod
    def from_dict(cls, d, source="features"):
        """Build from a plain mapping (YAML / rosparam / a manifest's ``to_dict``)."""
        if not isinstance(d, dict):
            raise ConfigError(f"{source} must be a mapping, got {type(d).__name__}")
        known = {"rate", "alignment", "blocks", "raw_average", "output_average",
                 "max_buffer_seconds", "tare_seconds", "feature_names"}
        extra = sorted(set(d) - known)
        if extra:
            raise ConfigError(f"{source}: unknown keys {extra}; expected a subset of {sorted(known)}")
        if d.get("alignment", "zero_order_hold") != "zero_order_hold":
            raise ConfigError(f"{source}.alignment must be 'zero_order_hold', got {d['alignment']!r}")
        blocks = None
        if "blocks" in d:
            blocks = []
            for i, b in enumerate(d["blocks"]):
                if not isinstance(b, dict) or b.get("kind") not in _BLOCK_KINDS:
                    raise ConfigError(f"{source}.blocks[{i}] must be a mapping with kind in "
                                      f"{sorted(_BLOCK_KINDS)}, got {b!r}")
                args = {k: v for k, v in b.items() if k != "kind"}
                try:
                    blocks.append(_BLOCK_KINDS[b["kind"]](**args))
                except TypeError as exc:
                    raise ConfigError(f"{source}.blocks[{i}]: {exc}") from None
        spec = cls(blocks=blocks, rate=d.get("rate"), raw_average=d.get("raw_average", {}) or {},
                   output_average=d.get("output_average", 1),
                   max_buffer_seconds=d.get("max_buffer_seconds", 30.0),
                   tare_seconds=d.get("tare_seconds", 0.0))
        if "feature_names" in d and list(d["feature_names"]) != spec.feature_names:
            raise ConfigError(f"{source}.feature_names {d['feature_names']} do not match the blocks "
                              f"({spec.feature_names})")
        return spec


def default_spec(rate=None, tare_seconds=0.5):
    """The paper's 17 features at ``rate`` Hz (default: the settings file's), the wrist FT zeroed on its first
    ``tare_seconds`` (start introspection with the arm at rest and the hand empty, as
    one zeroes a Robotiq sensor before a task)."""
    return FeatureSpec(rate=rate, tare_seconds=tare_seconds)


class FeatureRows(NamedTuple):
    """Aligned feature rows: ``t (T,)`` tick stamps and ``X (T, D)``."""
    t: np.ndarray
    X: np.ndarray


_RATES = {"endpoint": 100.0, "wrench": 1000.0, "tactile": 1000.0, "dynamic": 1000.0}

#: largest magnitude a raw value may have (m, m/s, N, Nm, taxel counts are all far below);
#: a larger one is a corrupt reading: its square would overflow a norm, or it would become
#: the wrist FT's tare for the rest of the run
MAX_ABS_VALUE = 1e9


class FeatureStream:
    """Streaming feature extraction: push raw samples as they arrive, :meth:`poll` rows.

    A tick ``t_k`` is complete (and emitted by :meth:`poll`) once every stream the
    spec needs has an accepted sample with stamp ``>= t_k`` (so no later sample can
    change its zero-order-hold value), or once :meth:`advance_to` declared it done.
    Output starts at the first tick at which every needed stream has a sample.

    Dropped (and counted in :attr:`stats`, reported through ``logger`` at most once per
    ``log_interval_s`` per stream and reason): samples with a non-finite stamp or value
    (``dropped_nonfinite``), with a value beyond ``max_abs`` (``dropped_implausible``),
    stamped outside ``stamps`` (a :class:`~.rejects.StampWindow`: ``dropped_unstamped``,
    ``dropped_stale``, ``dropped_future``), not later than the previous accepted one of the
    same stream (``dropped_out_of_order``), at or before a tick already emitted through
    :meth:`advance_to` (``dropped_late``).  A rejected sample never moves the stream's
    order watermark.  Rows that come out non-finite anyway are dropped
    (``rows_dropped_nonfinite``).

    Parameters
    ----------
    spec : FeatureSpec (default :func:`default_spec`)
    stamps : StampWindow or None; online use passes the node's clock (default: no clock,
        any finite stamp -- recordings may start at 0)
    max_abs : float, largest accepted magnitude of a raw value (default ``MAX_ABS_VALUE``)
    logger : object with ``warning(str)`` (default: this module's logger)
    """

    def __init__(self, spec=None, stamps=None, max_abs=MAX_ABS_VALUE, logger=None, log_interval_s=10.0):
        self._args = (spec, stamps, max_abs, logger, log_interval_s)
        self.spec = default_spec() if spec is None else spec
        self.stamp_window = StampWindow(require_positive=False) if stamps is None else stamps
        if not isinstance(self.stamp_window, StampWindow):
            raise ConfigError(f"stamps must be a StampWindow or None, got {stamps!r}")
        if isinstance(max_abs, bool) or not isinstance(max_abs, (int, float)) or not max_abs > 0:
            raise ConfigError(f"max_abs must be a number > 0, got {max_abs!r}")
        self.max_abs = float(max_abs)
        self.log = ThrottledLog(logger if logger is not None else logging.getLogger(__name__), log_interval_s)
        self.rows_dropped_nonfinite = 0
        self._buffers = {s: StreamBuffer(s, STREAMS[s],
                                         max_samples=int(self.spec.max_buffer_seconds * _RATES[s]) + 64)
                         for s in self.spec.streams}
        self._k_next = None        # next tick to emit
        self._horizon = -np.inf    # every tick <= horizon has been emitted (advance_to)
        self._carry = np.empty((0, self.spec.dim))  # last output_average - 1 unsmoothed rows
        self.ticks_emitted = 0
        self._tare = None              # (6,) FT offset once known
        self._tare_pending = []        # (stamps, values) received before it is known
        self._uses_endpoint_wrench = bool({"endpoint_force", "endpoint_torque"}
                                          & {getattr(b, "source", None) for b in self.spec.blocks})

    # ------------------------------------------------------------------ input
    def _checked(self, stream, stamps, values):
        """Shape-checked ``(stamps (n,), values (n, width))`` of the admissible samples, or None for a
        stream the spec does not use.  Raises DataError for a chunk of the wrong shape."""
        stamps = np.asarray(stamps, dtype=np.float64).reshape(-1)
        values = np.asarray(values, dtype=np.float64)
        width = STREAMS[stream]
        if values.ndim == 1 and len(stamps) == 1 and values.size == width:
            values = values.reshape(1, width)
        if values.ndim < 2 or values.shape[0] != len(stamps) or int(np.prod(values.shape[1:])) != width:
            raise DataError(f"{stream} samples: expected stamps (n,) and values (n, {width}) worth "
                            f"{width} numbers per sample, got stamps {stamps.shape} and values {values.shape}")
        if stream not in self._buffers:
            return None
        return self._admit(stream, stamps, values.reshape(len(stamps), width))

    def _admit(self, stream, stamps, values):
        """Drop (count, report) samples with a bad value or a stamp outside the stamp window:
        a few vectorised comparisons per chunk, the reasons only worked out when something is wrong."""
        if len(stamps) == 0:
            return stamps, values
        now = self.stamp_window.now()
        lo, hi = self.stamp_window.limits(now)
        m = self.max_abs
        # four reductions; a NaN anywhere makes its comparison False and takes the slow path
        if lo <= stamps.min() and stamps.max() <= hi and -m <= values.min() and values.max() <= m:
            return stamps, values
        ok = (np.abs(values) <= m).all(axis=1) & self.stamp_window.accept(stamps, now)
        stats = self._buffers[stream].stats
        nonfinite = ~(np.isfinite(stamps) & np.isfinite(values).all(axis=1))
        unstamped, stale, future = self.stamp_window.classify(stamps, now)
        bad_stamp = unstamped | stale | future
        for reason, mask in (("nonfinite", nonfinite), ("implausible", ~ok & ~nonfinite & ~bad_stamp),
                             ("unstamped", unstamped & ~nonfinite), ("stale", stale & ~nonfinite),
                             ("future", future & ~nonfinite)):
            n = int(np.count_nonzero(mask))
            if n:
                stats["dropped_" + reason] += n
                self._report(stream, reason, n, stamps[mask], now)
        return stamps[ok], values[ok]

    def _report(self, stream, reason, n, stamps, now):
        def message():
            what = {"nonfinite": "with a non-finite stamp or value",
                    "implausible": f"with a value beyond +-{self.max_abs:g}",
                    "unstamped": "stamped <= 0 (no stamp)",
                    "stale": f"stamped more than {self.stamp_window.max_age_s:g} s before the clock",
                    "future": f"stamped more than {self.stamp_window.max_future_s:g} s after the clock"}[reason]
            at = f"stamp {stamps[0]:.6f}" + (f", clock {now:.6f}" if now is not None else "")
            total = self._buffers[stream].stats["dropped_" + reason]
            return (f"feature stream: {stream}: rejected {n} sample(s) {what} ({at}); "
                    f"{total} rejected for this reason so far")
        self.log.warn((stream, reason), message)

    def _push(self, stream, stamps, values):
        checked = self._checked(stream, stamps, values)
        if checked is None:
            return 0
        return self._buffers[stream].push(*checked, self._horizon)

    def push_wrench(self, stamps, wrench):
        """Wrist FT samples: stamps (m,), wrench (m, 6) [fx fy fz tx ty tz].

        With ``spec.tare_seconds > 0`` the first seconds are held back until the offset
        (their mean) is known; every sample is then reported minus that offset."""
        if self.spec.tare_seconds <= 0 or "wrench" not in self._buffers:
            return self._push("wrench", stamps, wrench)
        stamps, values = self._checked("wrench", stamps, wrench)   # bad samples never reach the tare
        if self._tare is not None:
            return self._buffers["wrench"].push(stamps, values - self._tare, self._horizon)
        self._tare_pending.append((stamps, values))
        t = np.concatenate([p[0] for p in self._tare_pending])
        v = np.concatenate([p[1] for p in self._tare_pending])
        ok = np.isfinite(t) & np.all(np.isfinite(v), axis=1)
        if not ok.any():
            return 0
        # the tare is the mean of the samples that arrive before the first one stamped
        # tare_seconds after the first valid sample: an arrival-order rule, so chunked
        # streaming and one batch push give the same offset
        first = t[ok][0]
        late = np.flatnonzero(ok & (t >= first + self.spec.tare_seconds))
        if len(late) == 0:
            return 0
        window = ok.copy()
        window[late[0]:] = False
        return self._settle_tare(t, v, window)

    def _settle_tare(self, t, v, window):
        self._tare = v[window].mean(axis=0)
        self._tare_pending = []
        return self._buffers["wrench"].push(t, v - self._tare, self._horizon)

    def finish_tare(self):
        """End a tare early on whatever has arrived (a recording shorter than ``tare_seconds``)."""
        if self._tare is not None or not self._tare_pending:
            return 0
        t = np.concatenate([p[0] for p in self._tare_pending])
        v = np.concatenate([p[1] for p in self._tare_pending])
        ok = np.isfinite(t) & np.all(np.isfinite(v), axis=1)
        if not ok.any():
            return 0
        return self._settle_tare(t, v, ok)

    @property
    def tare(self):
        """The FT offset subtracted (None until known, or when taring is off)."""
        return None if self._tare is None else self._tare.copy()

    def push_endpoint(self, stamps, pose, twist, wrench=None):
        """Endpoint state: stamps (n,), pose (n, 7), twist (n, 6), wrench (n, 6) or None (zeros)."""
        stamps = np.asarray(stamps, dtype=np.float64).reshape(-1)
        n = len(stamps)
        parts = [np.asarray(pose, dtype=np.float64).reshape(n, -1) if n else np.empty((0, 7)),
                 np.asarray(twist, dtype=np.float64).reshape(n, -1) if n else np.empty((0, 6))]
        if wrench is None:
            if self._uses_endpoint_wrench:
                raise DataError("push_endpoint: this feature spec uses the endpoint wrench, got wrench=None")
            parts.append(np.zeros((n, 6)))
        else:
            parts.append(np.asarray(wrench, dtype=np.float64).reshape(n, -1) if n else np.empty((0, 6)))
        if [p.shape[1] for p in parts] != [7, 6, 6]:
            raise DataError(f"push_endpoint: expected pose (n, 7), twist (n, 6), wrench (n, 6), got "
                            f"{[p.shape for p in parts]}")
        return self._push("endpoint", stamps, np.concatenate(parts, axis=1))

    def push_tactile(self, stamps, taxels):
        """Static tactile data: stamps (k,), taxels (k, 2, 28) or (k, 56)."""
        return self._push("tactile", stamps, taxels)

    def push_dynamic(self, stamps, dynamic):
        """Dynamic tactile data: stamps (j,), values (j, 2)."""
        return self._push("dynamic", stamps, dynamic)

    def push_batch(self, batch):
        """Push every stream of a :class:`smach_recovery.sim.SensorBatch` (or any object with
        the same array attributes)."""
        self.push_endpoint(batch.endpoint_t, batch.endpoint_pose, batch.endpoint_twist,
                           batch.endpoint_wrench)
        self.push_wrench(batch.wrench_t, batch.wrench)
        self.push_tactile(batch.tactile_t, batch.tactile)
        self.push_dynamic(batch.dynamic_t, batch.dynamic)

    def reset(self):
        """Forget every sample, counter and the tick position (e.g. after the ROS clock jumped
        back when a bag restarts: later samples would otherwise all be dropped as out of order)."""
        self.__init__(*self._args)

    def advance_to(self, t):
        """Declare that no sample with stamp ``<= t`` will arrive any more: ticks up to ``t``
        become complete (zero-order hold of what has arrived); later samples with stamps
        ``<= t`` are dropped as late.  For an online node driven by a clock
        (``advance_to(now - max_latency)``) so one silent sensor cannot stall the output."""
        self._horizon = max(self._horizon, float(t))

    # ----------------------------------------------------------------- output
    @property
    def stats(self):
        """Per-stream counters plus ``ticks_emitted`` and ``rows_dropped_nonfinite``."""
        out = {s: dict(b.stats) for s, b in self._buffers.items()}
        out["ticks_emitted"] = self.ticks_emitted
        out["rows_dropped_nonfinite"] = self.rows_dropped_nonfinite
        return out

    @property
    def newest_stamp(self):
        """The latest stamp any stream has seen in order (accepted or late), or None."""
        s = max(b.last_stamp for b in self._buffers.values())
        return None if s == -np.inf else float(s)

    def poll(self):
        """Rows for every tick completed since the last call (possibly none)."""
        rate = self.spec.rate
        bufs = self._buffers.values()
        if self._k_next is None:
            if any(b.first_stamp is None for b in bufs):
                return self._empty()
            self._k_next = first_tick_at_or_after(max(b.first_stamp for b in bufs), rate)
        watermark = max(min(b.last_stamp for b in bufs), self._horizon)
        k_last = last_tick_at_or_before(watermark, rate)
        if k_last < self._k_next:
            return self._empty()
        ticks = tick_times(self._k_next, k_last, rate)
        sampled = {}
        for name, buf in self._buffers.items():
            sampled[name], last_idx = buf.sample(ticks, self.spec.average_of(name))
            buf.discard_before(last_idx - (self.spec.average_of(name) - 1))
        raw = np.concatenate([b.compute(sampled) for b in self.spec.blocks], axis=1)
        X = self._smooth(raw)
        self._k_next = k_last + 1
        self.ticks_emitted += len(ticks)
        if not np.isfinite(X).all():   # a derived feature overflowed (max_abs raised): the row never leaves
            good = np.isfinite(X).all(axis=1)
            bad = ticks[~good]
            self.rows_dropped_nonfinite += len(bad)
            self.log.warn("rows", lambda: (
                f"feature stream: dropped {len(bad)} non-finite feature row(s) at {bad[0]:.6f}..{bad[-1]:.6f} "
                f"(columns {sorted({self.spec.feature_names[j] for j in np.flatnonzero(~np.isfinite(X[~good]).all(axis=0))})}"
                f"); {self.rows_dropped_nonfinite} so far"))
            return FeatureRows(ticks[good], X[good])
        return FeatureRows(ticks, X)

    def _smooth(self, raw):
        w = self.spec.output_average
        if w == 1:
            return raw
        ext = np.concatenate([self._carry, raw], axis=0)
        c = len(self._carry)
        n = len(raw)
        total = ext[c:c + n].copy()
        # tick number of each new row since the first emitted one
        seq = self.ticks_emitted + np.arange(n)
        for j in range(1, w):
            valid = seq - j >= 0
            rows = ext[np.maximum(np.arange(c, c + n) - j, 0)]
            rows[~valid] = 0.0
            total += rows
        X = total / np.minimum(seq + 1, w).astype(np.float64)[:, None]
        self._carry = ext[-(w - 1):].copy()
        return X

    def _empty(self):
        return FeatureRows(np.empty(0), np.empty((0, self.spec.dim)))


def compute_features(spec=None, *, wrench=None, endpoint=None, tactile=None, dynamic=None, t_end=None):
    """Feature rows from whole recordings (the batch path = one streaming push).

    Each stream is a tuple of arrays: ``wrench=(t, wrench)``, ``endpoint=(t, pose, twist[, wrench])``,
    ``tactile=(t, taxels)``, ``dynamic=(t, values)``; streams the spec does not use may be
    omitted.  ``t_end``: also emit the ticks up to ``t_end`` that are not covered by every
    stream (zero-order hold of the last samples) — as :meth:`FeatureStream.advance_to`.
    """
    fs = FeatureStream(spec)
    if endpoint is not None:
        fs.push_endpoint(*endpoint)
    if wrench is not None:
        fs.push_wrench(*wrench)
    if tactile is not None:
        fs.push_tactile(*tactile)
    if dynamic is not None:
        fs.push_dynamic(*dynamic)
    fs.finish_tare()
    missing = [s for s in fs.spec.streams if fs._buffers[s].first_stamp is None]
    if missing:
        raise DataError(f"compute_features: the spec needs streams {list(fs.spec.streams)}; "
                        f"no valid samples for {missing}")
    if t_end is not None:
        fs.advance_to(t_end)
    return fs.poll()


def features_from_batch(batch, spec=None, t_end=None):
    """:func:`compute_features` of a :class:`smach_recovery.sim.SensorBatch`."""
    return compute_features(
        spec, endpoint=(batch.endpoint_t, batch.endpoint_pose, batch.endpoint_twist, batch.endpoint_wrench),
        wrench=(batch.wrench_t, batch.wrench), tactile=(batch.tactile_t, batch.tactile),
        dynamic=(batch.dynamic_t, batch.dynamic), t_end=t_end)
