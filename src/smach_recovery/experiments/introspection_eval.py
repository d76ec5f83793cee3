"""Evaluation of online anomaly identification + classification on batch-simulated trials
(paper Exp. 1 / 2 on the Exp. 3 anomaly lists, plus WC at move-to-box from Exp. 4).

Pipeline (``evaluate(...)``):

1. **Plan** the trials (:func:`plan_trials`): ``n_anomaly`` anomaly trials round-robin over
   the 10 (label, node) entries of ``SCENARIOS['exp3_wc']`` × 5 co-workers
   (:data:`COWORKERS`, seeded variations of placement and anomaly behaviour), and
   ``n_nominal`` nominal trials (anomalies off).  Every trial's world seed comes from
   ``SeedSequence(seed, spawn_key=(kind, index))``, so a trial does not change when
   more trials are asked for.
2. **Run** them as independent processes (plain arguments only; each worker writes its
   :class:`TrialRecord`, the parent reads it back).  ``<out>/trials`` is a cache: a record
   whose stored spec equals the planned one is reused.
3. **Split** by trial (seeded, stratified by scenario entry / nominal) into train and test.
4. **Train** on the training trials: nominal per-node segments and ±window windows around the
   ground-truth onsets (``DatasetWriter``), then ``train_bundle`` (sHDP-VAR-HMM or a finite
   Gaussian HMM) or the naive baseline (:class:`NaiveModel`).
5. **Test**: every node execution of every test trial through its node's detector; score
   with :mod:`.metrics`; classify the ±window around every true-positive flag.

One job per module: :mod:`.plan` (1, 3), :mod:`.runner` (2, the cache), :mod:`.datasets` and
:mod:`.baselines` (4), :mod:`.metrics` (scoring), :mod:`.figures`; this module keeps
:func:`evaluate` and the glue, and re-exports the old names.
"""

import os
import time

import numpy as np

from ..errors import DataError
from ..io import write_json
from .baselines import NaiveModel, window_stats
from .datasets import build_dataset, load_sequences as _load_sequences, pre_post as _pre_post
from .figures import figures as _figures, fmt_percent as _fmt
from .metrics import IdentificationCounts, classification_summary, node_executions, score_trial
from .plan import COWORKERS, plan_trials, split_trials, trial_configs as _configs, trial_seed
from .runner import LEGACY_TRIAL_RATE, _cached, run_trials
from .trials import TrialRecord

__all__ = ["COWORKERS", "MODELS", "PAPER", "plan_trials", "trial_seed", "run_trials", "split_trials",
           "evaluate", "NaiveModel", "DEFAULTS", "evaluation_config", "LEGACY_TRIAL_RATE", "build_dataset",
           "test_records", "classify_onset_windows", "comparison_table", "window_stats"]

PAPER = {"ad.accuracy": 0.9309, "ad.precision": 0.9409, "ad.recall": 0.9798, "ac.accuracy": 0.9615}

MODELS = {
    "shdp-gauss": {"alloc": "shdp", "obs": "gauss", "algo": "memovb", "n_states": 10},
    "shdp-ar1": {"alloc": "shdp", "obs": "ar1", "algo": "memovb", "n_states": 10},
    "hmm-gauss": {"alloc": "hmm", "obs": "gauss", "algo": "vb", "n_states": 5},
    "naive": None,
}
#: class-model overrides per model (None: the bundle default, ``bundle.CLASS_OVERRIDES``);
#: the finite-HMM baseline keeps its own K = 5 for the classes too (and the bundle's class
#: contamination, 1e-4, that its figures were measured with)
CLASS_MODELS = {"hmm-gauss": {"obs": "gauss", "outlier_rate": 1e-4}}

#: the experiment's own settings (trials, split); the introspection settings (rate, window,
#: detector, training) come from config/introspection.yaml: see :func:`evaluation_config`
DEFAULTS = {"n_anomaly": 200, "n_nominal": 40, "objects": 6, "anomaly_objects": 1, "stop_after": 4.5,
            "test_fraction": 0.3, "max_nominal_runs": 60}

def evaluation_config(settings=None, **overrides):
    """The evaluation's configuration: :data:`DEFAULTS` plus the introspection settings
    (``settings``, default the settings file), then ``overrides`` that are not None."""
    from ..introspection.settings import load_settings

    s = settings if settings is not None else load_settings()
    cfg = dict(DEFAULTS, rate=s.features.rate, window=[s.window.pre, s.window.post],
               min_nominal_runs=s.model.min_nominal_runs, folds=s.model.folds, restarts=s.model.restarts,
               warmup=s.detector.warmup, rule=s.detector.rule, gradient_window=s.detector.gradient_window)
    cfg.update({k: v for k, v in overrides.items() if v is not None})
    return cfg


class _Detectors:
    """Uniform interface over a bundle or the naive model."""

    def __init__(self, bundle=None, naive=None):
        self.bundle, self.naive = bundle, naive

    @property
    def nodes(self):
        return sorted(self.bundle.detectors) if self.bundle is not None else sorted(self.naive.thresholds)

    def run(self, node, X):
        if self.bundle is not None:
            return self.bundle.detectors[node].run(X)
        return self.naive.run(node, X)

    def threshold(self, node):
        if self.bundle is not None:
            return self.bundle.detectors[node].threshold
        return self.naive.thresholds[node]

    def classify(self, X):
        if self.bundle is not None:
            if self.bundle.classifier is None:
                return "unknown"
            return self.bundle.classifier.classify(X).label
        return self.naive.classify(X) if self.naive.centroids else "unknown"


def test_records(records, det, window, curves=None):
    """Identification + classification over the test records (scored by :func:`score_trial`)."""
    counts = IdentificationCounts()
    cls = []
    events = []
    skipped_nodes = {}
    unscored = 0
    in_next = 0
    for rec in records:
        onsets = [(float(a["onset"]), a["label"]) for a in rec.anomalies]
        execs = []
        for node, a, b in node_executions(rec.tags):
            if node not in det.nodes:
                skipped_nodes[str(node)] = skipped_nodes.get(str(node), 0) + 1
                continue
            if b - a < 2:
                continue
            t0, t1 = float(rec.t[a]), float(rec.t[b - 1])
            grads, flag = det.run(node, rec.X[a:b])
            ft = float(rec.t[a + flag]) if flag is not None else None
            execs.append((node, t0, t1, ft))
            if curves is not None:
                curves.append({"node": node, "g": np.asarray(grads), "t": rec.t[a:b] - t0,
                               "onsets": [o[0] - t0 for o in onsets if t0 <= o[0] <= t1 + 0.005],
                               "flag": None if ft is None else ft - t0})
        for ev in score_trial(execs, onsets):
            ev["trial"] = rec.name
            kind = ev["outcome"]
            if kind == "unscored":
                unscored += 1
                events.append(ev)
                continue
            counts.add(ev["node"], kind, ev.get("delay"), ev.get("extra_fp", False))
            if kind == "TP":
                in_next += int(ev["flag_in_next"])
                pred, rows = _classify_around(rec, ev["flag"], det, window)
                cls.append((ev["node"], ev["label"], pred))
                ev.update(true_label=ev["label"], predicted=pred, window_rows=rows)
            events.append(ev)
    scoring = {"unscored_post_anomaly_executions": unscored, "tp_flagged_in_next_execution": in_next}
    return counts, cls, events, skipped_nodes, scoring


def classify_onset_windows(records, det, window):
    """Every test anomaly's window (``w`` or ``(pre, post)`` s) around its ground-truth onset, classified: the same
    windows for every model, whatever its detector found (``[(node, true, predicted)]``)."""
    out = []
    for rec in records:
        for a in rec.anomalies:
            pred, rows = _classify_around(rec, float(a["onset"]), det, window)
            if rows >= 2:
                out.append((int(a.get("node_id") or 0), a["label"], pred))
    return out


def _classify_around(rec, t, det, window):
    """(label, rows) of the ``[t - pre, t + post]`` rows of a record (``unknown`` under 2 rows)."""
    pre, post = _pre_post(window)
    sel = (rec.t >= t - pre) & (rec.t <= t + post)
    rows = int(sel.sum())
    return (det.classify(rec.X[sel]) if rows >= 2 else "unknown"), rows


def evaluate(out_dir, seed=0, model="shdp-gauss", n_anomaly=None, n_nominal=None, jobs=2, skills_dir=None,
             objects=None, anomaly_objects=None, min_nominal_runs=None, test_fraction=None, compare=False,
             world_path=None, task_path=None, rule=None, say=print, settings=None):
    """The whole evaluation; returns the metrics dict (of ``model``; with ``compare`` all models).
    ``settings``: the introspection settings (default the settings file); see :func:`evaluation_config`."""
    from ..introspection.settings import load_settings

    settings = settings if settings is not None else load_settings()
    cfg = evaluation_config(settings, n_anomaly=n_anomaly, n_nominal=n_nominal, objects=objects,
                            anomaly_objects=anomaly_objects, min_nominal_runs=min_nominal_runs,
                            test_fraction=test_fraction, rule=rule)
    if model not in MODELS:
        raise DataError(f"unknown model {model!r}; choose from {sorted(MODELS)}")
    skills_dir = skills_dir or _default_skills()
    t_start = time.perf_counter()
    trials_dir = os.path.join(out_dir, "trials")
    specs = plan_trials(seed, cfg["n_anomaly"], cfg["n_nominal"], cfg["objects"], cfg["anomaly_objects"],
                        cfg["stop_after"], cfg["rate"])
    run_info = run_trials(specs, trials_dir, skills_dir, jobs, world_path, task_path, say)
    records = {s["name"]: TrialRecord.load(trials_dir, s["name"]) for s in specs}
    train, test = split_trials(specs, seed, cfg["test_fraction"])
    say(f"split: {len(train)} training, {len(test)} test trials")
    models = list(MODELS) if compare else [model]
    results = {}
    for m in models:
        results[m] = _evaluate_model(m, cfg, seed, out_dir, records, train, test, say, settings)
        results[m]["seeds"] = {"seed": int(seed), "trials": {s["name"]: s["seed"] for s in specs}}
        results[m]["trials"] = {"planned": len(specs), "train": train, "test": test, "run": run_info,
                                "anomalies_happened": sum(len(records[n].anomalies) for n in records),
                                "anomaly_trials_without_anomaly": [s["name"] for s in specs
                                                                   if s["kind"] == "anomaly"
                                                                   and not records[s["name"]].anomalies],
                                "labels_happened": _label_counts(records.values())}
        results[m]["settings"] = dict(cfg, seed=int(seed), model=m, skills=os.path.abspath(skills_dir),
                                      coworkers=list(COWORKERS), jobs=jobs, introspection=settings.to_dict())
        results[m]["timings"]["trials_s"] = run_info["wall_seconds"]
        results[m]["timings"]["total_s"] = round(time.perf_counter() - t_start, 2)
    if compare:
        table = comparison_table(results)
        for m in models:
            write_json(os.path.join(out_dir, f"metrics_{m}.json"), results[m])
        main = dict(results[model])
        main["comparison"] = {m: _headline(results[m]) for m in models}
        main["comparison"]["paper"] = dict(PAPER)
        write_json(os.path.join(out_dir, "metrics.json"), main)
        with open(os.path.join(out_dir, "comparison.md"), "w") as f:
            f.write(table)
        say(table)
        return main
    write_json(os.path.join(out_dir, "metrics.json"), results[model])
    return results[model]


def _default_skills():
    here = os.path.dirname(os.path.abspath(__file__))
    return os.path.normpath(os.path.join(here, "..", "..", "..", "test", "data", "skills"))


def _label_counts(records):
    c = {}
    for r in records:
        for a in r.anomalies:
            c[a["label"]] = c.get(a["label"], 0) + 1
    return dict(sorted(c.items()))


def _headline(m):
    return {k: m.get(k) for k in ("ad.accuracy", "ad.precision", "ad.recall", "ac.accuracy", "ac.onset_accuracy",
                                  "ad.median_delay_s")}


def _fmt(v):
    return "–" if v is None else f"{100 * v:.2f} %"


def comparison_table(results):
    lines = ["| model | AD accuracy | AD precision | AD recall | AC accuracy | AC, onset windows | median delay |",
             "|---|---|---|---|---|---|---|"]
    for m, r in results.items():
        d = r.get("ad.median_delay_s")
        lines.append(f"| {m} | {_fmt(r['ad.accuracy'])} | {_fmt(r['ad.precision'])} | {_fmt(r['ad.recall'])} | "
                     f"{_fmt(r['ac.accuracy'])} ({r['ac']['n']}) | {_fmt(r.get('ac.onset_accuracy'))} "
                     f"({r.get('ac_onset_windows', {}).get('n', 0)}) | {'–' if d is None else f'{d:.3f} s'} |")
    lines.append(f"| paper | {_fmt(PAPER['ad.accuracy'])} | {_fmt(PAPER['ad.precision'])} | "
                 f"{_fmt(PAPER['ad.recall'])} | {_fmt(PAPER['ac.accuracy'])} | – | – |")
    return "\n".join(lines) + "\n"


def _evaluate_model(m, cfg, seed, out_dir, records, train, test, say, settings=None):
    from ..introspection.bundle import IntrospectionBundle, train_bundle

    t0 = time.perf_counter()
    work = os.path.join(out_dir, "work", m)
    ds_dir = os.path.join(work, "dataset")
    ds = build_dataset([records[n] for n in train], ds_dir, cfg["window"], cfg["max_nominal_runs"], seed)
    say(f"[{m}] dataset: " + ", ".join(f"{k.split('.')[0]} {v['sequences']}" for k, v in sorted(ds["files"].items())))
    if MODELS[m] is None:
        naive = NaiveModel(ds["feature_names"], cfg["warmup"])
        skipped = {}
        for node in range(1, 6):
            seqs = _load_sequences(os.path.join(ds_dir, f"nominal_node_{node}.npz"))
            if len(seqs) < cfg["min_nominal_runs"]:
                skipped[f"node_{node}"] = f"{len(seqs)} nominal runs < {cfg['min_nominal_runs']}"
                continue
            naive.fit_node(node, seqs)
        import glob
        import re
        wins = {re.search(r"anomaly_(.+)\.npz$", p).group(1): _load_sequences(p)
                for p in sorted(glob.glob(os.path.join(ds_dir, "anomaly_*.npz")))}
        naive.fit_classes(wins)
        det = _Detectors(naive=naive)
        model_info = naive.to_dict()
        model_info["skipped"] = skipped
        labels = sorted(naive.centroids) + ["unknown"]
    else:
        bdir = os.path.join(work, "bundle")
        man = train_bundle(ds_dir, bdir, hmm_params=MODELS[m], rule={"name": cfg["rule"]}, warmup=cfg["warmup"],
                           folds=cfg["folds"], restarts=cfg["restarts"], seed=seed,
                           min_nominal_runs=cfg["min_nominal_runs"], window=_pre_post(cfg["window"]),
                           progress=lambda s: say(f"[{m}] {s}"), gradient_window=cfg["gradient_window"],
                           class_hmm_params=CLASS_MODELS.get(m), settings=settings)
        bundle = IntrospectionBundle.load(bdir)
        det = _Detectors(bundle=bundle)
        model_info = {"kind": "bundle", "hmm": man["hmm"], "rule": man["rule"], "nodes": man["nodes"],
                      "classes": man["classes"], "skipped": man["skipped"], "bundle": os.path.abspath(bdir)}
        labels = sorted(man["classes"]) + ["unknown"]
    t_train = time.perf_counter() - t0
    say(f"[{m}] trained in {t_train:.1f} s; testing {len(test)} trials")
    curves = []
    t1 = time.perf_counter()
    counts, cls, events, skipped_nodes, scoring = test_records([records[n] for n in test], det, cfg["window"],
                                                               curves)
    t_test = time.perf_counter() - t1
    ad = counts.summary()
    ac = classification_summary(cls, labels)
    ac_onset = classification_summary(classify_onset_windows([records[n] for n in test], det, cfg["window"]), labels)
    out = {"schema_version": 1, "model": m,
           "ad.accuracy": ad["accuracy"], "ad.precision": ad["precision"], "ad.recall": ad["recall"],
           "ad.median_delay_s": ad["median_delay_s"], "ac.accuracy": ac["accuracy"],
           "ac.onset_accuracy": ac_onset["accuracy"],
           "ad": ad, "ac": ac, "ac_onset_windows": ac_onset, "paper": dict(PAPER), "model_settings": model_info,
           "dataset": {"files": ds["files"], "capped": ds.get("capped", {}), "summary": ds.get("summary")},
           "untested_node_executions": skipped_nodes, "scoring": scoring,
           "events": events,
           "timings": {"train_s": round(t_train, 2), "test_s": round(t_test, 2)},
           "figures": {}}
    out["figures"] = _figures(out_dir, m, ac, curves, det)
    say(f"[{m}] AD acc {_fmt(out['ad.accuracy'])} prec {_fmt(out['ad.precision'])} rec {_fmt(out['ad.recall'])}"
        f" | AC acc {_fmt(out['ac.accuracy'])} ({ac['n']} classified), on onset windows "
        f"{_fmt(out['ac.onset_accuracy'])} ({ac_onset['n']})")
    return out


