"""Persistent anomalies in the batch world (issue 14): a flap left standing on the box wall makes
the WC persistent, the scripted operator teaches an adaptive node, the next object's WC is handled
by it, and a second run reuses the learned graph from the store; the same for a neighbour at pick
(4a1), an object in the place slot (4c) and an adaptation over an adaptation (6aoa).

Each story is asserted over several seeded trials, as a rate: a single seeded trial's course
(which label a re-run reads, whether a second object grazes the flap) moves with any change of
the world, and a story that holds on one seed only is not a property of the system.  Every trial
must end cleanly (a finished task, or a halt with its reason); the whole story must hold in at
least ``NEED`` of ``TRIALS`` trials, and the failures of the others are printed.  The trials are
deterministic, so the counts are too (docs/recovery.md, "The batch stories as rates")."""

import dataclasses
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
KEY = "nominal_node_4_anomaly_type_WC"
#: trials per story (world seeds 3.. for the WC teaching; trials 0.. of ``evaluate recovery --exp
#: EXP --seed 2`` for the others) and how many of them must follow the whole story
TRIALS, NEED = 4, 2


class Story:
    """Collects the checks of one trial that fail (instead of stopping at the first)."""

    def __init__(self, r):
        self.r = r
        self.failed = []

    def check(self, ok, what):
        if not ok:
            self.failed.append(what)
        return bool(ok)


def _rate(name, stories):
    held = [i for i, s in stories if not s.failed]
    report = "; ".join(f"trial {i}: {', '.join(s.failed)}" for i, s in stories if s.failed)
    for i, s in stories:      # a trial may fail the story, but not crash or end without a reason
        assert s.r["success"] or s.r["error"], f"{name} trial {i} ended without success and without a reason"
    print(f"{name}: the story held in trials {held} of {len(stories)}" + (f" ({report})" if report else ""))
    assert len(held) >= NEED, f"{name}: the story held in {len(held)} of {len(stories)} trials ({report})"
    return held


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


def _wc_story(r):
    s = Story(r)
    s.check(r["success"], f"failed: {r['error']}")
    s.check([a["label"] for a in r["anomalies"]] == ["WC"] * 4, "not four WCs")
    s.check([a["params"].get("persisting") for a in r["anomalies"][:3]] == [None, True, True],
            "the standing flap did not persist")
    decisions = [(e["node_id"], e["decision"]) for e in r["recoveries"]]
    s.check(decisions[:4] == [(4, "reenact"), (4, "reenact"), (4, "teach"), (4, "adapt")],
            f"decisions {decisions[:4]}")
    if s.check(len(r["recoveries"]) >= 4, "fewer than four recoveries"):
        teach = r["recoveries"][2]
        s.check(teach.get("taught") == KEY and teach.get("taught_node_id") == 6 and teach["result"] == "resolved",
                "the teaching did not add node 6 for the pair")
        s.check(r["recoveries"][3].get("target") == KEY and r["recoveries"][3]["result"] == "resolved",
                "the second WC was not resolved by the adaptive node")
    s.check(r["graph_revisions"] == 1 and r["adaptive_nodes"] == [KEY], "not one revision with the WC node")
    s.check(r["nodes"].count(6) >= 2 and r["nodes"][-1] == 5, "both objects not placed after node 6")
    if s.check(len(r["teachings"]) == 1, f"{len(r['teachings'])} teachings"):
        entry = r["teachings"][0]
        s.check(entry["node"] == KEY and entry["revision"] == 1 and not entry["refused"], "teaching entry")
        s.check(entry["fit"]["final_pos"] < 0.005, "the demonstration's fit ends off its goal")
    return s


@pytest.fixture(scope="module")
def taught(tmp_path_factory):
    """The WC teaching over world seeds 3..: (seed, store, result) per trial."""
    out = []
    for seed in range(3, 3 + TRIALS):
        store = tmp_path_factory.mktemp(f"learned{seed}")
        out.append((seed, store, _trial(store, seed, [("WC", 4, 0), ("WC", 4, 3)])))
    return out


def test_a_persistent_wall_collision_is_taught_and_the_adaptive_node_handles_the_next(taught):
    _rate("WC teaching", [(seed, _wc_story(r)) for seed, _store, r in taught])


def test_the_learned_graph_persists_and_a_later_run_adapts_at_once(taught):
    from smach_recovery.task.adaptation import parse_conservative_reference
    from smach_recovery.task.store import GraphStore

    stores = [(seed, store) for seed, store, r in taught if not _wc_story(r).failed]
    assert stores, "no trial taught the WC node"
    stories = []
    for seed, store in stores:
        graph = GraphStore(store).load()
        spec = graph.node(KEY)
        assert spec.parent == "move_to_box" and spec.successors == ["place"] and spec.behavior == 3
        parent, threshold = parse_conservative_reference(spec.introspection_model)
        assert parent == 4 and threshold < -80.0             # watched by node 4's model, conservatively
        r = _trial(store, seed + 100, [("WC", 4, 0)])        # a later run with another world seed
        s = Story(r)
        s.check(r["success"], f"failed: {r['error']}")
        s.check([(e["decision"], e.get("target")) for e in r["recoveries"]][:1] == [("adapt", KEY)],
                "the WC was not dispatched to the learned node at once")
        s.check(r["teachings"] == [] and r["graph_revisions"] == 0, "taught again")
        stories.append((seed, s))
    held = [i for i, s in stories if not s.failed]
    print(f"the stored graph: adapted at once in the later runs of seeds {held} of {[i for i, _ in stories]}")
    assert len(held) >= (len(stories) + 1) // 2, "; ".join(f"seed {i}: {s.failed}" for i, s in stories if s.failed)


def _spec_trial(store, exp, index=0, seed=2, modality="perfect"):
    """Trial ``index`` of ``evaluate recovery --exp EXP --seed SEED`` (the evaluator's own spec)."""
    from smach_recovery.experiments.adaptation_eval import plan_adaptation_trials, run_adaptation_spec

    spec = next(s for s in plan_adaptation_trials(exp, seed, trials=index + 1) if s["index"] == index
                and s["modality"] == modality)
    return run_adaptation_spec(spec, os.path.join(ROOT, "test", "data", "skills"),
                               os.path.join(ROOT, "test", "data", "introspection_bundle"), str(store),
                               critic_seed=index)


def _4a1_story(r):
    key = "nominal_node_2_anomaly_type_TC"
    s = Story(r)
    s.check(r["success"], f"failed: {r['error']}")
    tcs = [a for a in r["anomalies"] if a["label"] == "TC"]
    # the first object's descent meets the neighbour on every re-run: the re-enacted pre-pick goes
    # back to that object, and the neighbour is still there
    s.check([a["params"].get("persisting") for a in tcs[:3]] == [None, True, True], "the neighbour did not persist")
    s.check(len({a["params"].get("neighbour") for a in tcs[:3]}) == 1, "not the same neighbour")
    decisions = [(e["node_id"], e["decision"]) for e in r["recoveries"]]
    s.check(decisions[:4] == [(2, "reenact"), (2, "reenact"), (2, "teach"), (2, "adapt")], f"decisions {decisions[:4]}")
    if s.check(len(r["recoveries"]) >= 4, "fewer than four recoveries"):
        s.check(r["recoveries"][3].get("target") == key and r["recoveries"][3]["result"] == "resolved",
                "the second TC was not resolved by the turned pick")
    if s.check(len(r["teachings"]) == 1, f"{len(r['teachings'])} teachings"):
        entry = r["teachings"][0]
        s.check(entry["node"] == key and entry["release_trimmed_s"] > 0,   # the pull off the neighbour is not the skill
                "teaching entry")
    # both objects were grasped the turned way and lifted by the nominal lift (node 3) without a flag
    s.check(r["nodes"].count(6) >= 2 and r["nodes"].count(3) == 2, "not both objects by the turned pick and a lift")
    s.check(not [f for f in r["flags"] if f["node_id"] in (3, 6) and f["true_label"] is None],
            "false alarms at the lift or the turned pick")
    return s


def _spec_rate(tmp_path, exp, story):
    """``story(result, store)`` over trials 0..TRIALS-1 of ``exp``, each learning into a store of its own."""
    stories = []
    for i in range(TRIALS):
        store = tmp_path / f"store{i}"
        stories.append((i, story(_spec_trial(store, exp, index=i), store)))
    return _rate(exp, stories)


def test_a_neighbour_left_standing_makes_the_pick_collision_persistent_and_the_turned_pick_handles_both(tmp_path):
    _spec_rate(tmp_path, "4a1", lambda r, _store: _4a1_story(r))


def _4c_story(r, store):
    from smach_recovery.task.store import GraphStore

    key = "nominal_node_5_anomaly_type_TC"
    s = Story(r)
    s.check(r["success"], f"failed: {r['error']}")
    at_place = [a for a in r["anomalies"] if a["label"] == "TC" and a["params"].get("place")]
    s.check([a["params"].get("persisting") for a in at_place[:3]] == [None, True, True], "the slot's object did not persist")
    s.check([e["decision"] for e in r["recoveries"] if e["node_id"] == 5][:4] == ["reenact", "reenact", "teach", "adapt"],
            "place: not reenact, reenact, teach, adapt")
    s.check({t["node"] for t in r["teachings"]} >= {key, "nominal_node_2_anomaly_type_TC",
                                                  "nominal_node_4_anomaly_type_WC"}, "not all three taught")
    graph = GraphStore(store).load()
    if s.check(key in graph.nodes, "no place node stored"):
        shift = graph.node(key).goal_transform
        s.check(abs(shift[0]) > 0.1 or abs(shift[1]) > 0.1, "the place node does not move to another slot")
    return s


def test_an_object_left_in_the_place_slot_is_taught_around_and_the_next_slot_taken_is_handled(tmp_path):
    _spec_rate(tmp_path, "4c", _4c_story)


def _6aoa_story(r, store):
    """Exp. 6 AOA: the turned pick (node 6) meets a second neighbour where its fingers descend;
    its TC persists, the operator teaches a sideways slide with the fingers held just open
    enough (node 7, a child of node 6), and the second object goes pick -> 6 -> 7 by key."""
    from smach_recovery.task.store import GraphStore

    s = Story(r)
    s.check(r["success"], f"failed: {r['error']}")
    turned, slid = "nominal_node_2_anomaly_type_TC", "nominal_node_6_anomaly_type_TC"
    if not s.check([t["node"] for t in r["teachings"]] == [turned, slid], "not the turn, then the slide"):
        return s
    s.check(r["teachings"][0]["gripper_width"] is None, "the turn: fingers not fully open")
    s.check(0.07 < r["teachings"][1]["gripper_width"] < 0.08, "the slide: fingers not just open enough")
    # node 6's executions, its re-entry transit (tag 1006) included: the neighbour may be met there
    at6 = [a for a in r["anomalies"] if a["label"] == "TC" and a["node_id"] in (6, 1006)]
    s.check([a["params"].get("persisting") for a in at6[:3]] == [None, True, True], "node 6's TC did not persist")
    decisions = [(e["node_id"], e["decision"], e.get("target")) for e in r["recoveries"]]
    if s.check((6, "teach", slid) in decisions, "the slide was not taught at node 6"):
        # the second object: both adaptive nodes by their keys, no teaching
        after = decisions[decisions.index((6, "teach", slid)) + 1:]
        s.check((2, "adapt", turned) in after and (6, "adapt", slid) in after,
                "the second object did not run both adaptive nodes by key")
        s.check(not [d for d in after if d[1] == "teach"], "taught again")
    graph = GraphStore(store).load()
    if not s.check(slid in graph.nodes, "node 7 not stored"):
        return s
    node = graph.node(slid)
    s.check(node.parent == turned and graph.depth(slid) == 2 and node.node_id == 7, "node 7 is not a child of node 6")
    s.check(node.on_enter_gripper == "open" and node.gripper_width == pytest.approx(r["teachings"][1]["gripper_width"]),
            "node 7's gripper width")
    s.check(r["objects_in_box"] == 2 and r["nodes"].count(7) >= 2, "not both objects through node 7")
    return s


def test_an_adaptation_over_an_adaptation_grows_a_second_layer_that_the_next_object_runs(tmp_path):
    _spec_rate(tmp_path, "6aoa", _6aoa_story)
