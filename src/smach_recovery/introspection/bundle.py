"""Trained introspection models on disk, and training them from a dataset.

A bundle directory::

    manifest.json            schema_version, features, window, per-node detectors, per-class floors
    nodes/node_<id>/         nominal sHDP-VAR-HMM of each node (hmm model files)
    classes/<LABEL>/         one sHDP-VAR-HMM per anomaly class

is one artifact: :func:`train_bundle` writes it into a temporary sibling and
swaps it in atomically (:func:`smach_recovery.io.atomic_directory`), so a
crash (even SIGKILL) leaves the old bundle or the new one, and the leftovers
of a killed run are removed by the next ``train`` to the same path.
"""

import glob
import hashlib
import os
import re

import numpy as np

from ..errors import ConfigError, DataError, ModelFileError
from ..io import atomic_directory, check_schema_version, read_json, restore_missing, sha256_bytes, write_json
from .classifier import AnomalyClassifier
from .detector import ForwardGradientDetector, rule_from_dict

__all__ = ["IntrospectionBundle", "train_bundle", "DEFAULT_GRADIENT_WINDOW", "BUNDLE_SCHEMA_VERSION", "DEFAULT_HMM_PARAMS"]

BUNDLE_SCHEMA_VERSION = 1

# The HMM defaults (and why they are what they are) live in config/introspection.yaml
# (``model``: ``hmm``, ``detector_overrides``, ``class_overrides``); these old names read it.
_FROM_SETTINGS = {
    "DEFAULT_HMM_PARAMS": lambda s: dict(s.model.hmm),
    "DETECTOR_OVERRIDES": lambda s: dict(s.model.detector_overrides),
    "CLASS_OVERRIDES": lambda s: dict(s.model.class_overrides),
    "DEFAULT_GRADIENT_WINDOW": lambda s: s.detector.gradient_window,
}


def __getattr__(name):
    """The old module constants, read from the settings file on access."""
    if name in _FROM_SETTINGS:
        from .settings import IntrospectionSettings
        return _FROM_SETTINGS[name](IntrospectionSettings.load_default())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class IntrospectionBundle:
    def __init__(self, detectors, classifier, manifest):
        self.detectors = detectors          # node id -> ForwardGradientDetector
        self.classifier = classifier        # AnomalyClassifier or None
        self.manifest = manifest

    @property
    def window(self):
        """(pre, post) s the class models were trained on (a manifest without: the settings file's)."""
        w = self.manifest.get("window") or {}
        if "pre" not in w or "post" not in w:
            from .settings import IntrospectionSettings
            d = IntrospectionSettings.load_default().window
            w = dict({"pre": d.pre, "post": d.post}, **w)
        return float(w["pre"]), float(w["post"])

    @classmethod
    def load(cls, path):
        from ..hmm import IntrospectionHMM

        restore_missing(path)
        manifest = read_json(os.path.join(path, "manifest.json"), "introspection bundle manifest")
        check_schema_version(manifest, BUNDLE_SCHEMA_VERSION, f"{path}/manifest.json", "bundle")
        detectors = {}
        for key, info in manifest.get("nodes", {}).items():
            model = IntrospectionHMM.load(os.path.join(path, info["dir"]))
            try:
                detectors[int(key)] = ForwardGradientDetector(model, info["threshold"], info.get("warmup", 5),
                                                              info.get("gradient_window_steps", 1),
                                                              nominal_range=info.get("gradient_range"))
            except (ConfigError, TypeError, ValueError) as e:
                raise ModelFileError(f"{path}/manifest.json: node {key}: {e}") from e
        classifier = None
        if manifest.get("classes"):
            models = {label: IntrospectionHMM.load(os.path.join(path, info["dir"]))
                      for label, info in manifest["classes"].items()}
            cal = manifest.get("calibration")
            if not (isinstance(cal, dict) and "scale" in cal):
                cal = None
            try:
                classifier = AnomalyClassifier(models, {k: v["floor"] for k, v in manifest["classes"].items()
                                                        if v.get("floor") is not None}, cal,
                                               scored_rows=(manifest.get("window") or {}).get("scored_rows"))
            except DataError as e:
                raise ModelFileError(f"{path}/manifest.json: {e}") from e
        return cls(detectors, classifier, manifest)


def _calibrate(class_windows, class_params, classes_manifest, folds, seed, say, scored_rows=None):
    """Cross-fitted calibration and held-out floors (updates ``classes_manifest`` floors)."""
    from ..hmm import fit_algorithm1
    from .classifier import FALSE_POSITIVE, cross_fit_scores, fit_calibration, fit_false_alarm_confidence

    k = min(int(folds), min(len(v) for v in class_windows.values()))
    if k < 2:
        return {"skipped": f"a class has fewer than 2 windows for {folds}-fold cross-fitting"}
    say(f"classes: {k}-fold cross-fitting for the calibration")

    def fit(seqs, label, fold):
        return fit_algorithm1(seqs, class_params, k_splits=1, n_restarts=1,
                              seed=int(np.random.SeedSequence(int(seed), spawn_key=(8, fold)).generate_state(1)[0]))[0]

    S, y, labels, _ = cross_fit_scores(class_windows, fit, folds=k, seed=seed, scored_rows=scored_rows)
    cal = fit_calibration(S, y, labels)
    if FALSE_POSITIVE in labels and len(labels) > 1:         # how sure FP must be before the robot resumes
        tau, fa_info = fit_false_alarm_confidence(S, y, labels, cal)
        cal.info.update(fa_info)
        rule = fa_info["false_alarm_rule"]
        say(f"classes: resume on FP at posterior >= {tau:.2f} ({100 * rule['false_resume_rate']:.1f} % of held-out "
            f"anomalies would resume, {100 * rule['false_alarms_resumed']:.1f} % of false alarms do)")
    dim = next(iter(class_windows.values()))[0].shape[1]
    for yi, label in enumerate(labels):
        own = S[y == yi, yi]
        if np.isfinite(own).any():
            classes_manifest[label]["floor"] = AnomalyClassifier.floor_from_scores(own, dim)
            classes_manifest[label]["floor_from"] = "held-out windows"
    out = cal.to_dict()
    out["folds"] = k
    say(f"classes: held-out accuracy {100 * cal.info['heldout_accuracy_raw']:.1f} % plain, "
        f"{100 * cal.info['heldout_accuracy']:.1f} % calibrated")
    return out


def _sequences(path):
    from ..io import read_npz
    data = read_npz(path, what="dataset file")
    return [np.asarray(data[k], dtype=float) for k in sorted(data)]


def _dataset_record(dataset_dir, paths):
    """What a bundle was trained on: the dataset directory's name and a digest of its npz files.

    Not its absolute path: that is machine-specific and often a temporary directory that is
    gone.  The digest is sha256 over the sorted ``<file name> NUL <file sha256>`` lines, so the
    same files give the same digest wherever they are.
    """
    h = hashlib.sha256()
    for path in sorted(paths, key=os.path.basename):
        with open(path, "rb") as handle:
            h.update(f"{os.path.basename(path)}\0{sha256_bytes(handle.read())}\n".encode())
    return {"name": os.path.basename(os.path.normpath(os.path.abspath(dataset_dir))), "sha256": h.hexdigest()}


def train_bundle(dataset_dir, out_dir, hmm_params=None, rule=None, warmup=None, folds=None, restarts=None, seed=0,
                 min_nominal_runs=None, window=None, progress=None, gradient_window=None, class_hmm_params=None,
                 calibrate=True, class_fit_splits=None, detector_fit_splits=None, settings=None, score_lead=None):
    """Train per-node nominal detectors and per-class models from a DatasetWriter directory.

    Every argument left ``None`` comes from ``settings`` (an
    :class:`~.settings.IntrospectionSettings`; default ``config/introspection.yaml``):
    ``hmm_params`` overrides ``model.hmm`` for both model kinds, the detectors add
    ``model.detector_overrides``; ``rule`` is ``{"name": detector.rule}`` by default.

    Nodes with fewer than ``min_nominal_runs`` nominal sequences are skipped (and listed in
    the manifest's ``skipped``); at least one node or class must be trainable.
    ``gradient_window`` (s) is converted to steps with the dataset's feature rate.
    ``score_lead`` (s; default ``window.score_lead``, None = the whole window): the class models
    score a window's last ``post + score_lead`` seconds given the rows before (its floors and
    calibration are fitted on the same scores; the manifest's ``window.scored_rows``).
    ``class_hmm_params`` overrides ``hmm_params`` for the class models (default
    ``model.class_overrides``).  ``calibrate``: cross-fit the class models (``folds`` folds)
    and fit the classifier's :class:`~.classifier.Calibration` and open-set floors on the
    held-out scores (skipped, and said so in the manifest, when a class has fewer
    windows than folds).  ``class_fit_splits``: Algorithm 1 splits of the class fits.  1 (the
    default) fits each class on all its windows -- the procedure the calibration's fold fits use,
    and the better one on cross-fitted training windows (``bench/class_model_crossfit.py
    --k-splits 1 3``, docs/evaluation.md); ``folds`` keeps the paper's best of k splits, each
    fitted on (k-1)/k of the windows.  ``detector_fit_splits``: the same for the node models
    (default ``model.detector_fit_splits``, null = ``folds``: the paper's Algorithm 1).
    """
    from ..hmm import fit_algorithm1
    from .settings import IntrospectionSettings

    s = settings if settings is not None else IntrospectionSettings.load_default()
    m = s.model
    rule = {"name": s.detector.rule} if rule is None else rule
    warmup = s.detector.warmup if warmup is None else warmup
    gradient_window = s.detector.gradient_window if gradient_window is None else gradient_window
    window = (s.window.pre, s.window.post) if window is None else window
    score_lead = s.window.score_lead if score_lead is None else score_lead
    if score_lead is not None and not (isinstance(score_lead, (int, float)) and not isinstance(score_lead, bool)
                                       and 0 <= score_lead <= float(window[0])):
        raise DataError(f"score_lead must be a number of seconds in [0, window pre = {window[0]}], got {score_lead!r}")
    folds = m.folds if folds is None else folds
    restarts = m.restarts if restarts is None else restarts
    min_nominal_runs = m.min_nominal_runs if min_nominal_runs is None else min_nominal_runs
    class_fit_splits = m.class_fit_splits if class_fit_splits is None else class_fit_splits
    if detector_fit_splits is None:
        detector_fit_splits = folds if m.detector_fit_splits is None else m.detector_fit_splits
    for name, v in (("class_fit_splits", class_fit_splits), ("detector_fit_splits", detector_fit_splits)):
        if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
            raise DataError(f"{name} must be an integer >= 1, got {v!r}")

    params = dict(m.hmm, **(hmm_params or {}))
    detector_params = m.detector_params(params)
    class_params = m.class_params(params, class_hmm_params)
    rule_obj = rule_from_dict(rule)
    say = progress or (lambda *_: None)
    nominal, anomaly = _dataset_files(dataset_dir)
    manifest = {"schema_version": BUNDLE_SCHEMA_VERSION, "hmm": params, "detector_hmm": detector_params, "class_hmm": class_params,
                "rule": rule_obj.to_dict(),
                "class_fit": {"k_splits": class_fit_splits, "restarts": restarts},
                "detector_fit": {"k_splits": detector_fit_splits, "restarts": restarts},
                "window": {"pre": window[0], "post": window[1]}, "nodes": {}, "classes": {}, "skipped": {},
                "dataset": _dataset_record(dataset_dir, [p for _, p in nominal] + [p for _, p in anomaly])}
    dims = set()
    ds_manifest = os.path.join(dataset_dir, "manifest.json")
    rate = s.features.rate          # a dataset without a manifest: the configured rate
    if os.path.exists(ds_manifest):
        dsm = read_json(ds_manifest, "dataset manifest")
        manifest["features"] = dsm.get("features")
        rate = float(dsm.get("rate", rate))
    if not (isinstance(gradient_window, (int, float)) and 0 <= gradient_window <= 2.0):
        raise DataError(f"gradient_window must be in [0, 2] s, got {gradient_window!r}")
    win_steps = max(1, int(round(float(gradient_window) * rate)))
    manifest["gradient_window"] = {"seconds": float(gradient_window), "steps": win_steps, "rate": rate}
    scored_rows = None if score_lead is None else int(round((float(window[1]) + float(score_lead)) * rate)) + 1
    manifest["window"].update(score_lead=None if score_lead is None else float(score_lead), scored_rows=scored_rows)
    with atomic_directory(out_dir, marker="manifest.json") as tmp:
        for node_id, path in nominal:
            seqs = _sequences(path)
            dims.update(s.shape[1] for s in seqs)
            if len(seqs) < min_nominal_runs:
                manifest["skipped"][f"node_{node_id}"] = f"{len(seqs)} nominal runs < {min_nominal_runs}"
                continue
            say(f"node {node_id}: fitting on {len(seqs)} nominal runs")
            model, report = fit_algorithm1(seqs, detector_params, k_splits=detector_fit_splits, n_restarts=restarts,
                                           seed=seed)
            det = ForwardGradientDetector.fit(model, seqs, rule_obj, warmup, min_runs=min_nominal_runs,
                                              window=win_steps)
            rel = os.path.join("nodes", f"node_{node_id}")
            model.save(os.path.join(tmp, rel), atomic=False)    # the bundle is swapped in as a whole
            manifest["nodes"][str(node_id)] = {"dir": rel, "threshold": det.threshold, "warmup": warmup,
                                               "gradient_window_steps": win_steps,
                                               "runs": len(seqs), "states": int(model.n_states_)}
            if det.nominal_range is not None:       # the paper's rule's inputs: relaxed() re-applies it
                manifest["nodes"][str(node_id)]["gradient_range"] = list(det.nominal_range)
        class_windows = {}
        for label, path in anomaly:
            seqs = _sequences(path)
            dims.update(s.shape[1] for s in seqs)
            if len(seqs) < 2:
                manifest["skipped"][label] = f"{len(seqs)} windows < 2"
                continue
            class_windows[label] = seqs
            say(f"class {label}: fitting on {len(seqs)} windows")
            model, report = fit_algorithm1(seqs, class_params, k_splits=min(class_fit_splits, len(seqs)),
                                           n_restarts=restarts, seed=seed)
            rel = os.path.join("classes", label)
            model.save(os.path.join(tmp, rel), atomic=False)
            manifest["classes"][label] = {"dir": rel, "windows": len(seqs), "states": int(model.n_states_),
                                          "floor": AnomalyClassifier.floor_from_training(model, seqs, scored_rows),
                                          "floor_from": "training windows"}
        if calibrate and len(class_windows) >= 2:
            manifest["calibration"] = _calibrate(class_windows, class_params, manifest["classes"], folds, seed,
                                                 say, scored_rows)
        elif class_windows:
            manifest["calibration"] = {"skipped": "calibration off" if not calibrate else "fewer than 2 classes"}
        if not manifest["nodes"] and not manifest["classes"]:
            raise DataError(f"{dataset_dir}: nothing to train (skipped: {manifest['skipped']})")
        if len(dims) != 1:
            raise DataError(f"{dataset_dir}: sequences disagree on the feature dimension: {sorted(dims)}")
        manifest["dim"] = dims.pop()
        write_json(os.path.join(tmp, "manifest.json"), manifest)
    return manifest


_NOMINAL_RE = re.compile(r"^nominal_node_(\d+)\.npz$")
_ANOMALY_RE = re.compile(r"^anomaly_(.+)\.npz$")


def _dataset_files(dataset_dir):
    """``([(node id, path)], [(label, path)])`` of a dataset directory, sorted as before;
    :class:`DataError` if the directory is missing or a file name does not parse."""
    if not os.path.exists(dataset_dir):
        raise DataError(f"dataset directory not found: {dataset_dir}")
    if not os.path.isdir(dataset_dir):
        raise DataError(f"dataset {dataset_dir} is not a directory (expected a directory of "
                        f"nominal_node_<id>.npz and anomaly_<LABEL>.npz files)")
    nominal, anomaly = [], []
    for path in sorted(glob.glob(os.path.join(dataset_dir, "nominal_node_*.npz"))):
        m = _NOMINAL_RE.match(os.path.basename(path))
        if m is None:
            raise DataError(f"dataset file {path}: expected a name nominal_node_<integer node id>.npz, "
                            f"got {os.path.basename(path)!r}")
        nominal.append((int(m.group(1)), path))
    for path in sorted(glob.glob(os.path.join(dataset_dir, "anomaly_*.npz"))):
        anomaly.append((_ANOMALY_RE.match(os.path.basename(path)).group(1), path))
    return nominal, anomaly
