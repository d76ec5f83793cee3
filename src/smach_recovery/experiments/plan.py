"""Planning the evaluation's trials: seeds, specs, co-workers, world configs and the train/test split.

Every trial's world seed comes from ``SeedSequence(seed, spawn_key=(kind, index))``, so a
trial does not change when more trials are asked for; a spec is a plain dict (it is the
cache key of :mod:`.runner`).
"""

import numpy as np

__all__ = ["COWORKERS", "trial_seed", "plan_trials", "split_trials", "trial_configs"]

#: five simulated co-workers: overrides of the world config (``coworker``, ``anomalies`` sections)
COWORKERS = (
    {},
    {"coworker": {"delay": [0.5, 3.0]}, "anomalies": {"hc_force": [20.0, 45.0], "hc_tool_probability": 0.3}},
    {"coworker": {"delay": [2.0, 8.0]}, "anomalies": {"hc_force": [10.0, 30.0], "os_grip_ratio": [0.6, 0.9],
                                                     "no_knock_probability": 0.8}},
    {"coworker": {"yaw_range": [-0.6, 0.6]}, "anomalies": {"hc_duration": [0.3, 0.6],
                                                           "tc_overlap": [0.008, 0.012]}},
    {"coworker": {"first_delay": [0.2, 1.0]}, "anomalies": {"hc_force": [15.0, 40.0],
                                                            "hc_held_object_probability": 0.5,
                                                            "no_knock_probability": 0.1}},
)


def trial_seed(seed, kind, index):
    """World seed of trial ``index`` of ``kind`` (0 nominal, 1 anomaly): a SeedSequence child."""
    return int(np.random.SeedSequence(int(seed), spawn_key=(int(kind), int(index))).generate_state(1)[0])


def plan_trials(seed, n_anomaly, n_nominal, objects=6, anomaly_objects=1, stop_after=4.5, feature_rate=None):
    """Specs (plain dicts) of every trial (``feature_rate``: default the settings file's)."""
    from ..introspection.settings import load_settings
    from ..sim.anomalies import SCENARIOS

    rate = float(load_settings().features.rate if feature_rate is None else feature_rate)
    entries = SCENARIOS["exp3_wc"]
    specs = []
    for i in range(int(n_nominal)):
        cw = i % len(COWORKERS)
        specs.append({"name": f"nom_{i:03d}_cw{cw}", "kind": "nominal", "index": i, "coworker": cw,
                      "seed": trial_seed(seed, 0, i), "objects": int(objects), "scenario_index": -1,
                      "label": None, "node": None, "stop_after": None, "feature_rate": rate})
    for i in range(int(n_anomaly)):
        e = i % len(entries)
        cw = (i // len(entries)) % len(COWORKERS)
        label, node = entries[e]
        specs.append({"name": f"ano_{i:03d}_{label}{node}_cw{cw}", "kind": "anomaly", "index": i, "coworker": cw,
                      "seed": trial_seed(seed, 1, i), "objects": int(anomaly_objects), "scenario_index": e,
                      "label": label, "node": node, "stop_after": float(stop_after), "feature_rate": rate})
    return specs


def trial_configs(spec, world_path=None, task_path=None):
    from ..config import deep_update, default_config_path, load_yaml
    from ..sim import SimConfig

    world = load_yaml(world_path or default_config_path("mock_baxter.yaml"))
    task = load_yaml(task_path or default_config_path("task.yaml"))
    world = deep_update(world, COWORKERS[spec["coworker"]])
    world["seed"] = int(spec["seed"])
    an = dict(world.get("anomalies") or {})
    if spec["kind"] == "anomaly":
        an.update(enabled=True, scenario="exp3_wc", scenario_index=int(spec["scenario_index"]), visit=0)
    elif spec.get("bait"):
        # nominal, with false-alarm bait: FT noise bursts (a sensor artefact, like the torque
        # transients of the real recordings' false positives) at ``bait`` per s of a node; nothing
        # is injected, the bursts are never labelled.  (Not the co-worker's light brushes: a brush
        # is a physical contact, a light HC, and teaching the false-alarm class contacts makes it
        # swallow real collisions.)
        an.update(enabled=True, scenario="none", brush_rate=0.0, glitch_rate=float(spec["bait"]))
    else:
        an.update(enabled=False, scenario="none")
    world["anomalies"] = an
    # the paper's stack: a pick that closed on nothing goes on (lifts air) and is left to
    # the introspection, instead of the gripper's own check failing the node at once
    task = deep_update(task, {"gripper": {"verify_grasp": False}})
    return SimConfig.from_dict(world), task


def split_trials(specs, seed, test_fraction=0.3):
    """Seeded split by trial, stratified by scenario entry (nominal trials are one stratum)."""
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(2,)))
    strata = {}
    for s in specs:
        strata.setdefault(s["scenario_index"] if s["kind"] == "anomaly" else "nominal", []).append(s["name"])
    single = [k for k in sorted(strata, key=str) if len(strata[k]) < 2]
    if len(single) > 1:                     # singleton strata are pooled (small runs)
        strata["pooled"] = [n for k in single for n in strata.pop(k)]
    train, test = [], []
    for key in sorted(strata, key=str):
        names = sorted(strata[key])
        order = [names[i] for i in rng.permutation(len(names))]
        n_test = int(round(test_fraction * len(names)))
        if len(names) >= 2:
            n_test = min(max(n_test, 1), len(names) - 1)
        else:
            n_test = 0
        test += order[:n_test]
        train += order[n_test:]
    return sorted(train), sorted(test)


_configs = trial_configs      # the old name
