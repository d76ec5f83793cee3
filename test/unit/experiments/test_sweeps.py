"""The report's classification sweeps (experiments.sweeps) on windows made up here: two classes
a model tells apart by level, cropped windows, stratified folds, the four methods."""

import numpy as np

from smach_recovery.experiments.sweeps import METHODS, _crop, _stratified_folds, exp2_point, exp7_cell


def _shared(n_per=6, rate=25.0, dim=3, seed=0):
    rng = np.random.default_rng(seed)
    labels, X = [], []
    for label, level in (("HC", 0.0), ("OS", 3.0)):
        for _ in range(n_per):
            x = rng.normal(0.0, 0.2, size=(int(4 * rate) + 1, dim))
            x[int(2 * rate):] += level                 # the classes differ after the onset
            labels.append(label)
            X.append(np.round(x, 5).tolist())
    return {"labels": labels, "t0": [-2.0] * len(labels), "rate": rate, "X": X}


def test_crop_and_folds():
    sh = _shared()
    X = _crop(sh, 0, 0.5, 1.0)
    assert len(X) == int(1.5 * 25) + 1
    fold = _stratified_folds(sh["labels"], 3, seed=1)
    for label in ("HC", "OS"):
        f = fold[np.asarray(sh["labels"]) == label]
        assert sorted(np.bincount(f)) == [2, 2, 2]
    assert (fold == _stratified_folds(sh["labels"], 3, seed=1)).all()


def test_a_post_window_sees_the_difference_a_pre_window_alone_does_not():
    sh = _shared()
    after = [exp7_cell(0.5, 1.0, f, 2, 0, "d", shared=sh) for f in range(2)]
    assert sum(r["correct"] for r in after) == sum(r["total"] for r in after) == 12
    before = [exp7_cell(1.0, 0.0, f, 2, 0, "d", shared=sh) for f in range(2)]   # only the identical pre-onset part
    assert sum(r["correct"] for r in before) < 12


def test_every_method_runs_and_reports_f1():
    sh = _shared()
    for method in METHODS:
        r = exp2_point(method, 1.0, 0, 0, 2.0, 2.0, "d", shared=sh)
        assert r["total"] == 4 and r["train_windows"] == {"HC": 4, "OS": 4}
        assert 0.0 <= r["macro_f1"] <= 1.0 and r["accuracy"] is not None
    half = exp2_point("HMM-Gauss", 0.5, 0, 0, 2.0, 2.0, "d", shared=sh)
    assert half["train_windows"] == {"HC": 2, "OS": 2}
