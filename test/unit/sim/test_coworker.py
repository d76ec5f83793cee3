import itertools

import numpy as np
import pytest

from smach_recovery.sim import SimConfig, Simulator
from smach_recovery.sim.coworker import footprints_overlap
from smach_recovery.sim.world import quat_yaw


def _placement_log(seed, until=45.0):
    sim = Simulator(SimConfig(seed=seed))
    log = []
    while sim.time < until and len(log) < 6:
        sim.advance(0.05)
        placed = sim.world_summary()["objects_in_bin"]
        for name in placed:
            if name not in [n for n, _ in log]:
                log.append((name, sim.time))
    return sim, log


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_places_all_six_in_the_bin_without_overlap(seed):
    sim, log = _placement_log(seed)
    assert len(log) == 6, f"seed {seed}: only {log}"
    summary = sim.world_summary()
    assert summary["objects_placed_by_coworker"] == 6
    assert sorted(summary["objects_in_bin"]) == sorted(o.name for o in sim.cfg.objects)
    poses = sim.object_poses()
    w = sim.world
    rects = {}
    for name, pose in poses.items():
        spec = sim.object_info(name)
        yaw = quat_yaw(pose[3:])
        half = w.footprint_half(spec, yaw)
        assert np.all(pose[:2] - half >= w.bin_min - 1e-9) and np.all(pose[:2] + half <= w.bin_max + 1e-9)
        assert pose[2] == pytest.approx(sim.cfg.world.table_z + spec.size[2] / 2, abs=2e-3)   # upright on the table
        rects[name] = (pose[:2], yaw, np.array(spec.size[:2]) / 2)
    for a, b in itertools.combinations(rects, 2):
        assert not footprints_overlap(rects[a], rects[b]), (seed, a, b)


def test_one_at_a_time_with_random_delays_and_order():
    cfg = SimConfig()
    orders = []
    for seed in range(3):
        _, log = _placement_log(seed)
        times = np.array([t for _, t in log])
        lo, hi = cfg.coworker.first_delay
        assert lo <= times[0] <= hi + 0.05
        gaps = np.diff(times)
        assert np.all(gaps >= cfg.coworker.delay[0] - 0.05) and np.all(gaps <= cfg.coworker.delay[1] + 1.05)
        orders.append(tuple(n for n, _ in log))
    assert len(set(orders)) > 1


def test_footprint_overlap_test():
    a = (np.array([0.0, 0.0]), 0.0, np.array([0.05, 0.02]))
    assert footprints_overlap(a, (np.array([0.09, 0.0]), 0.0, np.array([0.05, 0.02])))
    assert not footprints_overlap(a, (np.array([0.11, 0.0]), 0.0, np.array([0.05, 0.02])))
    assert footprints_overlap(a, (np.array([0.11, 0.0]), 0.0, np.array([0.05, 0.02])), margin=0.02)
    assert not footprints_overlap(a, (np.array([0.0, 0.06]), np.pi / 2, np.array([0.03, 0.02])))


def test_nothing_is_put_under_the_working_gripper():
    sim = Simulator(SimConfig(seed=0))
    w, cw = sim.world, sim.coworker
    centre = (w.bin_min + w.bin_max) / 2
    whole_bin = (centre, 0.0, (w.bin_max - w.bin_min) / 2 + 0.05)
    t = cw.next_time
    assert cw.update(t, hand=whole_bin) is None            # the hand covers the bin: wait ...
    assert cw.next_time == pytest.approx(t + 1.0) and not sim.world_summary()["objects_in_bin"]
    corner = (w.bin_min + 0.05, 0.0, np.array([0.07, 0.07]))
    name = cw.update(cw.next_time, hand=corner)            # ... a hand in one corner: elsewhere
    assert name is not None
    pose = sim.object_poses()[name]
    rect = (pose[:2], quat_yaw(pose[3:]), np.array(sim.object_info(name).size[:2]) / 2)
    assert not footprints_overlap(rect, corner, sim.cfg.coworker.margin)
    # the simulator passes the hand's footprint at the arm's xy while the hand is low
    xy, _, half = sim._hand_footprint()
    np.testing.assert_allclose(xy, sim.endpoint_pose()[:2], atol=0.01)
    assert half[0] >= 0.07


def test_the_coworker_puts_only_its_places_in_the_bin_and_keeps_the_others_at_hand():
    import dataclasses

    from smach_recovery.errors import ConfigError

    cfg = SimConfig(seed=1)
    cfg = dataclasses.replace(cfg, coworker=dataclasses.replace(cfg.coworker, places=("water_bottle", "tea_box")))
    sim = Simulator(cfg)
    while sim.time < 40.0:
        sim.advance(0.1)
    s = sim.world_summary()
    assert sorted(s["objects_in_bin"]) == ["tea_box", "water_bottle"] and s["objects_placed_by_coworker"] == 2
    # one of the others put in the robot's way and taken back stays at hand; a placed one returns
    sim.place_object("juice_bottle", np.r_[0.7, 0.3, sim.world.table_z + 0.102, 1.0, 0.0, 0.0, 0.0])
    sim.remove_object("juice_bottle", requeue=True)
    sim.remove_object("tea_box", requeue=True)
    while sim.time < 60.0:
        sim.advance(0.1)
    assert sorted(sim.world_summary()["objects_in_bin"]) == ["tea_box", "water_bottle"]
    assert SimConfig.from_dict({"coworker": {"places": ["tea_box"]}}).coworker.places == ("tea_box",)
    with pytest.raises(ConfigError, match="coworker.places: \\['mug'\\] are not objects"):
        SimConfig.from_dict({"coworker": {"places": ["tea_box", "mug"]}})
