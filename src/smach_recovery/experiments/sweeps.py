"""The report's classification sweeps: Exp. 2's inference methods against the training fraction
and Exp. 7's reactivity contour over the pre- and post-window lengths.

Data: anomaly trials of the batch world without recovery (``experiments.plan.plan_trials``: one
object, each of the scenario's (label, node) cells in turn), and from each the feature rows from
``MAX_PRE`` s before to ``MAX_POST`` s after every true anomaly onset (:func:`window_trial`,
one job per trial).  The windows are thinned to every ``step``-th row (the 200 Hz features to 50
Hz by default) so that the sweeps' many fits stay within the report's time -- the production
class models keep the full rate; the sweeps compare windows and methods with each other.

* :func:`exp7_cell` -- one (pre, post, fold): per-class models (the settings' class model, one
  restart) fitted on the other folds' windows cropped to ``[-pre, +post]``, the held-out fold
  classified by the highest log-likelihood.
* :func:`exp2_point` -- one (method, training fraction, repeat): a seeded stratified 70/30 split,
  ``fraction`` of each class's training windows, the four methods of the paper's comparison
  (:data:`METHODS`); accuracy and macro F1 on the test windows.

The windows reach the jobs as the shared input of :func:`~.jobs.run_jobs` (not in every job's
arguments; its digest is).
"""

import numpy as np

__all__ = ["METHODS", "MAX_PRE", "MAX_POST", "window_trial", "exp7_cell", "exp2_point", "shared_windows",
           "gradient_curves"]

MAX_PRE = MAX_POST = 2.0
#: the paper's comparison of inference methods (Exp. 2): name -> HMM parameters
METHODS = {
    "sHDP-VAR-HMM memoVB": {"alloc": "shdp", "obs": "ar1", "algo": "memovb", "n_states": 10},
    "sHDP-HMM-Gauss memoVB": {"alloc": "shdp", "obs": "gauss", "algo": "memovb", "n_states": 10},
    "sHDP-HMM-Gauss VB": {"alloc": "shdp", "obs": "gauss", "algo": "vb", "n_states": 10},
    "HMM-Gauss": {"alloc": "hmm", "obs": "gauss", "algo": "vb", "n_states": 5},
}


def window_trial(spec, skills_dir, skills_digest, step=4):
    """Job: one anomaly trial without recovery; returns ``{"windows": [{label, node_id, onset,
    rate, X}]}`` -- the rows ``MAX_PRE`` s before to ``MAX_POST`` s after each true onset, every
    ``step``-th (rounded to 5 digits: plain JSON), only windows the recording covers."""
    import logging

    from ..task.runner import quiet_smach
    from .plan import trial_configs
    from .report import resolve_path
    from .trials import run_trial

    skills_dir = resolve_path(skills_dir)
    logging.getLogger("smach_recovery").setLevel(logging.CRITICAL)
    quiet_smach()
    sim_cfg, task_cfg = trial_configs(spec)
    rec = run_trial(sim_cfg, task_cfg, skills_dir, spec["name"], spec["objects"], stop_after=spec["stop_after"],
                    feature_rate=spec.get("feature_rate"))
    rate = rec.summary.get("feature_rate") or spec.get("feature_rate")
    if not rate:
        from ..introspection.settings import load_settings
        rate = load_settings().features.rate
    rate = float(rate)
    out = []
    for a in rec.anomalies:
        t0 = float(a["onset"])
        keep = (rec.t >= t0 - MAX_PRE - 1e-9) & (rec.t <= t0 + MAX_POST + 1e-9)
        idx = np.flatnonzero(keep)
        need = int(round((MAX_PRE + MAX_POST) * rate * 0.98))
        if len(idx) < need:
            continue                             # not covered by the recording
        X = rec.X[idx][:: int(step)]
        t = rec.t[idx][:: int(step)] - t0
        out.append({"label": a["label"], "node_id": int(a.get("node_id") or 0), "onset": round(t0, 4),
                    "rate": rate / int(step), "t0": round(float(t[0]), 5), "X": np.round(X, 5).tolist()})
    return {"name": spec["name"], "windows": out}


def shared_windows(results):
    """The sweeps' shared input from the window jobs' results: ``{"labels", "t0", "rate", "X"}``."""
    ws = [w for r in results for w in r["windows"]]
    return {"labels": [w["label"] for w in ws], "t0": [w["t0"] for w in ws],
            "rate": ws[0]["rate"] if ws else None, "X": [w["X"] for w in ws]}


def _crop(shared, i, pre, post):
    X = np.asarray(shared["X"][i], float)
    rate = float(shared["rate"])
    t = float(shared["t0"][i]) + np.arange(len(X)) / rate
    return X[(t >= -float(pre) - 1e-9) & (t <= float(post) + 1e-9)]


def _fit_and_classify(train, test, params, restarts, seed):
    """Class models from ``train`` {label: [X]}, labels of ``test`` [X] by max log-likelihood."""
    from ..hmm import fit_algorithm1

    models = {}
    for k, (label, seqs) in enumerate(sorted(train.items())):
        models[label], _ = fit_algorithm1(seqs, params, k_splits=1, n_restarts=int(restarts), seed=int(seed) + k)
    out = []
    for X in test:
        scores = {label: float(m.score(X)) for label, m in models.items()}
        out.append(max(scores, key=lambda lab: (scores[lab], lab)))
    return out


def _stratified_folds(labels, k, seed):
    rng = np.random.default_rng(int(seed))
    fold = np.zeros(len(labels), int)
    for label in sorted(set(labels)):
        idx = np.flatnonzero(np.asarray(labels) == label)
        idx = idx[rng.permutation(len(idx))]
        fold[idx] = np.arange(len(idx)) % int(k)
    return fold


def _class_params():
    from ..introspection.settings import load_settings
    return load_settings().model.class_params()


def exp7_cell(pre, post, fold, folds, seed, windows_digest, restarts=1, shared=None):
    """Job: one cell of the reactivity contour (module docs); ``{"correct", "total", "per_class"}``."""
    labels = shared["labels"]
    fid = _stratified_folds(labels, folds, seed)
    train, test, truth = {}, [], []
    for i, label in enumerate(labels):
        X = _crop(shared, i, pre, post)
        if fid[i] == int(fold):
            test.append(X)
            truth.append(label)
        else:
            train.setdefault(label, []).append(X)
    test_ok = [(X, y) for X, y in zip(test, truth) if y in train]
    pred = _fit_and_classify(train, [X for X, _ in test_ok], _class_params(), restarts, seed)
    per = {}
    for (_, y), p in zip(test_ok, pred):
        c = per.setdefault(y, [0, 0])
        c[0] += int(p == y)
        c[1] += 1
    return {"pre": pre, "post": post, "fold": fold, "correct": sum(c[0] for c in per.values()),
            "total": sum(c[1] for c in per.values()), "per_class": per}


def exp2_point(method, fraction, repeat, seed, pre, post, windows_digest, restarts=1, shared=None):
    """Job: one point of the inference-method comparison (module docs); accuracy and macro F1."""
    labels = shared["labels"]
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(7, int(repeat))))
    train, test, truth = {}, [], []
    for label in sorted(set(labels)):
        idx = np.flatnonzero(np.asarray(labels) == label)
        idx = idx[rng.permutation(len(idx))]
        n_test = max(1, int(round(0.3 * len(idx)))) if len(idx) > 1 else 0
        tr = idx[n_test:]
        n_use = max(1, int(round(float(fraction) * len(tr)))) if len(tr) else 0
        for i in tr[:n_use]:
            train.setdefault(label, []).append(_crop(shared, i, pre, post))
        for i in idx[:n_test]:
            test.append(_crop(shared, i, pre, post))
            truth.append(label)
    pred = _fit_and_classify(train, test, METHODS[method], restarts, int(seed) + 101 * int(repeat))
    correct = sum(p == y for p, y in zip(pred, truth))
    f1s = []
    for label in sorted(set(truth)):
        tp = sum(p == y == label for p, y in zip(pred, truth))
        fp = sum(p == label and y != label for p, y in zip(pred, truth))
        fn = sum(y == label and p != label for p, y in zip(pred, truth))
        f1s.append(0.0 if tp == 0 else 2 * tp / (2 * tp + fp + fn))
    return {"method": method, "fraction": fraction, "repeat": repeat, "correct": int(correct), "total": len(truth),
            "accuracy": None if not truth else round(correct / len(truth), 4),
            "macro_f1": None if not f1s else round(float(np.mean(f1s)), 4),
            "train_windows": {k: len(v) for k, v in train.items()}}


def gradient_curves(seed, skills_dir, skills_digest, bundle_dir, bundle_digest, node_id=4, points=400):
    """Job: the detector statistic ∇L of node ``node_id`` over one nominal execution and one with
    a push (HC) in it, without recovery -- the curves the paper plots with the threshold and the
    flag.  Returns both curves (time from the node's start, thinned to about ``points`` points),
    the threshold, the onset and the first flag (s from the node's start, None without one)."""
    import logging

    from ..introspection.bundle import IntrospectionBundle
    from ..sim.anomalies import SCENARIOS
    from ..task.runner import quiet_smach
    from .plan import trial_configs, trial_seed
    from .report import resolve_path
    from .trials import run_trial

    logging.getLogger("smach_recovery").setLevel(logging.CRITICAL)
    quiet_smach()
    skills_dir, bundle_dir = resolve_path(skills_dir), resolve_path(bundle_dir)
    det = IntrospectionBundle.load(bundle_dir).detectors[int(node_id)]
    cell = SCENARIOS["exp3_wc"].index(("HC", int(node_id)))
    out = {"node_id": int(node_id), "threshold": float(det.threshold)}
    for kind, spec in (("nominal", {"kind": "nominal", "scenario_index": -1}),
                       ("anomalous", {"kind": "anomaly", "scenario_index": cell})):
        spec = dict(spec, name=f"curve_{kind}", coworker=0, seed=trial_seed(seed, 9, 0), objects=1, index=0,
                    label=None, node=None, stop_after=3.0 if kind == "anomalous" else None)
        sim_cfg, task_cfg = trial_configs(spec)
        rec = run_trial(sim_cfg, task_cfg, skills_dir, spec["name"], 1, stop_after=spec["stop_after"])
        idx = np.flatnonzero(rec.tags == int(node_id))
        if not len(idx):
            out[kind] = None
            continue
        gaps = np.flatnonzero(np.diff(idx) > 1)
        idx = idx[: gaps[0] + 1] if len(gaps) else idx          # the node's first execution
        grads, flag = det.run(rec.X[idx])
        t = rec.t[idx] - rec.t[idx[0]]
        keep = np.unique(np.linspace(0, len(t) - 1, min(points, len(t))).astype(int))
        onset = next((float(a["onset"]) - float(rec.t[idx[0]]) for a in rec.anomalies
                      if int(a.get("node_id") or 0) == int(node_id)), None)
        out[kind] = {"t": np.round(t[keep], 4).tolist(), "grad": np.round(np.nan_to_num(grads[keep], nan=0.0), 3).tolist(),
                     "flag": None if flag is None else round(float(t[flag]), 4),
                     "onset": None if onset is None else round(onset, 4)}
    return out
