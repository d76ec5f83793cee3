"""evaluate recovery --exp 4a1/4a2/4b: the plan and the metrics (the trials themselves: test_teaching_batch.py)."""

import pytest

from smach_recovery.experiments.adaptation_eval import adaptation_metrics, plan_adaptation_trials


def test_the_plan_pairs_modalities_on_one_world_and_raises_the_flap_for_both_objects():
    specs = plan_adaptation_trials("4a2", seed=2, trials=3)
    assert [s["name"] for s in specs[:2]] == ["exp4a2_000_perfect", "exp4a2_000_imperfect"]
    assert specs[0]["seed"] == specs[1]["seed"] != specs[2]["seed"]
    assert specs[0]["entries"] == [["WC", 4, 0], ["WC", 4, 3], ["WC", 4, 4]] and specs[0]["objects"] == 2
    assert "anomalies" not in specs[0]
    assert plan_adaptation_trials("4a2", seed=2, trials=3) == specs              # seeded
    assert plan_adaptation_trials("4a2", seed=3, trials=3)[0]["seed"] != specs[0]["seed"]
    with pytest.raises(ValueError, match="4a1"):
        plan_adaptation_trials("4z", seed=2)


def test_the_pick_collision_plans_leave_the_neighbour_standing_and_4b_has_both():
    tc = plan_adaptation_trials("4a1", seed=2, trials=1)[0]
    assert tc["entries"] == [["TC", 2, 0], ["TC", 2, 3], ["TC", 2, 4]]
    assert tc["anomalies"] == {"tc_transient": False}      # not cleared away after the first touch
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
