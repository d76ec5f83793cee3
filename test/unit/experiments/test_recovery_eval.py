"""Exp. 3 bookkeeping: flags matched to true anomalies, success cells, intervals, and one real
batch trial with the recovery loop."""

import os

import pytest

from smach_recovery.experiments.recovery_eval import plan_recovery_trials, recovery_metrics, wilson
from smach_recovery.experiments.recovery_trials import true_label_of

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))


def test_a_flag_takes_the_label_of_the_latest_anomaly_in_its_window():
    anomalies = [{"onset": 10.0, "label": "HC"}, {"onset": 10.6, "label": "OS"}]
    assert true_label_of(10.3, anomalies) == "HC"
    assert true_label_of(10.5, anomalies) == "OS"          # inside both windows: the latest
    assert true_label_of(10.7, anomalies) == "OS"
    assert true_label_of(9.8, anomalies) == "HC"           # up to 0.25 s early is still the anomaly
    assert true_label_of(9.7, anomalies) is None
    assert true_label_of(13.0, anomalies) is None          # > 2 s late: a false positive


def test_a_blocked_trajectory_takes_the_label_of_the_anomaly_since_its_execution_began():
    from smach_recovery.task.anomaly import AnomalyFlag, true_label_of_flag

    anomalies = [{"onset": 5.0, "label": "HC"}, {"onset": 40.0, "label": "TC"}]
    nan = float("nan")
    # pressed on a neighbour from 40 s on, timed out at 52 s: the TC, not a false positive
    blocked = AnomalyFlag(52.0, 6, nan, nan, source="blocked_trajectory", since=38.0)
    assert true_label_of_flag(blocked, anomalies) == "TC"
    # nothing since the execution began (the HC was before it): none
    assert true_label_of_flag(AnomalyFlag(52.0, 6, nan, nan, source="blocked_trajectory", since=41.0), anomalies) is None
    # a detector flag keeps the ±window rule, and so does a blocked one without a start
    assert true_label_of_flag(AnomalyFlag(52.0, 6, -90.0, -50.0, since=38.0), anomalies) is None
    assert true_label_of_flag(AnomalyFlag(52.0, 6, nan, nan, source="blocked_trajectory"), anomalies) is None
    assert true_label_of_flag(AnomalyFlag(41.0, 6, -90.0, -50.0), anomalies) == "TC"


def test_wilson_interval():
    assert wilson(0, 0) is None
    lo, hi = wilson(95, 100)
    assert lo == pytest.approx(0.8883, abs=1e-3) and hi == pytest.approx(0.9785, abs=1e-3)
    assert wilson(10, 10)[1] == 1.0


def test_plan_pairs_modalities_on_one_world_seed():
    specs = plan_recovery_trials(1, trials_per_cell=2, baseline_per_cell=1, nominal=1)
    hc4 = [s for s in specs if s["kind"] == "anomaly" and s["label"] == "HC" and s["node"] == 4]
    assert sorted(s["modality"] for s in hc4) == ["imperfect", "imperfect", "none", "perfect", "perfect"]
    assert len({s["seed"] for s in hc4}) == 2
    assert plan_recovery_trials(1, 2, 1, 1) == specs                  # seeded, reproducible
    assert {s["seed"] for s in plan_recovery_trials(2, 2, 1, 1)}.isdisjoint({s["seed"] for s in specs})


def _rec(name, label, node, success, modality="imperfect", induced=True, events=()):
    return {"name": name, "modality": modality, "success": success, "error": None if success else "halted",
            "objects_in_box": int(success), "objects_total": 1,
            "spec": {"kind": "anomaly", "label": label, "node": node, "resume": True},
            "anomalies": [{"onset": 10.0, "label": label}] if induced else [],
            "flags": [{"stamp": 10.1, "hold_delay": 0.01}], "executions": [[node, 9.0, 10.1], [node, 12.0, 14.0]],
            "recoveries": list(events)}


def test_metrics_count_cells_by_paper_node_and_skip_anomalies_that_never_happened():
    ev = {"true_label": "OS", "classifier_label": "HC", "label": "HC", "decision": "reenact", "dispatch_delay": 2.1}
    ev2 = {"true_label": "OS", "classifier_label": "NO", "label": "NO", "decision": "reenact", "dispatch_delay": 2.1}
    recs = [_rec("a", "OS", 4, True, events=[ev, ev2]), _rec("b", "OS", 4, False), _rec("c", "HC", 2, True),
            _rec("d", "HC", 3, True), _rec("e", "NO", 2, False, induced=False)]
    m = recovery_metrics(recs)["modalities"]["imperfect"]
    assert m["cells"]["3|OS"]["n"] == 2 and m["cells"]["3|OS"]["success"] == 1
    assert m["cells"]["2|HC"]["n"] == 2                     # our nodes 2 and 3 are the paper's node 2
    assert m["not_induced"] == 1 and m["total"]["n"] == 4
    assert m["self_corrections"] == 1
    assert m["classification"]["n"] == 2 and m["classification"]["accuracy"] == 0.0
    ident = m["identification"]
    assert (ident["TP"], ident["FP"], ident["TN"], ident["FN"]) == (4, 1, 5, 0)   # e: a flag with no anomaly
    assert m["flag_to_hold_s"]["median"] == 0.01


def test_a_human_collision_on_move_to_box_is_recovered_in_the_batch_world():
    """The whole loop in-process: co-worker push -> flag -> hold -> classification -> critic -> re-run."""
    from smach_recovery.experiments.plan import trial_configs, trial_seed
    from smach_recovery.experiments.recovery_trials import run_recovery_trial
    from smach_recovery.introspection.bundle import IntrospectionBundle
    from smach_recovery.recovery import load_recovery_settings

    bundle = IntrospectionBundle.load(os.path.join(ROOT, "test", "data", "introspection_bundle"))
    spec = {"kind": "anomaly", "coworker": 0, "seed": trial_seed(1, 3, 6), "scenario_index": 6}
    sim_cfg, task_cfg = trial_configs(spec)
    r = run_recovery_trial(sim_cfg, task_cfg, os.path.join(ROOT, "test", "data", "skills"), bundle, "imperfect",
                           load_recovery_settings(), "hc4", objects_total=1, sim_limit=120)
    assert [a["label"] for a in r["anomalies"]] == ["HC"]
    assert r["success"], r["error"]
    first = r["recoveries"][0]
    assert first["node_id"] == 4 and first["true_label"] == "HC"
    assert first["decision"] == "reenact" and first["target"] == "move_to_box" and first["result"] == "resolved"
    assert r["flags"][0]["hold_delay"] is not None and r["flags"][0]["hold_delay"] <= 0.02
    assert r["nodes"].count(4) == 2
