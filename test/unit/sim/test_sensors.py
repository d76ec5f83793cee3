import dataclasses

import numpy as np
import pytest

from smach_recovery.geometry import quat_to_matrix
from smach_recovery.sim import Simulator, SimRobot
from smach_recovery.sim.tactile import contact_coverage

from sim_scenarios import pick, quiet_config, sim_with_object


def _held_batch(name, seed=0):
    sim, robot = sim_with_object(name, seed=seed)
    robot.wait(0.5)
    rest = robot.recorded()
    robot.batches.clear()
    pick(robot, name)
    full = robot.recorded()
    robot.batches.clear()
    robot.wait(0.5)
    return sim, rest, full, robot.recorded()


@pytest.fixture(scope="module", params=["juice_bottle", "cracker_box"])
def held(request):
    return (request.param,) + _held_batch(request.param)


def test_tactile_std_calibrated_no_contact_vs_holding(held):
    name, sim, rest, _, holding = held
    std_rest = np.median(rest.tactile.std(axis=2), axis=0)
    assert np.all((std_rest > 16.0) & (std_rest < 18.5)), std_rest
    std_hold = np.median(holding.tactile.std(axis=2), axis=0)
    assert 170.0 <= std_hold.max() <= 240.0, std_hold                # paper: max over the fingers
    assert np.all(std_hold > 130.0), std_hold


def test_pressure_pattern_depends_on_the_shape(held):
    name, sim, rest, _, holding = held
    pressure = np.median(holding.tactile, axis=0) - np.median(rest.tactile, axis=0)    # (2, 28)
    grid = pressure[0].reshape(7, 4)                                  # rows x columns
    col_share = grid.sum(axis=0) / grid.sum()
    if sim.object_info(name).shape == "bottle":                      # a vertical stripe (centred
        pairs = col_share[:-1] + col_share[1:]                        # on a column boundary)
        assert pairs.max() > 0.9 and col_share.min() < 0.05
    else:
        assert col_share.min() > 0.15                                 # a broad patch
    assert (grid > 100).sum() >= 4


def test_dynamic_channel_reacts_to_the_grasp(held):
    name, sim, rest, full, _ = held
    quiet = np.abs(rest.dynamic - rest.dynamic.mean(axis=0)).max()
    onset = full.gripper_t[np.argmax(full.gripper_gripping)]
    window = (full.dynamic_t > onset - 0.02) & (full.dynamic_t < onset + 0.1)
    peak = np.abs(full.dynamic[window] - rest.dynamic.mean(axis=0)).max()
    assert quiet < 15.0 and peak > 3 * quiet


def test_contact_patch_follows_the_object_position():
    cov_centre = contact_coverage(np.array([0.0]), np.array([0.0]), np.array([0.002]),
                                  np.array([0.004]), 0.02, 0.035)
    cov_side = contact_coverage(np.array([0.0075]), np.array([0.0]), np.array([0.002]),
                                np.array([0.004]), 0.02, 0.035)
    assert cov_centre.reshape(7, 4)[:, 1:3].sum() > 0.9 * cov_centre.sum()
    assert cov_side.reshape(7, 4)[:, 3].sum() > 0.9 * cov_side.sum()


def test_false_contacts_are_bursts_on_few_taxels():
    base = quiet_config(seed=8)
    cfg = dataclasses.replace(base, tactile=dataclasses.replace(base.tactile, false_contact_rate=20.0))
    sim = Simulator(cfg)
    b = sim.advance(2.0)
    excess = b.tactile - np.median(b.tactile, axis=0)
    spiking = (excess > 60).sum(axis=2)                               # taxels per pad per sample
    assert spiking.max() >= 1
    assert np.median(spiking[spiking > 0]) <= cfg.tactile.false_contact_taxels[1]   # (bursts may overlap)
    frac = (spiking > 0).any(axis=1).mean()
    assert 0.05 < frac < 0.8
    quiet = Simulator(quiet_config(seed=8)).advance(2.0)
    assert (quiet.tactile.std(axis=2) > 30).mean() < frac


def test_wrench_noise_levels_at_rest():
    sim = Simulator(quiet_config(seed=6))
    sim.advance(0.2)
    b = sim.advance(1.0)
    std = b.wrench.std(axis=0)
    assert np.all((std[:3] > 0.1) & (std[:3] < 0.5)), std
    assert np.all((std[3:] > 0.004) & (std[3:] < 0.03)), std
    # raw (not tared): the tool weight shows along the sensor z axis (tool pointing down)
    R = quat_to_matrix(sim.endpoint_pose()[3:])
    f_base = R @ b.wrench[:, :3].mean(axis=0)
    assert f_base[2] == pytest.approx(-sim.cfg.gripper.tool_mass * 9.81, abs=12.0)


def test_pressing_on_the_table_produces_a_reaction_force():
    from smach_recovery.sim.config import ArmConfig
    sim = Simulator(quiet_config(seed=2, arm=ArmConfig(squish_pause=0.0)))   # squish off: static press
    robot = SimRobot(sim, keep_batches=True)
    g = sim.cfg.gripper
    tip = g.pad_length / 2 + g.tip_extension
    table = sim.cfg.world.table_z
    target = sim.endpoint_pose()
    target[:2] = [0.45, -0.2]
    target[2] = table + tip + 0.02
    robot.execute_trajectory([1.5], [target])
    robot.wait(0.3)
    free = robot.batches[-1]
    robot.batches.clear()
    press = target.copy()
    press[2] = table + tip - 0.02                                     # 2 cm into the table
    sim.command_trajectory([1.0], [press])
    robot.wait(1.5)
    robot.batches.clear()
    robot.wait(0.5)
    pressed = robot.recorded()
    assert sim.trajectory_active                                      # obstructed: never gets there
    ee = sim.endpoint_pose()
    assert table + tip - 0.02 < ee[2] < table + tip                   # stopped at the surface
    R = quat_to_matrix(ee[3:])
    up = (R @ pressed.wrench[:, :3].mean(axis=0))[2] - (R @ free.wrench[:, :3].mean(axis=0))[2]
    arm = sim.cfg.arm
    stiffness = arm.effective_mass / arm.compliance_time_constant ** 2
    # the arm's impedance (stiffness m/tc^2) times how far the table holds the hand off its set-point
    expected = stiffness * (ee[2] - press[2])
    assert up == pytest.approx(expected, rel=0.3)                     # the table pushes back up
    assert pressed.endpoint_wrench[:, 2].mean() - free.endpoint_wrench[:, 2].mean() > 5.0
