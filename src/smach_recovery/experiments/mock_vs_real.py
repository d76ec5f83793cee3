"""How far the mock world is from the real recordings (issue 12, item 6).

The mock world's trials are recorded with the real exports' six features (:data:`REAL_FEATURES`:
‖F‖ and ‖τ‖ of the wrist FT, ‖v‖ and ‖ω‖ of the endpoint twist, the taxel std of each pad; 20 Hz,
causal 5-row average -- the recipe of the real folder's README; the FT zeroed on the first 0.5 s
with the hand empty, as the project's features are: the real nominal ‖F‖ of about 3.5 N says the
real sensor was zeroed with the gripper on, no gravity compensation afterwards), and
put beside a real-data folder (:mod:`.realdata`) statistic by statistic:

* **nominal variability**, per skill (real tags 3, 4, 5, 7, 8 = mock nodes 1-5) and feature:
  the level (median over executions of an execution's mean), the spread *across* executions
  (standard deviation of those means), the step noise *within* an execution (median absolute
  first difference / 0.6745 / √2, a robust per-sample noise level) and the share of values in
  flat runs (at least 3 exactly equal rows: stuck or quantized channels);
* **anomaly signatures**, per class: how far each feature moves in the 2 s after the onset
  (max |x_t − pre-onset mean| over the post-onset rows of the ±2 s window; median over windows);
* **the classification protocol on both**: the same per-class models and cross-validation
  (:func:`.realdata.classify_cv`) on the mock world's ±2 s windows and on the real ones.

No ROS; the trials run on the batch simulator (:mod:`.runner`), cached in ``<out>/trials``.
"""

import os
import time
from collections import defaultdict

import numpy as np

from ..hmm.stuck import run_lengths
from ..introspection.features import FeatureSpec, Norm, TactileStd
from .plan import plan_trials
from .realdata import LABEL_CODES, RealWindow, classify_cv
from .runner import run_trials
from .trials import TrialRecord

__all__ = ["REAL_FEATURES", "FEATURES", "TAG_TO_NODE", "plan_mock_trials", "mock_executions", "mock_windows",
           "nominal_stats", "anomaly_signatures", "compare", "markdown"]

#: the six features of the real exports, as the mock world computes them
REAL_FEATURES = FeatureSpec(blocks=(Norm("force"), Norm("torque"), Norm("linear_velocity"),
                                    Norm("angular_velocity"), TactileStd("none")),
                            rate=20.0, output_average=5, tare_seconds=0.5)
#: short names and units of the columns (the real folder's order)
FEATURES = ("‖F‖ (N)", "‖τ‖ (N·m)", "‖v‖ (m/s)", "‖ω‖ (rad/s)", "tactile L", "tactile R")
#: real skill tag -> mock node id (the real folder's README)
TAG_TO_NODE = {3: 1, 4: 2, 5: 3, 7: 4, 8: 5}
HALF = 40                      # rows either side of the onset in a ±2 s window at 20 Hz


def plan_mock_trials(seed, n_nominal, n_anomaly):
    """Trial specs (:func:`.plan.plan_trials`: the exp3_wc anomaly cells, the five co-workers)
    recording :data:`REAL_FEATURES`."""
    specs = plan_trials(seed, n_anomaly, n_nominal, objects=6, anomaly_objects=1, stop_after=4.5,
                        feature_rate=REAL_FEATURES.rate)
    for s in specs:
        s["features"] = REAL_FEATURES.to_dict()
    return specs


def mock_executions(records, min_rows=10):
    """``{node id: [X (T, 6)]}``: every execution of a node in the nominal trials (tag runs)."""
    out = defaultdict(list)
    for rec in records:
        if rec.anomalies:
            continue
        tags = np.asarray(rec.tags)
        edges = np.flatnonzero(np.diff(tags)) + 1
        for a, b in zip(np.r_[0, edges], np.r_[edges, len(tags)]):
            if tags[a] > 0 and b - a >= min_rows:
                out[int(tags[a])].append(np.asarray(rec.X[a:b], float))
    return dict(out)


def mock_windows(records):
    """±2 s windows (81 rows, onset at row 40) around every ground-truth onset of the anomaly
    trials, as :class:`~.realdata.RealWindow` (``experiment`` = the trial: CV folds keep a trial
    together)."""
    out = []
    for rec in records:
        t = np.asarray(rec.t)
        for j, a in enumerate(rec.anomalies):
            i = int(np.searchsorted(t, float(a["onset"])))
            if i - HALF < 0 or i + HALF + 1 > len(t):
                continue
            out.append(RealWindow(f"{rec.name}_{j}", np.asarray(rec.X[i - HALF:i + HALF + 1], float), a["label"],
                                  a["label"], rec.name, int(a.get("node_id", -1))))
    return out


def _flat_share(x, run=3):
    lengths = run_lengths(np.asarray(x)[:, None])[0]
    return float(lengths[lengths >= run].sum()) / max(1, len(x))


def _noise(x):
    return float(np.median(np.abs(np.diff(x))) / 0.6745 / np.sqrt(2)) if len(x) > 2 else 0.0


def nominal_stats(executions):
    """``{skill: {"n": executions, "level", "across", "noise", "flat": [6 values]}}`` plus ``"all"``
    (the median over the skills of each statistic)."""
    out = {}
    for skill, seqs in sorted(executions.items()):
        if not seqs:
            continue
        means = np.array([s.mean(axis=0) for s in seqs])
        out[str(skill)] = {
            "n": len(seqs),
            "level": np.median(means, axis=0).tolist(),
            "across": (means.std(axis=0, ddof=1) if len(seqs) > 1 else np.zeros(means.shape[1])).tolist(),
            "noise": np.median([[_noise(s[:, d]) for d in range(s.shape[1])] for s in seqs], axis=0).tolist(),
            "flat": np.mean([[_flat_share(s[:, d]) for d in range(s.shape[1])] for s in seqs], axis=0).tolist(),
        }
    if out:
        out["all"] = {k: np.median([v[k] for v in out.values()], axis=0).tolist()
                      for k in ("level", "across", "noise", "flat")}
        out["all"]["n"] = int(sum(v["n"] for k, v in out.items() if k != "all"))
    return out


def anomaly_signatures(windows):
    """``{class: {"n", "move": [6 values]}}``: median over the class's windows of the largest
    post-onset deviation from the pre-onset mean, per feature."""
    by = defaultdict(list)
    for w in windows:
        X = w.X
        pre = X[:HALF].mean(axis=0)
        by[w.label].append(np.max(np.abs(X[HALF:] - pre), axis=0))
    return {c: {"n": len(v), "move": np.median(v, axis=0).tolist()} for c, v in sorted(by.items())}


def compare(real, out_dir, seed=0, n_nominal=5, n_anomaly=40, jobs=2, skills_dir=None, fit=None, folds=3,
            say=print):
    """Run (or reuse) the mock trials, compute both sides; ``fit(seqs, label, fold)`` (optional)
    adds the classification protocol on both.  Returns the result dict (see :func:`markdown`)."""
    from .introspection_eval import _default_skills

    t0 = time.perf_counter()
    specs = plan_mock_trials(seed, n_nominal, n_anomaly)
    trials_dir = os.path.join(out_dir, "trials")
    run = run_trials(specs, trials_dir, skills_dir or _default_skills(), jobs, say=say)
    records = [TrialRecord.load(trials_dir, s["name"]) for s in specs]
    mock_exec = mock_executions(records)
    real_exec = {TAG_TO_NODE[t]: [w.X for w in ws] for t, ws in real.nominal.items() if t in TAG_TO_NODE}
    windows = mock_windows(records)
    real_windows = [w for w in real.ac if w.label in set(LABEL_CODES.values()) - {"FP"}]
    res = {"seed": int(seed), "trials": run, "features": list(FEATURES), "real": real.root,
           "nominal": {"mock": nominal_stats(mock_exec), "real": nominal_stats(real_exec)},
           "anomaly": {"mock": anomaly_signatures(windows), "real": anomaly_signatures(real_windows)}}
    if fit is not None:
        res["classification"] = {}
        for side, ws in (("mock", windows), ("real", real_windows)):
            say(f"classification protocol on the {side} windows ({len(ws)})")
            r = classify_cv(ws, fit, k=folds, seed=seed)
            res["classification"][side] = {k: r[k] for k in ("n", "accuracy", "recall", "confusion", "left_out")}
    res["wall_seconds"] = round(time.perf_counter() - t0, 1)
    return res


def _g(v):
    v = float(v)
    if v == 0:
        return "0"
    return f"{v:.3g}" if abs(v) >= 1e-3 else f"{v:.1e}"


def markdown(res):
    """The comparison as Markdown tables (mock | real in every cell)."""
    lines = []
    nm, nr = res["nominal"]["mock"], res["nominal"]["real"]
    lines.append(f"Nominal executions (median over the skills they share; mock {nm.get('all', {}).get('n', 0)}, "
                 f"real {nr.get('all', {}).get('n', 0)} executions). Each cell: mock / real.\n")
    lines.append("| feature | level | spread across executions | step noise | flat share |")
    lines.append("|---|---|---|---|---|")
    if "all" in nm and "all" in nr:
        for d, name in enumerate(res["features"]):
            cells = [f"{_g(nm['all'][k][d])} / {_g(nr['all'][k][d])}" for k in ("level", "across", "noise")]
            cells.append(f"{100 * nm['all']['flat'][d]:.0f} % / {100 * nr['all']['flat'][d]:.0f} %")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("Spread across executions per skill (standard deviation of the execution means; mock / real).\n")
    lines.append("| node (real tag) | executions | " + " | ".join(res["features"]) + " |")
    lines.append("|---|---|" + "---|" * len(res["features"]))
    tags = {str(n): t for t, n in TAG_TO_NODE.items()}
    for s_ in sorted(set(nm) & set(nr) - {"all"}):
        lines.append(f"| {s_} ({tags.get(s_, '-')}) | {nm[s_]['n']} / {nr[s_]['n']} | " + " | ".join(
            f"{_g(nm[s_]['across'][d])} / {_g(nr[s_]['across'][d])}" for d in range(len(res["features"]))) + " |")
    lines.append("")
    am, ar = res["anomaly"]["mock"], res["anomaly"]["real"]
    lines.append("Anomaly signatures: the largest move in the 2 s after the onset, median over windows "
                 "(mock / real).\n")
    lines.append("| class | windows | " + " | ".join(res["features"]) + " |")
    lines.append("|---|---|" + "---|" * len(res["features"]))
    for c in sorted(set(am) | set(ar)):
        m, r = am.get(c), ar.get(c)
        cells = [f"{_g(m['move'][d]) if m else '-'} / {_g(r['move'][d]) if r else '-'}"
                 for d in range(len(res["features"]))]
        lines.append(f"| {c} | {m['n'] if m else 0} / {r['n'] if r else 0} | " + " | ".join(cells) + " |")
    if "classification" in res:
        lines.append("")
        cm, cr = res["classification"]["mock"], res["classification"]["real"]
        lines.append(f"Classification protocol (the same models and {len(cm['recall'])}-class CV by recording): "
                     f"mock {100 * cm['accuracy']:.1f} % of {cm['n']} windows, real {100 * cr['accuracy']:.1f} % "
                     f"of {cr['n']}.")
        lines.append("Recall mock / real: " + ", ".join(
            f"{c} {100 * cm['recall'].get(c, float('nan')):.0f} / {100 * cr['recall'].get(c, float('nan')):.0f} %"
            for c in sorted(set(cm["recall"]) | set(cr["recall"]))))
    return "\n".join(lines) + "\n"
