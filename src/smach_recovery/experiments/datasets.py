"""Training datasets of the evaluation: ``DatasetWriter`` files from trial records."""

import os

import numpy as np

from ..io import write_json
from .runner import LEGACY_TRIAL_RATE

__all__ = ["build_dataset", "load_sequences", "pre_post"]


def pre_post(window):
    """``w`` or ``(pre, post)`` -> ``(pre, post)`` floats."""
    if isinstance(window, (list, tuple)):
        return float(window[0]), float(window[1])
    return float(window), float(window)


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
    pre, post = pre_post(window)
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


def load_sequences(path):
    from ..io import read_npz
    if not os.path.exists(path):
        return []
    data = read_npz(path, "dataset file")
    return [np.asarray(data[k], float) for k in sorted(data)]


_load_sequences = load_sequences
