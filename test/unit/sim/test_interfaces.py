import numpy as np
import pytest

from smach_recovery.sim import SimConfig, SimFrames, Simulator, SimRobot
from smach_recovery.task.interfaces import ABORTED, SUCCEEDED

from sim_scenarios import above, move_over_box_and_release, pick, quiet_config, wait_for_object


def test_execute_trajectory_succeeds_and_reports_batches():
    sim = Simulator(quiet_config())
    seen = []
    robot = SimRobot(sim, on_batch=lambda batch, tag: seen.append((batch.t_end, tag)))
    robot.set_active_tag(4)
    goal = sim.endpoint_pose()
    goal[:3] += [0.05, -0.1, 0.05]
    result = robot.execute_trajectory([0.5, 1.0], [above(goal, 0.02), goal])
    assert result.status == SUCCEEDED
    assert np.linalg.norm(result.final_pose[:3] - goal[:3]) < sim.cfg.arm.settle_position_tolerance
    np.testing.assert_allclose(robot.current_pose(), result.final_pose)
    assert seen and all(tag == 4 for _, tag in seen)
    assert 1.0 <= sim.time < 2.0
    robot.set_active_tag(0)
    assert [tag for _, tag in robot.tag_log] == [0, 4, 0]


def test_execute_trajectory_times_out_when_obstructed():
    sim = Simulator(quiet_config())
    robot = SimRobot(sim)
    goal = sim.endpoint_pose()
    goal[:2] = [0.45, -0.2]
    goal[2] = sim.cfg.world.table_z - 0.02                           # fingertips deep in the table
    result = robot.execute_trajectory([1.5], [goal], timeout=3.0)
    assert result.status == ABORTED and "3.000 s" in result.message
    assert not sim.trajectory_active                                   # stopped (holding)


def test_full_pick_and_place_through_the_interfaces():
    sim = Simulator(SimConfig(seed=3))
    robot = SimRobot(sim, keep_batches=True)
    frames = SimFrames(sim, robot)
    name = wait_for_object(robot)
    assert f"object_{name}" in frames.frames("object_")
    np.testing.assert_allclose(frames.lookup(f"object_{name}"), sim.object_poses()[name])
    np.testing.assert_allclose(frames.lookup("packaging_box"), sim.box_pose())
    results, grip = pick(robot, name)
    assert all(r.status == SUCCEEDED for r in results) and grip.gripping
    results, grip = move_over_box_and_release(robot, slot=1)
    assert all(r.status == SUCCEEDED for r in results) and not grip.gripping
    assert name in sim.world_summary()["objects_in_box"]
    rec = robot.recorded()
    assert rec.t_start == 0.0 and rec.t_end == pytest.approx(sim.time)
    assert len(rec.wrench_t) == round(sim.time * 1000)


def test_frames_wait_for_objects_and_raise_for_unknown():
    sim = Simulator(SimConfig(seed=1))
    frames = SimFrames(sim)
    first = sim.coworker.order[0]
    pose = frames.lookup(f"object_{first}", timeout=5.0)             # placed within first_delay
    assert pose.shape == (7,) and sim.time <= sim.cfg.coworker.first_delay[1] + 0.1
    with pytest.raises(LookupError, match="object_teapot"):
        frames.lookup("object_teapot", timeout=0.2)
    assert "right_gripper" in frames.frames()


def test_realtime_mode_paces_with_the_wall_clock():
    sim = Simulator(quiet_config())
    clock = [0.0]
    slept = []

    def sleep(seconds):
        slept.append(seconds)
        clock[0] += seconds

    robot = SimRobot(sim, realtime=True, clock=lambda: clock[0], sleep=sleep)
    robot.wait(0.1)
    assert slept and clock[0] == pytest.approx(0.1, abs=0.021)


def test_command_latency_delays_the_trajectory_and_is_seeded():
    from smach_recovery.sim import SimConfig, Simulator, SimRobot
    from smach_recovery.sim.config import CoworkerConfig, InterfaceConfig

    def start_delay(seed, latency):
        cfg = SimConfig(seed=seed, coworker=CoworkerConfig(enabled=False),
                        interface=InterfaceConfig(command_latency=latency))
        sim = Simulator(cfg)
        robot = SimRobot(sim)
        goal = sim.endpoint_pose().copy()
        goal[2] += 0.05
        t0 = sim.time
        robot.execute_trajectory([1.0], [goal])
        return sim.time - t0

    base = start_delay(3, (0.0, 0.0))
    delays = [start_delay(3, (0.2, 1.0)) - base for _ in range(2)]
    assert delays[0] == pytest.approx(delays[1], abs=1e-9)          # the same seed: the same latency
    assert 0.2 - 0.02 <= delays[0] <= 1.0 + 0.02                     # within [low, high] (one chunk)
    other = [start_delay(s, (0.2, 1.0)) - base for s in (4, 5, 6, 7)]
    assert len({round(d, 3) for d in other}) > 1                     # other seeds: other latencies
