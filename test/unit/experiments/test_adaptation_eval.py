"""evaluate recovery --exp 4a1/4a2/4b: the plan and the metrics (the trials themselves: test_teaching_batch.py)."""

import pytest

from smach_recovery.experiments.adaptation_eval import adaptation_metrics, plan_adaptation_trials


def test_the_plan_pairs_modalities_on_one_world_and_raises_the_flap_for_both_objects():
    specs = plan_adaptation_trials("4a2", seed=2, trials=3)
    assert [s["name"] for s in specs[:2]] == ["exp4a2_000_perfect", "exp4a2_000_imperfect"]
    assert specs[0]["seed"] == specs[1]["seed"] != specs[2]["seed"]
    assert specs[0]["entries"] == [["WC", 4, 0], ["WC", 4, 3], ["WC", 4, 4]] and specs[0]["objects"] == 2
    assert "anomalies" not in specs[0] and "world_objects" not in specs[0]
    assert plan_adaptation_trials("4a2", seed=2, trials=3) == specs              # seeded
    assert plan_adaptation_trials("4a2", seed=3, trials=3)[0]["seed"] != specs[0]["seed"]
    with pytest.raises(ValueError, match="4a1"):
        plan_adaptation_trials("4z", seed=2)


def test_the_pick_collision_plans_leave_the_neighbour_standing_and_4b_has_both():
    tc = plan_adaptation_trials("4a1", seed=2, trials=1)[0]
    assert tc["entries"] == [["TC", 2, 0], ["TC", 2, 3], ["TC", 2, 4]]
    assert tc["anomalies"] == {"tc_transient": False}      # not cleared away after the first touch
    assert tc["world_objects"] == "turnable"               # objects the turned grasp can hold
    both = plan_adaptation_trials("4b", seed=2, trials=1)[0]
    assert both["entries"] == tc["entries"] + [["WC", 4, 0], ["WC", 4, 3], ["WC", 4, 4]]
    assert both["anomalies"] == {"tc_transient": False}


def _record(name, modality, success, decisions, taught_id=6, flags=()):
    return {"name": name, "modality": modality, "success": success, "error": None if success else "halted",
            "objects_in_box": 2 if success else 0,
            "teachings": [{"node": "nominal_node_4_anomaly_type_WC", "node_id": taught_id, "refused": []}] if taught_id else [],
            "recoveries": [{"decision": d} for d in decisions],
            "executions": [(4, 0.0, 1.0), (6, 1.0, 2.0), (5, 2.0, 3.0), (4, 4.0, 5.0), (6, 5.0, 6.0)],
            "flags": list(flags)}


def test_metrics_count_success_teachings_adapt_dispatches_and_adaptive_flags():
    records = [_record("a_perfect", "perfect", True, ["reenact", "reenact", "teach", "adapt"],
                       flags=[{"node_id": 6, "true_label": None}, {"node_id": 4, "true_label": "WC"}]),
               _record("b_perfect", "perfect", False, ["reenact", "reenact", "reenact", "halt"], taught_id=None),
               _record("a_imperfect", "imperfect", True, ["reenact", "reenact", "teach", "adapt"])]
    m = adaptation_metrics(records, "4a2")
    p = m["perfect"]
    assert (p["trials"], p["succeeded"], p["teachings"], p["learned"], p["adapt_dispatches"]) == (2, 1, 1, 1, 1)
    assert p["adaptive_executions"] == 2 and p["adaptive_flags"] == 1 and p["adaptive_false_alarms"] == 1
    assert p["failures"] == [{"name": "b_perfect", "error": "halted", "objects_in_box": 0}]
    assert p["wilson95"][0] < 0.5 < p["wilson95"][1] and p["paper_rate"] == 85.0
    assert m["imperfect"]["success_rate"] == 1.0 and m["imperfect"]["paper_rate"] == 77.5
    assert adaptation_metrics(records, "4a1")["perfect"]["paper_rate"] == 90.0    # the paper's 4a.1


def test_exp5_and_6roa_plans_mix_accidental_and_persistent_anomalies():
    five = plan_adaptation_trials("5", seed=2, trials=1)[0]
    assert five["entries"][0] == ["TC", 2, 0, {"stays": False}]     # accidental: the neighbour is taken away
    assert ["HC", 4, 0] in five["entries"] and ["WC", 4, 2] in five["entries"] and ["TC", 5, 0] in five["entries"]
    assert five["anomalies"] == {"tc_transient": False}              # the place slot's object stays
    assert "world_objects" not in five                               # its TC at pick is accidental
    roa = plan_adaptation_trials("6roa", seed=2, trials=1)[0]
    assert roa["entries"][-1] == ["HC", 6, 1, {"link": "held_object", "force": 30.0, "duration": 0.3}]


def test_entry_params_in_a_config_are_checked():
    from smach_recovery.errors import ConfigError
    from smach_recovery.sim.config import SimConfig

    c = SimConfig.from_dict({"anomalies": {"entries": [
        {"kind": "HC", "node": 6, "visit": 1, "params": {"link": "held_object", "force": 30}}, {"kind": "TC", "node": 2}]}})
    assert c.anomalies.entries == (("HC", 6, 1, (("force", 30.0), ("link", "held_object"))), ("TC", 2, 0))
    with pytest.raises(ConfigError, match="params: unknown \\['colour'\\]"):
        SimConfig.from_dict({"anomalies": {"entries": [{"kind": "HC", "node": 6, "params": {"colour": "red"}}]}})
    with pytest.raises(ConfigError, match="link"):
        SimConfig.from_dict({"anomalies": {"entries": [{"kind": "HC", "node": 6, "params": {"link": "elbow"}}]}})


def test_a_trial_whose_planned_anomaly_found_no_room_is_not_counted():
    ran = dict(_record("a_perfect", "perfect", True, ["reenact", "reenact", "teach", "adapt"]),
               spec={"entries": [["TC", 2, 0], ["TC", 2, 3]]}, anomalies=[{"label": "TC", "node_id": 2}])
    empty = dict(_record("b_perfect", "perfect", True, []), spec={"entries": [["TC", 2, 0], ["TC", 2, 3]]},
                 anomalies=[])                               # no neighbour fitted: nothing was tested
    m = adaptation_metrics([ran, empty], "4a1")["perfect"]
    assert (m["trials"], m["succeeded"], m["not_run"]) == (1, 1, ["b_perfect"])


def test_the_turned_grasp_holds_round_objects_and_boxes_short_enough_for_the_opening():
    from smach_recovery.experiments.adaptation_eval import turnable_objects
    from smach_recovery.sim import SimConfig

    names = turnable_objects(SimConfig())
    assert "soap_box" not in names and {"tea_box", "cracker_box", "juice_bottle"} <= set(names)


def test_the_aoa_plan_puts_a_second_neighbour_where_the_turned_fingers_descend():
    aoa = plan_adaptation_trials("6aoa", seed=2, trials=1)[0]
    assert aoa["world_objects"] == "aoa" and aoa["anomalies"] == {"tc_transient": False}
    at_pick = [e for e in aoa["entries"] if e[1] == 2]
    at_turned = [e for e in aoa["entries"] if e[1] == 6]
    assert [e[2] for e in at_pick] == [0, 5, 6] and [e[2] for e in at_turned] == [0, 3, 4]
    assert all(e[3]["side"] == 1 and e[3]["cleared_after_pick"] for e in aoa["entries"])
    assert all(e[3]["below_palm"] and e[3]["at_grasp"] and e[3]["overlap"] == 0.0 for e in at_turned)


def test_the_new_tc_entry_params_are_checked_in_a_config():
    from smach_recovery.errors import ConfigError
    from smach_recovery.sim.config import SimConfig

    e = {"kind": "TC", "node": 6, "params": {"side": -1, "overlap": 0.0, "below_palm": True, "at": 0.45,
                                             "at_grasp": True, "cleared_after_pick": True}}
    (entry,) = SimConfig.from_dict({"anomalies": {"entries": [e]}}).anomalies.entries
    assert dict(entry[3]) == e["params"]
    for bad, what in (({"side": 2}, "side"), ({"overlap": 0.05}, "overlap"), ({"at": 1.5}, "at"),
                      ({"below_palm": "yes"}, "below_palm")):
        with pytest.raises(ConfigError, match=what):
            SimConfig.from_dict({"anomalies": {"entries": [{"kind": "TC", "node": 6, "params": bad}]}})
