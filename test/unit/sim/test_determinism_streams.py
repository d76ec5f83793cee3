import dataclasses

import numpy as np
import pytest

from smach_recovery.errors import ConfigError, DataError
from smach_recovery.sim import SensorBatch, SimConfig, Simulator


def _scripted(cfg, chunks):
    sim = Simulator(cfg)
    out = []
    for k, d in enumerate(chunks):
        if k == 3:
            pose = sim.endpoint_pose()
            pose[:3] += [0.05, 0.02, -0.05]
            sim.command_trajectory([0.4], [pose])
        if k == 5:
            sim.command_gripper(0.04)
        out.append(sim.advance(d))
    return sim, SensorBatch.concatenate(out)


CHUNKS = [0.0123, 0.25, 0.0007, 0.1, 0.333, 0.3, 0.0, 0.5001, 0.2]


def test_same_seed_bit_identical():
    cfg = SimConfig(seed=11)
    _, a = _scripted(cfg, CHUNKS)
    _, b = _scripted(cfg, CHUNKS)
    for name, arr in a.arrays().items():
        assert np.array_equal(arr, b.arrays()[name]), name


def test_different_seed_differs():
    _, a = _scripted(SimConfig(seed=1), CHUNKS)
    _, b = _scripted(SimConfig(seed=2), CHUNKS)
    assert not np.array_equal(a.wrench, b.wrench)
    assert not np.array_equal(a.tactile, b.tactile)


def test_physics_does_not_depend_on_the_chunking():
    def run(chunks):
        sim = Simulator(SimConfig(seed=4))
        for k, d in enumerate(chunks):
            if k == 2:
                pose = sim.endpoint_pose()
                pose[:3] += [0.1, 0.1, -0.1]
                sim.command_trajectory([0.5], [pose])
            sim.advance(d)
        return sim
    a = run([0.5, 0.5] + [1.0] * 3)
    b = run([0.5, 0.5] + [0.01] * 300)
    assert a.time == pytest.approx(b.time)
    assert np.array_equal(a.endpoint_pose(), b.endpoint_pose())
    pa, pb = a.object_poses(), b.object_poses()
    assert pa.keys() == pb.keys() and all(np.array_equal(pa[n], pb[n]) for n in pa)


def test_sensor_settings_do_not_change_the_world():
    base = SimConfig(seed=5)
    other = dataclasses.replace(base, tactile=dataclasses.replace(base.tactile, noise_std=9.0),
                                wrench_noise=dataclasses.replace(base.wrench_noise, spike_rate=50.0))
    sa, _ = _scripted(base, CHUNKS + [3.0, 3.0])
    sb, _ = _scripted(other, CHUNKS + [3.0, 3.0])
    pa, pb = sa.object_poses(), sb.object_poses()
    assert pa and pa.keys() == pb.keys()
    for name in pa:
        assert np.array_equal(pa[name], pb[name])
    assert np.array_equal(sa.endpoint_pose(), sb.endpoint_pose())


@pytest.mark.parametrize("rates", [None, {"endpoint_state": 100, "wrench": 1000, "tactile_static": 333,
                                          "tactile_dynamic": 1000, "gripper_state": 37}])
def test_streams_tile_time_exactly(rates):
    cfg = SimConfig(seed=3) if rates is None else SimConfig.from_dict({"seed": 3, "rates": rates})
    sim, batch = _scripted(cfg, CHUNKS)
    t_end = sim.time
    assert batch.t_start == 0.0 and batch.t_end == pytest.approx(t_end)
    r = cfg.rates
    for stamps, rate in [(batch.endpoint_t, r.endpoint_state), (batch.wrench_t, r.wrench),
                         (batch.tactile_t, r.tactile_static), (batch.dynamic_t, r.tactile_dynamic),
                         (batch.gripper_t, r.gripper_state)]:
        expected = np.arange(int(np.ceil(t_end * rate - 1e-6))) / rate
        np.testing.assert_array_equal(stamps, expected)


def test_shapes_and_units():
    sim = Simulator(SimConfig(seed=0))
    b = sim.advance(0.2)
    assert b.endpoint_pose.shape == (20, 7) and b.endpoint_twist.shape == (20, 6)
    assert b.endpoint_wrench.shape == (20, 6)
    assert b.wrench.shape == (200, 6) and b.tactile.shape == (200, 2, 28) and b.dynamic.shape == (200, 2)
    assert b.gripper_width.shape == (20,) and b.gripper_moving.dtype == bool
    np.testing.assert_allclose(np.linalg.norm(b.endpoint_pose[:, 3:], axis=1), 1.0)
    assert sim.time == pytest.approx(0.2)
    assert np.isfinite(b.wrench).all() and np.isfinite(b.tactile).all()


def test_advance_carries_sub_step_remainders():
    sim = Simulator(SimConfig(seed=0))
    for _ in range(1000):
        sim.advance(0.00025)              # a quarter physics step at a time
    assert sim.time == pytest.approx(0.25)


def test_advance_rejects_bad_durations():
    sim = Simulator(SimConfig())
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(DataError):
            sim.advance(bad)


def test_concatenate_checks_tiling():
    sim = Simulator(SimConfig())
    a = sim.advance(0.1)
    sim.advance(0.1)
    c = sim.advance(0.1)
    with pytest.raises(DataError, match="tile"):
        SensorBatch.concatenate([a, c])


def test_dead_left_pad_is_its_own_stream():
    """``tactile.dead_pad_probability``: the left pad reads 0 on every taxel for the whole run
    (real recordings do this); drawing it changes no other stream of the world."""
    live_cfg = SimConfig(seed=11)
    dead_cfg = dataclasses.replace(live_cfg, tactile=dataclasses.replace(live_cfg.tactile, dead_pad_probability=1.0))
    sim_l, a = _scripted(live_cfg, CHUNKS)
    sim_d, b = _scripted(dead_cfg, CHUNKS)
    assert np.all(b.tactile[:, 0] == 0.0) and b.tactile[:, 1].std() > 0
    np.testing.assert_array_equal(b.tactile[:, 1], a.tactile[:, 1])
    for name, arr in a.arrays().items():
        if name != "tactile":
            np.testing.assert_array_equal(arr, b.arrays()[name], err_msg=name)
    assert sim_d.world_summary()["sensor_faults"] == {"dead_tactile_pads": [0]}
    assert sim_l.world_summary()["sensor_faults"] == {"dead_tactile_pads": []}
    with pytest.raises(ConfigError, match="dead_pad_probability"):
        SimConfig.from_dict({"tactile": {"dead_pad_probability": 1.5}})
