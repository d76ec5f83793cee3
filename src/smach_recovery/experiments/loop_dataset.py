"""Class training windows recorded inside the recovery loop (flag -> hold -> ±window).

The class models classify windows the *running* loop cuts: centred on the detector's flag (not
on the true onset), the arm holding still from a few ms after the flag to the end of the
post-window.  Windows cut offline from trials without the loop (centred on the onset, the arm
moving on) look different, which costs accuracy inside the runs.  So the class training set is
recorded the way the paper's was, from the running stack:

* **anomaly trials** -- every entry of the ``exp3_wc`` scenario (the Exp. 3 cells plus WC on
  move-to-box), under the ``perfect`` modality so every recovery follows the true class; a
  flag's window is labelled with the true anomaly it caught (:func:`~.recovery_trials.true_label_of`).
  A flag with no true anomaly near it in an anomaly trial is left out: it comes from a
  recovery phase (a re-enactment from an unusual pose), not from a nominal execution, and the
  robot should not learn to ignore it.
* **nominal trials with false-alarm bait** -- anomalies off, FT noise bursts on (``glitch_rate``
  in ``config/mock_baxter.yaml``, :mod:`smach_recovery.sim.anomalies`; a sensor artefact like
  the torque transients of the real recordings' false positives -- not the co-worker's light
  brushes, which are contacts): every flag there is a false alarm, class ``FP``
  (:data:`~smach_recovery.introspection.classifier.FALSE_POSITIVE`, the real recordings'
  ``false_positive``), whose win the classifier answers ``unknown`` -- and the critic resumes.

World seeds come from their own SeedSequence branch (kinds 5 and 6), so a recording seed's
worlds are never the evaluation's (``evaluate recovery`` uses kinds 3 and 4).

:func:`record_loop_trials` runs (and caches) the trials; :func:`write_loop_dataset` writes a
dataset directory (``anomaly_<label>.npz`` + ``manifest.json``) that ``train_bundle`` reads.
"""

import os
from collections import Counter

import numpy as np

from ..errors import DataError
from ..introspection.classifier import FALSE_POSITIVE
from ..io import atomic_directory, read_json, read_npz, write_json, write_npz
from .plan import COWORKERS, trial_seed

__all__ = ["plan_loop_trials", "record_loop_trials", "write_loop_dataset", "DEFAULT_BAIT", "LOOP_KINDS"]

#: false-alarm bait of the nominal recording trials (FT noise bursts per s of a node)
DEFAULT_BAIT = 0.3
#: the SeedSequence kinds of the recording's world seeds (anomaly, nominal)
LOOP_KINDS = (5, 6)


def plan_loop_trials(seed, per_cell=12, nominal=24, bait=DEFAULT_BAIT):
    """Specs of the recording trials of ``seed``: ``per_cell`` per ``exp3_wc`` entry (every
    fourth at the node's second visit, two objects), ``nominal`` two-object nominal trials with
    ``bait``."""
    from ..sim.anomalies import SCENARIOS

    if int(per_cell) < 0 or int(nominal) < 0 or not (float(bait) >= 0):
        raise DataError(f"per_cell, nominal and bait must be >= 0, got {per_cell}, {nominal}, {bait}")
    specs = []
    for e, (label, node) in enumerate(SCENARIOS["exp3_wc"]):
        for i in range(int(per_cell)):
            visit = 1 if i % 4 == 3 else 0
            specs.append({"kind": "anomaly", "scenario_index": e, "label": label, "node": node, "visit": visit,
                          "objects": visit + 1, "coworker": i % len(COWORKERS),
                          "seed": trial_seed(seed, LOOP_KINDS[0], e * 1000 + i), "index": i,
                          "name": f"loop_{label}{node}_{i:03d}", "modality": "perfect", "resume": True})
    for i in range(int(nominal)):
        specs.append({"kind": "nominal", "scenario_index": -1, "label": None, "node": None, "visit": 0,
                      "objects": 2, "coworker": i % len(COWORKERS), "seed": trial_seed(seed, LOOP_KINDS[1], i),
                      "index": i, "name": f"loop_nominal_{i:03d}", "modality": "perfect", "resume": True,
                      "bait": float(bait), "bait_kinds": ["ft_glitch"]})
    return specs


def _paths(trials_dir, name):
    return os.path.join(trials_dir, f"{name}.json"), os.path.join(trials_dir, f"{name}.windows.npz")


def _job(spec, trials_dir, skills_dir, bundle_dir):
    from .recovery_eval import run_spec

    rec = run_spec(spec, skills_dir, bundle_dir, spec["index"], keep_windows=True)
    windows = rec.pop("windows")
    arrays = {}
    rec["windows"] = []
    for k, w in enumerate(windows):
        arrays[f"w{k:03d}_t"], arrays[f"w{k:03d}_X"] = np.asarray(w["t"], float), np.asarray(w["X"], float)
        rec["windows"].append({"key": f"w{k:03d}", "stamp": round(w["stamp"], 6), "node_id": w["node_id"],
                               "true_label": w["true_label"], "rows": int(len(w["t"]))})
    rec["spec"] = spec
    js, npz = _paths(trials_dir, spec["name"])
    write_npz(npz, arrays)            # first the arrays, then the record that says they are complete
    write_json(js, rec)
    return spec["name"], rec["wall_seconds"]


def _star(args):
    return _job(*args)


def _cached(trials_dir, spec):
    js, npz = _paths(trials_dir, spec["name"])
    if not (os.path.exists(js) and os.path.exists(npz)):
        return False
    try:
        return read_json(js, "loop trial").get("spec") == spec
    except Exception:                 # a broken cache file is simply re-run
        return False


def record_loop_trials(specs, trials_dir, skills_dir, bundle_dir, jobs=2, say=print):
    """Run the specs not cached in ``trials_dir`` (``jobs`` processes); returns the names."""
    from .recovery_eval import run_jobs

    os.makedirs(trials_dir, exist_ok=True)
    todo = [s for s in specs if not _cached(trials_dir, s)]
    say(f"loop trials: {len(specs) - len(todo)} cached, running {len(todo)} in {jobs} process(es)")
    run_jobs(_star, [(s, trials_dir, os.path.abspath(skills_dir), os.path.abspath(bundle_dir)) for s in todo],
             jobs, say, every=20)
    return [s["name"] for s in specs]


def window_label(kind, true_label):
    """The class a recorded window trains (None: left out, see the module docs)."""
    if true_label is not None:
        return str(true_label)
    return FALSE_POSITIVE if kind == "nominal" else None


def write_loop_dataset(trials_dirs, out_dir, min_rows=40, max_per_class=None, seed=0):
    """Write the class windows of every recorded trial in ``trials_dirs`` to ``out_dir``
    (atomically): ``anomaly_<label>.npz`` per class and ``manifest.json`` (rate, per-class
    counts, the windows left out and why).  ``max_per_class``: keep at most that many windows
    of a class (a seeded draw): the calibration learns class priors from the class sizes, and
    bait can raise more false alarms than the world has anomalies.  Returns the manifest."""
    per_class, left_out, rates, trials = {}, Counter(), [], 0
    for d in trials_dirs:
        names = sorted(f[:-len(".json")] for f in os.listdir(d) if f.endswith(".json"))
        for name in names:
            js, npz = _paths(d, name)
            if not os.path.exists(npz):
                continue
            rec = read_json(js, "loop trial")
            arrays = read_npz(npz, what="loop trial windows")
            trials += 1
            kind = rec["spec"]["kind"]
            for w in rec["windows"]:
                label = window_label(kind, w["true_label"])
                if label is None:
                    left_out["unlabelled flag in an anomaly trial (a recovery phase)"] += 1
                    continue
                t, X = arrays[f"{w['key']}_t"], arrays[f"{w['key']}_X"]
                if len(X) < int(min_rows):
                    left_out[f"shorter than {min_rows} rows"] += 1
                    continue
                if len(t) > 1:
                    rates.append(1.0 / float(np.median(np.diff(t))))
                per_class.setdefault(label, {})[f"{os.path.basename(os.path.normpath(d))}_{name}_{w['key']}"] = X
    if not per_class:
        raise DataError(f"no class windows in {list(trials_dirs)}: record trials first")
    recorded = {k: len(v) for k, v in per_class.items()}
    if max_per_class is not None:
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(9,)))
        for label in sorted(per_class):
            keys = sorted(per_class[label])
            if len(keys) > int(max_per_class):
                keep = set(keys[i] for i in rng.choice(len(keys), int(max_per_class), replace=False))
                per_class[label] = {k: v for k, v in per_class[label].items() if k in keep}
    dims = {X.shape[1] for c in per_class.values() for X in c.values()}
    if len(dims) != 1:
        raise DataError(f"windows disagree on the feature dimension: {sorted(dims)}")
    manifest = {"schema_version": 1, "source": "recorded inside the recovery loop (experiments/loop_dataset.py)",
                "format": "one 2-D float64 array (T_i x D) per key; sequences in sorted key order",
                "dim": dims.pop(), "rate": round(float(np.median(rates)), 6) if rates else None,
                "trials": trials, "recorded": recorded, "max_per_class": max_per_class, "files": {},
                "left_out": dict(left_out)}
    with atomic_directory(out_dir, marker="manifest.json") as tmp:
        for label, seqs in sorted(per_class.items()):
            name = f"anomaly_{label}.npz"
            manifest["files"][name] = {"kind": "anomaly", "label": label, "sequences": len(seqs),
                                       "sha256": write_npz(os.path.join(tmp, name), seqs)}
        write_json(os.path.join(tmp, "manifest.json"), manifest)
    return manifest
