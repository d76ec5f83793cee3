"""Anomalies of the mock world: each class's signature, ground truth, determinism, nominal = none."""

import json

import numpy as np
import pytest

from smach_recovery.errors import ConfigError, DataError
from smach_recovery.sim import (SCENARIOS, AnomalyPlan, PlannedAnomaly, SensorBatch, SimConfig, Simulator,
                                SimRobot, anomaly_labels_text)
from smach_recovery.sim.config import ANOMALY_KINDS, AnomalyConfig
from smach_recovery.task.interfaces import ABORTED

from sim_scenarios import above, carry_over_slot, grasp_pose, pick, quiet_config, sim_with_object
from smach_recovery.sim.world import quat_yaw, yaw_quat


def _tared_force(batch, tare):
    return np.linalg.norm(batch.wrench[:, :3] - tare, axis=1)


def _pad_std(batch):
    return batch.tactile.astype(float).std(axis=2)          # (k, 2)


def _hover(robot, name, dz=0.12):
    sim = robot.sim
    g = grasp_pose(sim, name)
    robot.set_gripper(sim.cfg.gripper.max_width)
    robot.execute_trajectory([1.2], [above(g, dz)])
    return g


# ----------------------------------------------------------------------------- nominal
def test_nominal_config_has_no_anomalies(yaml_path):
    cfg = SimConfig.from_yaml(yaml_path)
    assert not cfg.anomalies.enabled and cfg.anomalies.scenario == "none"
    sim = Simulator(cfg)
    robot = SimRobot(sim)
    assert sim.anomalies.plan.entries == [] and sim.anomalies.plan.probabilities == {}
    for tag in (1, 2, 3, 4, 5, 0):
        robot.set_active_tag(tag)
        robot.wait(0.4)
    assert sim.anomaly_log == [] and sim.anomalies.disturbances == [] and sim.anomalies.missed == []
    assert sim.external_forces == [] and sim.world.flaps == {} and sim.ft.glitches == []


def test_squish_detection_pauses_an_arm_pressing_on_the_table():
    from smach_recovery.sim.config import ArmConfig
    sim = Simulator(quiet_config(seed=2, arm=ArmConfig(squish_enabled=True)))
    robot = SimRobot(sim, keep_batches=True)
    g = sim.cfg.gripper
    tip = g.pad_length / 2 + g.tip_extension
    target = sim.endpoint_pose()
    target[:2] = [0.45, -0.2]
    target[2] = sim.cfg.world.table_z + tip + 0.02
    robot.execute_trajectory([1.5], [target])
    robot.wait(0.3)
    tare = robot.batches[-1].wrench[:, :3].mean(axis=0)
    robot.batches.clear()
    press = target.copy()
    press[2] -= 0.06                                                    # 4 cm into the table
    result = robot.execute_trajectory([1.0], [press], timeout=3.0)
    assert result.status == ABORTED and sim.squish_log                 # paused, never gets there
    f = _tared_force(robot.recorded(), tare)
    assert 12.0 < np.percentile(f, 90) < 30.0                           # ~ the squish threshold, not 60 N


# ----------------------------------------------------------------------------- the five classes
def test_hc_raises_force_and_angular_velocity_without_tactile_change():
    sim = Simulator(quiet_config(seed=3))
    robot = SimRobot(sim, keep_batches=True)
    robot.set_active_tag(1)
    robot.wait(1.0)
    calm = robot.batches[-25:]
    calm = SensorBatch.concatenate(calm)
    robot.batches.clear()
    t0 = sim.time
    sim.inject("HC", force=[0.0, 14.0, 0.0], duration=0.3, link="tool", point=[0.0, 0.0, -0.12])
    robot.wait(0.8)
    hit = robot.recorded()
    tare = calm.wrench[:, :3].mean(axis=0)
    assert _tared_force(hit, tare).max() > 5.0
    w_calm = np.linalg.norm(calm.endpoint_twist[:, 3:], axis=1).max()
    assert np.linalg.norm(hit.endpoint_twist[:, 3:], axis=1).max() > max(0.05, 3 * w_calm)
    assert np.linalg.norm(hit.endpoint_twist[:, :3], axis=1).max() > 0.05
    # empty hand: the pads' std stays at the no-contact level (medians: false contacts flicker)
    assert np.abs(np.median(_pad_std(hit), axis=0) - np.median(_pad_std(calm), axis=0)).max() < 3.0
    (rec,) = sim.anomaly_log
    assert rec.label == "HC" and rec.node_id == 1 and rec.onset == pytest.approx(t0, abs=2e-3)
    assert rec.params["link"] == "tool" and not rec.params["holding"]


def test_hc_on_the_arm_links_rotates_the_arm():
    sim = Simulator(quiet_config(seed=4))
    robot = SimRobot(sim, keep_batches=True)
    robot.wait(0.5)
    sim.inject("HC", force=[30.0, 0.0, 0.0], duration=0.3, link="arm", point=[0.0, 0.0, -0.4])
    robot.wait(0.6)
    hit = robot.recorded()
    assert np.linalg.norm(hit.endpoint_twist[:, 3:], axis=1).max() > 0.3
    assert np.linalg.norm(hit.endpoint_twist[:, :3], axis=1).max() > 0.1


def test_tc_a_finger_lands_on_a_neighbour_during_the_descent():
    sim, robot = sim_with_object("water_bottle", seed=5)
    g = _hover(robot, "water_bottle")
    robot.wait(0.3)
    tare = robot.batches[-1].wrench[:, :3].mean(axis=0)
    robot.batches.clear()
    sim.inject("TC")
    result = robot.execute_trajectory([1.2], [g])
    assert result.status == ABORTED                                     # the finger is stopped on top of it
    f = _tared_force(robot.recorded(), tare)
    assert f.max() > 10.0
    (rec,) = sim.anomaly_log
    assert rec.label == "TC" and rec.params["target"] == "water_bottle"
    n = rec.params["neighbour"]
    assert n in sim.object_poses() and n != "water_bottle"
    d = np.linalg.norm(sim.object_poses()[n][:2] - sim.object_poses()["water_bottle"][:2])
    assert d < 0.12                                                     # placed right next to the target
    assert sim.squish_log and sim.squish_log[0] > rec.onset


@pytest.mark.parametrize("side", [-1, 1])
def test_tc_a_finger_landing_near_the_neighbours_edge_stays_on_top(side):
    # the soft wrist tilts the hand under the fingertip load; the contact must stay on the top
    # face (not flip to the side face and slide off) for the thinnest configured overlap
    sim, robot = sim_with_object("water_bottle", seed=5)
    g = _hover(robot, "water_bottle")
    robot.wait(0.3)
    tare = robot.batches[-1].wrench[:, :3].mean(axis=0)
    robot.batches.clear()
    sim.inject("TC", overlap=sim.cfg.anomalies.tc_overlap[0], side=side)
    robot.execute_trajectory([1.2], [g])
    (rec,) = sim.anomaly_log
    b = robot.recorded()
    f = _tared_force(b, tare)
    late = (b.wrench_t > rec.onset + 0.6) & (b.wrench_t < rec.onset + 1.5)
    assert late.any() and np.median(f[late]) > 8.0                    # still pressing on the top
    assert f.max() > 12.0


def test_os_the_object_slips_out_tactile_drops_and_force_lowers():
    sim, robot = sim_with_object("juice_bottle", seed=6)
    pick(robot, "juice_bottle")
    robot.wait(1.0)
    before = SensorBatch.concatenate(robot.batches[-25:])
    robot.batches.clear()
    sim.inject("OS", ratio=0.8)
    robot.wait(1.5)
    after = robot.recorded()
    assert not sim.gripper_state().gripping
    (rec,) = sim.anomaly_log
    assert rec.label == "OS" and rec.params["object"] == "juice_bottle" and rec.params["slipped_out"]
    late = after.tactile_t > rec.params["slipped_out_at"] + 0.1
    held_std = np.median(_pad_std(before), axis=0)
    gone_std = np.median(_pad_std(after)[late], axis=0)
    assert held_std.min() > 100 and gone_std.max() < 25               # contact lost: no-contact level
    f_before = np.linalg.norm(before.wrench[:, :3].mean(axis=0))
    f_after = np.linalg.norm(after.wrench[after.wrench_t > rec.params["slipped_out_at"] + 0.2, :3].mean(axis=0))
    mg = sim.object_info("juice_bottle").mass * 9.81
    assert abs(f_before - f_after) > 0.5 * mg                           # the weight is gone from the wrist


def test_no_the_gripper_closes_on_air():
    sim, robot = sim_with_object("soap_box", seed=7)
    g = _hover(robot, "soap_box")
    sim.inject("NO", action="knock")
    robot.execute_trajectory([1.2], [g])
    grip = robot.set_gripper(0.0)
    assert not grip.gripping and grip.width == pytest.approx(0.0, abs=1e-3)
    (rec,) = sim.anomaly_log
    assert rec.label == "NO" and rec.params["action"] == "knock"
    assert np.linalg.norm(sim.object_poses()["soap_box"][:2] - g[:2]) > 0.15    # knocked elsewhere
    assert rec.onset > rec.params["cause_time"]                         # onset = the close on air


def test_wc_the_held_object_hits_a_raised_flap_on_the_lateral_move():
    sim, robot = sim_with_object("cracker_box", seed=8)
    pick(robot, "cracker_box")
    box = sim.box_pose()
    ee = sim.endpoint_pose()
    goal = ee.copy()
    goal[:2] = box[:2]
    goal[2] = box[2] + 0.35
    robot.batches.clear()
    sim.command_trajectory([2.5], [goal])
    sim.inject("WC")
    robot.wait(3.0)
    rec_b = robot.recorded()
    (rec,) = [r for r in sim.anomaly_log if r.label == "WC"]
    assert rec.params["side"] == "+y" and rec.params["flap_height"] > 0
    tare = rec_b.wrench[rec_b.wrench_t < rec.onset - 0.5, :3].mean(axis=0)
    after = (rec_b.wrench_t > rec.onset) & (rec_b.wrench_t < rec.onset + 0.75)
    assert _tared_force(rec_b, tare)[after].max() > 8.0
    v = np.linalg.norm(rec_b.endpoint_twist[:, :3], axis=1)
    pre = (rec_b.endpoint_t > rec.onset - 0.2) & (rec_b.endpoint_t < rec.onset)
    post = (rec_b.endpoint_t > rec.onset + 0.3) & (rec_b.endpoint_t < rec.onset + 0.75)
    assert v[pre].mean() > 0.1 and v[post].mean() < 0.5 * v[pre].mean()    # stopped by the wall
    assert sim.endpoint_pose()[1] > box[1] + sim.cfg.world.box.inner_size[1] / 2 - 0.02


# ----------------------------------------------------------------------------- plan, log, determinism
def _planned_run(seed):
    d = quiet_config(seed).to_dict()
    d["anomalies"] = {"enabled": True, "scenario": "exp3", "scenario_index": 0, "brush_rate": 2.0,
                      "glitch_rate": 2.0}
    sim = Simulator(SimConfig.from_dict(d))
    robot = SimRobot(sim, keep_batches=True)
    robot.set_active_tag(1)
    goal = sim.endpoint_pose()
    goal[:3] += [0.0, 0.2, 0.0]
    robot.execute_trajectory([1.5], [goal])
    robot.set_active_tag(0)
    return sim, robot.recorded()


def test_scenario_plan_is_deterministic_per_seed_and_logged_once():
    a, ra = _planned_run(11)
    b, rb = _planned_run(11)
    c, _ = _planned_run(12)
    la = [r.to_dict() for r in a.anomaly_log]
    assert la == [r.to_dict() for r in b.anomaly_log] and a.anomalies.disturbances == b.anomalies.disturbances
    assert np.array_equal(ra.wrench, rb.wrench) and np.array_equal(ra.endpoint_twist, rb.endpoint_twist)
    assert la != [r.to_dict() for r in c.anomaly_log]
    (rec,) = a.anomaly_log                                              # exp3[0] = HC at node 1
    assert (rec.label, rec.node_id) == SCENARIOS["exp3"][0]
    assert 0.0 < rec.onset < 1.6 and rec.params["cause_time"] == rec.onset
    assert a.anomalies.disturbances                                     # nominal bait: not labelled
    json.dumps([r.to_dict() for r in a.anomaly_log])
    assert anomaly_labels_text(a.anomaly_log) == "HC\n"


def test_plan_selection_and_labels_text():
    plan = AnomalyPlan([PlannedAnomaly("TC", 2, visit=1), PlannedAnomaly("HC", 5, visit=None)])
    rng = np.random.default_rng(0)
    assert plan.select(2, 0, rng) == [] and plan.select(2, 1, rng) == [("TC", {})]
    assert plan.select(5, 3, rng) == [("HC", {})]
    assert AnomalyPlan.scenario("exp3_wc", len(SCENARIOS["exp3_wc"]) - 1).entries[0] == PlannedAnomaly("WC", 4, 0)
    with pytest.raises(DataError, match="unknown anomaly scenario"):
        AnomalyPlan.scenario("exp9", 0)
    with pytest.raises(DataError, match="kind"):
        PlannedAnomaly("XX", 1)
    sim = Simulator(quiet_config())
    with pytest.raises(DataError, match="kind"):
        sim.inject("slip")
    # every class has its injector, found by its label
    assert sorted(sim.anomalies._injectors) == sorted(ANOMALY_KINDS)
    with pytest.raises(DataError, match=r"one of \('HC'.*got 'XX'"):
        sim.anomalies._act("XX", 0.0, 1, {})
    # an injection whose anomaly cannot happen is listed as missed, never labelled
    sim.inject("OS")
    sim.advance(0.01)
    assert sim.anomaly_log == [] and sim.anomalies.missed[0]["label"] == "OS"


def test_anomaly_config_validation_and_round_trip():
    cfg = SimConfig.from_dict({"anomalies": {"enabled": True, "probabilities": {2: {"TC": 0.5, "NO": 0.25}}}})
    assert cfg.anomalies.probability(2, "TC") == 0.5 and cfg.anomalies.probability(1, "HC") == 0.0
    assert SimConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError, match='quote'):
        SimConfig.from_dict({"anomalies": {"probabilities": {2: {False: 0.1}}}})
    with pytest.raises(ConfigError, match="anomalies.scenario"):
        SimConfig.from_dict({"anomalies": {"scenario": "exp4"}})
    with pytest.raises(ConfigError, match=r"anomalies.probabilities.3.OS"):
        SimConfig.from_dict({"anomalies": {"probabilities": {3: {"OS": 1.5}}}})
    assert AnomalyConfig().enabled is False


# ----------------------------------------------------------------------------- through the task
def test_an_anomaly_fails_the_nominal_task_without_hanging(tmp_path):
    from smach_recovery.cli.sim import _world, teach
    from smach_recovery.config import default_config_path, load_yaml
    from smach_recovery.skills import SkillLibrary
    from smach_recovery.task.kitting import kitting_graph
    from smach_recovery.task.runner import quiet_smach, run_graph, runtime_from_config

    quiet_smach()
    task = load_yaml(default_config_path("task.yaml"))
    teach(SimConfig(), task, str(tmp_path / "skills"))
    d = SimConfig(seed=4).to_dict()
    d["anomalies"] = {"enabled": True, "scenario": "exp3", "scenario_index": 3}      # NO at node 2
    sim, robot, frames = _world(SimConfig.from_dict(d))
    runtime, _, _ = runtime_from_config(task, robot, frames, SkillLibrary(str(tmp_path / "skills")),
                                        clock=lambda: sim.time, sleep=robot.wait)
    outcome, ctx = run_graph(kitting_graph(), runtime, 1)
    assert outcome == "task_failed" and "without gripping" in ctx.error
    (rec,) = sim.anomaly_log
    assert (rec.label, rec.node_id) == ("NO", 2) and sim.time < 30.0


@pytest.mark.parametrize("seed", [3, 11, 12])
def test_a_knocked_object_lands_where_the_co_worker_could_have_put_it(seed):
    # a crowded bin: the knocked object keeps the co-worker's placement margin from every
    # neighbour (against one, the re-pick would be a tool collision, not a re-pick after NO)
    from smach_recovery.sim.coworker import footprints_overlap
    sim, robot = sim_with_object("soap_box", seed=seed)
    w = sim.world
    for name, xy in (("juice_bottle", (0.60, 0.25)), ("tea_box", (0.78, 0.30)), ("spray_bottle", (0.58, -0.05))):
        spec = sim.object_info(name)
        sim.place_object(name, np.concatenate([[xy[0], xy[1], w.table_z + spec.size[2] / 2], yaw_quat(0.2)]))
    g = _hover(robot, "soap_box")
    sim.inject("NO", action="knock")
    robot.execute_trajectory([1.2], [g])
    robot.set_gripper(0.0)
    (rec,) = sim.anomaly_log
    assert rec.params["action"] == "knock"       # there is room in this bin
    poses = sim.object_poses()
    fp = lambda n: (poses[n][:2], quat_yaw(poses[n][3:]), np.array(sim.object_info(n).size[:2]) / 2)
    margin = sim.cfg.coworker.margin
    for other in ("juice_bottle", "tea_box", "spray_bottle"):
        assert not footprints_overlap(fp("soap_box"), fp(other), margin - 1e-6), other


def test_a_nominal_disturbance_moves_the_sensors_but_is_no_anomaly():
    sim = Simulator(quiet_config(seed=3))
    robot = SimRobot(sim, keep_batches=True)
    robot.set_active_tag(1)
    robot.wait(1.0)
    calm = SensorBatch.concatenate(robot.batches[-25:])
    robot.batches.clear()
    sim.inject("ft_glitch", std=4.0, duration=0.2)
    sim.inject("brush", delay=0.5, force=[6.0, 0.0, 0.0], duration=0.2)
    robot.wait(1.2)
    hit = robot.recorded()
    tare = calm.wrench[:, :3].mean(axis=0)
    assert _tared_force(hit, tare).max() > 3.0 * max(0.2, _tared_force(calm, tare).max())
    assert sim.anomaly_log == []
    assert [d["kind"] for d in sim.anomalies.disturbances] == ["ft_glitch", "brush"]
    for kind, params, match in (("brush", {"force": [500.0, 0, 0]}, "out of range"),
                                ("ft_glitch", {"std": float("nan")}, "out of range"),
                                ("ft_glitch", {"lever": 0.1}, "unknown parameter"),
                                ("brush", {"force": "x"}, "bad parameter")):
        with pytest.raises(DataError, match=match):
            sim.inject(kind, **params)
    with pytest.raises(DataError, match="kind must be one of"):
        sim.anomalies.disturb("HC")


def test_tc_at_place_an_object_stands_in_the_slot_and_stays_for_the_rerun():
    sim, robot = sim_with_object("cracker_box", seed=3, anomalies=AnomalyConfig(tc_transient=False))
    _, gr = pick(robot, "cracker_box")
    assert gr.gripping
    _, target, high = carry_over_slot(robot, slot=0, keep_higher=False)
    robot.set_active_tag(5)
    sim.inject("TC", delay=0.05)
    result = robot.execute_trajectory([1.5], [target])
    assert result.status == ABORTED                      # the held object landed on it
    (rec,) = sim.anomaly_log
    assert rec.label == "TC" and rec.params["place"] and rec.params["object"] == "cracker_box"
    obstacle = rec.params["neighbour"]
    low = [n for n in sim.object_poses() if sim.object_info(n).size[2] < 0.15 and n != "cracker_box"]
    assert obstacle in low and obstacle in sim.world_summary()["objects_in_box"]      # fits under it
    slot_xy = (sim.box_pose()[:3] + sim.box_slots()[0])[:2]
    assert np.linalg.norm(sim.object_poses()[obstacle][:2] - slot_xy) < 0.01
    # the robot backs off and re-runs the place: the object is still there, a persistent TC
    robot.set_active_tag(0)
    robot.execute_trajectory([1.0], [high])
    robot.set_active_tag(5)
    robot.execute_trajectory([1.5], [target])
    assert [r.label for r in sim.anomaly_log] == ["TC", "TC"] and sim.anomaly_log[1].params["persisting"]
    # the node going on after its own transit back onto its path is the same run: no new meeting
    robot.set_active_tag(1005)
    robot.set_active_tag(5)
    robot.wait(1.0)
    assert len(sim.anomaly_log) == 2
