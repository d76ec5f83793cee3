"""The MuJoCo world itself (sim/mj_scene.py, mj_engine.py, mj_simulator.py): the scene, the
physics-to-sensor conventions, determinism, sleeping and the moving parts (flaps, teleports).
The simulator's behaviour (gripper, arm, sensors, anomalies, co-worker) is tested by the
rest of this folder."""

import numpy as np
import pytest

from smach_recovery.errors import ConfigError
from smach_recovery.sim import SimConfig, Simulator, SimRobot
from smach_recovery.sim.config import ArmConfig
from smach_recovery.sim.mj_scene import SENSOR_LAYOUT, build_mjcf
from smach_recovery.sim.mj_simulator import FT, MjSimulator

from sim_scenarios import pick, quiet_config, sim_with_object


def _mj(seed=0, **overrides):
    overrides["engine"] = "mujoco"
    return Simulator(quiet_config(seed, **overrides))


def test_the_engine_key_selects_the_world_and_is_validated():
    assert isinstance(Simulator(SimConfig()), MjSimulator)
    assert isinstance(Simulator(SimConfig(engine="mujoco")), MjSimulator)
    with pytest.raises(ConfigError, match="engine"):
        SimConfig.from_dict({"engine": "bullet"})
    with pytest.raises(ConfigError, match="legacy.*removed"):          # the hand-written world is gone
        SimConfig.from_dict({"engine": "legacy"})
    with pytest.raises(ConfigError, match="contact"):                   # and its penalty-spring section
        SimConfig.from_dict({"contact": {"stiffness": 1e4}})
    with pytest.raises(ConfigError, match="Simulator needs a SimConfig"):
        Simulator({"engine": "mujoco"})


def test_the_scene_has_every_object_sensor_and_a_parked_flap():
    cfg = SimConfig(engine="mujoco")
    xml = build_mjcf(cfg)
    for spec in cfg.objects:
        assert f'name="obj_{spec.name}"' in xml
    sim = Simulator(cfg)
    m, d = sim.engine.model, sim.engine.data
    assert m.nsensordata == sum(w for _, w in SENSOR_LAYOUT)
    for side, g in sim.engine.flap_geom.items():            # folded away: below the table
        assert d.geom_xpos[g, 2] < cfg.world.table_z - 0.5
    assert sim.object_poses() == {}                          # nothing placed yet (all parked)


def _still():
    """Arm vibration off: the noise-free FT reading of one step is then exact."""
    return ArmConfig(vibration_accel_std=0.0, vibration_angular_accel_std=0.0)


def test_the_ft_sensor_reads_the_tool_weight_along_tool_z_pointing_down():
    sim = _mj(arm=_still())
    sim.advance(0.5)
    true = sim._last_row[FT]
    g = sim.cfg.gripper
    assert true[2] == pytest.approx(g.tool_mass * 9.81, rel=0.02)
    assert np.abs(true[:2]).max() < 0.05 and np.abs(true[3:]).max() < 0.05


def test_a_lifted_object_adds_its_weight_to_the_ft_reading():
    sim, robot = sim_with_object("juice_bottle", engine="mujoco", arm=_still())
    robot.wait(0.3)
    empty = sim._last_row[FT][2]
    (r1, r2, r3), gr = pick(robot, "juice_bottle")
    assert gr.gripping and sim.gripper_state().held_object == "juice_bottle"
    robot.wait(0.5)
    held = sim._last_row[FT][2]
    assert held - empty == pytest.approx(sim.object_info("juice_bottle").mass * 9.81, rel=0.05)
    assert sim.world.objects["juice_bottle"].status == "held"


def test_the_physics_does_not_depend_on_how_advance_is_called():
    a, b = _mj(seed=3), _mj(seed=3)
    for sim in (a, b):
        goal = sim.endpoint_pose()
        goal[:3] += [0.1, 0.1, -0.05]
        sim.command_trajectory([0.8], [goal])
    for _ in range(400):
        a.advance(0.0025)
    b.advance(0.6)
    b.advance(0.4)
    np.testing.assert_array_equal(a.engine.data.qpos, b.engine.data.qpos)
    assert a.time == pytest.approx(b.time)


def test_same_seed_same_calls_same_batches():
    def run():
        sim, robot = sim_with_object("soap_box", seed=6, engine="mujoco")
        robot.wait(0.2)
        pick(robot, "soap_box")
        return robot.recorded()
    x, y = run(), run()
    np.testing.assert_array_equal(x.wrench, y.wrench)
    np.testing.assert_array_equal(x.tactile, y.tactile)
    np.testing.assert_array_equal(x.endpoint_pose, y.endpoint_pose)


def test_the_arm_vibrates_below_a_millimetre_and_a_still_arm_does_not():
    shaky, still = _mj(seed=2), _mj(seed=2, arm=_still())
    def positions(sim):
        sim.advance(0.2)
        out = []
        for _ in range(100):
            sim.advance(0.01)
            out.append(sim.engine.tool_pose()[:3])           # the true pose (no read-out noise)
        return np.array(out)
    jitter = positions(shaky).std(axis=0)
    assert np.all(jitter < 1e-3) and np.all(jitter > 1e-6)
    assert np.all(positions(still).std(axis=0) < 1e-7)


def test_objects_at_rest_sleep_and_a_teleport_wakes_them():
    sim = _mj()
    spec = sim.object_info("tea_box")
    sim.place_object("tea_box", [0.7, 0.1, sim.cfg.world.table_z + spec.size[2] / 2 + 0.03, 1, 0, 0, 0])
    sim.advance(1.0)
    d = sim.engine.data
    assert d.ntree_awake == 1                                       # only the arm: cheap steps
    pose = sim.object_poses()["tea_box"]
    assert pose[2] == pytest.approx(sim.cfg.world.table_z + spec.size[2] / 2, abs=2e-3)   # it fell
    sim.place_object("tea_box", [0.6, 0.2, pose[2] + 0.05, 1, 0, 0, 0])
    sim.advance(0.5)
    assert sim.object_poses()["tea_box"][2] == pytest.approx(pose[2], abs=2e-3)           # woke, fell again


def test_a_raised_flap_is_geometry_and_folds_away():
    sim = _mj()
    box = sim.cfg.world.box
    sim.world.set_box_flap("+y", 0.05)
    g = sim.engine.flap_geom["+y"]
    d, m = sim.engine.data, sim.engine.model
    top = d.geom_xpos[g, 2] + m.geom_size[g, 2]
    assert top == pytest.approx(sim.world.box_origin[2] + box.wall_height + 0.05, abs=1e-6)
    sim.world.set_box_flap("+y", 0.0)
    assert d.geom_xpos[g, 2] < sim.cfg.world.table_z - 0.5 and sim.world.flaps == {}


def test_a_removed_object_is_parked_out_of_the_world():
    sim, robot = sim_with_object("tea_box", engine="mujoco")
    robot.wait(0.2)
    sim.remove_object("tea_box")
    robot.wait(0.2)
    assert "tea_box" not in sim.object_poses()
    assert sim.engine.object_pose("tea_box")[0] > 2.5                # on the parking spot


def test_the_endpoint_wrench_is_the_external_load_not_the_gripper():
    # Baxter's estimate knows its gripper: an empty, still hand reads ~0 N; holding an object adds
    # its weight (bias and noise off to read the model itself)
    from smach_recovery.sim.config import EndpointNoiseConfig

    quiet = EndpointNoiseConfig(bias_force_std=0.0, bias_torque_std=0.0, force_std=0.0, torque_std=0.0)
    sim, robot = sim_with_object("juice_bottle", seed=1, endpoint_noise=quiet)
    robot.wait(0.5)
    empty = np.median(robot.recorded().endpoint_wrench[:, :3], axis=0)
    assert np.linalg.norm(empty) < 0.5, empty
    robot.batches.clear()
    pick(robot, "juice_bottle")
    robot.batches.clear()
    robot.wait(0.5)
    held = np.median(robot.recorded().endpoint_wrench[:, :3], axis=0)
    weight = 9.81 * sim.object_info("juice_bottle").mass
    assert held[2] == pytest.approx(-weight, rel=0.15), held
    assert np.linalg.norm(held[:2]) < 1.0, held
