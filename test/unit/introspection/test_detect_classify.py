"""Forward-gradient identification, open-set classification, and the trained bundle on disk."""

import numpy as np
import pytest

from smach_recovery.errors import DataError, ModelFileError
from smach_recovery.hmm import IntrospectionHMM
from smach_recovery.hmm.synth import random_var_params, sample_switching_var
from smach_recovery.introspection.bundle import IntrospectionBundle, train_bundle
from smach_recovery.introspection.classifier import UNKNOWN, AnomalyClassifier
from smach_recovery.introspection.detector import (ForwardGradientDetector, PaperRule, QuantileRule,
                                                  nominal_gradients, windowed_gradient)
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
    assert manifest["detector_fit"] == {"k_splits": 2, "restarts": 1}          # Algorithm 1 over `folds`
    assert manifest["class_fit"] == {"k_splits": 1, "restarts": 1}
    bundle = IntrospectionBundle.load(str(out))
    assert bundle.detectors[2].threshold == pytest.approx(manifest["nodes"]["2"]["threshold"])
    assert bundle.classifier.labels == ["HC", "TC"]
    cal = manifest["calibration"]
    assert cal["folds"] == 2 and cal["scale"] > 0 and sorted(cal["offsets"]) == ["HC", "TC"]
    assert bundle.classifier.calibration.offsets == pytest.approx(cal["offsets"])
    assert all(c["floor_from"] == "held-out windows" for c in manifest["classes"].values())
    # a bundle from before the calibration (no block) loads with the plain arg-max; a broken
    # block is a ModelFileError naming the manifest
    import json
    mpath = out / "manifest.json"
    good = json.loads(mpath.read_text())
    mpath.write_text(json.dumps({k: v for k, v in good.items() if k != "calibration"}))
    assert IntrospectionBundle.load(str(out)).classifier.calibration is None
    mpath.write_text(json.dumps(dict(good, calibration={"scale": 0.0, "offsets": {"HC": 0.0, "TC": 0.0}})))
    with pytest.raises(ModelFileError, match="manifest.json: calibration scale must be > 0"):
        IntrospectionBundle.load(str(out))
    mpath.write_text(json.dumps(good))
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


class _Const:
    """A stand-in class model whose per-step score is a fixed function of the window."""

    def __init__(self, f):
        self.f = f

    def score(self, X):
        return self.f(np.asarray(X)) * len(X)


def test_open_set_label_is_the_best_class_that_explains_the_window():
    models = {"A": _Const(lambda X: X[0, 0]), "B": _Const(lambda X: X[0, 1])}
    clf = AnomalyClassifier(models, {"A": 10.0, "B": 0.0})
    X = np.array([[5.0, 3.0], [0.0, 0.0]])             # A scores higher but under A's floor; B explains it
    res = clf.classify(X)
    assert res.best_label == "A" and res.label == "B" and res.explained_by == ["B"]
    res = clf.classify(np.array([[5.0, -3.0], [0.0, 0.0]]))
    assert res.label == UNKNOWN and res.explained_by == []
    res = clf.classify(np.array([[12.0, 3.0], [0.0, 0.0]]))
    assert res.label == "A" and res.explained_by == ["A", "B"]


def test_calibration_learns_a_systematic_bias_from_held_out_scores():
    from smach_recovery.introspection.classifier import Calibration, fit_calibration
    rng = np.random.default_rng(3)
    n = 60
    y = np.repeat([0, 1, 2], n // 3)
    S = rng.normal(0.0, 1.0, (n, 3))
    S[np.arange(n), y] += 3.0                           # the true class is ahead by 3 nats/step ...
    S[:, 2] += 4.0                                      # ... but class C scores 4 nats/step high on everything
    raw = np.mean(S.argmax(1) == y)
    cal = fit_calibration(S, y, ["A", "B", "C"])
    assert raw < 0.55 and cal.info["heldout_accuracy"] > 0.8
    assert cal.offsets["C"] < cal.offsets["A"] - 1.0 and abs(sum(cal.offsets.values())) < 1e-6
    assert cal.scale > 0
    # the classifier uses it: same windows, calibrated decisions
    models = {k: _Const(lambda X, j=j: X[0, j]) for j, k in enumerate("ABC")}
    clf = AnomalyClassifier(models, calibration=cal.to_dict())
    pred = [clf.classify(np.vstack([s, s])).label for s in S]
    assert np.mean(np.array(["ABC".index(p) for p in pred]) == y) == pytest.approx(cal.info["heldout_accuracy"])
    assert Calibration.from_dict(cal.to_dict()).offsets == pytest.approx(cal.offsets)
    with pytest.raises(DataError, match="scale must be > 0"):
        Calibration.from_dict({"scale": -1.0, "offsets": {"A": 0.0}})
    with pytest.raises(DataError, match="must be numbers"):
        Calibration.from_dict({"scale": "fast", "offsets": {"A": 0.0}})
    with pytest.raises(DataError, match="must be numbers"):
        Calibration.from_dict({"scale": 1.0, "offsets": [1, 2]})
    with pytest.raises(DataError, match="offsets are for"):
        AnomalyClassifier(models, calibration={"scale": 1.0, "offsets": {"A": 0.0}})


def test_cross_fit_scores_never_scores_a_window_with_a_model_that_saw_it():
    from smach_recovery.introspection.classifier import cross_fit_scores
    windows = {k: [np.full((3, 1), 100 * j + i, float) for i in range(5)] for j, k in enumerate("AB")}
    seen = []

    def fit(seqs, label, fold):
        ids = {float(s[0, 0]) for s in seqs}
        seen.append((label, fold, ids))
        return _Const(lambda X, ids=ids: -1.0 if float(X[0, 0]) in ids else 1.0)

    S, y, labels, fold_of = cross_fit_scores(windows, fit, folds=3, seed=0)
    assert labels == ["A", "B"] and S.shape == (10, 2) and sorted(y.tolist()) == [0] * 5 + [1] * 5
    assert np.all(S == 1.0)                             # never scored by a model fitted on it
    assert len(seen) == 6 and all(len(ids) in (3, 4) for _, _, ids in seen)
    S2, *_ = cross_fit_scores(windows, fit, folds=3, seed=0)
    np.testing.assert_array_equal(S, S2)
    with pytest.raises(DataError, match=">= 3 windows per class"):
        cross_fit_scores({"A": windows["A"], "B": windows["B"][:2]}, fit, folds=3)


def test_cross_fit_scores_with_folds_given_by_the_caller():
    from smach_recovery.introspection.classifier import cross_fit_scores
    windows = {k: [np.full((3, 1), 100 * j + i, float) for i in range(4)] for j, k in enumerate("AB")}
    fitted = {}

    def fit(seqs, label, fold):
        fitted[(label, fold)] = sorted(float(s[0, 0]) for s in seqs)
        return _Const(lambda X: 0.0)

    assign = {"A": [0, 0, 1, 1], "B": [1, 0, 1, 0]}            # e.g. the recording each window came from
    S, y, labels, fold_of = cross_fit_scores(windows, fit, folds=2, assign=assign)
    assert fitted[("A", 0)] == [2.0, 3.0] and fitted[("A", 1)] == [0.0, 1.0]
    assert fitted[("B", 0)] == [100.0, 102.0] and fitted[("B", 1)] == [101.0, 103.0]
    assert sorted(fold_of.tolist()) == [0, 0, 0, 0, 1, 1, 1, 1]
    with pytest.raises(DataError, match="no training window outside fold 0"):
        cross_fit_scores(windows, fit, folds=2, assign={"A": [0, 0, 0, 0], "B": [0, 1, 0, 1]})
    with pytest.raises(DataError, match="class 'B' needs one fold index"):
        cross_fit_scores(windows, fit, folds=2, assign={"A": [0, 0, 1, 1], "B": [0, 1, 2, 1]})


def test_class_models_are_fitted_on_all_their_windows_by_default(tmp_path):
    from smach_recovery.hmm import fit_algorithm1
    from smach_recovery.introspection.bundle import DEFAULT_HMM_PARAMS

    rng = np.random.default_rng(4)
    ds = tmp_path / "dataset"
    wins = classes(rng)
    for label, seqs in wins.items():
        write_npz(ds / f"anomaly_{label}.npz", {f"w{i:02d}": s for i, s in enumerate(seqs)})
    fast = dict(FAST, n_states=3)
    params = dict(DEFAULT_HMM_PARAMS, **fast)          # class_hmm_params replace the class overrides
    probe = wins["TC"][0]
    scores = {}
    for splits in (1, 3):
        out = tmp_path / f"bundle_{splits}"
        man = train_bundle(str(ds), str(out), hmm_params=fast, class_hmm_params={"n_states": 3},
                           calibrate=False, class_fit_splits=splits, seed=7)
        assert man["class_fit"] == {"k_splits": splits, "restarts": 1}
        scores[splits] = IntrospectionBundle.load(str(out)).classifier.models["TC"].score(probe)
        expect = fit_algorithm1(wins["TC"], dict(params, **{"n_states": 3}), k_splits=splits, seed=7)[0]
        assert scores[splits] == pytest.approx(expect.score(probe), rel=1e-9)
    assert scores[1] != pytest.approx(scores[3], rel=1e-6)      # the default is not the k-split fit
    with pytest.raises(DataError, match="class_fit_splits must be an integer >= 1"):
        train_bundle(str(ds), str(tmp_path / "bad"), hmm_params=fast, class_fit_splits=0)


def test_the_false_positive_class_answers_unknown_and_names_itself_as_best():
    from smach_recovery.introspection.classifier import FALSE_POSITIVE

    models = {"HC": _Const(lambda X: X[0, 0]), FALSE_POSITIVE: _Const(lambda X: X[0, 1])}
    clf = AnomalyClassifier(models, {"HC": -100.0, FALSE_POSITIVE: -100.0})
    res = clf.classify(np.array([[1.0, 2.0], [0.0, 0.0]]))
    assert res.label == UNKNOWN and res.best_label == FALSE_POSITIVE
    assert res.confidence > 0.5                     # the FP class's own posterior
    res = clf.classify(np.array([[3.0, 2.0], [0.0, 0.0]]))
    assert res.label == "HC" and res.best_label == "HC"


def test_an_unsure_false_alarm_win_answers_the_best_anomaly_class():
    from smach_recovery.introspection.classifier import FALSE_ALARM_MIN_CONFIDENCE, FALSE_POSITIVE

    models = {"HC": _Const(lambda X: X[0, 0]), "OS": _Const(lambda X: X[0, 0] - 5.0),
              FALSE_POSITIVE: _Const(lambda X: X[0, 1])}
    clf = AnomalyClassifier(models, {"HC": -100.0, "OS": -100.0, FALSE_POSITIVE: -100.0})
    assert clf.false_alarm_min_confidence == FALSE_ALARM_MIN_CONFIDENCE == 0.7
    sure = clf.classify(np.array([[0.0, 3.0], [0.0, 0.0]]))        # FP posterior ~0.95
    assert sure.label == UNKNOWN and sure.best_label == FALSE_POSITIVE
    unsure = clf.classify(np.array([[0.0, 0.3], [0.0, 0.0]]))      # FP wins, posterior ~0.57
    assert unsure.best_label == FALSE_POSITIVE and unsure.label == "HC"
    assert unsure.confidence < 0.5                                 # HC's own posterior
    # only FP explains the window, unsure: no anomaly class fits either -> unknown
    alone = AnomalyClassifier(models, {"HC": 50.0, "OS": 50.0, FALSE_POSITIVE: -100.0})
    assert alone.classify(np.array([[0.0, 0.3], [0.0, 0.0]])).label == UNKNOWN
    with pytest.raises(DataError, match="false_alarm_min_confidence"):
        AnomalyClassifier(models, false_alarm_min_confidence=1.5)


def test_a_bundle_learns_how_sure_a_false_alarm_must_be_to_resume():
    from smach_recovery.introspection.classifier import (FALSE_POSITIVE, MAX_FALSE_RESUME_RATE, Calibration,
                                                         fit_false_alarm_confidence)

    labels = [FALSE_POSITIVE, "HC"]
    cal = Calibration(1.0, {FALSE_POSITIVE: 0.0, "HC": 0.0})
    rng = np.random.default_rng(3)
    # 100 false alarms (FP ahead by 1-4 nats) and 100 collisions, 10 of which FP wins by 0.2-2.5 nats
    fa = np.column_stack([rng.uniform(1, 4, 100), np.zeros(100)])
    hc = np.column_stack([np.zeros(100), rng.uniform(0.5, 3, 100)])
    hc[:10] = np.column_stack([np.linspace(0.2, 2.5, 10), np.zeros(10)])
    S, y = np.vstack([fa, hc]), np.r_[np.zeros(100, int), np.ones(100, int)]
    tau, info = fit_false_alarm_confidence(S, y, labels, cal)
    post = 1 / (1 + np.exp(-np.linspace(0.2, 2.5, 10)))             # FP's posterior on those ten
    rule = info["false_alarm_rule"]
    assert rule["false_resume_rate"] <= MAX_FALSE_RESUME_RATE
    assert np.sum(post >= tau) <= 2 and np.sum(post >= tau - 0.01) > 2   # the smallest such tau
    assert 0.5 < rule["false_alarms_resumed"] < 1.0
    # nothing to fear: no collision ever won by FP -> the grid's lowest
    clean = S.copy()
    clean[100:110] = [0.0, 1.0]
    assert fit_false_alarm_confidence(clean, y, labels, cal)[0] == 0.5
    # the classifier takes the bundle's learned value from its calibration; an explicit one wins
    models = {"HC": _Const(lambda X: X[0, 0]), FALSE_POSITIVE: _Const(lambda X: X[0, 1])}
    learned = Calibration(1.0, {FALSE_POSITIVE: 0.0, "HC": 0.0}, dict(info))
    assert AnomalyClassifier(models, calibration=learned).false_alarm_min_confidence == tau
    assert AnomalyClassifier(models, calibration=learned, false_alarm_min_confidence=0.9).false_alarm_min_confidence == 0.9
    assert AnomalyClassifier(models, calibration=cal).false_alarm_min_confidence == 0.7      # older bundles
    with pytest.raises(DataError, match="no FP class"):
        fit_false_alarm_confidence(S, y, ["HC", "OS"], Calibration(1.0, {"HC": 0.0, "OS": 0.0}))
    with pytest.raises(DataError, match="held-out windows of FP and of an anomaly"):
        fit_false_alarm_confidence(S[:100], y[:100], labels, cal)


def test_scored_rows_classify_the_anomaly_given_the_skill_before_it(tmp_path):
    """Two classes that differ after row 50 of an 80-row window, under a first part that differs
    by the skill (not by the class): the last 30 rows scored given the rest tell the classes apart,
    the scores are the curves' tails, the session equals the batch answer, and a bundle records
    and reloads the rule."""
    rng = np.random.default_rng(5)
    A, S = random_var_params(1, D, rng, radius=0.7, noise=(0.05, 0.1))

    def window(label, skill):
        x = sample_switching_var(A, S, 80, rng)[0]
        x[:30] += 3.0 * skill
        x[50:] += 3.0 * (label == "TC")
        return x
    # training: HC mostly in skill 1, TC mostly in skill 0; tested in both skills
    data = {"HC": [window("HC", int(i < 7)) for i in range(8)], "TC": [window("TC", int(i >= 7)) for i in range(8)]}
    models = {k: IntrospectionHMM(random_state=0, **dict(FAST, obs="gauss")).fit(np.concatenate(v),
                                                                                 [len(s) for s in v])
              for k, v in data.items()}
    test = [(k, window(k, skill)) for k in ("HC", "TC") for skill in (0, 1) for _ in range(3)]
    tail = AnomalyClassifier(models, scored_rows=30)
    assert all(tail.classify(x).best_label == k for k, x in test)
    # the scores are the tails' given the context, per scored row
    x = test[0][1]
    L = models["HC"].loglik_curve(x)[0]
    assert tail.classify(x).logliks[0] == pytest.approx(L[-1] - L[49])
    assert tail.classify(x).per_step[0] == pytest.approx((L[-1] - L[49]) / 30)
    sess = tail.session()
    for chunk in np.array_split(x, 6):
        sess.feed(chunk)
    np.testing.assert_allclose(sess.result().logliks, tail.classify(x).logliks, rtol=1e-9)
    with pytest.raises(DataError, match="scored_rows"):
        AnomalyClassifier(models, scored_rows=1)
    # a bundle trained with a lead stores the scored rows (post + lead at the dataset's rate)
    ds = tmp_path / "dataset"
    for label, seqs in data.items():
        write_npz(ds / f"anomaly_{label}.npz", {f"w{i:02d}": s for i, s in enumerate(seqs)})
    from smach_recovery.io import write_json
    write_json(ds / "manifest.json", {"rate": 10.0})
    manifest = train_bundle(str(ds), str(tmp_path / "b"), hmm_params=FAST, folds=2, window=(5.0, 2.5),
                            score_lead=0.5)
    assert manifest["window"] == {"pre": 5.0, "post": 2.5, "score_lead": 0.5, "scored_rows": 31}
    assert IntrospectionBundle.load(str(tmp_path / "b")).classifier.scored_rows == 31
    with pytest.raises(DataError, match="score_lead"):
        train_bundle(str(ds), str(tmp_path / "c"), hmm_params=FAST, window=(1.0, 1.0), score_lead=2.0)


def test_a_false_alarm_relaxes_the_detector_by_the_papers_rule_with_it_as_a_nominal_run(world):
    rng, params, train, model = world
    det = ForwardGradientDetector.fit(model, train, PaperRule(), warmup=5, window=5)
    lo, hi = det.nominal_range
    grads = np.concatenate(nominal_gradients(model, train, 5, 5))
    assert (lo, hi) == (grads.min(), grads.max()) and det.threshold == pytest.approx(lo - (hi - lo) / 2)
    score = det.threshold - 3.0                        # a flag 3 nats below the threshold, judged nominal
    new = det.relaxed(score)
    assert new is not det and det.threshold == pytest.approx(lo - (hi - lo) / 2)      # the old one untouched
    assert new.nominal_range == (score, hi)
    assert new.threshold == pytest.approx(score - (hi - score) / 2)   # the rule over the runs plus that one
    assert new.threshold < score < det.threshold
    # a score above the nominal minimum changes nothing; the running state is carried over
    seq = nominal(rng, 1, params=params)[0]
    for x in seq[:40]:
        det.step(x)
    same = det.relaxed(lo + 1.0)
    assert same.threshold == det.threshold and same.t == det.t == 40
    assert same.step(seq[40])[0] == pytest.approx(det.with_threshold(det.threshold).run(seq[:41])[0][-1])
    # no range (another rule, an old bundle), or a non-finite score: nothing to re-apply
    assert ForwardGradientDetector.fit(model, train, QuantileRule(), warmup=5).relaxed(score) is None
    assert det.relaxed(float("nan")) is None
    # an adaptive node's conservative threshold: the range that gives it by the rule, same maximum
    cons = det.conservative(0.5)
    clo, chi = cons.nominal_range
    assert chi == hi and cons.threshold == pytest.approx(clo - (chi - clo) / 2)
    worse = cons.threshold - 4.0
    assert cons.relaxed(worse).threshold == pytest.approx(worse - (hi - worse) / 2)
    assert ForwardGradientDetector(model, -1.0).with_threshold(-5.0).relaxed(score) is None
    with pytest.raises(Exception, match="nominal gradient range"):
        ForwardGradientDetector(model, -1.0, nominal_range=(2.0, 1.0))


def test_a_relaxed_node_stays_relaxed_while_it_is_resumed_and_not_after_another_node_ran(world):
    from smach_recovery.introspection.online import NodeSwitchingDetector
    rng, params, train, model = world
    det = ForwardGradientDetector.fit(model, train, PaperRule(), warmup=5, window=5)
    shared = {1: det, 2: det}
    online = NodeSwitchingDetector(shared, min_flag_gap=0.0)
    a, b = nominal(rng, 2, params=params)
    for i, x in enumerate(a[:30]):
        online.step(i * 0.005, x, 2)
    old, new = online.accept_false_alarm(2, det.threshold - 2.0)
    assert old == det.threshold and new < old and online.relaxed_node == 2
    assert online.active is online.detectors[2] and online.active.t == 30        # mid-execution, state kept
    assert shared[2] is det and det.threshold == old                             # the caller's detectors untouched
    online.step(1.0, a[30], -1)                      # the anomaly handling (no detector) ...
    online.step(1.1, a[31], 2)                       # ... then the resumed node: still relaxed
    assert online.active.threshold == new and online.relaxed_node == 2
    online.step(2.0, b[0], 1)                        # another scored node runs: the relaxation ends
    assert online.detectors[2] is det and online.relaxed_node is None
    assert online.accept_false_alarm(3, -1e3) is None                            # no detector for node 3
    # a dip deeper than one nominal range below the node's own threshold is not learned from, also
    # not after an earlier relaxation (a collision read as a false alarm again and again)
    lo, hi = det.nominal_range
    assert online.accept_false_alarm(2, det.threshold - (hi - lo) - 1.0) is None
    first = online.accept_false_alarm(2, det.threshold - 1.0)
    assert first is not None and online.accept_false_alarm(2, first[1] - 1.0) is None
    assert online.detectors[2].threshold == first[1]
    # a detector put in by someone else meanwhile (a new graph revision's) is not undone
    fresh = det.with_threshold(det.threshold - 5.0)
    online.detectors[2] = fresh
    online.step(3.0, b[1], 2)
    online.step(3.1, b[2], 1)
    assert online.detectors[2] is fresh and online.relaxed_node is None
    assert NodeSwitchingDetector({2: ForwardGradientDetector(model, -9.0)}).accept_false_alarm(2, -20.0) is None


def test_a_bundle_keeps_the_nominal_range_of_its_detectors(tmp_path, world):
    import json
    rng, params, train, _ = world
    ds = tmp_path / "dataset"
    write_npz(ds / "nominal_node_2.npz", {f"t{i:02d}": s for i, s in enumerate(train)})
    out = tmp_path / "bundle"
    manifest = train_bundle(str(ds), str(out), hmm_params=FAST, folds=2)
    lo, hi = manifest["nodes"]["2"]["gradient_range"]
    assert manifest["nodes"]["2"]["threshold"] == pytest.approx(lo - (hi - lo) / 2)
    assert IntrospectionBundle.load(str(out)).detectors[2].nominal_range == (lo, hi)
    mpath = out / "manifest.json"
    good = json.loads(mpath.read_text())
    old = json.loads(mpath.read_text())
    del old["nodes"]["2"]["gradient_range"]              # a bundle from before: loads, cannot relax
    mpath.write_text(json.dumps(old))
    assert IntrospectionBundle.load(str(out)).detectors[2].relaxed(-1e3) is None
    good["nodes"]["2"]["gradient_range"] = [1.0, "x"]
    mpath.write_text(json.dumps(good))
    with pytest.raises(ModelFileError, match="manifest.json: node 2"):
        IntrospectionBundle.load(str(out))
