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


def _spec_trial(store, exp, index=0, seed=2, modality="perfect"):
    """Trial ``index`` of ``evaluate recovery --exp EXP --seed SEED`` (the evaluator's own spec)."""
    from smach_recovery.experiments.adaptation_eval import plan_adaptation_trials, run_adaptation_spec

    spec = next(s for s in plan_adaptation_trials(exp, seed, trials=index + 1) if s["index"] == index
                and s["modality"] == modality)
    return run_adaptation_spec(spec, os.path.join(ROOT, "test", "data", "skills"),
                               os.path.join(ROOT, "test", "data", "introspection_bundle"), str(store),
                               critic_seed=index)


def test_a_neighbour_left_standing_makes_the_pick_collision_persistent_and_the_turned_pick_handles_both(tmp_path):
    key = "nominal_node_2_anomaly_type_TC"
    r = _spec_trial(tmp_path / "store", "4a1")
    assert r["success"], r["error"]
    tcs = [a for a in r["anomalies"] if a["label"] == "TC"]
    # the first object's descent meets the neighbour on every re-run: the re-enacted pre-pick goes
    # back to that object, and the neighbour is still there
    assert [a["params"].get("persisting") for a in tcs[:3]] == [None, True, True]
    assert len({a["params"]["neighbour"] for a in tcs[:3]}) == 1
    decisions = [(e["node_id"], e["decision"]) for e in r["recoveries"]]
    assert decisions[:4] == [(2, "reenact"), (2, "reenact"), (2, "teach"), (2, "adapt")]
    assert r["recoveries"][3]["target"] == key and r["recoveries"][3]["result"] == "resolved"
    (entry,) = r["teachings"]
    assert entry["node"] == key and entry["release_trimmed_s"] > 0      # the pull off the neighbour is not the skill
    # both objects were grasped the turned way and lifted by the nominal lift (node 3) without a flag
    assert r["nodes"].count(6) >= 2 and r["nodes"].count(3) == 2
    assert not [f for f in r["flags"] if f["node_id"] in (3, 6) and f["true_label"] is None]


def test_an_object_left_in_the_place_slot_is_taught_around_and_the_next_slot_taken_is_handled(tmp_path):
    from smach_recovery.task.store import GraphStore

    key = "nominal_node_5_anomaly_type_TC"
    r = _spec_trial(tmp_path / "store", "4c", index=1)
    assert r["success"], r["error"]
    at_place = [a for a in r["anomalies"] if a["label"] == "TC" and a["params"].get("place")]
    assert [a["params"].get("persisting") for a in at_place[:3]] == [None, True, True]
    assert [e["decision"] for e in r["recoveries"] if e["node_id"] == 5][:4] == ["reenact", "reenact", "teach",
                                                                                 "adapt"]
    assert {t["node"] for t in r["teachings"]} >= {key, "nominal_node_2_anomaly_type_TC",
                                                  "nominal_node_4_anomaly_type_WC"}
    graph = GraphStore(tmp_path / "store").load()
    shift = graph.node(key).goal_transform
    assert abs(shift[0]) > 0.1 or abs(shift[1]) > 0.1              # moved to another slot, not on top


def test_an_adaptation_over_an_adaptation_grows_a_second_layer_that_the_next_object_runs(tmp_path):
    """Exp. 6 AOA: the turned pick (node 6) meets a second neighbour where its fingers descend;
    its TC persists, the operator teaches a sideways slide with the fingers held just open
    enough (node 7, a child of node 6), and the second object goes pick -> 6 -> 7 by key."""
    from smach_recovery.task.store import GraphStore

    r = _spec_trial(tmp_path / "store", "6aoa")
    assert r["success"], r["error"]
    turned, slid = "nominal_node_2_anomaly_type_TC", "nominal_node_6_anomaly_type_TC"
    assert [t["node"] for t in r["teachings"]] == [turned, slid]
    assert r["teachings"][0]["gripper_width"] is None                     # the turn: fingers fully open
    assert 0.07 < r["teachings"][1]["gripper_width"] < 0.08               # the slide: just open enough
    at6 = [a for a in r["anomalies"] if a["label"] == "TC" and a["node_id"] == 6]
    assert [a["params"].get("persisting") for a in at6[:3]] == [None, True, True]
    decisions = [(e["node_id"], e["decision"], e.get("target")) for e in r["recoveries"]]
    assert (6, "teach", slid) in decisions
    # the second object: both adaptive nodes by their keys, no teaching
    after = decisions[decisions.index((6, "teach", slid)) + 1:]
    assert (2, "adapt", turned) in after and (6, "adapt", slid) in after
    assert not [d for d in after if d[1] == "teach"]
    graph = GraphStore(tmp_path / "store").load()
    assert graph.node(slid).parent == turned and graph.depth(slid) == 2 and graph.node(slid).node_id == 7
    assert graph.node(slid).on_enter_gripper == "open" and graph.node(slid).gripper_width == \
        pytest.approx(r["teachings"][1]["gripper_width"])
    assert r["objects_in_box"] == 2 and r["nodes"].count(7) >= 2
