"""The Appendix-B dataset from our kitting trials: trial folders -> feature rows -> dataset files.

A trial folder ``experiment_at_<time>/`` holds ``record.bag`` (our topics, :mod:`.names`;
read by :mod:`.bag_reading`) and ``anomaly_labels.txt``.  :func:`extract_trials` turns
them into aligned feature rows (:mod:`smach_recovery.introspection.features`, through
:func:`features_from_streams`), a skill tag per row and the anomaly stamps, written by
:class:`~smach_recovery.introspection.dataset.DatasetWriter` (``nominal_node_<id>.npz``,
``anomaly_<LABEL>.npz``, ``manifest.json``).
"""

import os
import time

import numpy as np

from ..errors import DataError, SmachRecoveryError
from ..introspection.dataset import DatasetWriter, align_tags, read_anomaly_labels
from ..introspection.features import FeatureStream, default_spec
from ..io import atomic_directory, write_json
from . import names
from .bag_reading import STREAM_TOPIC, open_bag, read_trial_streams

__all__ = ["TRIAL_BAG", "TRIAL_LABELS", "trial_bag_path", "find_trials", "features_from_streams",
           "extract_trials"]

TRIAL_BAG = "record.bag"
TRIAL_LABELS = "anomaly_labels.txt"


def trial_bag_path(trial_dir):
    """``record.bag`` of a trial folder, else ``record.bag.active`` (interrupted), else None."""
    for name in (TRIAL_BAG, TRIAL_BAG + ".active"):
        p = os.path.join(trial_dir, name)
        if os.path.isfile(p):
            return p
    return None


def find_trials(paths):
    """Expand the command-line paths: a trial folder is used as is; a folder without a bag
    whose sub-folders are trials (e.g. a session holding ``experiment_at_*``) is replaced
    by those, sorted.  Anything else is returned too (and reported as unreadable later)."""
    out = []
    for p in paths:
        p = os.path.normpath(p)
        if os.path.isdir(p) and trial_bag_path(p) is None:
            subs = sorted(os.path.join(p, d) for d in os.listdir(p)
                          if os.path.isdir(os.path.join(p, d)) and trial_bag_path(os.path.join(p, d)))
            if subs:
                out.extend(subs)
                continue
        out.append(p)
    return out


def features_from_streams(spec, streams, chunk_seconds=1.0):
    """Feature rows of whole recordings through :class:`FeatureStream`, fed in time-ordered
    chunks of ``chunk_seconds``.  Identical (bit for bit) to
    :func:`~smach_recovery.introspection.features.compute_features` — the pipeline is
    chunk-invariant — but a recording longer than ``spec.max_buffer_seconds`` does not
    overflow the per-stream buffers.  Returns ``(rows, stats)``."""
    fs = FeatureStream(spec)
    needed = fs.spec.streams
    missing = [s for s in needed if s not in streams or len(streams[s][0]) == 0]
    if missing:
        raise DataError(f"the feature spec needs streams {list(needed)}; no samples for {missing} "
                        f"(topics {[STREAM_TOPIC.get(s, s) for s in missing]})")
    t_lo = min(float(np.nanmin(streams[s][0])) for s in needed)
    t_hi = max(float(np.nanmax(streams[s][0])) for s in needed)
    if not (np.isfinite(t_lo) and np.isfinite(t_hi)):
        raise DataError("stream stamps are not finite")
    # chunk boundaries by sample index: stream order is kept (the pipeline drops samples that
    # are not later than their predecessor, exactly as the online node does)
    bounds = np.arange(t_lo + chunk_seconds, t_hi + chunk_seconds, chunk_seconds)
    # running max of the stamps: chunk ends by stamp while the recording order is kept (a sample
    # not later than its predecessor is dropped by the pipeline, exactly as in the online node)
    runmax = {s: np.maximum.accumulate(np.where(np.isfinite(streams[s][0]), streams[s][0], -np.inf))
              for s in needed}
    pos = {s: 0 for s in needed}
    ts, xs = [], []
    push = {"endpoint": fs.push_endpoint, "wrench": fs.push_wrench, "tactile": fs.push_tactile,
            "dynamic": fs.push_dynamic}
    for b in list(bounds) + [np.inf]:
        for s in needed:
            a = pos[s]
            e = len(runmax[s]) if b == np.inf else max(a, int(np.searchsorted(runmax[s], b, side="left")))
            if e > a:
                push[s](*(x[a:e] for x in streams[s]))
                pos[s] = e
        rows = fs.poll()
        if len(rows.t):
            ts.append(rows.t)
            xs.append(rows.X)
    t = np.concatenate(ts) if ts else np.empty(0)
    X = np.concatenate(xs, axis=0) if xs else np.empty((0, fs.spec.dim))
    return (t, X), fs.stats


def _trial_name(trial_dir):
    return os.path.basename(os.path.normpath(trial_dir))


def extract_trials(trial_dirs, out_dir, spec=None, pre=None, post=None, min_gap=1.0, precursor="raw",
                   log=print, progress_every=100000):
    """Extract the Appendix-B dataset from trial folders into ``out_dir``.

    A trial that cannot be used (no bag, unreadable bag, missing labels or topics,
    label/stamp counts that differ) is reported through ``log`` and recorded in the
    manifest; the others are processed.  Returns the manifest dict (also written as
    ``out_dir/manifest.json``), with ``failed_trials`` and per-trial ``bag`` notes added.
    ``spec`` (default :func:`default_spec`), ``pre``, ``post``: default from the settings file.
    """
    if pre is None or post is None:
        from ..introspection.settings import IntrospectionSettings
        window = IntrospectionSettings.load_default().window
        pre = window.pre if pre is None else pre
        post = window.post if post is None else post
    spec = default_spec() if spec is None else spec
    log = log or (lambda *_a, **_k: None)
    writer = DatasetWriter(spec.feature_names, spec.rate, pre=pre, post=post, min_gap=min_gap,
                           precursor=precursor, features=spec.to_dict())
    failed = []
    trials = find_trials(trial_dirs)
    t_start = time.monotonic()
    for i, trial_dir in enumerate(trials, 1):
        name = _trial_name(trial_dir)
        head = f"[{i}/{len(trials)}] {name}"
        try:
            rec = _extract_one(writer, trial_dir, spec, head, log, progress_every)
        except SmachRecoveryError as exc:
            failed.append({"trial": name, "source": trial_dir, "status": "failed", "reason": str(exc)})
            log(f"{head}: FAILED: {exc}")
            continue
        if rec["status"] == "used":
            per_label = {}
            for a in rec["anomalies"]:
                per_label[a["label"]] = per_label.get(a["label"], 0) + 1
            nodes = sorted({s["node"] for s in rec["nominal"]})
            skipped = f", {len(rec['skipped_anomalies'])} skipped" if rec["skipped_anomalies"] else ""
            log(f"{head}: used: {rec['rows']} rows, {rec['raw_anomaly_stamps']} anomaly signals -> "
                f"{len(rec['anomaly_stamps'])} anomalies, windows {per_label or '{}'}{skipped}; "
                f"{len(rec['nominal'])} nominal segments (nodes {nodes}), "
                f"{len(rec['dropped_nominal'])} left out")
            for s in rec["skipped_anomalies"]:
                log(f"    skipped window {s['label']} at {s['stamp']:.3f}: {s['reason']}")
        else:
            log(f"{head}: DISCARDED: {rec['reason']}")
    with atomic_directory(out_dir, marker="manifest.json") as tmp:   # replaced as one unit
        manifest = writer.write(tmp, atomic=False)
        manifest["failed_trials"] = failed
        s = manifest["summary"]
        s["trials_failed"] = len(failed)
        s["trials_total"] = len(trials)
        s["anomaly_windows"] = {f["label"]: f["sequences"] for f in manifest["files"].values()
                                if f["kind"] == "anomaly"}
        s["nominal_segments"] = {str(f["node"]): f["sequences"] for f in manifest["files"].values()
                                 if f["kind"] == "nominal"}
        write_json(os.path.join(tmp, "manifest.json"), manifest)
    log(f"total: {len(trials)} trials: {s['trials_used']} used, {s['trials_discarded']} discarded, "
        f"{len(failed)} failed; anomaly windows {s['anomaly_windows'] or '{}'}; nominal segments per "
        f"node {s['nominal_segments'] or '{}'}; {time.monotonic() - t_start:.1f} s -> {out_dir}")
    return manifest


def _extract_one(writer, trial_dir, spec, head, log, progress_every):
    if not os.path.isdir(trial_dir):
        raise DataError(f"trial folder not found: {trial_dir}")
    bag_path = trial_bag_path(trial_dir)
    if bag_path is None:
        raise DataError(f"no {TRIAL_BAG} (nor {TRIAL_BAG}.active) in {trial_dir}")
    labels = read_anomaly_labels(os.path.join(trial_dir, TRIAL_LABELS))
    size = os.path.getsize(bag_path)
    log(f"{head}: reading {os.path.basename(bag_path)} ({size / 1e6:.1f} MB)")

    def progress(n, total):
        log(f"{head}:   {n}/{total} messages")

    with open_bag(bag_path) as (bag, note):
        if note:
            log(f"{head}: note: {note}")
        streams = read_trial_streams(bag, progress=progress, every=progress_every)
    for topic in (names.SKILL_TAG,):
        if topic not in streams["topics"]:
            raise DataError(f"bag {bag_path} has no topic {topic}; it has {sorted(streams['topics'])}")
    (t, X), stats = features_from_streams(spec, streams)
    tag_t, tag_v = streams["tag"]
    tags = align_tags(tag_t, tag_v, t)
    bag_info = {"path": bag_path, "messages": streams["messages"], "note": note,
                "malformed_tactile": streams["malformed"],  # static or dynamic
                "samples": {s: int(len(streams[s][0])) for s in spec.streams},
                "feature_stats": stats}
    dropped = {s: {k: v for k, v in st.items() if v} for s, st in stats.items()
               if isinstance(st, dict) and any(st.get(k) for k in ("dropped_nonfinite",
                                                                    "dropped_out_of_order",
                                                                    "dropped_late", "overflow"))}
    if dropped:
        log(f"{head}: note: samples dropped by the feature pipeline: {dropped}")
    if len(t) < 2:
        raise DataError(f"bag {bag_path} yields {len(t)} feature rows (streams do not overlap?)")
    rec = writer.add_trial(trial_dir, t, X, tags, streams["anomaly"], labels, source=trial_dir)
    rec["bag"] = bag_info
    return rec
