"""The critic's resume / halt decisions, request checks, its state file and config/recovery.yaml."""

import json
import math
import os

import pytest

from smach_recovery.config import default_config_path
from smach_recovery.errors import ConfigError, DataError, ModelFileError
from smach_recovery.recovery import (ADAPT, ASK, DECISIONS, HALT, PAPER_COUNTS, REENACT, RESUME, TEACH, PairCounts,
                                     RecoveryCritic, RecoverySettings, load_recovery_settings)
from smach_recovery.task.errors import UnknownNodeError
from smach_recovery.task.graph import NodeSpec
from smach_recovery.task.kitting import kitting_graph


# ----------------------------------------------------------------------------- decisions
def test_a_false_alarm_resumes_the_node_and_counts_nothing(tmp_path):
    critic = RecoveryCritic(kitting_graph(), state_path=tmp_path / "s.json")
    d = critic.decide(4, "unknown", confidence=0.3, stamp=12.5)
    assert (d.action, d.target, d.target_node_id) == (RESUME, "move_to_box", 4)
    assert "false alarm" in d.reason
    assert critic.counts() == {} and not (tmp_path / "s.json").exists()


def test_rounds_cap_halts_with_a_reason():
    critic = RecoveryCritic(kitting_graph())           # max_rounds 3: re-enact, re-enact, teach, halt
    actions = [critic.decide(4, "HC") for _ in range(5)]
    assert [d.action for d in actions] == [REENACT, REENACT, TEACH, HALT, HALT]
    assert "3 recovery rounds" in actions[3].reason and "max_rounds 3" in actions[3].reason
    assert actions[3].target is None and actions[3].target_node_id == 0
    assert critic.decide(4, "OS").action == REENACT    # another pair counts apart
    critic.node_succeeded(4)
    assert critic.decide(4, "HC").action == REENACT    # a reached milestone clears the cap


def test_adaptive_node_rounds_also_count_toward_the_cap():
    graph = kitting_graph()
    critic = RecoveryCritic(graph, max_rounds=4)
    key = [critic.decide(2, "TC") for _ in range(3)][-1].key
    parent = graph.node(2)
    graph.add(NodeSpec(graph.next_node_id(), key, "adaptive_skill", parent.goal_rule, list(parent.successors),
                       behavior=parent.behavior, kind="adaptive", parent=parent.name))
    critic.adaptive_learned(key)
    d = critic.decide(2, "TC")
    assert (d.action, d.target, d.target_node_id) == (ADAPT, key, 6)
    assert [critic.decide(2, "TC").action for _ in range(4)] == [ADAPT, ADAPT, ADAPT, HALT]


def test_reenact_names_the_target_node_id_and_reserved_decisions_exist():
    d = RecoveryCritic(kitting_graph()).decide(2, "TC")
    assert (d.action, d.target, d.target_node_id, d.target_behavior) == (REENACT, "move_to_pre_pick", 1, 1)
    assert d.key == "nominal_node_2_anomaly_type_TC" and "re-enact behaviour 1" in d.reason
    assert ASK in DECISIONS and set(DECISIONS) == {"reenact", "adapt", "resume", "teach", "ask", "halt"}


def test_outcomes_count_failures_or_clear_the_node():
    critic = RecoveryCritic(kitting_graph())
    critic.decide(4, "HC")
    assert critic.outcome(4, "HC", resolved=False) == PairCounts(failures=1, pending=False, rounds=1)
    assert critic.decide(4, "HC").failures == 1          # not counted twice
    assert critic.outcome(4, "HC", False).failures == 2
    assert critic.outcome(4, "HC", False).failures == 2  # nothing pending: no change
    assert critic.outcome(4, "HC", True) == PairCounts()
    assert critic.counts() == {}


@pytest.mark.parametrize("args, error, match", [
    ((9, "HC"), UnknownNodeError, "no node with id 9; ids: \\[1, 2, 3, 4, 5\\]"),
    ((4, "XX"), DataError, "unknown anomaly label 'XX'; expected one of \\['HC', 'TC', 'OS', 'NO', 'WC', 'unknown'\\]"),
    ((4, "HC", math.nan), DataError, "confidence must be a finite number, got nan"),
    ((4, "HC", 1.5), DataError, "confidence must be in \\[0.0, 1.0\\], got 1.5"),
    ((4, "HC", -0.1), DataError, "confidence must be in"),
    ((4, "HC", 0.9, math.inf), DataError, "stamp must be a finite number, got inf"),
    ((4, "HC", 0.9, -1.0), DataError, "stamp must be in \\[0.0, inf\\]"),
])
def test_bad_requests_name_the_cause_and_change_nothing(args, error, match):
    critic = RecoveryCritic(kitting_graph())
    critic.decide(4, "HC")
    with pytest.raises(error, match=match):
        critic.decide(*args)
    assert critic.counts() == {("move_to_box", "HC"): PairCounts(0, True, 1)}


def test_bad_outcome_and_critic_arguments():
    critic = RecoveryCritic(kitting_graph())
    with pytest.raises(DataError, match="resolved must be true/false"):
        critic.outcome(4, "HC", 1)
    with pytest.raises(ConfigError, match="max_rounds \\(2\\) must exceed persist_after \\(2\\)"):
        RecoveryCritic(kitting_graph(), max_rounds=2)
    with pytest.raises(ConfigError, match="on_corrupt_state must be"):
        RecoveryCritic(kitting_graph(), on_corrupt_state="ignore")


# ----------------------------------------------------------------------------- state file
def test_counts_survive_a_new_critic_instance(tmp_path):
    path = tmp_path / "critic" / "state.json"
    first = RecoveryCritic(kitting_graph(), state_path=path)
    first.decide(4, "HC")
    first.decide(4, "HC")
    first.decide(2, "TC")
    data = json.loads(path.read_text())
    assert data["schema_version"] == 1 and data["graph"] == "kitting"
    second = RecoveryCritic(kitting_graph(), state_path=path)      # a respawned critic
    assert second.counts() == first.counts()
    assert second.decide(4, "HC").action == TEACH                  # continues where the first was
    second.node_succeeded(4)
    assert RecoveryCritic(kitting_graph(), state_path=path).counts() == {
        ("pre_pick_to_pick", "TC"): PairCounts(0, True, 1)}


def test_state_is_written_atomically(tmp_path, monkeypatch):
    path = tmp_path / "state.json"
    critic = RecoveryCritic(kitting_graph(), state_path=path)
    critic.decide(4, "HC")
    before = path.read_bytes()

    def killed(*_a, **_k):
        raise KeyboardInterrupt("killed mid-write")
    monkeypatch.setattr(os, "replace", killed)                     # the writer dies before its rename
    with pytest.raises(KeyboardInterrupt):
        critic.decide(4, "HC")
    monkeypatch.undo()
    assert path.read_bytes() == before                             # the old file, whole
    assert sorted(os.listdir(tmp_path)) == ["state.json"]          # no temporary left behind


@pytest.mark.parametrize("text, match", [
    ("{not json", "is corrupt \\(not valid JSON"),
    ('{"schema_version": 9, "graph": "kitting", "pairs": []}', "schema_version 9"),
    ('{"schema_version": 1, "graph": "other", "pairs": []}', "state of graph 'other'"),
    ('{"schema_version": 1, "graph": "kitting", "pairs": [{"node": "fly", "label": "HC"}]}',
     "node 'fly' is not in graph 'kitting'"),
    ('{"schema_version": 1, "graph": "kitting", "pairs": [{"node": "place", "label": "HC", "failures": -1}]}',
     "'failures' must be an integer >= 0, got -1"),
])
def test_a_corrupt_state_file_raises_or_is_moved_aside(tmp_path, text, match):
    path = tmp_path / "state.json"
    path.write_text(text)
    with pytest.raises(ModelFileError, match=match):
        RecoveryCritic(kitting_graph(), state_path=path)
    warnings = []
    critic = RecoveryCritic(kitting_graph(), state_path=path, on_corrupt_state="move_aside", warn=warnings.append)
    assert critic.counts() == {} and not path.exists()
    moved = [n for n in os.listdir(tmp_path) if n.startswith("state.json.corrupt-")]
    assert len(moved) == 1 and (tmp_path / moved[0]).read_text() == text
    assert len(warnings) == 1 and moved[0] in warnings[0] and "starting with no counts" in warnings[0]


# ----------------------------------------------------------------------------- settings
def test_the_config_file_holds_the_paper_table():
    s = load_recovery_settings()
    assert (s.policy_mode, s.persist_after, s.max_rounds) == ("sample", 2, 3)
    assert {(e.behavior, e.anomaly): dict(e.targets) for e in s.policies} == PAPER_COUNTS
    pol = s.policy()
    extra = {(e.behavior, e.anomaly) for e in s.extra_policies}
    assert extra and extra.isdisjoint(PAPER_COUNTS)        # extra pairs only add what the table lacks
    assert {p: pol.counts(*p) for p in pol.pairs() if p not in extra} == PAPER_COUNTS
    assert pol.choose(4, "OS") == 2                          # a slip while placing re-picks
    assert default_config_path("recovery.yaml").endswith("config/recovery.yaml")


def test_sample_mode_is_seeded_and_mode_mode_takes_the_mode():
    def draws(settings, seed):
        critic = settings.critic(kitting_graph(), seed=seed)
        out = []
        for _ in range(40):
            out.append(critic.decide(2, "OS").target)
            critic.node_succeeded(2)
        return out
    sample = load_recovery_settings()
    assert draws(sample, 3) == draws(sample, 3) and "move_to_pre_pick" in draws(sample, 3)
    mode = RecoverySettings.from_dict(dict(sample.to_dict(), policy_mode="mode"), "test")
    assert set(draws(mode, 3)) == {"pre_pick_to_pick"}


@pytest.mark.parametrize("data, match", [
    ({"policy_mode": "greedy"}, "t.policy_mode: expected one of \\['mode', 'sample'\\]"),
    ({"max_rounds": 2}, "t.max_rounds: expected more than persist_after"),
    ({"policies": [{"behavior": 2, "anomaly": "XX", "targets": {1: 1}}]}, "t.policies\\[0\\].anomaly"),
    ({"policies": [{"behavior": 2, "anomaly": "HC", "targets": {1: -2}}]}, "t.policies\\[0\\].targets.1"),
    ({"policies": [{"behavior": 2, "anomaly": "HC", "targets": {1: 1}}] * 2}, "repeats the pair \\(2, HC\\)"),
    ({"policies": [{"behavior": 2, "anomaly": False, "targets": {1: 1}}]}, "anomaly"),
    ({"persist": 2}, "unknown key\\(s\\) \\['persist'\\]"),
])
def test_bad_settings_name_the_key(data, match):
    with pytest.raises(ConfigError, match=match):
        RecoverySettings.from_dict(data, "t")
