"""Node-switching online identification: the one code path the feature node runs on the
live stream and the batch code runs on a recording (so a replayed bag gives the same flags).

Rows arrive with the id of the node active at their stamp.  A change of node switches to
that node's detector with a fresh filter (rows of node 0 -- between nodes -- and of nodes
without a model are not scored).  After a flag the detector keeps watching; flags closer
than ``min_flag_gap`` seconds to the previous one are not reported again.
"""

import bisect
import math
from typing import NamedTuple

import numpy as np

from .rejects import StampWindow, ThrottledLog

__all__ = ["Flag", "NodeSwitchingDetector", "TagTimeline", "node_ids_at"]


class Flag(NamedTuple):
    stamp: float
    node: int
    score: float
    threshold: float


class NodeSwitchingDetector:
    def __init__(self, detectors, min_flag_gap=1.0):
        self.detectors = dict(detectors)          # node id -> ForwardGradientDetector
        self.min_flag_gap = float(min_flag_gap)
        self.active_node = None
        self.active = None
        self.last_flag = -np.inf
        self.skipped_nonfinite = 0               # rows with a NaN/inf (never fed to a filter)
        self._relaxed = None                     # (node, its own detector, the relaxed one put in) while relaxed

    def step(self, t, x, node):
        """One row; returns a :class:`Flag` or None.  A row with a non-finite value is
        counted and skipped (the filter never sees it)."""
        x = np.asarray(x, dtype=float)
        if not (np.all(np.isfinite(x)) and np.isfinite(t)):
            self.skipped_nonfinite += 1
            return None
        node = int(node)
        if node != self.active_node:
            if self._relaxed is not None and node != self._relaxed[0] and node in self.detectors:
                self._end_relaxation()               # another scored node runs: the relaxation ends
            self.active_node = node
            self.active = self.detectors.get(node)
            if self.active is not None:
                self.active.reset()
        det = self.active
        if det is None:
            return None
        grad, flag = det.step(x)
        if not flag:
            return None
        det.flagged_at = None                      # keep watching; reports are rate-limited
        if t - self.last_flag < self.min_flag_gap:
            return None
        self.last_flag = float(t)
        return Flag(float(t), node, float(grad), float(det.threshold))

    def accept_false_alarm(self, node, score):
        """A flag of node ``node`` at statistic ``score`` was a false alarm (resumed): until
        another scored node runs, that node is watched by its
        :meth:`~.detector.ForwardGradientDetector.relaxed` detector -- at once, mid-execution
        too, its filter state carried over -- so the resumed execution is not flagged again for
        the same dip; the next execution of the node has its own threshold again (a false alarm
        says something about this execution, and a lasting relaxation would blunt the node for
        every later object).  A ``score`` more than one nominal range (``∇L_max - ∇L_min``) below
        the node's own threshold is not taken as nominal, so a collision the classifier keeps
        reading as a false alarm cannot walk the threshold away.  Returns ``(old threshold, new
        threshold)``, or None when the node has no detector, its rule cannot be re-applied (no
        nominal range) or the score is too deep.  The replaced detector object is left as it
        was (it may be a bundle's, shared)."""
        node = int(node)
        det = self.detectors.get(node)
        if det is None:
            return None
        holds = self._relaxed is not None and self._relaxed[0] == node and self._relaxed[2] is det
        own = self._relaxed[1] if holds else det         # the node's own detector, unrelaxed
        if own.nominal_range is not None:
            lo, hi = own.nominal_range
            if float(score) < own.threshold - (hi - lo):
                # deeper than a whole nominal range below the node's own threshold: not evidence of
                # a nominal execution, whatever the classifier said (it is resumed, not learned from)
                return None
        new = det.relaxed(score)
        if new is None:
            return None
        if self._relaxed is not None and self._relaxed[0] != node:
            self._end_relaxation()                   # (a switch has ended it already)
        self._relaxed = (node, own, new)
        self.detectors[node] = new
        if self.active is det:
            self.active = new
        return det.threshold, new.threshold

    def _end_relaxation(self):
        """Give the relaxed node its own detector back -- unless someone replaced the relaxed
        one meanwhile (an adaptive node's detector from a new graph revision): that one stays."""
        node, own, installed = self._relaxed
        if self.detectors.get(node) is installed:
            self.detectors[node] = own
        self._relaxed = None

    @property
    def relaxed_node(self):
        """The node watched by a relaxed detector now, or None."""
        return None if self._relaxed is None else self._relaxed[0]

    def run(self, stamps, X, nodes):
        """All flags of a recording's rows (in order)."""
        out = []
        for t, x, n in zip(np.asarray(stamps, float), np.asarray(X, float), np.asarray(nodes)):
            f = self.step(float(t), x, int(n))
            if f is not None:
                out.append(f)
        return out


def node_ids_at(change_stamps, change_ids, stamps):
    """The node active at each of ``stamps`` given the tag changes ``(stamp, id)`` (id 0 before
    the first change) -- the rule the feature node uses on its tag messages."""
    t = np.concatenate([[-np.inf], np.asarray(change_stamps, float)])
    ids = np.concatenate([[0], np.asarray(change_ids, np.int64)])
    idx = np.searchsorted(t, np.asarray(stamps, float), side="right") - 1
    return ids[np.maximum(idx, 0)]


class TagTimeline:
    """The skill-tag changes a live node labels its rows with, kept in stamp order.

    :meth:`add` inserts a change by its stamp, not at the end: a tag that arrives late (after a
    later one) labels the rows stamped after it and before the next change, and the rows after
    that change keep theirs.  Rejected and counted in :attr:`stats` (reported through
    ``logger``, rate-limited): a non-finite stamp, a stamp ``<= 0`` (ROS: none), one outside
    ``stamps`` (a :class:`~.rejects.StampWindow`: ahead of the clock or stale) -- such a tag
    would relabel every later row.  Accepted but counted as ``late``: a tag stamped before
    the newest row already labelled by :meth:`ids_at` (those rows keep their label; rows
    not yet labelled get the right one).  At most ``keep`` changes are kept (the newest by stamp).
    """

    def __init__(self, stamps=None, keep=100, logger=None, log_interval_s=10.0):
        self.stamp_window = StampWindow() if stamps is None else stamps
        self.keep = int(keep)
        self._t, self._id = [], []
        self._labelled_until = -math.inf
        self.log = ThrottledLog(logger, log_interval_s)
        self.stats = {"accepted": 0, "rejected_nonfinite": 0, "rejected_unstamped": 0,
                      "rejected_stale": 0, "rejected_future": 0, "late": 0}

    def add(self, stamp, node):
        """Insert the change ``(stamp, node)``; returns False if it was rejected."""
        stamp = float(stamp)
        if not math.isfinite(stamp):
            return self._reject("nonfinite", stamp, node, None)
        now = self.stamp_window.now()
        unstamped, stale, future = self.stamp_window.classify(np.array([stamp]), now)
        for reason, mask in (("unstamped", unstamped), ("stale", stale), ("future", future)):
            if mask[0]:
                return self._reject(reason, stamp, node, now)
        i = bisect.bisect_right(self._t, stamp)
        self._t.insert(i, stamp)
        self._id.insert(i, int(node))
        if len(self._t) > self.keep:
            del self._t[:-self.keep], self._id[:-self.keep]
        self.stats["accepted"] += 1
        if stamp < self._labelled_until:
            self.stats["late"] += 1
            self.log.warn("late", lambda: (
                f"skill tag {int(node)} stamped {stamp:.6f} arrived after rows up to {self._labelled_until:.6f} "
                f"were labelled; those keep their label ({self.stats['late']} late tags so far)"))
        return True

    def _reject(self, reason, stamp, node, now):
        self.stats["rejected_" + reason] += 1
        self.log.warn(reason, lambda: (
            f"skill tag {int(node)}: rejected its stamp {stamp!r} ({reason}"
            + (f", clock {now:.6f}" if now is not None else "") + f"); "
            f"{self.stats['rejected_' + reason]} rejected for this reason so far"))
        return False

    def ids_at(self, stamps):
        """The node active at each of ``stamps`` (0 before the first change)."""
        stamps = np.asarray(stamps, float)
        if len(stamps):
            self._labelled_until = max(self._labelled_until, float(stamps.max()))
        return node_ids_at(self._t, self._id, stamps)

    @property
    def changes(self):
        """``[(stamp, node)]`` in stamp order."""
        return list(zip(self._t, self._id))
