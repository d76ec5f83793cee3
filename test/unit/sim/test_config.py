import pytest
import yaml

from smach_recovery.errors import ConfigError
from smach_recovery.sim import SimConfig


def test_yaml_equals_defaults(yaml_path):
    assert SimConfig.from_yaml(yaml_path) == SimConfig()


def test_round_trip_to_dict():
    cfg = SimConfig()
    assert SimConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize("data, key", [
    ({"arm": {"max_linear_velocity": "fast"}}, "arm.max_linear_velocity"),
    ({"seed": 1.5}, "seed"),
    ({"seed": True}, "seed"),
    ({"physics_dt": -0.001}, "physics_dt"),
    ({"rates": {"wrench": 0}}, "rates.wrench"),
    ({"arm": {"home_pose": [0, 0, 0]}}, "arm.home_pose"),
    ({"world": {"box": {"inner_size": [0.3]}}}, "world.box.inner_size"),
    ({"objects": [{"name": "a", "tag_id": 1, "shape": "sphere"}]}, "objects[0].shape"),
    ({"objects": "many"}, "objects"),
    ({"coworker": {"enabled": "yes"}}, "coworker.enabled"),
    ({"tactile": {"false_contact_duration": [0.1, 0.01]}}, "tactile.false_contact_duration"),
    ({"gripper": []}, "gripper"),
])
def test_rejects_bad_values_naming_the_key(data, key):
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        SimConfig.from_dict(data)


def test_rejects_unknown_keys():
    with pytest.raises(ConfigError, match="arm.*max_speed"):
        SimConfig.from_dict({"arm": {"max_speed": 1.0}})


def test_rejects_duplicates_and_objects_too_wide():
    obj = {"name": "a", "tag_id": 1, "shape": "box", "size": [0.05, 0.05, 0.1], "mass": 0.1}
    with pytest.raises(ConfigError, match="duplicate name"):
        SimConfig.from_dict({"objects": [obj, dict(obj, tag_id=2)]})
    with pytest.raises(ConfigError, match="do not fit the gripper"):
        SimConfig.from_dict({"objects": [dict(obj, size=[0.2, 0.2, 0.1])]})


def test_rates_cannot_exceed_physics_rate():
    # the world interpolates between steps, up to the real sensors' 1 kHz
    assert SimConfig.from_dict({"engine": "mujoco", "physics_dt": 0.002, "rates": {"wrench": 1000}}).rates.wrench == 1000
    with pytest.raises(ConfigError, match="rates.wrench"):
        SimConfig.from_dict({"engine": "mujoco", "physics_dt": 0.002, "rates": {"wrench": 2000}})


def test_home_outside_workspace():
    with pytest.raises(ConfigError, match="home_pose"):
        SimConfig.from_dict({"arm": {"home_pose": [2.0, 0, 0, 0, 1, 0, 0]}})


def test_from_yaml_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        SimConfig.from_yaml(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("seed: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        SimConfig.from_yaml(bad)
    partial = tmp_path / "partial.yaml"
    partial.write_text(yaml.safe_dump({"seed": 7, "rates": {"wrench": 500}}))
    cfg = SimConfig.from_yaml(partial)
    assert cfg.seed == 7 and cfg.rates.wrench == 500 and cfg.rates.tactile_static == 1000


def test_object_specs_match_the_paper():
    cfg = SimConfig()
    masses = [o.mass for o in cfg.objects]
    volumes = [o.volume for o in cfg.objects]
    assert len(cfg.objects) == 6
    assert min(masses) == pytest.approx(0.031, abs=1e-3) and max(masses) == pytest.approx(1.055)
    assert min(volumes) >= 3.2e-4 - 1e-9 and max(volumes) <= 1e-3 + 1e-9
    assert {o.shape for o in cfg.objects} == {"box", "bottle"}
    assert len({o.tag_id for o in cfg.objects}) == 6


def test_a_list_scenario_plans_every_entry_at_its_visit():
    import numpy as np
    import pytest
    from smach_recovery.errors import ConfigError
    from smach_recovery.sim.anomalies import AnomalyPlan
    from smach_recovery.sim.config import AnomalyConfig
    cfg = AnomalyConfig.from_dict({"enabled": True, "scenario": "list", "entries": [
        {"kind": "HC", "node": 1, "visit": 1}, {"kind": "OS", "node": 3}]}, "anomalies")
    plan = AnomalyPlan.from_config(cfg, np.random.default_rng(0))
    rng = np.random.default_rng(0)
    assert plan.select(1, 0, rng) == [] and plan.select(1, 1, rng) == [("HC", {})]
    assert plan.select(3, 0, rng) == [("OS", {})]
    with pytest.raises(ConfigError, match="entries"):
        AnomalyConfig.from_dict({"scenario": "list", "entries": [{"kind": "XX", "node": 1}]}, "anomalies")
