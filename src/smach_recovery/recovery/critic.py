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
   With ``persistence="node"`` a re-enactment that was flagged again counts as unresolved
   whatever the next flag's label, and the *node's* unresolved re-enactments in a row make the
   anomaly persistent; the pair taught is the one of the label seen most often in that streak
   (ties: the latest) -- a persistent cause read as TC on one re-run and HC on the next is still
   one persistent cause.  ``"pair"`` (the paper's rule) needs one label every time.
3. **No policy.**  A pair the :class:`~.policy.ReenactmentPolicy` has no counts for (the paper
   halted there, Exp. 5) is handled by ``no_policy``: ``ask`` (default) -- the critic answers
   ``ask`` and the operator's choice, given back through :meth:`RecoveryCritic.answer` (a target
   behaviour to re-enact, or a demonstration), is recorded into the policy (and its file,
   ``policy_path``) so the pair has a policy from then on; ``reenact`` -- re-enact the node's own
   behaviour without asking; ``halt`` -- the paper's behaviour.
4. **Re-enactment.**  Otherwise the :class:`~.policy.ReenactmentPolicy` of the node's behaviour
   picks the behaviour to re-enact, and the critic names the node to go to: the current node when
   the target is the node's own behaviour (re-run it from where the arm stopped), except after a
   label of ``reenact_from_entry`` (default OS, NO: the grasp is lost, so the behaviour is re-run
   from its entry node -- a re-pick re-opens the gripper and descends again); otherwise the entry
   node of the target behaviour.

Two guards come before these rules:

* **resume.**  The classifier's ``unknown`` (no class model explains the window) while the node's
  detector statistic is back above its threshold (``signal_returned``) is a false alarm: the node
  goes on from where it is toward the same goal, and nothing is counted.  An ``unknown`` whose
  signal has *not* returned is an anomaly of no known class: it re-enacts the node's own
  behaviour (no operator can be asked about a class nobody named).
* **halt.**  A pair that already had ``max_rounds`` recovery rounds (any of adapt / teach /
  re-enact) without its node succeeding stops the task: recovery is not converging, a human
  must look.

With ``state_path`` the counts are written atomically after every change and read back at start
(:mod:`.state`), so a respawned critic continues where it was; with ``policy_path`` the policy's
learned part (the operator's answers, the outcomes) likewise.  ``learn_outcomes`` (off by
default, so the paper's behaviour is reproducible): every re-enactment's outcome is recorded and
targets are drawn by count times posterior success rate (:mod:`.policy`).

Pure logic over a :class:`~smach_recovery.task.graph.TaskGraph`: no ROS, no clock.
"""

import logging
import math
import os
from dataclasses import dataclass
from typing import Optional

from ..errors import ConfigError, DataError, ModelFileError
from ..introspection.classifier import UNKNOWN
from ..labels import ANOMALY_LABELS
from ..task.errors import GraphError
from ..task.graph import adaptive_key, adaptive_key_parts
from .policy import ReenactmentPolicy
from .state import PairCounts, load_state, move_aside, save_state

__all__ = ["RecoveryCritic", "DEFAULT_REENACT_FROM_ENTRY", "NO_POLICY_CHOICES", "Decision", "adaptive_key", "check_label", "REENACT", "ADAPT", "RESUME", "TEACH",
           "ASK", "HALT", "DECISIONS", "FALSE_ALARM", "CRITIC_LABELS", "PERSISTENCE_CHOICES"]

REENACT, ADAPT, RESUME, TEACH, ASK, HALT = "reenact", "adapt", "resume", "teach", "ask", "halt"
#: every decision the critic can name
DECISIONS = (REENACT, ADAPT, RESUME, TEACH, ASK, HALT)
#: the classifier's label for a window no class model explains: a false alarm
FALSE_ALARM = UNKNOWN
#: the labels a decision may be asked for
CRITIC_LABELS = tuple(ANOMALY_LABELS) + (FALSE_ALARM,)
#: labels after which re-enacting the node's own behaviour starts at the behaviour's entry node
DEFAULT_REENACT_FROM_ENTRY = ("OS", "NO")
#: what the critic does for a pair its policy has no counts for (see the module docs)
NO_POLICY_CHOICES = ("ask", "reenact", "halt")
#: what makes an anomaly persistent (see the module docs)
PERSISTENCE_CHOICES = ("pair", "node")


def check_label(label):
    """``label`` if it is an anomaly label or ``unknown``, else DataError listing the labels."""
    if label not in CRITIC_LABELS:
        raise DataError(f"unknown anomaly label {label!r}; expected one of {list(CRITIC_LABELS)}")
    return label


def _check_finite(value, what, lo=-math.inf, hi=math.inf):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DataError(f"{what} must be a finite number, got {value!r}")
    if not lo <= value <= hi:
        raise DataError(f"{what} must be in [{lo}, {hi}], got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Decision:
    """What the critic decided for one anomaly.

    ``action``: one of :data:`DECISIONS` -- ``reenact`` (go to ``target``, a graph node name),
    ``adapt`` (run the adaptive node ``target``), ``resume`` (a false alarm: go on with
    ``target``, the current node), ``teach`` (pause for a demonstration; ``key`` is the name the
    new adaptive node must get), ``ask`` (no policy for the pair: hold and ask the operator, then
    :meth:`RecoveryCritic.answer`), ``halt`` (stop; ``reason`` says why).  ``failures``:
    consecutive unresolved re-enactments of the pair before this anomaly (of the node, when
    persistence "node" made it persistent).  ``target_node_id``:
    the id of ``target`` (0 without one).
    """

    action: str
    target: Optional[str]
    key: str
    node: str
    label: str
    failures: int
    target_behavior: Optional[int] = None
    target_node_id: int = 0
    reason: str = ""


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
    max_rounds : int
        Recovery rounds one pair may have before the critic halts (default 3: re-enact, re-enact,
        teach; a fourth anomaly of the pair halts).  Must exceed ``persist_after``.
    state_path : path or None
        The counts' JSON file (:mod:`.state`): read at start, written after every change.
    on_corrupt_state : ``"raise"`` or ``"move_aside"``
        A state file that cannot be read: raise its ModelFileError, or rename it
        (:func:`.state.move_aside`), warn through ``warn`` and start with no counts.
    warn : callable(str) or None
        Where warnings go (default: this module's logger).
    resume_false_alarms : bool
        False: a false alarm halts instead of resuming (what a robot without false-alarm handling
        does; the benchmark's baseline).
    reenact_from_entry : labels
        After these, a re-enactment of the node's own behaviour starts at the behaviour's entry
        node instead of the current node (default OS, NO: the object is no longer held).
    no_policy : ``"ask"``, ``"reenact"`` or ``"halt"``
        A pair without a policy (module docs).
    policy_path : path or None
        The learned policy's JSON file (:meth:`~.policy.ReenactmentPolicy.save`): read at start
        over ``policy`` (its pairs and outcomes replace the configured ones), written after every
        answer and recorded outcome.  A corrupt one is handled like the state file.
    learn_outcomes : bool
        Record every re-enactment's outcome and weigh targets by their success (module docs).
    persistence : ``"pair"`` or ``"node"``
        ``persist_after`` unresolved re-enactments of one (node, anomaly) pair (the paper), or
        of one node whatever the labels (module docs).
    """

    def __init__(self, graph, policy=None, persist_after=2, rng=None, max_rounds=3, state_path=None,
                 on_corrupt_state="raise", warn=None, reenact_from_entry=DEFAULT_REENACT_FROM_ENTRY,
                 resume_false_alarms=True, no_policy="ask", policy_path=None, learn_outcomes=False,
                 persistence="pair"):
        for name, value in (("persist_after", persist_after), ("max_rounds", max_rounds)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")
        if max_rounds <= persist_after:
            raise ConfigError(f"max_rounds ({max_rounds}) must exceed persist_after ({persist_after}): "
                              f"otherwise a persistent anomaly halts before it can be taught")
        if on_corrupt_state not in ("raise", "move_aside"):
            raise ConfigError(f"on_corrupt_state must be 'raise' or 'move_aside', got {on_corrupt_state!r}")
        for label in reenact_from_entry:
            if label not in CRITIC_LABELS:
                raise ConfigError(f"reenact_from_entry: unknown label {label!r}; expected some of {list(CRITIC_LABELS)}")
        if no_policy not in NO_POLICY_CHOICES:
            raise ConfigError(f"no_policy must be one of {list(NO_POLICY_CHOICES)}, got {no_policy!r}")
        if persistence not in PERSISTENCE_CHOICES:
            raise ConfigError(f"persistence must be one of {list(PERSISTENCE_CHOICES)}, got {persistence!r}")
        self.no_policy = no_policy
        self.persistence = persistence
        self.learn_outcomes = bool(learn_outcomes)
        self.reenact_from_entry = frozenset(reenact_from_entry)
        self.resume_false_alarms = bool(resume_false_alarms)
        self.graph = graph
        self.policy = policy if policy is not None else ReenactmentPolicy()
        self.persist_after, self.max_rounds = persist_after, max_rounds
        self.rng = rng
        self.state_path = None if state_path is None else str(state_path)
        self.warn = warn or logging.getLogger(__name__).warning
        self._pairs = {}               # (node name, label) -> PairCounts
        self._asked = set()            # pairs whose last decision was ``ask``, waiting for answer()
        self._targets = {}             # pair -> behaviour of its pending re-enactment (for outcomes)
        if self.state_path is not None:
            self._pairs = self._load(on_corrupt_state)
        self.policy_path = None if policy_path is None else str(policy_path)
        if self.policy_path is not None:
            self._load_policy(on_corrupt_state)

    # state -------------------------------------------------------------------
    def _load(self, on_corrupt):
        try:
            return load_state(self.state_path, self.graph, CRITIC_LABELS)
        except ModelFileError as exc:
            if on_corrupt == "raise":
                raise
            moved = move_aside(self.state_path)
            self.warn(f"recovery critic: {exc}; moved it to {moved} and starting with no counts")
            return {}

    def _load_policy(self, on_corrupt):
        if not os.path.exists(self.policy_path):
            return
        try:
            learned = ReenactmentPolicy.load(self.policy_path)
        except ModelFileError as exc:
            if on_corrupt == "raise":
                raise
            moved = move_aside(self.policy_path)
            self.warn(f"recovery critic: {exc}; moved it to {moved} and starting with the configured policy")
            return
        self.policy.update(learned)

    def _save(self):
        if self.state_path is not None:
            save_state(self.state_path, self.graph.name, self._pairs)

    def _save_policy(self):
        if self.policy_path is not None:
            self.policy.save(self.policy_path)

    def _learn(self, pair, success):
        """The pending re-enactment of ``pair`` ended (``learn_outcomes`` only)."""
        target = self._targets.pop(pair, None)
        if not self.learn_outcomes or target is None:
            return
        behaviour = self.graph.node(pair[0]).behavior
        if behaviour >= 1:
            self.policy.record_outcome(behaviour, pair[1], target, bool(success))
            self._save_policy()

    def counts(self):
        """``{(node name, label): PairCounts}`` of the pairs with something to remember (copies)."""
        return {p: PairCounts(c.failures, c.pending, c.rounds) for p, c in sorted(self._pairs.items())
                if c.failures or c.pending or c.rounds}

    def failures(self, node, label):
        c = self._pairs.get((self.graph.node(node).name, label))
        return c.failures if c else 0

    # decisions ---------------------------------------------------------------
    def decide(self, node, label, confidence=None, stamp=None, signal_returned=True):
        """The :class:`Decision` for anomaly ``label`` during ``node`` (graph name or id).

        ``confidence`` (in [0, 1]) and ``stamp`` (s, >= 0), when given, are only checked.
        ``signal_returned``: the node's detector statistic is back above its threshold at the end
        of the post-window (with ``unknown``: a false alarm, resumed).
        Raises UnknownNodeError / DataError naming a bad argument.
        """
        spec = self.graph.node(node)
        check_label(label)
        if confidence is not None:
            _check_finite(confidence, "confidence", 0.0, 1.0)
        if stamp is not None:
            _check_finite(stamp, "stamp", 0.0)
        if not isinstance(signal_returned, bool):
            raise DataError(f"signal_returned must be true/false, got {signal_returned!r}")
        if label == FALSE_ALARM and signal_returned and not self.resume_false_alarms:
            return Decision(HALT, None, "", spec.name, label, 0, reason="a false alarm, and resuming false alarms is off")
        if label == FALSE_ALARM and signal_returned:
            return Decision(RESUME, spec.name, "", spec.name, label, self.failures(spec.name, label),
                            spec.behavior or None, spec.node_id,
                            "no anomaly class explains the window: a false alarm, the node goes on")
        key = adaptive_key(spec.node_id, label)
        pair = (spec.name, label)
        before = self._pairs.get(pair)
        c = PairCounts() if before is None else PairCounts(before.failures, before.pending, before.rounds)
        failed = c.pending
        if c.pending:                              # the last re-enactment did not resolve it
            c.failures += 1
            c.pending = False
        others = {}                                # persistence "node": the node's other pairs, updated
        if self.persistence == "node":
            for p, o in self._pairs.items():
                if p[0] == spec.name and p != pair:
                    # a re-enactment for another label that was flagged again did not resolve it either
                    others[p] = PairCounts(o.failures + int(o.pending), False, o.rounds)
        decision = self._decide(spec, label, key, c, others)   # on an error the counts stay as they were
        if failed:
            self._learn(pair, False)
        for p, o in others.items():
            if self._pairs[p].pending:
                self._learn(p, False)
            self._pairs[p] = o
        if decision.action == REENACT:
            self._targets[pair] = decision.target_behavior
        self._asked.discard(pair)
        if decision.action == ASK:
            self._asked.add(pair)
        self._pairs[pair] = c
        self._save()
        return decision

    def _decide(self, spec, label, key, c, others=None):
        if c.rounds >= self.max_rounds:
            return Decision(HALT, None, key, spec.name, label, c.failures, reason=(
                f"({spec.name}, {label}) had {c.rounds} recovery rounds without the node succeeding "
                f"(max_rounds {self.max_rounds}): recovery is not converging"))
        c.rounds += 1
        if key in self.graph.nodes:
            return self._adapt(spec, label, key, c.failures,
                               f"the adaptive node learned for ({spec.name}, {label}) exists")
        persistent = self._persistent(spec, label, key, c, others)
        if persistent is not None:
            taught, taught_key, failures, why = persistent
            if taught_key in self.graph.nodes:             # persistence "node": named by another label
                return self._adapt(spec, taught, taught_key, failures,
                                   f"{why}: the adaptive node learned for ({spec.name}, {taught}) exists")
            return Decision(TEACH, None, taught_key, spec.name, taught, failures,
                            reason=f"{why}: persistent, demonstrate an adaptive node named {taught_key}")
        behaviour = spec.behavior
        if behaviour < 1:
            raise GraphError(f"node '{spec.name}' has no behaviour number (NodeSpec.behavior), "
                             f"so no re-enactment policy applies to it")
        if label != FALSE_ALARM and not self.policy.has(behaviour, label) and self.no_policy != "reenact":
            if self.no_policy == "halt":
                return Decision(HALT, None, key, spec.name, label, c.failures, reason=(
                    f"no re-enactment policy for behaviour {behaviour} and {label} (no_policy: halt)"))
            return Decision(ASK, None, key, spec.name, label, c.failures, behaviour, 0, (
                f"no re-enactment policy for behaviour {behaviour} and {label}: the operator names the "
                f"behaviour to re-enact (or asks to teach {key})"))
        target_b = self.policy.choose(behaviour, label, self.rng, use_outcomes=self.learn_outcomes)
        return self._reenact(spec, label, key, c, target_b,
                             f"accidental ({c.failures} unresolved re-enactments so far)")

    def _adapt(self, spec, label, key, failures, why):
        target = self.graph.nodes[key]
        return Decision(ADAPT, key, key, spec.name, label, failures, target.behavior or None, target.node_id, why)

    def _persistent(self, spec, label, key, c, others):
        """``(label, key, failures, why)`` of the pair to teach when the anomaly is persistent,
        else None: the pair's own unresolved re-enactments (the paper), or with persistence
        "node" (``others``: the node's other pairs) the node's, named by the label seen most
        often in the streak (ties: this anomaly's; ``unknown`` only when no class was seen)."""
        if c.failures >= self.persist_after:
            return label, key, c.failures, f"{c.failures} re-enactments did not resolve it"
        if not others:
            return None
        streak = c.failures + sum(o.failures for o in others.values())
        if streak < self.persist_after:
            return None
        votes = {p[1]: o.failures for p, o in others.items()}
        votes[label] = c.failures + 1
        named = {l: n for l, n in votes.items() if l != FALSE_ALARM and n > 0}
        taught = max(named or votes, key=lambda l: (votes[l], l == label))
        return (taught, adaptive_key(spec.node_id, taught), streak,
                f"{streak} re-enactments of '{spec.name}' did not resolve it (labels {dict(sorted(votes.items()))})")

    def _reenact(self, spec, label, key, c, target_b, why):
        own = target_b == spec.behavior and label not in self.reenact_from_entry
        target = self.entry_node(target_b, prefer=spec.name if own else None)
        c.pending = True
        return Decision(REENACT, target, key, spec.name, label, c.failures, target_b,
                        self.graph.node(target).node_id, f"{why}: re-enact behaviour {target_b} from {target}")

    def answer(self, node, label, target_behavior=None, teach=False):
        """The operator's answer to an ``ask`` for (``node``, ``label``): re-enact
        ``target_behavior`` (recorded into the policy, so the pair has one from now on) or, with
        ``teach``, demonstrate an adaptive node.  Returns the :class:`Decision` to dispatch
        (``reenact`` or ``teach``).  Raises DataError when nothing was asked for the pair (and
        it has a policy), or naming a bad answer (the question stays open)."""
        spec = self.graph.node(node)
        check_label(label)
        pair = (spec.name, label)
        # a pair still without a policy may be answered after a respawn too (the question itself is
        # not in the state file)
        if pair not in self._asked and (spec.behavior < 1 or self.policy.has(spec.behavior, label)):
            asked = ", ".join(f"({n}, {l})" for n, l in sorted(self._asked)) or "none"
            raise DataError(f"nothing was asked for ({spec.name}, {label}); waiting for an answer: {asked}")
        if not isinstance(teach, bool):
            raise DataError(f"teach must be true/false, got {teach!r}")
        key = adaptive_key(spec.node_id, label)
        c = self._pairs.setdefault(pair, PairCounts())
        if teach:
            decision = Decision(TEACH, None, key, spec.name, label, c.failures, reason=(
                f"the operator asked to teach an adaptive node named {key}"))
        else:
            behaviours = sorted({s.behavior for s in self.graph.nodes.values() if s.kind == "nominal" and s.behavior >= 1})
            if isinstance(target_behavior, bool) or not isinstance(target_behavior, int) \
                    or target_behavior not in behaviours:
                raise DataError(f"the answer must name a behaviour to re-enact, one of {behaviours}, "
                                f"or ask to teach; got {target_behavior!r}")
            self.policy.record(spec.behavior, label, target_behavior)
            self._save_policy()
            decision = self._reenact(spec, label, key, c, target_behavior,
                                     f"the operator chose behaviour {target_behavior} (learned into the policy)")
            self._targets[pair] = target_behavior
        self._asked.discard(pair)
        self._save()
        return decision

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

    # outcomes ----------------------------------------------------------------
    def outcome(self, node, label, resolved):
        """Report how the recovery of (``node``, ``label``) ended.

        ``resolved``: the node reached its milestone (:meth:`node_succeeded`).  Not resolved:
        a pending re-enactment counts as a failure now (instead of at the pair's next anomaly).
        Returns the pair's :class:`~.state.PairCounts` after the report.
        """
        spec = self.graph.node(node)
        check_label(label)
        if not isinstance(resolved, bool):
            raise DataError(f"resolved must be true/false, got {resolved!r}")
        if resolved:
            self.node_succeeded(spec.name)
        else:
            c = self._pairs.get((spec.name, label))
            if c is not None and c.pending:
                c.failures += 1
                c.pending = False
                self._learn((spec.name, label), False)
                self._save()
        c = self._pairs.get((spec.name, label))
        return PairCounts(c.failures, c.pending, c.rounds) if c else PairCounts()

    def node_succeeded(self, node):
        """``node`` finished: anomalies of it that were being recovered are resolved."""
        name = self.graph.node(node).name
        gone = [p for p in self._pairs if p[0] == name]
        for pair in gone:
            if self._pairs[pair].pending:
                self._learn(pair, True)
            self._targets.pop(pair, None)
            self._asked.discard(pair)
            del self._pairs[pair]
        if gone:
            self._save()

    def adaptive_learned(self, key):
        """A demonstration for ``key`` was turned into a graph node: the pair starts afresh (with
        ``persistence="node"`` every pair of its node: the streak ended in the teaching)."""
        parts = adaptive_key_parts(key)
        gone = [] if parts is None else [
            p for p in self._pairs if self.graph.node(p[0]).node_id == parts[0]
            and (self.persistence == "node" or p[1] == parts[1])]
        for pair in gone:
            del self._pairs[pair]
        if gone:
            self._save()
