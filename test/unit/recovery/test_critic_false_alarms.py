"""The critic's false-alarm rule and the re-enactment entry node after a lost grasp."""

import pytest

from smach_recovery.errors import ConfigError, DataError
from smach_recovery.recovery import RecoveryCritic, load_recovery_settings
from smach_recovery.task.kitting import kitting_graph


def test_unknown_with_the_signal_back_resumes_without_counting():
    c = RecoveryCritic(kitting_graph())
    d = c.decide(4, "unknown", 0.4, 10.0, signal_returned=True)
    assert (d.action, d.target) == ("resume", "move_to_box")
    assert c.counts() == {}


def test_unknown_with_the_signal_still_out_is_reenacted():
    c = RecoveryCritic(kitting_graph())
    d = c.decide(4, "unknown", 0.4, 10.0, signal_returned=False)
    assert (d.action, d.target) == ("reenact", "move_to_box")


def test_resume_can_be_switched_off_for_the_baseline():
    c = RecoveryCritic(kitting_graph(), resume_false_alarms=False)
    assert c.decide(4, "unknown", signal_returned=True).action == "halt"


def test_signal_returned_must_be_a_boolean():
    with pytest.raises(DataError, match="signal_returned"):
        RecoveryCritic(kitting_graph()).decide(4, "HC", signal_returned="yes")


def test_a_slip_during_the_lift_re_picks_from_the_behaviours_entry_node():
    c = RecoveryCritic(kitting_graph())
    assert c.decide(3, "OS").target == "pre_pick_to_pick"      # (2, OS) -> behaviour 2, grasp lost
    assert c.decide(3, "HC").target == "pick_to_pre_pick"      # still holding: re-run the lift


def test_reenact_from_entry_comes_from_the_settings_file_and_is_checked():
    s = load_recovery_settings()
    assert set(s.reenact_from_entry) == {"OS", "NO"}
    assert s.critic(kitting_graph()).reenact_from_entry == {"OS", "NO"}
    with pytest.raises(ConfigError, match="reenact_from_entry"):
        RecoveryCritic(kitting_graph(), reenact_from_entry=("XX",))


def test_extra_policies_may_not_repeat_a_pair_of_the_table():
    from smach_recovery.recovery.settings import RecoverySettings
    with pytest.raises(ConfigError, match="already in policies"):
        RecoverySettings.from_dict({"extra_policies": [{"behavior": 3, "anomaly": "OS", "targets": {2: 1}}]}, "x")
