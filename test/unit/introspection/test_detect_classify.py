"""Forward-gradient identification, open-set classification, and the trained bundle on disk."""

import numpy as np
import pytest

from smach_recovery.errors import DataError, ModelFileError
from smach_recovery.hmm import IntrospectionHMM
from smach_recovery.hmm.synth import random_var_params, sample_switching_var
from smach_recovery.introspection.bundle import IntrospectionBundle, train_bundle
from smach_recovery.introspection.classifier import UNKNOWN, AnomalyClassifier
from smach_recovery.introspection.detector import (ForwardGradientDetector, PaperRule, QuantileRule,
                                                  windowed_gradient)
from smach_recovery.io import write_npz

D = 4
FAST = {"n_states": 4, "max_iter": 30}


def nominal(rng, n, T=150, params=None):
    A, S = params
    return [sample_switching_var(A, S, T, rng)[0] for _ in range(n)]


@pytest.fixture(scope="module")
def world():
    rng = np.random.default_rng(0)
    params = random_var_params(2, D, rng, radius=0.8, noise=(0.05, 0.1))
    train = nominal(rng, 8, params=params)
    model = IntrospectionHMM(random_state=0, **FAST).fit(np.concatenate(train), [len(s) for s in train])
    return rng, params, train, model


def test_no_flags_on_held_out_nominal_runs_and_a_flag_right_after_a_kick(world):
    rng, params, train, model = world
    det = ForwardGradientDetector.fit(model, train, PaperRule(), warmup=5)
    for seq in nominal(rng, 5, params=params):
        _, flag = det.run(seq)
        assert flag is None
    seq = nominal(rng, 1, params=params)[0]
    seq[100:] += np.array([3.0, -2.0, 0.0, 1.0])           # a collision-like step change
    grads, flag = det.run(seq)
    assert flag is not None and 100 <= flag <= 102
    assert grads[flag] < det.threshold


def test_windowed_gradient_online_equals_batch_and_catches_a_moderate_sustained_shift(world):
    rng, params, train, model = world
    seq = nominal(rng, 1, params=params)[0]
    seq[100:130] += np.array([0.6, -0.4, 0.0, 0.3])        # moderate, 30 steps long
    one = ForwardGradientDetector.fit(model, train, PaperRule(), warmup=5, window=1)
    win = ForwardGradientDetector.fit(model, train, PaperRule(), warmup=5, window=10)
    g1, _ = one.run(seq)
    gw, flag = win.run(seq)
    np.testing.assert_allclose(gw, windowed_gradient(g1, 10), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(gw[9:], np.convolve(g1, np.ones(10) / 10, mode="valid"), rtol=1e-9, atol=1e-9)
    assert flag is not None and 100 <= flag <= 112
    for s in nominal(rng, 5, params=params):
        assert win.run(s)[1] is None


def test_windowed_gradient_keeps_an_unexplained_reading_visible():
    g = np.array([1.0, 1.0, -np.inf, 1.0, np.nan, 1.0])
    w = windowed_gradient(g, 3)
    assert np.all(np.isfinite(w)) and w[2] < -1e11 and w[5] < -1e11 and w[1] == pytest.approx(1.0)
    with pytest.raises(Exception, match="window must be >= 1"):
        ForwardGradientDetector(None, 0.0, window=0)


def test_paper_rule_is_min_minus_half_range():
    g = [np.array([1.0, 3.0]), np.array([2.0, 5.0])]
    assert PaperRule().threshold(g) == pytest.approx(1.0 - 2.0)
    assert QuantileRule(q=0.0, margin=0.0).threshold(g) == pytest.approx(1.0)


def test_fewer_than_seven_nominal_runs_is_refused(world):
    _, _, train, model = world
    with pytest.raises(DataError, match=">= 7 nominal runs"):
        ForwardGradientDetector.fit(model, train[:6])


def classes(rng, n=8, T=80):
    out = {}
    for label, shift in (("HC", 0.0), ("TC", 1.5)):
        A, S = random_var_params(1, D, rng, radius=0.7, noise=(0.05, 0.1))
        out[label] = [sample_switching_var(A, S, T, rng)[0] + shift for _ in range(n)]
    return out


def test_classifier_labels_and_rejects_the_unfamiliar():
    rng = np.random.default_rng(1)
    data = classes(rng, n=10)
    models = {k: IntrospectionHMM(random_state=0, **FAST).fit(np.concatenate(v[:8]), [len(s) for s in v[:8]])
              for k, v in data.items()}
    floors = {k: AnomalyClassifier.floor_from_training(models[k], v[:8]) for k, v in data.items()}
    clf = AnomalyClassifier(models, floors)
    for label, seqs in data.items():
        for w in seqs[8:]:
            res = clf.classify(w)
            assert res.label == label and 0.5 < res.confidence <= 1.0
    weird = rng.standard_normal((80, D)) * 5.0 + 10.0
    res = clf.classify(weird)
    assert res.label == UNKNOWN and res.best_label in data
    with pytest.raises(DataError, match="window"):
        clf.classify(np.zeros((1, D)))
    # the incremental session (the service feeds rows as they arrive) equals the batch answer
    w = data["TC"][9]
    sess = clf.session()
    for chunk in np.array_split(w, 7):
        sess.feed(chunk)
    inc, batch = sess.result(), clf.classify(w)
    assert inc.label == batch.label and inc.confidence == pytest.approx(batch.confidence, abs=1e-6)
    np.testing.assert_allclose(inc.logliks, batch.logliks, rtol=1e-7)
    with pytest.raises(DataError, match=">= 2 rows"):
        clf.session().feed(w[0]).result()


def test_bundle_round_trip_and_atomic_failure(tmp_path, world):
    rng, params, train, _ = world
    ds = tmp_path / "dataset"
    write_npz(ds / "nominal_node_2.npz", {f"t{i:02d}": s for i, s in enumerate(train)})
    write_npz(ds / "nominal_node_3.npz", {f"t{i:02d}": s for i, s in enumerate(train[:3])})   # too few
    for label, seqs in classes(rng).items():
        write_npz(ds / f"anomaly_{label}.npz", {f"w{i:02d}": s for i, s in enumerate(seqs)})
    out = tmp_path / "bundle"
    manifest = train_bundle(str(ds), str(out), hmm_params=FAST, folds=2)
    assert sorted(manifest["nodes"]) == ["2"] and "node_3" in manifest["skipped"]
    bundle = IntrospectionBundle.load(str(out))
    assert bundle.detectors[2].threshold == pytest.approx(manifest["nodes"]["2"]["threshold"])
    assert bundle.classifier.labels == ["HC", "TC"]
    # a failing re-train leaves the old bundle untouched and no temp dirs behind
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataError, match="nothing to train"):
        train_bundle(str(empty), str(out))
    assert IntrospectionBundle.load(str(out)).classifier.labels == ["HC", "TC"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bundle", "dataset", "empty"]
    (out / "manifest.json").write_text('{"schema_version": 99}')
    with pytest.raises(ModelFileError, match="schema_version 99"):
        IntrospectionBundle.load(str(out))


def test_node_switching_detector_resets_per_node_rate_limits_and_skips_node_zero(world):
    from smach_recovery.introspection.online import NodeSwitchingDetector, node_ids_at
    rng, params, train, model = world
    det = ForwardGradientDetector.fit(model, train, PaperRule(), warmup=5, window=5)
    a, b = nominal(rng, 2, params=params)
    kick = np.array([3.0, -2.0, 0.0, 1.0])
    b[60:] += kick                                    # node 2: an anomaly from row 60 on
    gap = np.zeros((20, D)) + 50.0                    # between nodes: garbage, not scored
    X = np.concatenate([a, gap, b])
    t = np.arange(len(X)) * 0.005
    nodes = node_ids_at([0.0, t[len(a)], t[len(a) + 20]], [1, 0, 2], t)
    assert list(np.unique(nodes)) == [0, 1, 2]
    online = NodeSwitchingDetector({1: det, 2: det}, min_flag_gap=1.0)
    flags = online.run(t, X, nodes)
    assert len(flags) == 1                            # sustained, but reported once per second
    f = flags[0]
    assert f.node == 2 and f.score < f.threshold == det.threshold
    assert len(a) + 20 + 60 <= round(f.stamp / 0.005) <= len(a) + 20 + 66
    # the same rows one at a time give the same flags (it is the online code path)
    again = NodeSwitchingDetector({1: det, 2: det}, min_flag_gap=1.0)
    assert [again.step(ti, xi, ni) for ti, xi, ni in zip(t, X, nodes) if True].count(None) == len(t) - 1
    assert node_ids_at([], [], [1.0, 2.0]).tolist() == [0, 0]
    # a NaN row is counted and skipped, never fed to a filter
    bad = a[10].copy()
    bad[1] = np.nan
    assert again.step(99.0, bad, 1) is None and again.skipped_nonfinite == 1
