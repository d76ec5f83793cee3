from smach_recovery.experiments.introspection_eval import COWORKERS, _configs, plan_trials, split_trials, trial_seed
from smach_recovery.experiments import introspection_eval, plan, runner


def test_trial_seeds_deterministic_and_distinct():
    a = plan_trials(3, 20, 5)
    b = plan_trials(3, 20, 5)
    assert a == b
    seeds = [s["seed"] for s in a]
    assert len(set(seeds)) == len(seeds)
    assert plan_trials(4, 20, 5)[0]["seed"] != a[0]["seed"]
    assert trial_seed(3, 1, 7) == trial_seed(3, 1, 7) != trial_seed(3, 0, 7)


def test_more_trials_keep_the_earlier_ones():
    small = {s["name"]: s for s in plan_trials(3, 10, 2)}
    big = {s["name"]: s for s in plan_trials(3, 40, 6)}
    assert all(big[n] == s for n, s in small.items())


def test_plan_covers_entries_and_coworkers():
    specs = [s for s in plan_trials(0, 50, 0)]
    assert {(s["label"], s["node"]) for s in specs} == {("HC", 1), ("HC", 2), ("TC", 2), ("NO", 2), ("HC", 3),
                                                        ("OS", 3), ("HC", 4), ("OS", 4), ("HC", 5), ("WC", 4)}
    assert {s["coworker"] for s in specs} == set(range(len(COWORKERS)))


def test_split_seeded_disjoint_stratified():
    specs = plan_trials(1, 30, 6)
    tr, te = split_trials(specs, 1, 0.3)
    assert (tr, te) == split_trials(specs, 1, 0.3)
    assert not set(tr) & set(te) and len(tr) + len(te) == len(specs)
    test_entries = {s["scenario_index"] for s in specs if s["name"] in te and s["kind"] == "anomaly"}
    assert len(test_entries) == 10                     # every (label, node) entry is tested
    assert split_trials(specs, 2, 0.3)[1] != te


def test_every_coworker_config_validates():
    for i, s in enumerate(plan_trials(0, 10 * len(COWORKERS), len(COWORKERS))):
        cfg, _task = _configs(s)
        assert cfg.seed == s["seed"]
        assert cfg.anomalies.enabled == (s["kind"] == "anomaly")


def test_old_names_are_re_exported_from_their_new_homes():
    assert introspection_eval.plan_trials is plan.plan_trials and introspection_eval.run_trials is runner.run_trials
    assert introspection_eval._configs is plan.trial_configs and introspection_eval._cached is runner._cached


def test_cached_record_without_a_planned_rate_counts_as_legacy_rate(tmp_path):
    import json
    spec = plan_trials(5, 1, 0, feature_rate=runner.LEGACY_TRIAL_RATE)[0]
    old = {k: v for k, v in spec.items() if k != "feature_rate"}
    (tmp_path / f"trial_{spec['name']}.json").write_text(json.dumps({"summary": {"spec": old}}))
    (tmp_path / f"trial_{spec['name']}.npz").write_bytes(b"")
    assert runner._cached(str(tmp_path), spec)
    assert not runner._cached(str(tmp_path), dict(spec, feature_rate=100.0))
