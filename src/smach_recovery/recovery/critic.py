"""The recovery critic: re-enact an accidental anomaly, adapt to a persistent one (paper, "Recovery").

For an anomaly of class ``x`` during node ``i`` the critic decides, in this order:

1. **Adaptive node.**  If the graph already holds the adaptive node learned for this pair --
   found by the compound key ``nominal_node_<i>_anomaly_type_<x>``, e.g.
   ``nominal_node_5_anomaly_type_TC`` (:func:`adaptive_key`), the adaptive node's name -- it runs (``R_A: S_Ni | F_x -> N_ij``).  The key uses the id of the node
   the anomaly happened in, so an anomaly during an adaptive node ``N_ij`` finds a nested
   ``N_ijk``.
2. **Persistence.**  Every anomaly is accidental until re-enactment failed to resolve it twice in
   a row for the same (node, anomaly) pair (``persist_after``): then it is persistent and the
   critic asks for a demonstration of an adaptive skill (``teach``).  "Resolved" means the
   milestone was reached: :meth:`RecoveryCritic.node_succeeded` for that node clears its counts.
3. **Re-enactment.**  Otherwise the :class:`~.policy.ReenactmentPolicy` of the node's behaviour
   picks the behaviour to re-enact, and the critic names that behaviour's entry node in the graph.

Pure logic over a :class:`~smach_recovery.task.graph.TaskGraph`: no ROS, no clock.
"""

from dataclasses import dataclass
from typing import Optional

from ..errors import ConfigError
from ..task.errors import GraphError
from .policy import ReenactmentPolicy

__all__ = ["RecoveryCritic", "Decision", "adaptive_key", "REENACT", "ADAPT", "TEACH"]

REENACT, ADAPT, TEACH = "reenact", "adapt", "teach"


def adaptive_key(node_id, label):
    """The compound key (and graph name) of the adaptive node for anomaly ``label`` at node ``node_id``."""
    if isinstance(node_id, bool) or not isinstance(node_id, int) or node_id <= 0:
        raise ConfigError(f"adaptive_key: node id must be a positive integer, got {node_id!r}")
    if not isinstance(label, str) or not label.isidentifier():
        raise ConfigError(f"adaptive_key: anomaly label must be an identifier such as 'TC', got {label!r}")
    return f"nominal_node_{node_id}_anomaly_type_{label}"


@dataclass(frozen=True)
class Decision:
    """What the critic decided for one anomaly.

    ``action``: ``reenact`` (go to ``target``, a graph node name), ``adapt`` (run the adaptive
    node ``target``) or ``teach`` (pause for a demonstration; ``key`` is the name the new
    adaptive node must get).  ``failures``: consecutive unresolved re-enactments of the pair
    before this anomaly.
    """

    action: str
    target: Optional[str]
    key: str
    node: str
    label: str
    failures: int
    target_behavior: Optional[int] = None


class RecoveryCritic:
    """Re-enactment vs adaptation for anomalies during a task graph's nodes.

    Parameters
    ----------
    graph : TaskGraph
        Looked up at every decision, so adaptive nodes added at run time are found.
    policy : ReenactmentPolicy or None
        Default: the paper's table.
    persist_after : int
        Consecutive unresolved re-enactments of one (node, anomaly) pair that make it
        persistent (the paper's 2).
    rng : numpy Generator or None
        Draw re-enactment targets from the multinomial; None takes its mode.
    """

    def __init__(self, graph, policy=None, persist_after=2, rng=None):
        if isinstance(persist_after, bool) or not isinstance(persist_after, int) or persist_after < 1:
            raise ConfigError(f"persist_after must be an integer >= 1, got {persist_after!r}")
        self.graph = graph
        self.policy = policy if policy is not None else ReenactmentPolicy()
        self.persist_after = persist_after
        self.rng = rng
        self._failures = {}            # (node name, label) -> consecutive unresolved re-enactments
        self._pending = set()          # pairs whose last decision was a re-enactment not yet resolved

    def failures(self, node, label):
        return self._failures.get((self.graph.node(node).name, label), 0)

    def decide(self, node, label):
        """The :class:`Decision` for anomaly ``label`` during ``node`` (graph name or id)."""
        spec = self.graph.node(node)
        key = adaptive_key(spec.node_id, label)
        pair = (spec.name, label)
        if pair in self._pending:                   # the last re-enactment did not resolve it
            self._failures[pair] = self._failures.get(pair, 0) + 1
            self._pending.discard(pair)
        failures = self._failures.get(pair, 0)
        if key in self.graph.nodes:
            return Decision(ADAPT, key, key, spec.name, label, failures)
        if failures >= self.persist_after:
            return Decision(TEACH, None, key, spec.name, label, failures)
        behaviour = spec.behavior
        if behaviour < 1:
            raise GraphError(f"node '{spec.name}' has no behaviour number (NodeSpec.behavior), "
                             f"so no re-enactment policy applies to it")
        target_b = self.policy.choose(behaviour, label, self.rng)
        target = self.entry_node(target_b, prefer=spec.name if target_b == behaviour else None)
        self._pending.add(pair)
        return Decision(REENACT, target, key, spec.name, label, failures, target_b)

    def entry_node(self, behaviour, prefer=None):
        """The graph node that starts behaviour ``behaviour``: ``prefer`` if it belongs to it
        (a self re-enactment re-runs the current node), else the nominal node of that behaviour
        with the lowest id."""
        if prefer is not None and self.graph.node(prefer).behavior == behaviour:
            return prefer
        nominal = [s for s in self.graph.nodes.values() if s.behavior == behaviour and s.kind == "nominal"]
        if not nominal:
            raise GraphError(f"graph '{self.graph.name}' has no nominal node of behaviour {behaviour}; "
                             f"behaviours: {sorted({s.behavior for s in self.graph.nodes.values()})}")
        return min(nominal, key=lambda s: s.node_id).name

    def node_succeeded(self, node):
        """``node`` finished: anomalies of it that were being re-enacted are resolved."""
        name = self.graph.node(node).name
        for pair in [p for p in self._failures if p[0] == name]:
            del self._failures[pair]
        self._pending = {p for p in self._pending if p[0] != name}

    def adaptive_learned(self, key):
        """A demonstration for ``key`` was turned into a graph node: the pair starts afresh."""
        for pair in [p for p in list(self._failures) + list(self._pending)
                     if adaptive_key(self.graph.node(p[0]).node_id, p[1]) == key]:
            self._failures.pop(pair, None)
            self._pending.discard(pair)
