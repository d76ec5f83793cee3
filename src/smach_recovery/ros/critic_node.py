"""The recovery critic as a service: what to do about a classified anomaly (smach_recovery.recovery).

Parameters
----------
~policies : str, default config/recovery.yaml    the critic's settings: policy_mode (sample | mode),
    seed, persist_after, max_rounds, persistence (pair | node) and the re-enactment table (RecoverySettings)
~state_path : str, default $ROS_HOME/smach_recovery/recovery_critic_state.json
    the unresolved counts per (node, anomaly), written atomically after every change and read at
    start, so a respawned critic continues where it was.  A corrupt file is moved aside to
    ``<state_path>.corrupt-<UTC time>`` with a warning and the critic starts with no counts.
~seed : int, default the settings' seed          seed of the sampled re-enactment targets
~graph_path : str, default ""                    a task graph JSON file (TaskGraph.save); "": the kitting graph
~store_dir : str, default ""                     the learned graph's store (task.store.GraphStore): its current
    revision is the graph, re-read whenever teaching writes a new one (so the next anomaly of a
    taught pair is dispatched to its adaptive node by key)
~no_policy : str, default the settings'          ask | reenact | halt: a (behaviour, anomaly) pair without a
    re-enactment policy (RecoveryCritic)
~policy_path : str, default <store_dir>/policies.json, else <state_path without .json>_policies.json
    the learned part of the policy (operator answers, outcomes), read at start over the settings' table

Provides
--------
/recovery_critic/decide (smach_recovery/RecoveryDecision): a decision for (node_id, label, confidence, stamp)
/recovery_critic/outcome (smach_recovery/RecoveryOutcome): the recovery resolved the anomaly or not
/recovery_critic/answer (smach_recovery/RecoveryAnswer): the operator's answer to an ``ask`` (learned into the policy)
~stats (smach_recovery/GetJson): requests, errors, decisions per kind, the current counts, the state file

A bad request is answered ``ok: false`` with its cause; nothing is counted and the node stays up.
"""

import json
import os
import threading

import rospy

from smach_recovery.srv import (GetJson, GetJsonResponse, RecoveryAnswer, RecoveryAnswerResponse, RecoveryDecision,
                                RecoveryDecisionResponse, RecoveryOutcome, RecoveryOutcomeResponse)

from ..config import check_choice, check_number, check_string
from ..errors import SmachRecoveryError
from ..recovery import DECISIONS, load_recovery_settings
from ..recovery.critic import NO_POLICY_CHOICES
from ..task.graph import TaskGraph
from ..task.kitting import kitting_graph
from . import names
from .params import private_params

__all__ = ["CriticService", "main", "OPTION_CHECKS"]

OPTION_CHECKS = {"policies": lambda v, k: check_string(v, k), "state_path": lambda v, k: check_string(v, k),
                 "graph_path": lambda v, k: check_string(v, k), "store_dir": lambda v, k: check_string(v, k),
                 "policy_path": lambda v, k: check_string(v, k),
                 "no_policy": lambda v, k: v if v == "" else check_choice(v, k, set(NO_POLICY_CHOICES)),
                 "seed": lambda v, k: check_number(v, k, 0, 2**32 - 1, integer=True)}


class CriticService:
    """The services' handlers around one :class:`~smach_recovery.recovery.RecoveryCritic` (one lock:
    rospy answers each service in its own thread)."""

    def __init__(self, critic, info, store=None):
        self.critic, self.info = critic, dict(info)
        self.lock = threading.Lock()
        self.requests = self.errors = 0
        self.decisions = {d: 0 for d in DECISIONS}
        self.answers = 0
        self.restored = len(critic.counts())
        self.store = store
        self.revision = store.revision() if store is not None else None
        self.reloads = 0

    def refresh(self):
        """Follow the store: a new revision (teaching added a node) replaces the critic's graph,
        and the pairs of newly learned adaptive nodes start afresh."""
        if self.store is None:
            return
        changed = self.store.read_if_changed(self.revision)
        if changed is None:
            return
        old = set(self.critic.graph.nodes)
        self.critic.graph, revision = changed
        self.revision = revision
        self.reloads += 1
        for name in sorted(set(self.critic.graph.nodes) - old):
            if self.critic.graph.nodes[name].kind == "adaptive":
                self.critic.adaptive_learned(name)
                rospy.loginfo("recovery_critic: learned graph revision %d adds adaptive node '%s'", revision, name)

    def _answer(self, respond, fail):
        with self.lock:
            self.requests += 1
            try:
                self.refresh()
                return respond()
            except (SmachRecoveryError, ValueError, OSError) as exc:   # a bad request never takes the node down
                self.errors += 1
                return fail(f"{type(exc).__name__}: {exc}")

    def decide(self, req):
        def respond():
            d = self.critic.decide(int(req.node_id), req.label, float(req.confidence), float(req.stamp),
                                   signal_returned=bool(req.signal_returned))
            self.decisions[d.action] += 1
            return RecoveryDecisionResponse(ok=True, message="", decision=d.action, target=d.target or "",
                                            target_node_id=d.target_node_id, key=d.key, failures=d.failures,
                                            reason=d.reason)
        return self._answer(respond, lambda msg: RecoveryDecisionResponse(ok=False, message=msg))

    def answer(self, req):
        def respond():
            d = self.critic.answer(int(req.node_id), req.label, None if req.teach else int(req.target_behavior),
                                   teach=bool(req.teach))
            self.answers += 1
            self.decisions[d.action] += 1
            return RecoveryAnswerResponse(ok=True, message="", decision=d.action, target=d.target or "",
                                          target_node_id=d.target_node_id, key=d.key, failures=d.failures,
                                          reason=d.reason)
        return self._answer(respond, lambda msg: RecoveryAnswerResponse(ok=False, message=msg))

    def outcome(self, req):
        def respond():
            c = self.critic.outcome(int(req.node_id), req.label, bool(req.resolved))
            return RecoveryOutcomeResponse(ok=True, message=f"failures {c.failures}, rounds {c.rounds}",
                                           failures=c.failures, rounds=c.rounds)
        return self._answer(respond, lambda msg: RecoveryOutcomeResponse(ok=False, message=msg))

    def stats(self, _req=None):
        with self.lock:
            counts = [dict(node=node, label=label, failures=c.failures, pending=c.pending, rounds=c.rounds)
                      for (node, label), c in self.critic.counts().items()]
            return GetJsonResponse(json.dumps(dict(self.info, requests=self.requests, errors=self.errors,
                                                   decisions=self.decisions, restored_pairs=self.restored,
                                                   answers=self.answers, policy_path=self.critic.policy_path,
                                                   policy=self.critic.policy.to_dict(),
                                                   counts=counts, graph_revision=self.revision,
                                                   graph_reloads=self.reloads,
                                                   nodes=sorted(self.critic.graph.nodes))))


def main():
    rospy.init_node("recovery_critic")
    try:
        o = private_params(OPTION_CHECKS)
        o = {k: OPTION_CHECKS[k](v, "~" + k) for k, v in o.items()}
        settings = load_recovery_settings(os.path.expanduser(o["policies"]) if o.get("policies") else None)
        graph = TaskGraph.load(os.path.expanduser(o["graph_path"])) if o.get("graph_path") else kitting_graph()
        store = None
        if o.get("store_dir"):
            from ..task.store import GraphStore
            store = GraphStore(os.path.expanduser(o["store_dir"]), warn=rospy.logwarn)
            graph = store.load(default=lambda: graph)
        state_path = os.path.expanduser(o.get("state_path") or os.path.join(
            os.environ.get("ROS_HOME") or os.path.expanduser("~/.ros"), "smach_recovery", "recovery_critic_state.json"))
        policy_path = os.path.expanduser(o.get("policy_path") or (
            os.path.join(os.path.expanduser(o["store_dir"]), "policies.json") if o.get("store_dir")
            else os.path.splitext(state_path)[0] + "_policies.json"))
        extra = {"no_policy": o["no_policy"]} if o.get("no_policy") else {}
        critic = settings.critic(graph, seed=o.get("seed"), state_path=state_path, on_corrupt_state="move_aside",
                                 warn=rospy.logwarn, policy_path=policy_path, **extra)
    except (SmachRecoveryError, ValueError, OSError) as exc:
        rospy.logfatal("recovery_critic: %s", exc)
        raise SystemExit(2)
    seed = o.get("seed", settings.seed)
    service = CriticService(critic, dict(state_path=state_path, graph=graph.name, policy_mode=settings.policy_mode,
                                         seed=seed, max_rounds=settings.max_rounds, no_policy=critic.no_policy,
                                         learn_outcomes=critic.learn_outcomes), store=store)
    rospy.Service(names.RECOVERY_DECIDE, RecoveryDecision, service.decide)
    rospy.Service(names.RECOVERY_OUTCOME, RecoveryOutcome, service.outcome)
    rospy.Service(names.RECOVERY_ANSWER, RecoveryAnswer, service.answer)
    rospy.Service("~stats", GetJson, service.stats)
    rospy.loginfo("recovery_critic: graph %s, policy %s (seed %s), %d unresolved pair(s) restored from %s",
                  graph.name, settings.policy_mode, seed, service.restored, state_path)
    rospy.spin()
