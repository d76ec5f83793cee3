"""Hooks for the later anomaly issues: external forces, object removal, slips."""

import math

import numpy as np
import pytest

from smach_recovery.geometry import quat_to_matrix
from smach_recovery.sim import ExternalForce, SensorBatch, Simulator

from sim_scenarios import above, grasp_pose, pick, quiet_config, sim_with_object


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
    assert not grip.gripping and grip.width == pytest.approx(0.0, abs=1e-3)     # an air grasp


def test_reduced_grip_friction_makes_the_object_slip_out():
    sim, robot = sim_with_object("juice_bottle")
    pick(robot, "juice_bottle")
    assert sim.gripper_state().gripping
    sim.gripper.slip_gain = 0.2                                       # e.g. a greasy bottle
    robot.wait(1.5)
    assert not sim.gripper_state().gripping
    for _ in range(15):                          # a dropped bottle may rock for a while before it settles
        if sim.world.objects["juice_bottle"].status != "falling":
            break
        robot.wait(0.1)
    pose = sim.object_poses()["juice_bottle"]
    assert pose[2] == pytest.approx(sim.cfg.world.table_z + sim.object_info("juice_bottle").size[2] / 2, abs=2e-3)
    assert sim.world_summary()["objects_in_bin"] == ["juice_bottle"]   # fell back into the bin


def test_held_object_hitting_a_box_wall_shows_in_the_wrench():
    sim, robot = sim_with_object("cracker_box")
    pick(robot, "cracker_box")
    box = sim.box_pose()
    spec = sim.object_info("cracker_box")
    wall_y = box[1] + sim.cfg.world.box.inner_size[1] / 2                  # the +y (near) wall
    ee = sim.endpoint_pose()
    bottom_below_ee = ee[2] - (sim.object_poses()["cracker_box"][2] - spec.size[2] / 2)
    start = ee.copy()
    start[:3] = [box[0], wall_y + 0.15, box[2] + 0.05 + bottom_below_ee]    # object bottom below the rim
    robot.execute_trajectory([2.0], [start])
    calm = sim.advance(0.3)
    into = start.copy()
    into[1] = wall_y - 0.12                                                 # sweep 12 cm past the wall, inwards
    sim.command_trajectory([1.5], [into])
    hit = SensorBatch.concatenate([sim.advance(0.05) for _ in range(30)])
    R = quat_to_matrix(sim.endpoint_pose()[3:])
    f = (R @ (hit.wrench[:, :3] - calm.wrench[:, :3].mean(axis=0)).T).T
    assert f[:, 1].max() > 5.0                                              # the wall pushes back (+y)
    # the arm keeps pushing (its set-point goes on): the wall either stops it or, once the
    # load beats the grip's friction, knocks the object out of the fingers
    knocked_out = not sim.gripper_state().gripping
    # (with real contact the object may also turn in the grasp, tilted over the wall by it)
    obj_z = quat_to_matrix(sim.object_poses()["cracker_box"][3:])[:, 2]
    turned = float(obj_z[2]) < math.cos(math.radians(10.0))
    assert knocked_out or turned or sim.endpoint_pose()[1] > wall_y, (knocked_out, sim.endpoint_pose())
    if knocked_out:
        assert sim.world.objects["cracker_box"].status in ("falling", "table", "box")
