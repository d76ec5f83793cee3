"""Anomaly flags reaching the running node, and what the recovery loop needs to act on them.

The introspection (the feature node over ROS, :class:`~smach_recovery.introspection.inprocess.InProcessIntrospection`
in the batch simulator) posts every flag to a :class:`FlagWatch`.  The running node *arms* the
watch with its id; a flag for the armed node -- or for the node that ended just before, within
``grace`` seconds (over ROS a flag trails its rows by the feature lag) -- *trips* it: the
``on_trip`` callbacks run at once in the poster's thread (the robot holds: the trajectory goal is
cancelled) and the node, which polls :meth:`FlagWatch.tripped` while it waits for the robot,
leaves with the ``anomaly`` outcome.  A flag for another node, or one while nothing is armed
(between nodes, during anomaly handling), is counted and ignored.

The recovery state then asks a :class:`Classifier` for the flag's label, and a :class:`Critic`
what to do (:mod:`smach_recovery.recovery`).  Both are protocols: ROS service clients
(:mod:`smach_recovery.ros.recovery_clients`) or the in-process objects of the batch runner.

Pure Python and thread-safe: no ROS.
"""

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, List, Optional, Protocol

from ..errors import SmachRecoveryError

__all__ = ["true_label_of", "true_label_of_flag", "EARLY", "LATE", "AnomalyFlag", "FlagWatch", "ClassifiedAnomaly", "Classifier", "Critic", "ClassificationError",
           "ANOMALY_TAG"]

#: the skill tag while the robot handles an anomaly (the original stack's -1)
ANOMALY_TAG = -1
#: skill tag of a node's recovery motion (its transit back onto its path): 1000 + node id
RECOVERY_TAG_BASE = 1000
#: a flag belongs to a true anomaly whose onset is at most EARLY s after and LATE s before it
EARLY, LATE = 0.25, 2.0


def true_label_of(flag_stamp, anomalies, early=EARLY, late=LATE):
    """The label of the latest true anomaly with ``onset - early <= stamp <= onset + late``
    (``anomalies``: records with ``onset`` and ``label``), or None (a false positive)."""
    best = None
    for a in anomalies:
        onset = float(a.onset if hasattr(a, "onset") else a["onset"])
        if onset - early <= flag_stamp <= onset + late and (best is None or onset > best[0]):
            best = (onset, a.label if hasattr(a, "label") else a["label"])
    return None if best is None else best[1]


def true_label_of_flag(flag, anomalies, early=EARLY, late=LATE):
    """:func:`true_label_of` for an :class:`AnomalyFlag`.  A blocked trajectory's flag comes when
    the trajectory times out, long after what stopped it began (a finger pressing on a neighbour
    for the whole time-out), so for it the latest true anomaly since its node execution began
    (``flag.since``: when the node's execution began, its transits included) counts too."""
    stamp, since = float(flag.stamp), float(flag.since)
    if flag.source == "blocked_trajectory" and math.isfinite(since):
        late = max(late, stamp - since + early)      # onsets from ``since - early`` on
    return true_label_of(stamp, anomalies, early, late)


class ClassificationError(SmachRecoveryError):
    """The classification of a flag failed or timed out (the message says why)."""


@dataclass(frozen=True)
class AnomalyFlag:
    """One flag: ``stamp`` (robot clock, s) of the row that crossed, ``node_id`` it was scored
    against, the detector's statistic ``score`` (∇L) and ``threshold``."""

    stamp: float
    node_id: int
    score: float
    threshold: float
    source: str = "detector"
    since: float = float("nan")        # blocked trajectories: when the node execution that could not finish began

    def __post_init__(self):
        if not (isinstance(self.stamp, (int, float)) and math.isfinite(self.stamp)):
            raise ValueError(f"anomaly flag stamp must be a finite number, got {self.stamp!r}")

    def to_dict(self):
        return {"stamp": round(float(self.stamp), 6), "node_id": int(self.node_id),
                "score": _finite_or_none(self.score), "threshold": _finite_or_none(self.threshold),
                "source": self.source}


def _finite_or_none(x):
    x = float(x)
    return round(x, 6) if math.isfinite(x) else None


class FlagWatch:
    """Where flags meet the running node (see the module docs).

    ``grace``: seconds after a node was disarmed during which a flag for it still trips the
    watch when the next node is armed; ``clock``: monotonic seconds (the grace only).
    """

    def __init__(self, grace=0.5, clock=None):
        self.grace = float(grace)
        self._clock = clock or time.monotonic
        self._lock = threading.Lock()
        self._armed = None
        self._previous = None              # (node id, disarmed at)
        self._flag = None
        self.tripped_at = None               # clock time of the last trip
        self._tripped = threading.Event()
        self._callbacks: List[Callable[[AnomalyFlag], None]] = []
        self.stats = {"received": 0, "tripped": 0, "ignored_other_node": 0, "ignored_unarmed": 0,
                      "ignored_already_tripped": 0}
        self.ignored: List[AnomalyFlag] = []          # the last ignored flags (at most 100)

    def on_trip(self, fn):
        """Call ``fn(flag)`` whenever the watch trips (in the poster's thread; keep it short)."""
        self._callbacks.append(fn)

    def arm(self, node_id):
        """Node ``node_id`` starts: flags for it trip the watch (a previous trip is cleared)."""
        with self._lock:
            self._armed = int(node_id)
            self._flag = None
            self._tripped.clear()

    def disarm(self):
        """The running node ended (or the robot handles an anomaly): flags are ignored."""
        with self._lock:
            if self._armed is not None:
                self._previous = (self._armed, self._clock())
            self._armed = None

    @property
    def armed(self):
        return self._armed

    def tripped(self):
        return self._tripped.is_set()

    def flag(self):
        """The flag that tripped the watch (None if it has not)."""
        with self._lock:
            return self._flag

    def post(self, flag: AnomalyFlag):
        """A flag from the introspection; returns True if it tripped the watch."""
        with self._lock:
            self.stats["received"] += 1
            reason = None
            if self._armed is None:
                reason = "ignored_unarmed"
            elif self._tripped.is_set():
                reason = "ignored_already_tripped"
            elif int(flag.node_id) != self._armed:
                prev = self._previous
                if not (prev and prev[0] == int(flag.node_id) and self._clock() - prev[1] <= self.grace):
                    reason = "ignored_other_node"
            if reason is not None:
                self.stats[reason] += 1
                self.ignored = (self.ignored + [flag])[-100:]
                return False
            self._flag = flag
            self.tripped_at = self._clock()
            self._tripped.set()
            self.stats["tripped"] += 1
            callbacks = list(self._callbacks)
        for fn in callbacks:
            fn(flag)
        return True


@dataclass
class ClassifiedAnomaly:
    """A flag's classification: ``label`` (an anomaly class or ``unknown``) with ``confidence``;
    ``signal_returned``: the node's detector statistic is back above its threshold at the end of
    the post-window (with ``unknown``: a false alarm); ``true_label``: the simulator's ground
    truth when known (batch runs); ``source``: ``classifier`` or ``oracle`` (perfect modality)."""

    label: str
    confidence: float
    best_label: str = ""
    signal_returned: bool = False
    end_score: Optional[float] = None
    window_rows: int = 0
    source: str = "classifier"
    true_label: Optional[str] = None
    window: object = None                      # (t, X) of the ±window (stored as nominal data on a false alarm)
    latency: Optional[float] = None            # s from the flag to the answer (robot clock)
    extra: dict = field(default_factory=dict)


class Classifier(Protocol):
    def classify(self, flag: AnomalyFlag) -> ClassifiedAnomaly:
        """Wait for the post-window and classify; raises ClassificationError naming the cause."""


class Critic(Protocol):
    def decide(self, node_id: int, label: str, confidence: float, stamp: float, signal_returned: bool):
        """A :class:`smach_recovery.recovery.Decision`; raises SmachRecoveryError naming the cause."""

    def outcome(self, node_id: int, label: str, resolved: bool):
        """Report how a recovery ended."""
