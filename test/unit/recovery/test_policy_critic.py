"""Re-enactment policies (the paper's table) and the recovery critic's re-enact / teach / adapt rule."""

import json

import numpy as np
import pytest

from smach_recovery.errors import ConfigError, ModelFileError
from smach_recovery.recovery import (ADAPT, PAPER_COUNTS, REENACT, TEACH, RecoveryCritic, ReenactmentPolicy,
                                     adaptive_key)
from smach_recovery.task.errors import GraphError
from smach_recovery.task.graph import NodeSpec
from smach_recovery.task.kitting import kitting_graph


# ----------------------------------------------------------------------------- policy
def test_paper_table_probabilities_and_modes():
    pol = ReenactmentPolicy()
    assert pol.probabilities(2, "OS") == pytest.approx({1: 0.2, 2: 0.8})
    assert pol.probabilities(2, "NO") == pytest.approx({1: 1 / 25, 2: 24 / 25})
    assert pol.choose(2, "TC") == 1                    # a tool collision during pick: back to pre-pick
    assert pol.choose(3, "OS") == 2                    # a slip on move-to-box: pick again
    assert pol.choose(4, "HC") == 4
    # a pair the table does not know re-enacts the current behaviour (accidental by default)
    assert not pol.has(4, "WC")
    assert pol.probabilities(4, "WC") == {4: 1.0} and pol.choose(4, "WC") == 4


def test_sampling_follows_the_multinomial_and_is_seeded():
    pol = ReenactmentPolicy()
    draws = [pol.choose(2, "OS", np.random.default_rng(s)) for s in range(2000)]
    share = draws.count(1) / len(draws)
    assert 0.17 < share < 0.23                          # θ_1 = 5 / 25
    a = [pol.choose(2, "OS", np.random.default_rng(7)) for _ in range(3)]
    b = [pol.choose(2, "OS", np.random.default_rng(7)) for _ in range(3)]
    assert a == b


def test_recording_human_choices_updates_the_counts_and_the_mode():
    pol = ReenactmentPolicy({(3, "WC"): {3: 1}})
    assert pol.choose(3, "WC") == 3
    pol.record(3, "WC", 2, count=2)
    assert pol.counts(3, "WC") == {3: 1, 2: 2} and pol.choose(3, "WC") == 2
    with pytest.raises(ConfigError, match="count must be an integer >= 1"):
        pol.record(3, "WC", 2, count=0)


@pytest.mark.parametrize("counts, match", [
    ({(0, "HC"): {1: 1}}, "behaviour number >= 1"),
    ({(1, ""): {1: 1}}, "non-empty anomaly label"),
    ({(1, "HC"): {}}, "non-empty mapping"),
    ({(1, "HC"): {1: -1}}, "count must be an integer >= 0"),
    ({(1, "HC"): {1: 0, 2: 0}}, "all counts are 0"),
    ({"1-HC": {1: 1}}, r"\(behaviour, anomaly label\)"),
])
def test_bad_policies_name_the_cause(counts, match):
    with pytest.raises(ConfigError, match=match):
        ReenactmentPolicy(counts)


def test_policy_file_round_trip_and_bad_files(tmp_path):
    pol = ReenactmentPolicy()
    pol.record(4, "WC", 3)
    path = tmp_path / "policy.json"
    pol.save(path)
    back = ReenactmentPolicy.load(path)
    assert back.pairs() == pol.pairs() and all(back.counts(*p) == pol.counts(*p) for p in pol.pairs())
    assert len(back.pairs()) == len(PAPER_COUNTS) + 1
    data = json.loads(path.read_text())
    path.write_text(json.dumps(dict(data, schema_version=7)))
    with pytest.raises(ModelFileError, match="schema_version 7"):
        ReenactmentPolicy.load(path)
    path.write_text(json.dumps({"schema_version": 1, "policies": [{"behavior": 1}]}))
    with pytest.raises(ModelFileError, match="malformed policy file"):
        ReenactmentPolicy.load(path)
    path.write_text(json.dumps({"schema_version": 1, "policies": [
        {"behavior": 1, "anomaly": "HC", "targets": {"1": 2}},
        {"behavior": 1, "anomaly": "HC", "targets": {"1": 3}}]}))
    with pytest.raises(ModelFileError, match="repeats the pair"):
        ReenactmentPolicy.load(path)


# ----------------------------------------------------------------------------- critic
def test_compound_key():
    assert adaptive_key(3, "TC") == "nominal_node_3_anomaly_type_TC"
    with pytest.raises(ConfigError, match="positive integer"):
        adaptive_key(0, "TC")
    with pytest.raises(ConfigError, match="identifier"):
        adaptive_key(3, "tool collision")


def test_reenactment_targets_are_entry_nodes_of_the_policy_behaviour():
    critic = RecoveryCritic(kitting_graph())
    d = critic.decide("pre_pick_to_pick", "TC")
    assert (d.action, d.target, d.target_behavior) == (REENACT, "move_to_pre_pick", 1)
    d = critic.decide(4, "OS")                          # slip on move-to-box: pick again, from its start
    assert (d.action, d.target) == (REENACT, "pre_pick_to_pick")
    d = critic.decide("pick_to_pre_pick", "HC")          # a self re-enactment re-runs the current node
    assert (d.action, d.target) == (REENACT, "pick_to_pre_pick")


def test_two_unresolved_reenactments_make_an_anomaly_persistent_then_the_adaptive_node_is_used():
    graph = kitting_graph()
    critic = RecoveryCritic(graph)
    first = critic.decide(2, "TC")
    second = critic.decide(2, "TC")                      # the first re-enactment did not resolve it
    third = critic.decide(2, "TC")
    assert [first.action, second.action, third.action] == [REENACT, REENACT, TEACH]
    assert [first.failures, second.failures, third.failures] == [0, 1, 2]
    assert third.key == "nominal_node_2_anomaly_type_TC" and third.target is None
    # the demonstration becomes an adaptive node named by the compound key, inheriting the parent's behaviour
    parent = graph.node(2)
    graph.add(NodeSpec(graph.next_node_id(), third.key, "adaptive_skill", parent.goal_rule, list(parent.successors),
                       behavior=parent.behavior, kind="adaptive", parent=parent.name))
    critic.adaptive_learned(third.key)
    d = critic.decide(2, "TC")
    assert (d.action, d.target, d.failures) == (ADAPT, third.key, 0)
    # an anomaly during the adaptive node: its own key (nested N_ijk) or the inherited policy
    nid = graph.node(third.key).node_id
    d = critic.decide(third.key, "HC")
    assert d.key == f"nominal_node_{nid}_anomaly_type_HC"
    assert (d.action, d.target) == (REENACT, third.key)   # behaviour 2's HC policy: re-run itself


def test_a_reached_milestone_resolves_the_pair_and_other_pairs_count_apart():
    critic = RecoveryCritic(kitting_graph())
    critic.decide(4, "HC")
    critic.decide(4, "HC")
    assert critic.failures(4, "HC") == 1
    critic.decide(4, "OS")                               # another anomaly of the same node
    assert critic.failures(4, "OS") == 0 and critic.failures(4, "HC") == 1
    critic.node_succeeded(4)
    assert critic.failures(4, "HC") == 0
    again = critic.decide(4, "HC")
    assert (again.action, again.failures) == (REENACT, 0)              # counting starts afresh


def test_critic_errors_name_the_cause():
    with pytest.raises(ConfigError, match="persist_after"):
        RecoveryCritic(kitting_graph(), persist_after=0)
    graph = kitting_graph()
    graph.add(NodeSpec(9, "free_move", "place", "place", ["place"]))          # no behaviour number
    with pytest.raises(GraphError, match="no behaviour number"):
        RecoveryCritic(graph).decide("free_move", "HC")
    pol = ReenactmentPolicy({(1, "HC"): {7: 1}})
    with pytest.raises(GraphError, match="no nominal node of behaviour 7"):
        RecoveryCritic(kitting_graph(), pol).decide(1, "HC")


# ----------------------------------------------------------------------------- persistence by node
def test_by_pair_a_label_that_changes_between_reruns_never_becomes_persistent():
    critic = RecoveryCritic(kitting_graph())                           # the paper's rule
    acts = [critic.decide(2, lab).action for lab in ("TC", "HC", "TC")]
    assert acts == [REENACT, REENACT, REENACT]


def test_by_node_a_persistent_cause_read_under_two_labels_is_taught_under_the_most_seen():
    graph = kitting_graph()
    critic = RecoveryCritic(graph, persistence="node")
    first, second, third = (critic.decide(2, lab) for lab in ("TC", "HC", "TC"))
    assert [first.action, second.action] == [REENACT, REENACT]
    assert (third.action, third.key, third.label, third.failures) == (TEACH, adaptive_key(2, "TC"), "TC", 2)
    assert "labels {'HC': 1, 'TC': 2}" in third.reason
    # the third flag read HC instead: TC and HC were seen once each before it -> its own label wins the tie
    c2 = RecoveryCritic(kitting_graph(), persistence="node")
    d = [c2.decide(2, lab) for lab in ("TC", "HC", "HC")][-1]
    assert (d.action, d.key) == (TEACH, adaptive_key(2, "HC"))
    c3 = RecoveryCritic(kitting_graph(), persistence="node")
    d = [c3.decide(2, lab) for lab in ("TC", "TC", "HC")][-1]
    assert (d.action, d.key, d.label) == (TEACH, adaptive_key(2, "TC"), "TC")      # TC twice, HC once
    # the teaching ends the node's streak: every pair of the node starts afresh
    parent = graph.node(2)
    graph.add(NodeSpec(graph.next_node_id(), third.key, "adaptive_skill", parent.goal_rule, list(parent.successors),
                       behavior=parent.behavior, kind="adaptive", parent=parent.name))
    critic.adaptive_learned(third.key)
    assert critic.counts() == {}
    # the next object: the cause misread as HC is re-enacted, read as TC the learned node is used
    assert critic.decide(2, "HC").action == REENACT
    d = critic.decide(2, "TC")
    assert (d.action, d.target) == (ADAPT, third.key)
    # a streak whose most seen label already has its adaptive node (a graph learned while these
    # counts were kept, e.g. by a critic that was respawned): that node runs, nothing is taught twice
    graph2 = kitting_graph()
    c4 = RecoveryCritic(graph2, persistence="node")
    c4.decide(2, "TC")
    c4.decide(2, "TC")
    graph2.add(NodeSpec(graph2.next_node_id(), adaptive_key(2, "TC"), "adaptive_skill", parent.goal_rule,
                        list(parent.successors), behavior=parent.behavior, kind="adaptive", parent=parent.name))
    d = c4.decide(2, "HC")
    assert (d.action, d.target, d.label) == (ADAPT, adaptive_key(2, "TC"), "TC")


def test_by_node_a_resolved_node_and_other_nodes_count_apart_and_bad_values_are_refused():
    critic = RecoveryCritic(kitting_graph(), persistence="node")
    critic.decide(2, "TC")
    critic.decide(3, "HC")                                             # another node: its own streak
    assert critic.decide(2, "HC").action == REENACT
    critic.node_succeeded(2)                                           # resolved: afresh
    assert [critic.decide(2, lab).action for lab in ("HC", "TC")] == [REENACT, REENACT]
    assert critic.failures(3, "HC") == 0
    with pytest.raises(ConfigError, match="persistence"):
        RecoveryCritic(kitting_graph(), persistence="label")


def test_by_node_an_unknown_in_the_streak_counts_but_a_class_names_the_taught_node():
    critic = RecoveryCritic(kitting_graph(), persistence="node")
    critic.decide(3, "unknown", signal_returned=False)      # an anomaly of no known class: re-enacted
    critic.decide(3, "unknown", signal_returned=False)
    d = critic.decide(3, "OS")
    assert (d.action, d.key, d.failures) == (TEACH, adaptive_key(3, "OS"), 2)
    only = RecoveryCritic(kitting_graph(), persistence="node")
    d = [only.decide(3, "unknown", signal_returned=False) for _ in range(3)][-1]
    assert (d.action, d.key) == (TEACH, adaptive_key(3, "unknown"))   # as the pair rule does
