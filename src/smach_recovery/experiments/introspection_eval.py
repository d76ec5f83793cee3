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
   with :mod:`.metrics`; classify the ±2 s window around every true-positive flag.
"""

import os
import time

import numpy as np

from ..errors import DataError
from ..io import read_json, write_json
from .metrics import IdentificationCounts, classification_summary, node_executions, score_trial
from .trials import TrialRecord, run_trial

__all__ = ["COWORKERS", "MODELS", "PAPER", "plan_trials", "trial_seed", "run_trials", "split_trials",
           "evaluate", "NaiveModel", "DEFAULTS", "evaluation_config", "LEGACY_TRIAL_RATE"]

PAPER = {"ad.accuracy": 0.9309, "ad.precision": 0.9409, "ad.recall": 0.9798, "ac.accuracy": 0.9615}

#: five simulated co-workers: overrides of the world config (``coworker``, ``anomalies`` sections)
COWORKERS = (
    {},
    {"coworker": {"delay": [0.5, 3.0]}, "anomalies": {"hc_force": [20.0, 45.0], "hc_tool_probability": 0.3}},
    {"coworker": {"delay": [2.0, 8.0]}, "anomalies": {"hc_force": [10.0, 30.0], "os_grip_ratio": [0.6, 0.9],
                                                     "no_knock_probability": 0.8}},
    {"coworker": {"yaw_range": [-0.6, 0.6]}, "anomalies": {"hc_duration": [0.3, 0.6],
                                                           "tc_overlap": [0.008, 0.012]}},
    {"coworker": {"first_delay": [0.2, 1.0]}, "anomalies": {"hc_force": [15.0, 40.0],
                                                            "hc_held_object_probability": 0.5,
                                                            "no_knock_probability": 0.1}},
)

MODELS = {
    "shdp-gauss": {"alloc": "shdp", "obs": "gauss", "algo": "memovb", "n_states": 10},
    "shdp-ar1": {"alloc": "shdp", "obs": "ar1", "algo": "memovb", "n_states": 10},
    "hmm-gauss": {"alloc": "hmm", "obs": "gauss", "algo": "vb", "n_states": 5},
    "naive": None,
}
#: class-model overrides per model (None: the bundle default, ``bundle.CLASS_OVERRIDES``);
#: the finite-HMM baseline keeps its own K = 5 for the classes too
CLASS_MODELS = {"hmm-gauss": {"obs": "gauss"}}

#: the experiment's own settings (trials, split); the introspection settings (rate, window,
#: detector, training) come from config/introspection.yaml: see :func:`evaluation_config`
DEFAULTS = {"n_anomaly": 200, "n_nominal": 40, "objects": 6, "anomaly_objects": 1, "stop_after": 4.5,
            "test_fraction": 0.3, "max_nominal_runs": 60}

#: trial records cached before the feature rate was part of a trial's spec were made at this rate
LEGACY_TRIAL_RATE = 200.0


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


def _pre_post(window):
    """``w`` or ``(pre, post)`` -> ``(pre, post)`` floats."""
    if isinstance(window, (list, tuple)):
        return float(window[0]), float(window[1])
    return float(window), float(window)


# ---------------------------------------------------------------------------- planning
def trial_seed(seed, kind, index):
    """World seed of trial ``index`` of ``kind`` (0 nominal, 1 anomaly): a SeedSequence child."""
    return int(np.random.SeedSequence(int(seed), spawn_key=(int(kind), int(index))).generate_state(1)[0])


def plan_trials(seed, n_anomaly, n_nominal, objects=6, anomaly_objects=1, stop_after=4.5, feature_rate=None):
    """Specs (plain dicts) of every trial (``feature_rate``: default the settings file's)."""
    from ..introspection.settings import load_settings
    from ..sim.anomalies import SCENARIOS

    rate = float(load_settings().features.rate if feature_rate is None else feature_rate)
    entries = SCENARIOS["exp3_wc"]
    specs = []
    for i in range(int(n_nominal)):
        cw = i % len(COWORKERS)
        specs.append({"name": f"nom_{i:03d}_cw{cw}", "kind": "nominal", "index": i, "coworker": cw,
                      "seed": trial_seed(seed, 0, i), "objects": int(objects), "scenario_index": -1,
                      "label": None, "node": None, "stop_after": None, "feature_rate": rate})
    for i in range(int(n_anomaly)):
        e = i % len(entries)
        cw = (i // len(entries)) % len(COWORKERS)
        label, node = entries[e]
        specs.append({"name": f"ano_{i:03d}_{label}{node}_cw{cw}", "kind": "anomaly", "index": i, "coworker": cw,
                      "seed": trial_seed(seed, 1, i), "objects": int(anomaly_objects), "scenario_index": e,
                      "label": label, "node": node, "stop_after": float(stop_after), "feature_rate": rate})
    return specs


def _configs(spec, world_path=None, task_path=None):
    from ..config import deep_update, default_config_path, load_yaml
    from ..sim import SimConfig

    world = load_yaml(world_path or default_config_path("mock_baxter.yaml"))
    task = load_yaml(task_path or default_config_path("task.yaml"))
    world = deep_update(world, COWORKERS[spec["coworker"]])
    world["seed"] = int(spec["seed"])
    an = dict(world.get("anomalies") or {})
    if spec["kind"] == "anomaly":
        an.update(enabled=True, scenario="exp3_wc", scenario_index=int(spec["scenario_index"]), visit=0)
    else:
        an.update(enabled=False, scenario="none")
    world["anomalies"] = an
    # the paper's stack: a pick that closed on nothing goes on (lifts air) and is left to
    # the introspection, instead of the gripper's own check failing the node at once
    task = deep_update(task, {"gripper": {"verify_grasp": False}})
    return SimConfig.from_dict(world), task


def _trial_job(spec, trials_dir, skills_dir, world_path, task_path):
    """Worker: run one trial and write its record; returns (name, wall seconds)."""
    from ..task.runner import quiet_smach
    import logging

    logging.getLogger("smach_recovery").setLevel(logging.CRITICAL)
    quiet_smach()
    t0 = time.perf_counter()
    sim_cfg, task_cfg = _configs(spec, world_path, task_path)
    rec = run_trial(sim_cfg, task_cfg, skills_dir, spec["name"], spec["objects"], stop_after=spec["stop_after"],
                    feature_rate=spec.get("feature_rate", LEGACY_TRIAL_RATE))
    rec.summary["spec"] = spec
    rec.save(trials_dir)
    return spec["name"], time.perf_counter() - t0



def _cached(trials_dir, spec):
    path = os.path.join(trials_dir, f"trial_{spec['name']}.json")
    if not os.path.exists(path):
        return False
    try:
        meta = read_json(path, "trial record")
    except Exception:          # a broken cache file is simply re-run
        return False
    stored = meta.get("summary", {}).get("spec")
    if isinstance(stored, dict) and "feature_rate" not in stored:          # cached before the rate was planned
        stored = dict(stored, feature_rate=LEGACY_TRIAL_RATE)
    return stored == spec and os.path.exists(path[:-5] + ".npz")


def run_trials(specs, trials_dir, skills_dir, jobs=2, world_path=None, task_path=None, say=print):
    """Run the specs not yet cached (in ``jobs`` processes); returns timing info."""
    import multiprocessing as mp

    os.makedirs(trials_dir, exist_ok=True)
    todo = [s for s in specs if not _cached(trials_dir, s)]
    info = {"planned": len(specs), "cached": len(specs) - len(todo), "ran": len(todo)}
    t0 = time.perf_counter()
    if todo:
        say(f"trials: {len(specs) - len(todo)} cached, running {len(todo)} in {jobs} process(es)")
        args = [(s, trials_dir, skills_dir, world_path, task_path) for s in todo]
        done = 0
        if jobs <= 1:
            results = (_trial_job(*a) for a in args)
            pool = None
        else:
            pool = mp.get_context("spawn").Pool(jobs)
            results = pool.imap_unordered(_star_job, args)
        try:
            for name, _wall in results:
                done += 1
                el = time.perf_counter() - t0
                eta = el / done * (len(todo) - done)
                if done == len(todo) or done % max(1, len(todo) // 20) == 0:
                    say(f"trials {done}/{len(todo)} done, {el:.0f} s elapsed, ETA {eta:.0f} s")
        finally:
            if pool is not None:
                pool.close()
                pool.join()
    info["wall_seconds"] = round(time.perf_counter() - t0, 2)
    return info


def _star_job(a):
    return _trial_job(*a)


def split_trials(specs, seed, test_fraction=0.3):
    """Seeded split by trial, stratified by scenario entry (nominal trials are one stratum)."""
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(2,)))
    strata = {}
    for s in specs:
        strata.setdefault(s["scenario_index"] if s["kind"] == "anomaly" else "nominal", []).append(s["name"])
    single = [k for k in sorted(strata, key=str) if len(strata[k]) < 2]
    if len(single) > 1:                     # singleton strata are pooled (small runs)
        strata["pooled"] = [n for k in single for n in strata.pop(k)]
    train, test = [], []
    for key in sorted(strata, key=str):
        names = sorted(strata[key])
        order = [names[i] for i in rng.permutation(len(names))]
        n_test = int(round(test_fraction * len(names)))
        if len(names) >= 2:
            n_test = min(max(n_test, 1), len(names) - 1)
        else:
            n_test = 0
        test += order[:n_test]
        train += order[n_test:]
    return sorted(train), sorted(test)


# ---------------------------------------------------------------------------- the naive baseline
def window_stats(X):
    X = np.asarray(X, float)
    return np.concatenate([X.mean(0), X.std(0), X.max(0)])


class NaiveModel:
    """Force-norm threshold per node (max over nominal training runs + 10 % of the nominal
    range) and a nearest-centroid classifier on standardised (mean, std, max) window stats."""

    MARGIN = 0.1

    def __init__(self, feature_names, warmup=5):
        self.col = list(feature_names).index("force_norm")
        self.warmup = warmup
        self.thresholds, self.centroids, self.mu, self.sd = {}, {}, None, None

    def fit_node(self, node, sequences):
        f = np.concatenate([np.asarray(s, float)[self.warmup:, self.col] for s in sequences])
        self.thresholds[int(node)] = float(f.max() + self.MARGIN * (f.max() - f.min()))

    def fit_classes(self, windows):
        """``windows``: label -> list of (T, D)."""
        feats = {k: np.array([window_stats(w) for w in v]) for k, v in windows.items() if v}
        if not feats:
            return
        allf = np.concatenate(list(feats.values()))
        self.mu, self.sd = allf.mean(0), allf.std(0)
        self.sd[self.sd < 1e-12] = 1.0
        self.centroids = {k: ((v - self.mu) / self.sd).mean(0) for k, v in feats.items()}

    def run(self, node, X):
        f = np.asarray(X, float)[:, self.col]
        hit = np.flatnonzero(f[self.warmup:] > self.thresholds[int(node)])
        return f, (int(hit[0]) + self.warmup if len(hit) else None)

    def classify(self, X):
        z = (window_stats(X) - self.mu) / self.sd
        labels = sorted(self.centroids)
        d = [float(np.linalg.norm(z - self.centroids[k])) for k in labels]
        return labels[int(np.argmin(d))]

    def to_dict(self):
        return {"kind": "naive", "margin": self.MARGIN, "thresholds": {str(k): v for k, v in self.thresholds.items()},
                "classes": sorted(self.centroids)}


# ---------------------------------------------------------------------------- datasets
def _anomaly_pairs(rec):
    return [(float(a["onset"]), a["label"]) for a in rec.anomalies]


def build_dataset(records, out_dir, window=None, max_nominal_runs=30, seed=0):
    """DatasetWriter files from the training records (nominal runs capped per node, seeded).
    ``window``: ``w`` or ``(pre, post)`` s (default the settings file's)."""
    from ..introspection import DatasetWriter
    from ..introspection.settings import load_settings
    from ..io import atomic_directory, read_npz, write_npz

    if window is None:
        window = (load_settings().window.pre, load_settings().window.post)
    pre, post = _pre_post(window)
    rate = float(records[0].summary.get("feature_rate", LEGACY_TRIAL_RATE))
    # trials have no recovery: what follows an anomaly is not nominal
    w = DatasetWriter(records[0].feature_names, rate, pre=pre, post=post, min_gap=0.0,
                      nominal_after_anomaly=False)
    for rec in records:
        pairs = _anomaly_pairs(rec)
        w.add_trial(rec.name, rec.t, rec.X, rec.tags, [p[0] for p in pairs], [p[1] for p in pairs],
                    source=f"trial_{rec.name}")
    with atomic_directory(out_dir, marker="manifest.json") as tmp:   # capped files and manifest: one unit
        manifest = w.write(tmp, atomic=False)
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(3,)))
        capped = {}
        for name, info in sorted(manifest["files"].items()):
            if info["kind"] != "nominal" or info["sequences"] <= max_nominal_runs:
                continue
            path = os.path.join(tmp, name)
            data = read_npz(path, "dataset file")
            keys = sorted(data)
            keep = sorted(keys[i] for i in rng.choice(len(keys), max_nominal_runs, replace=False))
            write_npz(path, {k: data[k] for k in keep})
            capped[name] = {"available": len(keys), "used": max_nominal_runs}
        manifest["capped"] = capped
        write_json(os.path.join(tmp, "manifest.json"), manifest)
    return manifest


def _load_sequences(path):
    from ..io import read_npz
    if not os.path.exists(path):
        return []
    data = read_npz(path, "dataset file")
    return [np.asarray(data[k], float) for k in sorted(data)]


# ---------------------------------------------------------------------------- evaluation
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


# ---------------------------------------------------------------------------- figures
def _figures(out_dir, m, ac, curves, det):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = {}
    conf = ac["confusion"]
    M = np.array(conf["matrix"], dtype=float)
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    if M.size:
        norm = M / np.maximum(M.sum(1, keepdims=True), 1)
        ax.imshow(norm, cmap="Blues", vmin=0, vmax=1)
        for i in range(M.shape[0]):
            for j in range(M.shape[1]):
                ax.text(j, i, f"{int(M[i, j])}", ha="center", va="center",
                        color="white" if norm[i, j] > 0.5 else "black")
    ax.set_xticks(range(len(conf["cols_pred"])), conf["cols_pred"])
    ax.set_yticks(range(len(conf["rows_true"])), conf["rows_true"])
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    acc = ac["accuracy"]
    ax.set_title(f"{m}: classification of TP detections (acc {_fmt(acc)})")
    fig.tight_layout()
    path = os.path.join(out_dir, f"confusion_{m}.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    figs["confusion"] = os.path.basename(path)

    nodes = sorted({c["node"] for c in curves})
    if nodes:
        fig, axes = plt.subplots(len(nodes), 1, figsize=(8, 2.2 * len(nodes)), squeeze=False)
        for ax, node in zip(axes[:, 0], nodes):
            mine = [c for c in curves if c["node"] == node]
            nom = [c for c in mine if not c["onsets"]][:6]
            ano = [c for c in mine if c["onsets"]][:4]
            for c in nom:
                ax.plot(c["t"], c["g"], color="tab:blue", lw=0.7, alpha=0.7)
            for c in ano:
                ax.plot(c["t"], c["g"], color="tab:red", lw=0.8)
                for o in c["onsets"]:
                    ax.axvline(o, color="tab:red", ls=":", lw=0.8)
            ax.axhline(det.threshold(node), color="k", ls="--", lw=0.8)
            allg = np.concatenate([c["g"][5:] for c in nom + ano if len(c["g"]) > 5] or [np.zeros(1)])
            allg = allg[np.isfinite(allg)]
            if len(allg):
                lo = min(np.percentile(allg, 0.5), det.threshold(node))
                hi = np.percentile(allg, 99.9)
                ax.set_ylim(lo - 0.1 * (hi - lo + 1e-9), hi + 0.1 * (hi - lo + 1e-9))
            ax.set_ylabel(f"node {node}")
        axes[0, 0].set_title(f"{m}: " + ("force norm (N)" if det.bundle is None else "forward gradient ∇L")
                             + " — blue nominal, red anomalous (dotted: onset), dashed: threshold")
        axes[-1, 0].set_xlabel("time in node execution (s)")
        fig.tight_layout()
        path = os.path.join(out_dir, f"curves_{m}.png")
        fig.savefig(path, dpi=90)
        plt.close(fig)
        figs["curves"] = os.path.basename(path)
    return figs
