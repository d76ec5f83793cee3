"""The critic's ``ask`` for pairs without a policy, the operator's answer, the learned policy file,
and the optional outcome-weighted policies."""

import json

import numpy as np
import pytest

from smach_recovery.errors import ConfigError, DataError, ModelFileError
from smach_recovery.recovery import RecoveryCritic, RecoverySettings, load_recovery_settings
from smach_recovery.recovery.policy import ReenactmentPolicy
from smach_recovery.task.kitting import kitting_graph


def test_a_pair_without_a_policy_is_asked_and_the_answer_is_learned(tmp_path):
    path = tmp_path / "learned.json"
    critic = RecoveryCritic(kitting_graph(), policy_path=path)
    d = critic.decide(4, "WC")                     # (3, WC): not in the paper's table
    assert (d.action, d.target, d.target_behavior, d.key) == ("ask", None, 3, "nominal_node_4_anomaly_type_WC")
    assert critic.counts()[("move_to_box", "WC")].rounds == 1
    d = critic.answer(4, "WC", target_behavior=3)
    assert (d.action, d.target, d.target_behavior) == ("reenact", "move_to_box", 3)
    assert "operator chose behaviour 3" in d.reason
    assert critic.counts()[("move_to_box", "WC")].rounds == 1       # the answer is not another round
    assert critic.policy.counts(3, "WC") == {3: 1}
    saved = json.loads(path.read_text())
    assert {"behavior": 3, "anomaly": "WC", "targets": {"3": 1}} in saved["policies"]
    # the next WC there has a policy now: re-enacted without asking
    assert critic.decide(4, "WC").action == "reenact"
    # a restarted critic reads the learned policy over the configured table
    again = RecoveryCritic(kitting_graph(), policy_path=path)
    assert again.decide(4, "WC").action == "reenact"
    assert again.policy.counts(2, "HC") == {2: 30}                  # the configured pairs stay


def test_an_answer_can_ask_to_teach_and_bad_answers_name_the_cause():
    critic = RecoveryCritic(kitting_graph())
    with pytest.raises(DataError, match="nothing was asked for \\(move_to_box, HC\\)"):
        critic.answer(4, "HC", target_behavior=3)                    # (3, HC) has a policy
    assert critic.decide(5, "TC").action == "ask"                     # (4, TC): none
    with pytest.raises(DataError, match="one of \\[1, 2, 3, 4\\]"):
        critic.answer(5, "TC", target_behavior=7)
    with pytest.raises(DataError, match="one of"):
        critic.answer(5, "TC", target_behavior=True)
    with pytest.raises(DataError, match="teach must be"):
        critic.answer(5, "TC", teach="yes")
    assert not critic.policy.has(4, "TC")                              # the question stays open
    d = critic.answer(5, "TC", teach=True)
    assert (d.action, d.key) == ("teach", "nominal_node_5_anomaly_type_TC")
    assert not critic.policy.has(4, "TC")                              # teaching is not a re-enactment choice


def test_a_respawned_critic_takes_the_answer_to_a_question_it_did_not_see(tmp_path):
    first = RecoveryCritic(kitting_graph(), state_path=tmp_path / "s.json")
    assert first.decide(1, "TC").action == "ask"
    second = RecoveryCritic(kitting_graph(), state_path=tmp_path / "s.json")
    d = second.answer(1, "TC", target_behavior=1)
    assert d.action == "reenact" and second.counts()[("move_to_pre_pick", "TC")].pending


def test_no_policy_reenact_and_halt_and_unknown_is_never_asked():
    assert RecoveryCritic(kitting_graph(), no_policy="reenact").decide(4, "WC").target == "move_to_box"
    d = RecoveryCritic(kitting_graph(), no_policy="halt").decide(4, "WC")
    assert d.action == "halt" and "no_policy: halt" in d.reason
    d = RecoveryCritic(kitting_graph()).decide(4, "unknown", signal_returned=False)
    assert (d.action, d.target) == ("reenact", "move_to_box")
    with pytest.raises(ConfigError, match="no_policy must be one of"):
        RecoveryCritic(kitting_graph(), no_policy="guess")


def test_a_corrupt_learned_policy_file_raises_or_is_moved_aside(tmp_path):
    path = tmp_path / "learned.json"
    path.write_text("{not json")
    with pytest.raises(ModelFileError, match="learned.json"):
        RecoveryCritic(kitting_graph(), policy_path=path)
    warnings = []
    critic = RecoveryCritic(kitting_graph(), policy_path=path, on_corrupt_state="move_aside", warn=warnings.append)
    assert critic.policy.counts(2, "HC") == {2: 30} and "moved it to" in warnings[0]
    assert not path.exists() and list(tmp_path.glob("learned.json.corrupt-*"))


def test_outcomes_weigh_targets_only_when_learning_is_on(tmp_path):
    policy = ReenactmentPolicy({(2, "OS"): {2: 20, 1: 5}})
    for _ in range(30):
        policy.record_outcome(2, "OS", 2, False)
    assert policy.probabilities(2, "OS") == {1: 0.2, 2: 0.8}           # the fixed table by default
    theta = policy.probabilities(2, "OS", use_outcomes=True)
    assert theta[1] > theta[2]                       # 20 * 1/32 < 5 * 1/2: the failing target lost weight
    assert policy.choose(2, "OS", use_outcomes=True) == 1
    back = ReenactmentPolicy.from_dict(json.loads(json.dumps(policy.to_dict())))
    assert back.outcomes(2, "OS") == {2: (0, 30)}
    with pytest.raises(ModelFileError, match="integers >= 0"):
        ReenactmentPolicy.from_dict({"schema_version": 1, "policies": [],
                                     "outcomes": [{"behavior": 2, "anomaly": "OS", "targets": {"2": [-1, 0]}}]})


def test_the_critic_records_outcomes_of_its_reenactments_when_asked_to(tmp_path):
    path = tmp_path / "learned.json"
    critic = RecoveryCritic(kitting_graph(), learn_outcomes=True, policy_path=path)
    d = critic.decide(4, "HC")
    critic.outcome(4, "HC", False)                     # did not resolve it
    critic.decide(4, "HC")
    critic.node_succeeded(4)                           # the second one did
    assert critic.policy.outcomes(3, "HC") == {3: (1, 1)} and d.target_behavior == 3
    assert json.loads(path.read_text())["outcomes"] == [{"behavior": 3, "anomaly": "HC", "targets": {"3": [1, 1]}}]
    off = RecoveryCritic(kitting_graph())
    off.decide(4, "HC")
    off.node_succeeded(4)
    assert off.policy.outcomes(3, "HC") == {}


def test_settings_carry_no_policy_and_learn_outcomes():
    s = load_recovery_settings()
    assert (s.no_policy, s.learn_outcomes) == ("ask", False)
    critic = s.critic(kitting_graph(), seed=0)
    assert critic.no_policy == "ask" and not critic.learn_outcomes
    assert critic.decide(4, "WC").action == "ask"
    assert s.critic(kitting_graph(), no_policy="halt").no_policy == "halt"
    with pytest.raises(ConfigError, match="no_policy"):
        RecoverySettings.from_dict({"no_policy": "maybe"}, "recovery.yaml")
    with pytest.raises(ConfigError, match="learn_outcomes"):
        RecoverySettings.from_dict({"learn_outcomes": "yes"}, "recovery.yaml")
    assert np.isclose(sum(critic.policy.probabilities(2, "OS").values()), 1.0)
