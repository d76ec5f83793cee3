"""Persistent anomalies in the batch world: a flap left standing on the box wall makes the WC
persistent, the scripted operator teaches an adaptive node, the next object's WC is handled by
it, and a second run reuses the learned graph from the store (issue 14)."""

import dataclasses
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
KEY = "nominal_node_4_anomaly_type_WC"


def _trial(store, seed, entries, modality="perfect"):
    from smach_recovery.experiments.plan import trial_configs, trial_seed
    from smach_recovery.experiments.recovery_trials import run_recovery_trial
    from smach_recovery.introspection.bundle import IntrospectionBundle
    from smach_recovery.recovery import load_recovery_settings
    from smach_recovery.task.runner import quiet_smach

    quiet_smach()
    spec = {"kind": "anomaly", "coworker": 0, "seed": trial_seed(1, 3, seed), "scenario_index": 6}
    sim_cfg, task_cfg = trial_configs(spec)
    plan = dataclasses.replace(sim_cfg.anomalies, enabled=True, scenario="list", entries=list(entries))
    sim_cfg = dataclasses.replace(sim_cfg, anomalies=plan)
    bundle = IntrospectionBundle.load(os.path.join(ROOT, "test", "data", "introspection_bundle"))
    return run_recovery_trial(sim_cfg, task_cfg, os.path.join(ROOT, "test", "data", "skills"), bundle, modality,
                              load_recovery_settings(), "wc_teach", objects_total=2, sim_limit=300,
                              store_dir=str(store), teach=True)


@pytest.fixture(scope="module")
def taught(tmp_path_factory):
    store = tmp_path_factory.mktemp("learned")
    return store, _trial(store, 3, [("WC", 4, 0), ("WC", 4, 3)])


def test_a_persistent_wall_collision_is_taught_and_the_adaptive_node_handles_the_next(taught):
    _store, r = taught
    assert r["success"], r["error"]
    assert [a["label"] for a in r["anomalies"]] == ["WC"] * 4
    assert [a["params"].get("persisting") for a in r["anomalies"][:3]] == [None, True, True]  # the standing flap
    decisions = [(e["node_id"], e["decision"]) for e in r["recoveries"]]
    assert decisions[:4] == [(4, "reenact"), (4, "reenact"), (4, "teach"), (4, "adapt")]
    teach = r["recoveries"][2]
    assert teach["taught"] == KEY and teach["taught_node_id"] == 6 and teach["result"] == "resolved"
    assert r["recoveries"][3]["target"] == KEY and r["recoveries"][3]["result"] == "resolved"
    assert r["graph_revisions"] == 1 and r["adaptive_nodes"] == [KEY]
    assert r["nodes"].count(6) >= 2 and r["nodes"][-1] == 5          # both objects placed after node 6
    (entry,) = r["teachings"]
    assert entry["node"] == KEY and entry["revision"] == 1 and not entry["refused"]
    assert entry["fit"]["final_pos"] < 0.005


def test_the_learned_graph_persists_and_a_later_run_adapts_at_once(taught):
    from smach_recovery.task.adaptation import parse_conservative_reference
    from smach_recovery.task.store import GraphStore

    store, _ = taught
    graph = GraphStore(store).load()
    spec = graph.node(KEY)
    assert spec.parent == "move_to_box" and spec.successors == ["place"] and spec.behavior == 3
    parent, threshold = parse_conservative_reference(spec.introspection_model)
    assert parent == 4 and threshold < -80.0             # watched by node 4's model, conservatively
    r = _trial(store, 4, [("WC", 4, 0)])
    assert r["success"], r["error"]
    assert [(e["decision"], e["target"]) for e in r["recoveries"]][:1] == [("adapt", KEY)]
    assert r["teachings"] == [] and r["graph_revisions"] == 0
