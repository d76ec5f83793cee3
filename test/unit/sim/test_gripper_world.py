import numpy as np
import pytest

from smach_recovery.errors import DataError
from smach_recovery.geometry import pose_relative, quat_to_matrix
from smach_recovery.sim import Simulator

from sim_scenarios import (above, grasp_pose, move_over_box_and_release, pick, quiet_config,
                           sim_with_object)

G = 9.81


@pytest.fixture(scope="module")
def picked():
    """The juice bottle (heaviest) picked and lifted; batches and relative poses kept."""
    sim, robot = sim_with_object("juice_bottle")
    g = grasp_pose(sim, "juice_bottle")
    robot.execute_trajectory([1.5], [above(g, 0.15)])                 # hover where it will be lifted to
    robot.batches.clear()
    robot.wait(0.5)
    before = robot.recorded()
    robot.batches.clear()
    results, grip = pick(robot, "juice_bottle")
    rel_lifted = pose_relative(sim.endpoint_pose(), sim.object_poses()["juice_bottle"])
    robot.batches.clear()
    robot.wait(0.5)
    return dict(sim=sim, robot=robot, before=before, results=results, grip=grip,
                rel=rel_lifted, last=robot.recorded())


def test_gripper_closes_on_the_object_and_holds_it(picked):
    sim, grip = picked["sim"], picked["grip"]
    assert [r.status for r in picked["results"]] == ["succeeded"] * 3
    assert grip.gripping
    spec = sim.object_info("juice_bottle")
    assert grip.width == pytest.approx(spec.size[0], abs=0.004)      # stopped on the bottle
    st = sim.gripper_state()
    assert st.gripping and st.held_object == "juice_bottle" and not st.moving
    assert sim.world_summary()["objects_held"] == ["juice_bottle"]


def test_held_object_moves_rigidly_with_the_end_effector(picked):
    sim = picked["sim"]
    pose = sim.object_poses()["juice_bottle"]
    assert pose[2] > sim.cfg.world.table_z + 0.1                      # lifted off the table
    rel = pose_relative(sim.endpoint_pose(), pose)
    np.testing.assert_allclose(rel, picked["rel"], atol=2e-3)       # rubber pads: sub-mm


def _force_in_base(batch, sim):
    """Mean FT force rotated to the base frame (at the batch's mean orientation)."""
    R = quat_to_matrix(batch.endpoint_pose[:, 3:].mean(axis=0))
    return R @ batch.wrench[:, :3].mean(axis=0)


def test_held_weight_appears_in_the_wrench(picked):
    sim = picked["sim"]
    empty = _force_in_base(picked["before"], sim)
    held = _force_in_base(picked["last"], sim)
    m = sim.object_info("juice_bottle").mass
    delta = held - empty
    assert delta[2] == pytest.approx(-m * G, abs=0.4)                # pulls down by m g
    assert np.linalg.norm(delta[:2]) < 0.4
    # Baxter's own estimate sees it too, noisier
    ep = picked["last"].endpoint_wrench[:, 2].mean() - picked["before"].endpoint_wrench[:, 2].mean()
    assert ep == pytest.approx(-m * G, abs=2.0)


def test_release_above_the_box_puts_it_in_the_box(picked):
    sim, robot = picked["sim"], picked["robot"]
    _, grip = move_over_box_and_release(robot, slot=3)
    assert not grip.gripping
    summary = sim.world_summary()
    assert summary["objects_in_box"] == ["juice_bottle"] and summary["objects_dropped"] == []
    pose = sim.object_poses()["juice_bottle"]
    box = sim.box_pose()
    spec = sim.object_info("juice_bottle")
    local = pose[:3] - box[:3]
    inner = np.array(sim.cfg.world.box.inner_size) / 2
    assert np.all(np.abs(local[:2]) <= inner - spec.size[0] / 2 + 1e-9)
    assert local[2] == pytest.approx(spec.size[2] / 2, abs=2e-3)      # standing on the floor
    assert np.linalg.norm(local[:2] - sim.box_slots()[3][:2]) < 0.02


def test_release_over_the_table_drops_it():
    sim, robot = sim_with_object("tea_box")
    pick(robot, "tea_box")
    lift = sim.endpoint_pose()
    lift[:2] = [0.45, -0.20]                                          # neither bin nor box
    robot.execute_trajectory([1.5], [lift])
    robot.set_gripper(0.1)
    robot.wait(1.0)
    summary = sim.world_summary()
    assert summary["objects_dropped"] == ["tea_box"]
    pose = sim.object_poses()["tea_box"]
    assert pose[2] == pytest.approx(sim.cfg.world.table_z + sim.object_info("tea_box").size[2] / 2, abs=2e-3)
    assert np.linalg.norm(pose[:2] - [0.45, -0.20]) < 0.02


def test_closing_on_nothing_closes_fully():
    sim, robot = sim_with_object("soap_box")
    res = robot.set_gripper(0.0)
    assert res.width == pytest.approx(0.0, abs=1e-3) and not res.gripping
    assert not sim.gripper_state().moving


def test_a_second_object_lands_on_the_first_in_the_box():
    sim, robot = sim_with_object("soap_box")
    box = sim.box_pose()
    spec = sim.object_info("soap_box")
    sim.place_object("soap_box", np.concatenate([box[:3] + [0, 0, spec.size[2] / 2], [1, 0, 0, 0]]))
    other = sim.object_info("tea_box")
    sim.place_object("tea_box", np.concatenate([[0.70, 0.10, sim.cfg.world.table_z + other.size[2] / 2],
                                                [1, 0, 0, 0]]))
    pick(robot, "tea_box")
    over = sim.endpoint_pose()
    over[:2] = box[:2]
    over[2] = box[2] + 0.25
    robot.execute_trajectory([1.5], [over])
    robot.set_gripper(0.1)
    robot.wait(1.0)
    pose = sim.object_poses()["tea_box"]
    assert sorted(sim.world_summary()["objects_in_box"]) == ["soap_box", "tea_box"]
    assert pose[2] == pytest.approx(box[2] + spec.size[2] + other.size[2] / 2, abs=3e-3)


def test_gripper_command_is_checked():
    sim = Simulator(quiet_config())
    with pytest.raises(DataError, match="gripper width"):
        sim.command_gripper(0.5)
    with pytest.raises(DataError):
        sim.object_info("teapot")


def test_object_info_and_box_geometry():
    sim = Simulator(quiet_config())
    info = sim.object_info("juice_bottle")
    assert info.shape == "bottle" and info.tag_id == 3 and info.size[2] > info.size[0]
    assert sim.box_slots().shape == (6, 3)
    box = sim.box_pose()
    assert box[1] < -0.3 and box[2] == pytest.approx(sim.cfg.world.table_z + sim.cfg.world.box.floor_thickness)
    assert sim.object_poses() == {}


def test_an_object_dropped_onto_the_box_wall_lands_beside_it_clear_of_the_wall():
    # released straddling the box's +y wall (centre just outside it): it may not rest inside the
    # wall's collision slab, and the open fingers must fit between it and the wall
    sim, robot = sim_with_object("cracker_box")
    pick(robot, "cracker_box")
    box = sim.cfg.world.box
    wall_out = box.position[1] + box.inner_size[1] / 2 + box.wall_thickness
    over = sim.endpoint_pose()
    over[:2] = [box.position[0] + 0.02, wall_out + 0.012]
    robot.execute_trajectory([2.0], [over])
    robot.set_gripper(0.1)
    robot.wait(1.0)
    assert sim.world_summary()["objects_dropped"] == ["cracker_box"]
    landed = sim.object_poses()["cracker_box"]
    assert landed[1] > wall_out and landed[2] < sim.cfg.world.table_z + 0.1       # outside, down on the table
    # physics: it tipped off the wall's top edge; resting, it presses on nothing of the box
    robot.wait(0.5)
    assert np.linalg.norm(sim.engine.object_velocity("cracker_box")[:3]) < 0.01
    g1, g2, f = sim.engine.contacts()
    box_geoms = sim.engine.box_geoms
    mine = set(sim.engine.obj_geoms["cracker_box"])
    assert not any((a in box_geoms and b in mine) or (b in box_geoms and a in mine) for a, b in zip(g1, g2))


def test_an_object_rolling_past_the_tables_edge_drops_off_and_comes_back_later():
    """The physics' table is an unbounded plane; the world's table ends at ``world.table_min`` /
    ``table_max``: a bottle rolling towards the far edge leaves the world there (it would roll
    on for good on the plane) and goes back into the co-worker's queue."""
    sim = Simulator(quiet_config(seed=2))
    spec = sim.object_info("water_bottle")
    r = float(spec.size[0]) / 2
    edge = sim.cfg.world.table_max[0]
    lying = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])     # axis along base y
    sim.place_object("water_bottle", np.concatenate([[edge - 0.15, 0.1, sim.cfg.world.table_z + r], lying]))
    eng = sim.engine
    a = eng.obj_dadr["water_bottle"]
    eng.data.qvel[a:a + 6] = [0.6, 0.0, 0.0, 0.0, 0.6 / r, 0.0]             # rolling in +x
    seen_on_table = False
    for _ in range(30):
        sim.advance(0.05)
        pose = sim.world.objects["water_bottle"].pose
        if pose is not None:
            seen_on_table = True
            assert pose[0] <= edge + 1e-9                 # never beyond the edge while in the world
    assert seen_on_table
    assert [n for _, n in sim.off_table_log] == ["water_bottle"]
    assert sim.world.objects["water_bottle"].status == "pending"             # the co-worker's again
    assert sim.world.objects["water_bottle"].pose is None
    assert "water_bottle" in sim.coworker.order


def test_a_bottle_at_rest_near_the_edge_stays():
    sim = Simulator(quiet_config(seed=2))
    spec = sim.object_info("water_bottle")
    edge = sim.cfg.world.table_max[0]
    sim.place_object("water_bottle", np.array([edge - 0.05, 0.1, sim.cfg.world.table_z + spec.size[2] / 2,
                                               1.0, 0.0, 0.0, 0.0]))
    sim.advance(1.0)
    assert sim.off_table_log == [] and sim.world.objects["water_bottle"].status == "table"
