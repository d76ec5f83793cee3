"""Hooks for the later anomaly issues: external forces, object removal, slips."""

import numpy as np
import pytest

from smach_recovery.geometry import quat_to_matrix
from smach_recovery.sim import ExternalForce, Simulator

from conftest import quiet_config, sim_with_object
from sim_scenarios import above, grasp_pose, pick


def test_push_on_the_arm_deflects_it_and_shows_in_the_endpoint_estimate_only():
    sim = Simulator(quiet_config(seed=2))
    sim.advance(0.3)
    calm = sim.advance(0.3)
    start = sim.endpoint_pose()
    sim.add_external_force(ExternalForce(start=sim.time + 0.05, duration=0.3, force=[0, 30.0, 0], link="arm"))
    pushed = sim.advance(0.4)
    dy = pushed.endpoint_pose[:, 1].max() - start[1]
    assert 0.005 < dy < 0.05                                          # compliant, comes back
    assert pushed.endpoint_wrench[:, 1].max() - calm.endpoint_wrench[:, 1].mean() > 10.0
    ft_change = np.abs(pushed.wrench[:, :3] - calm.wrench[:, :3].mean(axis=0)).max()
    assert ft_change < 5.0                                            # proximal: FT sees inertia only
    sim.advance(1.0)
    assert np.linalg.norm(sim.endpoint_pose()[:3] - start[:3]) < 0.003


def test_push_on_the_tool_is_measured_by_the_ft_sensor():
    sim = Simulator(quiet_config(seed=2))
    sim.advance(0.3)
    calm = sim.advance(0.3)
    sim.add_external_force(ExternalForce(start=sim.time, duration=0.2, force=[20.0, 0, 0], link="tool",
                                         profile="constant"))
    pushed = sim.advance(0.15)
    R = quat_to_matrix(sim.endpoint_pose()[3:])
    delta = R @ (pushed.wrench[-50:, :3].mean(axis=0) - calm.wrench[:, :3].mean(axis=0))
    assert delta[0] == pytest.approx(20.0, abs=4.0)


def test_push_on_the_held_object_is_measured_once():
    sim, robot = sim_with_object("juice_bottle")
    pick(robot, "juice_bottle")
    robot.wait(0.3)
    calm = sim.advance(0.3)
    sim.add_external_force(ExternalForce(start=sim.time, duration=0.3, force=[10.0, 0, 0], link="held_object",
                                         profile="constant"))
    pushed = sim.advance(0.25)
    assert sim.gripper_state().gripping                               # 21 N of friction: no slip
    R = quat_to_matrix(sim.endpoint_pose()[3:])
    delta = R @ (pushed.wrench[-100:, :3].mean(axis=0) - calm.wrench[:, :3].mean(axis=0))
    assert delta[0] == pytest.approx(10.0, abs=2.0)


def test_remove_object_takes_it_out_of_the_world():
    sim, robot = sim_with_object("soap_box")
    target = grasp_pose(sim, "soap_box")
    robot.execute_trajectory([1.5], [above(target, 0.1)])
    sim.remove_object("soap_box")                                     # the co-worker takes it back
    assert "soap_box" not in sim.object_poses()
    assert sim.world_summary()["objects_removed"] == ["soap_box"]
    robot.execute_trajectory([1.0], [target])
    grip = robot.set_gripper(0.0)
    assert not grip.gripping and grip.width == pytest.approx(0.0)     # an air grasp


def test_reduced_grip_friction_makes_the_object_slip_out():
    sim, robot = sim_with_object("juice_bottle")
    pick(robot, "juice_bottle")
    assert sim.gripper_state().gripping
    sim.gripper.slip_gain = 0.2                                       # e.g. a greasy bottle
    robot.wait(1.5)
    assert not sim.gripper_state().gripping
    pose = sim.object_poses()["juice_bottle"]
    assert pose[2] == pytest.approx(sim.cfg.world.table_z + sim.object_info("juice_bottle").size[2] / 2)
    assert sim.world_summary()["objects_in_bin"] == ["juice_bottle"]   # fell back into the bin
