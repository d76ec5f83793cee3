"""Bad input: the stamp window a live stream accepts, and rate-limited reports of rejections.

A running node must survive any single message: a sample is either accepted or rejected
with a reason, counted, and reported -- never allowed to block what follows.  The rules
(see ``docs/introspection.md``, "Bad input"):

* a stamp that is not finite, or ``<= 0`` (ROS: "no stamp"), is rejected;
* against a clock (the node's time, ``now > 0``): a stamp later than ``now + max_future_s``
  is rejected (it would push the stream's order watermark into the future, and every real
  sample after it would be "out of order"), and so is one older than ``now - max_age_s``
  (a stale sample from before a restart or a bogus stamp: it would become the stream's
  first sample and the wrist FT's tare).  While the clock reads ``<= 0`` (simulated time
  before the first ``/clock``) there is no reference and only the first rule applies.

:class:`ThrottledLog` reports each kind of rejection at most once per ``interval_s`` with
the number suppressed in between, so a flood of bad samples cannot flood the log.
"""

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = ["StampWindow", "ThrottledLog"]

_TINY = 5e-324                       # the smallest float > 0: ``s >= _TINY`` is ``s > 0``
_BIG = float(np.finfo(np.float64).max)


@dataclass(frozen=True)
class StampWindow:
    """Which stamps a live stream accepts relative to ``clock()`` (seconds, the stamps' time base).

    ``clock=None``: no reference, only finite stamps ``> 0`` are accepted (``require_positive``;
    batch use turns it off, recordings may start at 0).
    """
    clock: object = None
    max_future_s: float = 2.0
    max_age_s: float = 120.0
    require_positive: bool = True

    def __post_init__(self):
        for name in ("max_future_s", "max_age_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise ConfigError(f"{name} must be a number of seconds > 0, got {v!r}")
        if self.clock is not None and not callable(self.clock):
            raise ConfigError(f"clock must be a callable returning seconds, got {self.clock!r}")

    def now(self):
        """The clock's time, or None without a usable reference (no clock, or it reads <= 0)."""
        if self.clock is None:
            return None
        now = float(self.clock())
        return now if math.isfinite(now) and now > 0 else None

    def limits(self, now):
        """``(lo, hi)``: a stamp ``s`` is in the window at clock time ``now`` (from :meth:`now`) iff
        ``lo <= s <= hi`` -- both finite, so the test is False for NaN and +-inf stamps too."""
        lo = _TINY if self.require_positive else -_BIG
        if now is None:
            return lo, _BIG
        return max(lo, now - self.max_age_s), now + self.max_future_s

    def accept(self, stamps, now):
        """Mask of the stamps ``(n,)`` in the window at clock time ``now``."""
        lo, hi = self.limits(now)
        return (stamps >= lo) & (stamps <= hi)

    def classify(self, stamps, now):
        """Masks ``(unstamped, stale, future)`` of the finite stamps outside the window (the reasons,
        worked out only when :meth:`accept` found something); a non-finite stamp is in none."""
        finite = np.isfinite(stamps)
        unstamped = finite & (stamps <= 0.0) if self.require_positive else np.zeros(len(stamps), bool)
        if now is None:
            return unstamped, np.zeros(len(stamps), bool), np.zeros(len(stamps), bool)
        stale = finite & ~unstamped & (stamps < now - self.max_age_s)
        future = finite & (stamps > now + self.max_future_s)
        return unstamped, stale, future


class ThrottledLog:
    """``warn(key, message)`` logs at most once per ``interval_s`` per key, adding how many were
    suppressed since the last line.  ``logger``: anything with ``warning(str)``."""

    def __init__(self, logger=None, interval_s=10.0, clock=time.monotonic):
        self.log = logger if logger is not None else logging.getLogger("smach_recovery.introspection")
        self.interval_s = float(interval_s)
        self._clock = clock
        self._last = {}          # key -> clock time of the last line
        self._suppressed = {}    # key -> calls since then

    def warn(self, key, message):
        now = self._clock()
        last = self._last.get(key)
        if last is not None and now - last < self.interval_s:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return False
        n = self._suppressed.pop(key, 0)
        self._last[key] = now
        text = message() if callable(message) else message
        if n:
            text += f" ({n} similar report(s) suppressed in the last {self.interval_s:g} s)"
        self.log.warning(text)
        return True
