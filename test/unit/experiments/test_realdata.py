"""The real-data folder loader and the classification protocol, on a synthetic folder in the
development split's format (no test depends on the real recordings)."""

import json
import os

import numpy as np
import pytest

from smach_recovery.errors import DataError
from smach_recovery.experiments.realdata import (SCORE_LEAD_S, MaxAbsScaler, RealWindow, classify_cv,
                                                 folds_by_recording, load_realdata, window_score,
                                                 window_score_start)

LABELS = ["human_collision", "object_slip", "tool_collision", "false_positive"]


def _folder(tmp_path, n_per=6, seed=0):
    rng = np.random.default_rng(seed)
    arrays, meta = {}, []
    for c, lab in enumerate(LABELS):
        for i in range(n_per if lab != "false_positive" else 2):
            k = f"w{c}{i:02d}"
            X = rng.normal(0, 0.1 * 3.0 ** c, (81, 6)) + c   # class c: mean c, noise 0.1 * 3^c on every feature
            X[:, 4] *= 1000.0                             # scales differ by orders of magnitude
            arrays[k] = X
            meta.append({"key": k, "label": lab, "skill_tag": 7, "experiment": f"rec{c}{i // 2}"})
    np.savez(tmp_path / "ac_windows.npz", **arrays)
    (tmp_path / "ac_windows.json").write_text(json.dumps(meta))
    nom = {"s000": rng.normal(0, 0.1, (50, 6)), "s001": rng.normal(0, 0.1, (60, 6))}
    np.savez(tmp_path / "nominal_skill_3.npz", **nom)
    (tmp_path / "nominal.json").write_text(json.dumps(
        [{"file": "nominal_skill_3.npz", "key": k, "skill_tag": 3, "experiment": "recN"} for k in nom]))
    return tmp_path


class MeanModel:
    """A stand-in class model: Gaussian around the training mean (unit variance)."""

    def __init__(self, seqs):
        self.mu = np.vstack(seqs).mean(axis=0)

    def score(self, X):
        return float(-0.5 * np.sum((np.asarray(X) - self.mu) ** 2))


def test_a_folder_loads_with_class_codes_and_nominal_runs_by_skill(tmp_path):
    data = load_realdata(_folder(tmp_path))
    d = data.describe()
    assert d["ac_windows"] == {"HC": 6, "OS": 6, "TC": 6, "FP": 2}
    assert d["nominal"] == {3: 2} and d["ad_trials"] == 0
    assert {w.raw_label for w in data.ac} == set(LABELS)


def test_folds_keep_a_recording_together_and_stratify(tmp_path):
    data = load_realdata(_folder(tmp_path))
    use = [w for w in data.ac if w.label != "FP"]
    fold = folds_by_recording(use, k=3, seed=1)
    by_rec = {}
    for w, f in zip(use, fold):
        by_rec.setdefault(w.experiment, set()).add(int(f))
    assert all(len(s) == 1 for s in by_rec.values())          # a recording is never split
    for lab in ("HC", "OS", "TC"):
        per_fold = np.bincount([f for w, f in zip(use, fold) if w.label == lab], minlength=3)
        assert per_fold.tolist() == [2, 2, 2]                  # 3 recordings of 2 windows: one per fold
    assert np.array_equal(fold, folds_by_recording(use, k=3, seed=1))   # seeded


def test_classification_cv_separates_separable_classes_and_leaves_out_rare_ones(tmp_path):
    data = load_realdata(_folder(tmp_path))
    res = classify_cv(data.ac, lambda seqs, label, fold: MeanModel(seqs), k=3, seed=0)
    assert res["left_out"] == {"FP": 2} and res["labels"] == ["HC", "OS", "TC"]
    assert res["accuracy"] == 1.0 and res["n"] == 18
    assert res["confusion"]["HC"] == {"HC": 6, "OS": 0, "TC": 0}
    # a model that ignores its data cannot do better than chance: the protocol can fail
    const = classify_cv(data.ac, lambda seqs, label, fold: MeanModel([np.zeros((2, 6))]), k=3, seed=0)
    assert const["accuracy"] < 0.5


class ProfileModel:
    """A stand-in class model with a time profile: the training windows' mean row by row (unit
    variance, rows independent), so ``score(X[:s])`` is the score of the first ``s`` rows."""

    def __init__(self, seqs):
        self.mu = np.mean(np.stack(seqs), axis=0)

    def score(self, X):
        X = np.asarray(X, float)
        return float(-0.5 * np.sum((X - self.mu[:len(X)]) ** 2))


def _context_windows(seed=0):
    """Two classes that differ only in the skill before the alarm (rows 0-19: a level of 0 or 3)
    and two that differ only after it (rows 45-80): scoring from 0.5 s before the alarm (row 30)
    sees only the second difference."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(24):
        anomaly, skill = i % 2, (i // 2) % 2
        X = rng.normal(0, 0.3, (81, 6))
        X[:20] += 3.0 * skill
        X[45:] += 2.0 * anomaly
        out.append(RealWindow(f"w{i:02d}", X, ["HC", "OS"][anomaly], "x", f"rec{i}", 7, 40))
    return out


def test_scoring_from_the_lead_ignores_the_skill_before_the_alarm():
    ws = _context_windows()
    assert [window_score_start(w) for w in ws[:1]] == [40 - int(round(SCORE_LEAD_S * 20))] == [30]
    fit = lambda seqs, label, fold: ProfileModel(seqs)
    res = classify_cv(ws, fit, k=3, seed=0)
    assert res["accuracy"] == 1.0 and res["score_lead_s"] == SCORE_LEAD_S
    # labelled by the skill instead, the classes differ only in the context: the lead scoring
    # cannot tell them apart, the whole window can
    by_skill = [RealWindow(w.key, w.X, ["HC", "OS"][int(w.X[:20].mean() > 1.5)], "x", w.experiment, 7, 40) for w in ws]
    assert classify_cv(by_skill, fit, k=3, seed=0, lead=None)["accuracy"] == 1.0
    assert classify_cv(by_skill, fit, k=3, seed=0)["accuracy"] <= 0.75


def test_the_scored_rows_follow_the_alarm_row_and_bad_leads_are_refused():
    X = np.zeros((81, 6))
    w = RealWindow("w", X, "HC", "x", "r", 7, 50)
    assert window_score_start(w, 0.5) == 40 and window_score_start(w, None) == 0
    assert window_score_start(w, 10.0) == 0                      # a lead longer than the context: all rows
    assert window_score_start(RealWindow("w", X, "HC", "x", "r", 7, None), 0.5) == 30   # the README's row 40
    with pytest.raises(DataError, match="score lead"):
        window_score_start(w, -0.1)
    with pytest.raises(DataError, match="outside its 81 rows"):
        window_score_start(RealWindow("w", X, "HC", "x", "r", 7, 90), 0.5)
    m = ProfileModel([np.ones((81, 6))])
    assert window_score(m, X, 30) == pytest.approx(m.score(X) - m.score(X[:30]))
    assert window_score(m, X, 0) == m.score(X)


def test_the_scaler_uses_the_training_data_only_and_keeps_dead_channels():
    s = MaxAbsScaler([np.array([[2.0, 0.0, -4.0]]), np.array([[1.0, 0.0, 1.0]])])
    np.testing.assert_allclose(s(np.array([[2.0, 5.0, 2.0]])), [[1.0, 5.0, 0.5]])


def test_bad_folders_name_the_cause(tmp_path):
    with pytest.raises(DataError, match="not a directory"):
        load_realdata(str(tmp_path / "missing"))
    with pytest.raises(DataError, match="ac_windows.npz"):
        load_realdata(str(tmp_path))
    _folder(tmp_path)
    meta = json.loads((tmp_path / "ac_windows.json").read_text())
    meta[0]["key"] = "nope"
    (tmp_path / "ac_windows.json").write_text(json.dumps(meta))
    with pytest.raises(DataError, match="'nope' has no array"):
        load_realdata(str(tmp_path))


def test_a_non_finite_window_is_refused(tmp_path):
    _folder(tmp_path)
    arrays = dict(np.load(tmp_path / "ac_windows.npz"))
    arrays["w000"][3, 2] = np.nan
    np.savez(tmp_path / "ac_windows.npz", **arrays)
    with pytest.raises(DataError, match="non-finite"):
        load_realdata(str(tmp_path))


def test_the_cli_runs_the_protocol_with_a_real_hmm_and_writes_its_result(tmp_path, capsys):
    from smach_recovery.cli import main
    _folder(tmp_path)
    out = tmp_path / "res.json"
    rc = main(["evaluate", "real", "--data", str(tmp_path), "--obs", "gauss", "--no-robust", "--K", "2",
               "--restarts", "1", "--out", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    assert res["labels"] == ["HC", "OS", "TC"] and res["accuracy"] >= 0.9     # well separated classes
    assert res["score_lead_s"] == SCORE_LEAD_S
    assert "AC accuracy" in capsys.readouterr().out
    assert main(["evaluate", "real", "--data", str(tmp_path / "nope")]) == 2
    assert main(["evaluate", "real", "--data", str(tmp_path), "--whole-window", "--score-lead", "1"]) == 2
    assert main(["evaluate", "real", "--data", str(tmp_path), "--score-lead", "-1"]) == 2
    assert "--score-lead" in capsys.readouterr().err
    for p in res["predictions"]:                              # every class's score, the best one predicted
        assert len(p["scores"]) == 3 and p["pred"] == res["labels"][int(np.argmax(p["scores"]))]
    assert main(["evaluate", "real", "--data", str(tmp_path), "--var-floor", "0"]) == 2
    assert "--var-floor" in capsys.readouterr().err
    assert main(["evaluate", "real", "--data", str(tmp_path), "--obs", "gauss", "--K", "2", "--restarts", "1",
                 "--var-floor", "1e-3", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["model"]["var_floor"] == 1e-3
    assert json.loads(out.read_text())["model"]["increments"] is True        # the default: the increments
    assert main(["evaluate", "real", "--data", str(tmp_path), "--obs", "gauss", "--K", "2", "--restarts", "1",
                 "--levels", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["model"]["increments"] is False
    with pytest.raises(SystemExit):                                           # one or the other
        main(["evaluate", "real", "--data", str(tmp_path), "--levels", "--increments"])
    assert "not allowed with" in capsys.readouterr().err


def _with_ad(tmp_path, seed=0):
    """Skill 3: 12 smooth nominal executions; 4 unsuccessful ones with a force step at row 40."""
    rng = np.random.default_rng(seed)
    _folder(tmp_path)
    t = np.linspace(0, 1, 60)[:, None]
    base = lambda: np.hstack([np.sin(3 * t) + rng.normal(0, 0.02, (60, 1)) for _ in range(6)])
    nom = {f"s{i:03d}": base() for i in range(12)}
    np.savez(tmp_path / "nominal_skill_3.npz", **nom)
    (tmp_path / "nominal.json").write_text(json.dumps(
        [{"file": "nominal_skill_3.npz", "key": k, "skill_tag": 3, "experiment": f"r{k}"} for k in nom]))
    ad = {}
    for i in range(4):
        X = base()
        X[40:, 0] += 3.0                                   # a collision: the force jumps and stays
        ad[f"a{i:03d}"] = X
    np.savez(tmp_path / "ad_trials.npz", **ad)
    (tmp_path / "ad_trials.json").write_text(json.dumps(
        [{"key": k, "label": "human_collision", "skill_tag": 3, "experiment": f"x{k}", "anomaly_row": 40}
         for k in ad]))
    return tmp_path


def test_identification_flags_the_unsuccessful_executions_and_not_the_held_out_nominal_ones(tmp_path):
    from smach_recovery.experiments.realdata import identify
    from smach_recovery.hmm.train import fit_algorithm1
    data = load_realdata(_with_ad(tmp_path))
    assert data.ad[0].anomaly_row == 40

    def fit(seqs, tag):
        return fit_algorithm1(seqs, {"alloc": "hmm", "obs": "gauss", "n_states": 3, "robust": False},
                              k_splits=1, n_restarts=1, seed=0)[0]

    res = identify(data, fit, train_runs=7, seed=0, curves="train")
    s3 = res["per_skill"]["3"]
    assert s3["trained_on"] == 7 and not s3["below_paper_runs"]
    assert (s3["TP"], s3["FN"]) == (4, 0) and s3["TN"] + s3["FP"] == 5 and s3["FP"] <= 1
    assert s3["early"] == 0                                 # nothing flagged before the step
    assert res["total"]["recall"] == 1.0
    # the bound: the best threshold on these executions is at least as good as the paper's rule
    b = s3["bound"]
    assert b["TP"] + b["FN"] == 4 and b["TP"] + b["FN"] + b["FP"] + b["TN"] == 9
    assert b["FP"] + b["FN"] <= s3["FP"] + s3["FN"]
    assert res["bound"]["TP"] == b["TP"] and res["bound"]["accuracy"] >= res["total"]["accuracy"]


def test_best_threshold_is_the_fewest_errors_split():
    from smach_recovery.experiments.realdata import best_threshold
    # separable: every anomalous execution dips below every nominal one
    thr, c = best_threshold([-900.0, -400.0, -50.0], [-20.0, -3.0, 5.0, 8.0])
    assert dict(c) == {"TP": 3, "FP": 0, "FN": 0, "TN": 4} and -50.0 < thr <= -20.0
    # overlapping: one nominal dip below an anomaly; the best split costs one error
    thr, c = best_threshold([-30.0, -10.0], [-20.0, 1.0, 2.0])
    assert c["FP"] + c["FN"] == 1
    # an anomaly the score cannot see (above every nominal execution): missed at any threshold
    # that keeps the nominal ones
    thr, c = best_threshold([-100.0, 12.0], [0.0, 3.0, 4.0, 5.0])
    assert dict(c) == {"TP": 1, "FP": 0, "FN": 1, "TN": 4}
    # no executions of one kind
    thr, c = best_threshold([], [1.0, 2.0])
    assert dict(c) == {"TP": 0, "FP": 0, "FN": 0, "TN": 2}


def test_leave_one_out_threshold_curves_fit_once_per_training_execution_and_sit_lower(tmp_path):
    from smach_recovery.errors import ConfigError
    from smach_recovery.experiments.realdata import identify
    from smach_recovery.hmm.train import fit_algorithm1
    data = load_realdata(_with_ad(tmp_path))
    sizes = []

    def fit(seqs, tag):
        sizes.append(len(seqs))
        return fit_algorithm1(seqs, {"alloc": "hmm", "obs": "gauss", "n_states": 3, "robust": False},
                              k_splits=1, n_restarts=1, seed=0)[0]

    paper = identify(data, fit, train_runs=7, seed=0, curves="train")
    assert sizes == [7]
    sizes.clear()
    loo = identify(data, fit, train_runs=7, seed=0)                # the default: held-out curves
    assert sizes == [7] + [6] * 7                            # the model, then one fit per left-out run
    assert loo["threshold_curves"] == "loo" and paper["threshold_curves"] == "train"
    # held-out curves dip deeper than the training executions' own: a looser threshold
    assert loo["per_skill"]["3"]["threshold"] < paper["per_skill"]["3"]["threshold"]
    assert loo["per_skill"]["3"]["TP"] == 4                  # the force step still flags
    with pytest.raises(ConfigError, match="curves must be one of"):
        identify(data, fit, curves="held-out")


def test_the_hmmlearn_peer_filters_online_to_its_own_likelihood_and_classifies(tmp_path, capsys):
    from smach_recovery.cli import main
    from smach_recovery.experiments.realdata import HmmlearnPeer
    rng = np.random.default_rng(0)
    seqs = [np.cumsum(rng.normal(size=(60, 3)), axis=0) * 0.1 for _ in range(4)]
    peer = HmmlearnPeer(seqs, n_states=3, restarts=2, seed=1)
    X = seqs[0] + 0.05
    np.testing.assert_allclose(peer.forward_gradient(X)[0].sum(), peer.score(X), rtol=1e-9)
    _folder(tmp_path)
    out = tmp_path / "peer.json"
    assert main(["evaluate", "real", "--data", str(tmp_path), "--peer", "hmmlearn", "--K", "2", "--restarts", "1",
                 "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["model"]["peer"].startswith("hmmlearn") and res["accuracy"] >= 0.9
    capsys.readouterr()
    # the project's model flags do not silently fall away on the peer
    assert main(["evaluate", "real", "--data", str(tmp_path), "--peer", "hmmlearn", "--increments", "--no-robust"]) == 2
    err = capsys.readouterr().err
    assert "--no-robust, --increments" in err and "hmmlearn" in err
    assert main(["evaluate", "real", "--data", str(tmp_path), "--peer", "hmmlearn", "--levels"]) == 2
    assert "--levels configure" in capsys.readouterr().err


def test_several_seeds_in_one_run_are_pooled(tmp_path, capsys):
    from smach_recovery.cli import main
    _with_ad(tmp_path)
    out = tmp_path / "seeds.json"
    assert main(["evaluate", "real", "--data", str(tmp_path), "--obs", "gauss", "--no-robust", "--K", "2",
                 "--restarts", "1", "--seeds", "0", "1", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["seeds"] == [0, 1] and [r["seed"] for r in res["runs"]] == [0, 1]
    p = res["pooled"]
    assert p["accuracy"] == [r["accuracy"] for r in res["runs"]]
    assert p["mean_accuracy"] == pytest.approx(np.mean(p["accuracy"]), abs=1e-4)
    n = sum(sum(row.values()) for row in p["confusion"].values())
    assert n == sum(r["n"] for r in res["runs"])
    assert "mean" in capsys.readouterr().out
    out2 = tmp_path / "seeds_ad.json"
    assert main(["evaluate", "real", "--data", str(tmp_path), "--protocol", "ad", "--obs", "gauss", "--no-robust",
                 "--K", "2", "--restarts", "1", "--seeds", "0", "1", "--out", str(out2)]) == 0
    whole = json.loads(out2.read_text())
    assert [r["threshold_curves"] for r in whole["runs"]] == ["loo", "loo"]      # the defaults: held-out curves,
    assert whole["model"]["increments"] is True                                 # the increments
    ad = whole["pooled"]
    assert len(ad["totals"]) == 2
    assert ad["mean"]["recall"] == pytest.approx(np.mean([t["recall"] for t in ad["totals"]]), abs=1e-4)
    assert main(["evaluate", "real", "--data", str(tmp_path), "--seeds", "1", "1"]) == 2
    assert "distinct" in capsys.readouterr().err
