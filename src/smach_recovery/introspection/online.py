"""Node-switching online identification: the one code path the feature node runs on the
live stream and the batch code runs on a recording (so a replayed bag gives the same flags).

Rows arrive with the id of the node active at their stamp.  A change of node switches to
that node's detector with a fresh filter (rows of node 0 -- between nodes -- and of nodes
without a model are not scored).  After a flag the detector keeps watching; flags closer
than ``min_flag_gap`` seconds to the previous one are not reported again.
"""

from typing import NamedTuple

import numpy as np

__all__ = ["Flag", "NodeSwitchingDetector", "node_ids_at"]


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

    def step(self, t, x, node):
        """One row; returns a :class:`Flag` or None.  A row with a non-finite value is
        counted and skipped (the filter never sees it)."""
        x = np.asarray(x, dtype=float)
        if not (np.all(np.isfinite(x)) and np.isfinite(t)):
            self.skipped_nonfinite += 1
            return None
        node = int(node)
        if node != self.active_node:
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
