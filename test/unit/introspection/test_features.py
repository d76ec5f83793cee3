"""Feature rows: hand-worked values, batch == streaming (bit for bit), robustness."""

from types import SimpleNamespace

import numpy as np
import pytest

from smach_recovery.errors import ConfigError, DataError
from smach_recovery.introspection import (Components, FeatureSpec, FeatureStream, Norm, TactileStd,
                                          compute_features, features_from_batch)


def regular(rate, duration, start=0.0):
    n = int(round(duration * rate))
    return start + np.arange(n) / rate


def synthetic(rng, duration=3.0, jitter=0.0):
    """Random raw streams at the mock Baxter's rates (optionally with jittered stamps)."""
    te, tw, tt = regular(100, duration), regular(1000, duration), regular(1000, duration)
    if jitter:
        te = te + rng.uniform(0, jitter, len(te))
        tw = tw + rng.uniform(0, jitter / 10, len(tw))
        tt = tt + rng.uniform(0, jitter / 10, len(tt))
    return {
        "endpoint": (te, rng.normal(size=(len(te), 7)), rng.normal(size=(len(te), 6)), rng.normal(size=(len(te), 6))),
        "wrench": (tw, rng.normal(size=(len(tw), 6)) * 5),
        "tactile": (tt, rng.gamma(2.0, 1.0, size=(len(tt), 2, 28))),
    }


def corrupt(rng, data):
    """Insert NaN samples and out-of-order / duplicate samples into every stream."""
    out = {}
    for name, (t, *vals) in data.items():
        t = t.copy()
        vals = [v.copy() for v in vals]
        n = len(t)
        bad = rng.choice(np.arange(5, n), size=max(n // 50, 2), replace=False)
        vals[0][bad] = np.nan
        t[bad[: len(bad) // 2]] = np.nan if name == "wrench" else t[bad[: len(bad) // 2]]
        # out of order: copy an earlier stamp forward, and a duplicate stamp
        for i in rng.choice(np.arange(10, n), size=max(n // 100, 2), replace=False):
            t[i] = t[i - 3]
        out[name] = (t, *vals)
    return out


def stream_in_chunks(spec, data, rng, max_chunk=(40, 40, 5), t_end=None):
    fs = FeatureStream(spec)
    pos = {k: 0 for k in data}
    limits = dict(zip(("wrench", "tactile", "endpoint"), max_chunk))
    out = []
    while any(pos[k] < len(data[k][0]) for k in data):
        for name in rng.permutation(list(data)):
            i = pos[name]
            m = int(rng.integers(0, limits[name] + 1))
            part = [a[i:i + m] for a in data[name]]
            getattr(fs, f"push_{name}")(*part)
            pos[name] = i + m
        if rng.random() < 0.6:
            out.append(fs.poll())
    if t_end is not None:
        fs.advance_to(t_end)
    out.append(fs.poll())
    return (np.concatenate([o.t for o in out]), np.concatenate([o.X for o in out], axis=0), fs)


# ------------------------------------------------------------------ definition
def test_default_is_the_papers_17_features():
    spec = FeatureSpec()
    assert spec.dim == 17 and spec.rate == 200.0
    assert spec.feature_names[:3] == ["force_x", "force_y", "force_z"]
    assert spec.feature_names[12:] == ["force_norm", "torque_norm", "linear_velocity_norm",
                                       "angular_velocity_norm", "tactile_std_max"]
    assert spec.streams == ("endpoint", "wrench", "tactile")


def test_hand_worked_values_zero_order_hold():
    """fx = raw index of the 1 kHz sample, vx = index of the 100 Hz sample: tick k at 200 Hz
    must hold wrench sample 5k and endpoint sample floor(k / 2)."""
    tw, te, tt = regular(1000, 1.0), regular(100, 1.0), regular(1000, 1.0)
    W = np.zeros((len(tw), 6))
    W[:, 0] = np.arange(len(tw))
    W[:, 1:3] = [4.0, 12.0]          # |F| = sqrt(i^2 + 160)
    twist = np.zeros((len(te), 6))
    twist[:, 0] = np.arange(len(te))
    twist[:, 5] = 2.0
    tact = np.zeros((len(tt), 2, 28))
    tact[:, 0, :] = np.arange(28)    # std of 0..27 = sqrt((28^2 - 1) / 12)
    tact[:, 1, :] = 3.0              # std 0
    r = compute_features(FeatureSpec(tare_seconds=0), wrench=(tw, W), endpoint=(te, np.zeros((len(te), 7)), twist),
                         tactile=(tt, tact))
    k = np.arange(len(r.t))
    np.testing.assert_array_equal(r.t, k / 200.0)
    assert r.t[-1] == pytest.approx(0.99)   # the last tick covered by every stream
    np.testing.assert_array_equal(r.X[:, 0], 5 * k)
    np.testing.assert_array_equal(r.X[:, 6], k // 2)
    np.testing.assert_allclose(r.X[:, 12], np.sqrt((5.0 * k) ** 2 + 160.0), rtol=1e-15)
    np.testing.assert_allclose(r.X[:, 14], k // 2, rtol=1e-15)
    np.testing.assert_array_equal(r.X[:, 15], 2.0)
    np.testing.assert_allclose(r.X[:, 16], np.sqrt((28 ** 2 - 1) / 12.0), rtol=1e-14)


def test_variant_with_both_finger_sigmas_is_18_dims():
    spec = FeatureSpec(blocks=list(FeatureSpec().blocks[:-1]) + [TactileStd("none")])
    assert spec.dim == 18 and spec.feature_names[-2:] == ["tactile_std_f0", "tactile_std_f1"]
    tt = regular(1000, 0.2)
    tact = np.zeros((len(tt), 2, 28))
    tact[:, 1, :] = np.arange(28)
    te = regular(100, 0.2)
    r = compute_features(spec, wrench=(tt, np.ones((len(tt), 6))),
                         endpoint=(te, np.zeros((len(te), 7)), np.zeros((len(te), 6))), tactile=(tt, tact))
    np.testing.assert_allclose(r.X[:, -2:], [[0.0, np.sqrt((28 ** 2 - 1) / 12.0)]] * len(r.t), rtol=1e-14)


def test_spec_round_trips_through_a_plain_dict():
    spec = FeatureSpec(blocks=[Components("force"), Norm("force", name="fmag"), Components("position"),
                               TactileStd("none")], rate=250, raw_average={"wrench": 5}, output_average=3)
    again = FeatureSpec.from_dict(spec.to_dict())
    assert again == spec and again.dim == 3 + 1 + 3 + 2
    with pytest.raises(ConfigError, match="unknown feature source"):
        Components("forse")
    with pytest.raises(ConfigError, match="kind"):
        FeatureSpec.from_dict({"blocks": [{"kind": "fft", "source": "force"}]})
    with pytest.raises(ConfigError, match="duplicates"):
        FeatureSpec(blocks=[Norm("force"), Norm("force")])
    with pytest.raises(ConfigError, match="output_average"):
        FeatureSpec(output_average=0)
    with pytest.raises(ConfigError, match="raw_average"):
        FeatureSpec(raw_average={"camera": 2})


def test_raw_and_output_averages_are_causal_moving_means():
    tw, te = regular(1000, 0.5), regular(100, 0.5)
    W = np.zeros((len(tw), 6))
    W[:, 0] = np.arange(len(tw))
    spec = FeatureSpec(blocks=[Components("force"), Components("linear_velocity")],
                       raw_average={"wrench": 5}, output_average=1, tare_seconds=0)
    r = compute_features(spec, wrench=(tw, W), endpoint=(te, np.zeros((len(te), 7)), np.zeros((len(te), 6))))
    k = np.arange(len(r.t))
    # mean of samples 5k-4 .. 5k (fewer at the start)
    expected = np.array([np.mean(np.arange(max(0, 5 * i - 4), 5 * i + 1)) for i in k])
    np.testing.assert_allclose(r.X[:, 0], expected, rtol=1e-15)
    spec2 = FeatureSpec(blocks=spec.blocks, output_average=4, tare_seconds=0)
    r2 = compute_features(spec2, wrench=(tw, W), endpoint=(te, np.zeros((len(te), 7)), np.zeros((len(te), 6))))
    expected2 = np.array([np.mean(5 * np.arange(max(0, i - 3), i + 1)) for i in k])
    np.testing.assert_allclose(r2.X[:, 0], expected2, rtol=1e-15)


# --------------------------------------------------------- batch == streaming
@pytest.mark.parametrize("spec", [
    FeatureSpec(),
    FeatureSpec(rate=500.0, raw_average={"wrench": 5, "tactile": 3, "endpoint": 2}, output_average=5),
    FeatureSpec(rate=50.0, blocks=list(FeatureSpec().blocks[:-1]) + [TactileStd("none")]),
], ids=["paper-200Hz", "smoothed-500Hz", "18dims-50Hz"])
def test_streaming_in_irregular_chunks_equals_batch(spec, rng):
    data = corrupt(rng, synthetic(rng, duration=3.0, jitter=0.004))
    batch = compute_features(spec, **data)
    t, X, fs = stream_in_chunks(spec, data, rng)
    assert len(batch.t) > 2.9 * spec.rate - 2
    np.testing.assert_array_equal(t, batch.t)
    assert np.max(np.abs(X - batch.X)) <= 1e-12
    assert np.all(np.diff(t) > 0) and np.allclose(np.diff(t), 1.0 / spec.rate)
    assert np.isfinite(X).all()
    st = fs.stats
    assert st["wrench"]["dropped_nonfinite"] > 0 and st["wrench"]["dropped_out_of_order"] > 0
    assert st["endpoint"]["dropped_out_of_order"] > 0 and st["tactile"]["dropped_nonfinite"] > 0


def test_streaming_one_sample_at_a_time_equals_batch(rng):
    data = synthetic(rng, duration=0.3)
    batch = compute_features(FeatureSpec(output_average=5, tare_seconds=0), **data)
    t, X, _ = stream_in_chunks(FeatureSpec(output_average=5, tare_seconds=0), data, rng, max_chunk=(1, 1, 1))
    np.testing.assert_array_equal(t, batch.t)
    assert np.max(np.abs(X - batch.X)) <= 1e-12


def test_advance_to_holds_a_silent_stream_in_both_paths(rng):
    data = synthetic(rng, duration=2.0)
    te, tt = data["endpoint"][0], data["tactile"][0]
    cut = tt < 1.0                                    # the tactile sensor goes silent at 1 s
    data["tactile"] = (tt[cut], data["tactile"][1][cut])
    plain = compute_features(**data)
    assert plain.t[-1] == pytest.approx(0.995)
    held = compute_features(t_end=1.99, **data)
    assert held.t[-1] == pytest.approx(1.99)
    last = data["tactile"][1][-1]                     # the sample at 0.999 s, held from then on
    np.testing.assert_array_equal(held.X[len(plain.t):, 16], last.std(axis=1).max())
    t, X, fs = stream_in_chunks(FeatureSpec(), data, rng, t_end=1.99)
    np.testing.assert_array_equal(t, held.t)
    assert np.max(np.abs(X - held.X)) <= 1e-12
    fs.push_tactile([1.5], np.ones((1, 2, 28)))     # before the declared horizon: late
    assert fs.stats["tactile"]["dropped_late"] == 1 and len(fs.poll().t) == 0
    assert te[-1] == pytest.approx(1.99)


def test_push_batch_matches_features_from_batch(rng):
    d = synthetic(rng, duration=0.5)
    te, pose, twist, ew = d["endpoint"]
    n = len(d["wrench"][0])
    batch = SimpleNamespace(endpoint_t=te, endpoint_pose=pose, endpoint_twist=twist, endpoint_wrench=ew,
                            wrench_t=d["wrench"][0], wrench=d["wrench"][1], tactile_t=d["tactile"][0],
                            tactile=d["tactile"][1], dynamic_t=d["wrench"][0], dynamic=np.ones((n, 2)))
    fs = FeatureStream(FeatureSpec(tare_seconds=0))
    fs.push_batch(batch)
    a = fs.poll()
    b = features_from_batch(batch, FeatureSpec(tare_seconds=0))
    np.testing.assert_array_equal(a.X, b.X)
    assert "dynamic" not in fs.stats          # not needed by the spec: ignored


def test_bad_input_is_reported_and_piling_up_is_bounded(rng):
    fs = FeatureStream(FeatureSpec(max_buffer_seconds=0.5))
    with pytest.raises(DataError, match="wrench samples"):
        fs.push_wrench([0.0, 0.001], np.zeros((2, 5)))
    with pytest.raises(DataError, match="endpoint"):
        fs.push_endpoint([0.0], np.zeros((1, 7)), np.zeros((1, 5)))
    tw = regular(1000, 2.0)
    fs.push_wrench(tw, np.zeros((len(tw), 6)))   # endpoint and tactile never arrive
    assert len(fs.poll().t) == 0
    assert fs.stats["wrench"]["overflow"] > 0
    assert fs._buffers["wrench"].n <= 0.5 * 1000 + 64
    with pytest.raises(DataError, match="no valid samples"):
        compute_features(wrench=(tw, np.zeros((len(tw), 6))))


def test_ros_epoch_stamps_and_reset(rng):
    """Stamps around 1.7e9 s (ROS wall time): same grid rule, same chunk invariance; a clock
    jump back drops everything until reset()."""
    data = synthetic(rng, duration=1.0, jitter=0.003)
    shifted = {k: (v[0] + 1.7e9, *v[1:]) for k, v in data.items()}
    batch = compute_features(**shifted)
    np.testing.assert_array_equal(batch.t * 200.0, np.round(batch.t * 200.0))
    t, X, fs = stream_in_chunks(FeatureSpec(), shifted, rng)
    np.testing.assert_array_equal(t, batch.t)
    assert np.max(np.abs(X - batch.X)) <= 1e-12
    fs.push_wrench(*data["wrench"])                  # clock went back to 0
    assert fs.stats["wrench"]["dropped_out_of_order"] == len(data["wrench"][0])
    fs.reset()
    for name, arrays in data.items():
        getattr(fs, f"push_{name}")(*arrays)
    np.testing.assert_array_equal(fs.poll().X, compute_features(**data).X)


def test_the_wrist_ft_is_tared_on_its_first_half_second(rng):
    """Default spec: FT minus the mean of the samples before the first one stamped >= 0.5 s
    after the first valid one -- identical in one batch push and in random chunks."""
    data = synthetic(rng, duration=2.0)
    tw, W = data["wrench"]
    batch = compute_features(FeatureSpec(), **data)
    raw = compute_features(FeatureSpec(tare_seconds=0), **data)
    ok = np.isfinite(tw) & np.all(np.isfinite(W), axis=1)
    first = tw[ok][0]
    cut = np.flatnonzero(ok & (tw >= first + 0.5))[0]
    offset = W[:cut][ok[:cut]].mean(axis=0)
    common, ia, ib = np.intersect1d(batch.t, raw.t, return_indices=True)
    assert len(common) > 200
    np.testing.assert_allclose(batch.X[ia, :6], raw.X[ib, :6] - offset, atol=1e-9)
    t, X, fs = stream_in_chunks(FeatureSpec(), data, rng)
    np.testing.assert_array_equal(t, batch.t)
    assert np.max(np.abs(X - batch.X)) <= 1e-12
    np.testing.assert_allclose(fs.tare, offset, atol=1e-12)
