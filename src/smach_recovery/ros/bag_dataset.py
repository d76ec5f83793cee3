"""Datasets from rosbags: our kitting trials (Appendix B) and the original stack's recordings.

Needs the ``rosbag`` Python library (Debian's python3-rosbag), never a roscore.

* :func:`extract_trials` — trial folders ``experiment_at_<time>/`` holding ``record.bag``
  (our topics, :mod:`.names`) and ``anomaly_labels.txt`` -> aligned feature rows
  (:mod:`smach_recovery.introspection.features`), skill tag per row, anomaly stamps ->
  :class:`~smach_recovery.introspection.dataset.DatasetWriter` (``nominal_node_<id>.npz``,
  ``anomaly_<LABEL>.npz``, ``manifest.json``).
* :func:`import_tag_multimodal` — the original stack's ``/tag_multimodal`` bags
  (``birl_baxter_tasks/Tag_MultiModal``), read from the message definitions stored in the
  bag (no birl/baxter packages needed) -> ``tag_<k>.npz`` per skill tag + ``manifest.json``.

An interrupted recording (``record.bag.active``, or a bag whose index was cut off) is
reindexed on a temporary copy (the original is never modified); what the chunks still
hold is used, and the note is recorded.
"""

import contextlib
import os
import shutil
import tempfile
import time

import numpy as np
import rosbag

from ..errors import DataError, SmachRecoveryError
from ..introspection.dataset import DatasetWriter, align_tags, read_anomaly_labels
from ..introspection.features import Components, FeatureSpec, FeatureStream, Norm, default_spec
from ..introspection.resample import accept_mask
from ..io import atomic_directory, write_json, write_npz
from . import names

__all__ = [
    "TRIAL_BAG",
    "TRIAL_LABELS",
    "TAG_MULTIMODAL_TOPIC",
    "TAG_MULTIMODAL_TYPE",
    "IMPORT_SCHEMA_VERSION",
    "open_bag",
    "find_trials",
    "trial_bag_path",
    "read_trial_streams",
    "features_from_streams",
    "extract_trials",
    "tag_multimodal_spec",
    "read_tag_multimodal",
    "tag_segments",
    "import_tag_multimodal",
]

TRIAL_BAG = "record.bag"
TRIAL_LABELS = "anomaly_labels.txt"
TAG_MULTIMODAL_TOPIC = "/tag_multimodal"
TAG_MULTIMODAL_TYPE = "birl_baxter_tasks/Tag_MultiModal"
IMPORT_SCHEMA_VERSION = 1

_TRIAL_TOPICS = (names.ENDPOINT_STATE, names.WRENCH, names.TACTILE_STATIC, names.TACTILE_DYNAMIC,
                 names.SKILL_TAG, names.ANOMALY_SIGNAL)
_STREAM_TOPIC = {"endpoint": names.ENDPOINT_STATE, "wrench": names.WRENCH,
                 "tactile": names.TACTILE_STATIC, "dynamic": names.TACTILE_DYNAMIC}


def _quiet(*_a, **_k):
    pass


# --------------------------------------------------------------------------- bags
@contextlib.contextmanager
def open_bag(path):
    """Open a bag for reading; yields ``(bag, note)``.

    An unindexed bag (recording interrupted: ``*.bag.active``, or its index cut off) is
    copied to a temporary directory, reindexed there and opened from the copy; ``note``
    then says so and how many messages were recovered (``None`` for a healthy bag).
    Raises :class:`DataError` naming the file and the cause if the bag cannot be read.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise DataError(f"bag not found: {path}")
    tmpdir = None
    try:
        try:
            bag = rosbag.Bag(path, "r")
            note = None
        except rosbag.ROSBagUnindexedException:
            tmpdir = tempfile.mkdtemp(prefix="sr_reindex_")
            bag, note = _reindexed_copy(path, tmpdir)
        except (rosbag.ROSBagException, OSError, ValueError, EOFError) as exc:
            raise DataError(f"cannot read bag {path}: {type(exc).__name__}: {exc}") from None
        with bag:
            yield bag, note
    finally:
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)


def _reindexed_copy(path, tmpdir):
    copy = os.path.join(tmpdir, "reindexed.bag")
    try:
        shutil.copyfile(path, copy)
        with rosbag.Bag(copy, "a", allow_unindexed=True) as bag:
            for _pos in bag.reindex():
                pass
        bag = rosbag.Bag(copy, "r")
    except (rosbag.ROSBagException, OSError, ValueError, EOFError, KeyError) as exc:
        raise DataError(f"cannot read bag {path}: it is unindexed (recording interrupted?) and "
                        f"reindexing a temporary copy failed: {type(exc).__name__}: {exc}") from None
    n = bag.get_message_count()
    if n == 0:
        bag.close()
        raise DataError(f"cannot read bag {path}: it is unindexed (recording interrupted?) and no "
                        "complete message could be recovered from it")
    return bag, (f"unindexed bag (interrupted recording?): reindexed a temporary copy, "
                 f"{n} messages recovered")


def _topic_types(bag):
    return {t: info.msg_type for t, info in bag.get_type_and_topic_info().topics.items()}


# ------------------------------------------------------------------------- trials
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


def _stamp(msg):
    return msg.header.stamp.to_sec()


class _Rows:
    """A float64 (n, width) array filled row by row; preallocated from the bag's per-topic message
    count (memory ~ 8 bytes per value, not a Python tuple per message), grown if it is exceeded."""

    def __init__(self, capacity, width):
        self.a = np.empty((max(int(capacity), 16), width), dtype=np.float64)
        self.n = 0

    def next(self):
        if self.n == len(self.a):
            self.a = np.concatenate([self.a, np.empty_like(self.a)], axis=0)
        self.n += 1
        return self.a[self.n - 1]

    def get(self):
        return self.a[:self.n]


def read_trial_streams(bag, progress=None, every=100000):
    """The raw streams of one trial bag, by header stamp, in recording order.

    Returns a dict: ``endpoint`` ``(t, pose (n,7) [x y z qw qx qy qz], twist (n,6),
    wrench (n,6))``, ``wrench`` ``(t, (m,6))``, ``tactile`` ``(t, (k,56))`` (finger-major),
    ``dynamic`` ``(t, (j,2))``, ``tag`` ``(t, tags)``, ``anomaly`` stamps, ``malformed``
    (tactile messages without 2 x 28 taxels or 2 dynamic readings, skipped), ``messages``
    (read), ``topics`` (present -> type).
    """
    info = bag.get_type_and_topic_info().topics
    topics = {t: i.msg_type for t, i in info.items()}
    count = {t: (info[t].message_count if t in info else 0) for t in _TRIAL_TOPICS}
    ep = _Rows(count[names.ENDPOINT_STATE], 20)          # stamp + pose 7 + twist 6 + wrench 6
    w = _Rows(count[names.WRENCH], 7)                    # stamp + wrench 6
    tc = _Rows(count[names.TACTILE_STATIC], 57)          # stamp + 2 x 28 taxels
    dy = _Rows(count[names.TACTILE_DYNAMIC], 3)          # stamp + 2 fingers
    tag_t, tags, anomaly = [], [], []
    malformed = 0
    total = sum(count.values())
    n = 0
    for topic, msg, _bt in bag.read_messages(topics=list(_TRIAL_TOPICS)):
        n += 1
        if progress is not None and n % every == 0:
            progress(n, total)
        if topic == names.WRENCH:
            f, tq = msg.wrench.force, msg.wrench.torque
            w.next()[:] = (_stamp(msg), f.x, f.y, f.z, tq.x, tq.y, tq.z)
        elif topic == names.TACTILE_STATIC:
            if len(msg.taxels) != 2 or any(len(x.values) != 28 for x in msg.taxels):
                malformed += 1
                continue
            row = tc.next()
            row[0] = _stamp(msg)
            row[1:29] = msg.taxels[0].values
            row[29:57] = msg.taxels[1].values
        elif topic == names.TACTILE_DYNAMIC:
            if len(msg.data) != 2:
                malformed += 1
                continue
            dy.next()[:] = (_stamp(msg), msg.data[0].value, msg.data[1].value)
        elif topic == names.ENDPOINT_STATE:
            p, q = msg.pose.position, msg.pose.orientation
            lv, av = msg.twist.linear, msg.twist.angular
            f, tq = msg.wrench.force, msg.wrench.torque
            ep.next()[:] = (_stamp(msg), p.x, p.y, p.z, q.w, q.x, q.y, q.z, lv.x, lv.y, lv.z,
                            av.x, av.y, av.z, f.x, f.y, f.z, tq.x, tq.y, tq.z)
        elif topic == names.SKILL_TAG:
            tag_t.append(_stamp(msg))
            tags.append(int(msg.tag))
        elif topic == names.ANOMALY_SIGNAL:
            anomaly.append(_stamp(msg))
    E, W, C, D = ep.get(), w.get(), tc.get(), dy.get()
    return {
        "endpoint": (E[:, 0].copy(), E[:, 1:8], E[:, 8:14], E[:, 14:20]),
        "wrench": (W[:, 0].copy(), W[:, 1:7]),
        "tactile": (C[:, 0].copy(), C[:, 1:57]),
        "dynamic": (D[:, 0].copy(), D[:, 1:3]),
        "tag": (np.asarray(tag_t, dtype=np.float64), np.asarray(tags, dtype=np.int64)),
        "anomaly": np.asarray(anomaly, dtype=np.float64),
        "malformed": malformed, "messages": n, "topics": topics,
    }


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
                        f"(topics {[_STREAM_TOPIC.get(s, s) for s in missing]})")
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
    log = log or _quiet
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


# ------------------------------------------------------------ original recordings
def tag_multimodal_spec(rate=100.0):
    """Force, torque, linear and angular velocity plus their norms (D = 16, the paper's
    features without the tactile block: these recordings have no tactile sensor)."""
    sig = ("force", "torque", "linear_velocity", "angular_velocity")
    return FeatureSpec(blocks=[Components(s) for s in sig] + [Norm(s) for s in sig], rate=rate,
                       tare_seconds=0.0)      # the original stack used its FT readings as recorded


def _read_messages(bag, topic):
    """Messages of ``topic`` as objects of classes that rosbag generates (genpy.dynamic) from
    the definitions stored in the bag's connection headers: the original packages
    (birl_baxter_tasks, baxter_core_msgs) need not be installed.  (``raw=True`` would not
    help if that failed: this rosbag builds the class for raw reads too.)"""
    try:
        for _topic, msg, _t in bag.read_messages(topics=[topic]):
            yield msg
    except (rosbag.ROSBagException, ImportError, SyntaxError) as exc:
        raise DataError(f"cannot decode {topic} messages from the definition stored in the bag: "
                        f"{type(exc).__name__}: {exc}") from None


def read_tag_multimodal(bag, topic=TAG_MULTIMODAL_TOPIC):
    """``(t, twist (n,6), wrench (n,6), tag (n,))`` of a ``/tag_multimodal`` recording, in
    recording order; ``t`` is the message header stamp (falls back to the wrench_stamped,
    then the endpoint_state stamp when the outer header is zero)."""
    topics = _topic_types(bag)
    if topic not in topics:
        raise DataError(f"bag has no topic {topic}; it has {sorted(topics)}")
    if topics[topic] != TAG_MULTIMODAL_TYPE:
        raise DataError(f"{topic} has type {topics[topic]}, expected {TAG_MULTIMODAL_TYPE}")
    t, tw, wr, tag = [], [], [], []
    try:
        for msg in _read_messages(bag, topic):
            s = msg.header.stamp
            if s.secs == 0 and s.nsecs == 0:
                s = msg.wrench_stamped.header.stamp
                if s.secs == 0 and s.nsecs == 0:
                    s = msg.endpoint_state.header.stamp
            lv, av = msg.endpoint_state.twist.linear, msg.endpoint_state.twist.angular
            f, tq = msg.wrench_stamped.wrench.force, msg.wrench_stamped.wrench.torque
            t.append(s.to_sec())
            tw.append((lv.x, lv.y, lv.z, av.x, av.y, av.z))
            wr.append((f.x, f.y, f.z, tq.x, tq.y, tq.z))
            tag.append(int(msg.tag))
    except AttributeError as exc:
        raise DataError(f"{topic} messages do not have the Tag_MultiModal layout: {exc}") from None
    return (np.asarray(t, dtype=np.float64), np.asarray(tw, dtype=np.float64).reshape(-1, 6),
            np.asarray(wr, dtype=np.float64).reshape(-1, 6), np.asarray(tag, dtype=np.int64))


def tag_segments(tags):
    """Maximal runs of one tag: list of ``(tag, start, stop)`` (stop exclusive)."""
    tags = np.asarray(tags).reshape(-1)
    if len(tags) == 0:
        return []
    starts = np.flatnonzero(np.concatenate([[True], tags[1:] != tags[:-1]]))
    ends = np.concatenate([starts[1:], [len(tags)]])
    return [(int(tags[a]), int(a), int(b)) for a, b in zip(starts, ends)]


def _per_message_features(spec, twist, wrench):
    """The spec's blocks evaluated on each message (no resampling)."""
    n = len(twist)
    endpoint = np.concatenate([np.zeros((n, 7)), twist, np.zeros((n, 6))], axis=1)
    sampled = {"endpoint": endpoint, "wrench": wrench}
    return np.concatenate([b.compute(sampled) for b in spec.blocks], axis=1)


def _fmt_skipped(skipped):
    if not skipped:
        return "none"
    return ", ".join(f"tag {k}: {v['segments']} runs / {v['messages']} rows" for k, v in skipped.items())


def _safe_key(name):
    import re
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name)).strip("_") or "bag"


def import_tag_multimodal(bags, out_dir, rate=None, topic=TAG_MULTIMODAL_TOPIC, min_rows=2, log=print):
    """Convert original ``/tag_multimodal`` recordings into ``tag_<k>.npz`` per skill tag.

    ``rate=None`` (default): one feature row per message (the recordings are 100 Hz).
    ``rate=R``: resample both signals onto the absolute grid ``k / R`` with the feature
    pipeline's zero-order hold.  Runs of one tag ``> 0`` become sequences keyed
    ``<bagstem>_<k:03d>`` (k counts that tag's runs within the bag, so sorted keys are
    chronological); tags ``<= 0`` are skipped and counted; runs shorter than ``min_rows``
    are left out.  A bag that cannot be read is reported and skipped.  Returns the manifest.
    """
    log = log or _quiet
    spec = tag_multimodal_spec(100.0 if rate is None else rate)
    seqs = {}
    bag_recs = []
    seen = set()
    t_start = time.monotonic()
    for i, path in enumerate(bags, 1):
        stem = _safe_key(os.path.basename(path).split(".bag")[0])
        head = f"[{i}/{len(bags)}] {os.path.basename(path)}"
        rec = {"source": path, "stem": stem}
        try:
            if stem in seen:
                raise DataError(f"another bag already used the key stem {stem!r}; rename one")
            with open_bag(path) as (bag, note):
                if note:
                    log(f"{head}: note: {note}")
                    rec["note"] = note
                t, twist, wrench, tag = read_tag_multimodal(bag, topic)
            seen.add(stem)
            rec.update(_import_one(spec, rate, stem, t, twist, wrench, tag, min_rows, seqs))
        except SmachRecoveryError as exc:
            rec.update(status="failed", reason=str(exc))
            bag_recs.append(rec)
            log(f"{head}: FAILED: {exc}")
            continue
        bag_recs.append(rec)
        used = {}
        for s in rec["segments"]:
            used[s["tag"]] = used.get(s["tag"], 0) + 1
        log(f"{head}: {rec['messages']} messages, {rec['rows']} rows; segments per tag {used or '{}'}; "
            f"skipped (tag <= 0) {_fmt_skipped(rec['skipped_tags'])}"
            + (f"; dropped {rec['dropped_messages']} messages" if rec["dropped_messages"] else "")
            + (f"; {len(rec['short_segments'])} short segments left out" if rec["short_segments"] else ""))
    with atomic_directory(out_dir, marker="manifest.json") as tmp:   # replaced as one unit
        files = {}
        for k in sorted(seqs):
            name = f"tag_{k}.npz"
            files[name] = {"tag": k, "sequences": len(seqs[k]),
                           "sha256": write_npz(os.path.join(tmp, name), seqs[k])}
        skipped = {}
        for r in bag_recs:
            for k, v in r.get("skipped_tags", {}).items():
                d = skipped.setdefault(k, {"segments": 0, "messages": 0})
                d["segments"] += v["segments"]
                d["messages"] += v["messages"]
        manifest = {
            "schema_version": IMPORT_SCHEMA_VERSION,
            "kind": "tag_multimodal_import",
            "format": "one 2-D float64 array (T_i x D) per key; sequences in sorted key order",
            "source_topic": topic, "source_type": TAG_MULTIMODAL_TYPE,
            "feature_names": spec.feature_names, "dim": spec.dim,
            "alignment": "per_message" if rate is None else "zero_order_hold",
            "rate": 100.0 if rate is None else float(rate),
            "features": spec.to_dict(),
            "tags": {"0": "idle", "-1": "anomaly handling", "-2": "rollback", "-3": "human demonstration",
                     ">0": "skill id", ">=1000": "recovery skill"},
            "files": files, "bags": bag_recs,
            "summary": {"bags": len(bags), "bags_used": sum(r.get("status") == "used" for r in bag_recs),
                        "bags_failed": sum(r.get("status") == "failed" for r in bag_recs),
                        "sequences_per_tag": {str(k): len(v) for k, v in sorted(seqs.items())},
                        "skipped_tags": {str(k): v for k, v in sorted(skipped.items())}},
        }
        if rate is None:
            manifest["features"]["alignment"] = "per_message"
        write_json(os.path.join(tmp, "manifest.json"), manifest)
    s = manifest["summary"]
    log(f"total: {len(bags)} bags ({s['bags_failed']} failed); sequences per tag "
        f"{s['sequences_per_tag'] or '{}'}; skipped (tag <= 0) {_fmt_skipped(s['skipped_tags'])}; "
        f"{time.monotonic() - t_start:.1f} s -> {out_dir}")
    return manifest


def _import_one(spec, rate, stem, t, twist, wrench, tag, min_rows, seqs):
    n_msg = len(t)
    if n_msg == 0:
        raise DataError("no messages on the topic")
    if rate is None:
        keep, _nf, _ooo = accept_mask(t, np.concatenate([twist, wrench], axis=1), -np.inf)
        rt, X, rtag = t[keep], _per_message_features(spec, twist[keep], wrench[keep]), tag[keep]
        dropped = int(n_msg - keep.sum())
    else:
        z7, z6 = np.zeros((n_msg, 7)), np.zeros((n_msg, 6))
        streams = {"endpoint": (t, z7, twist, z6), "wrench": (t, wrench)}
        (rt, X), stats = features_from_streams(spec, streams)
        rtag = align_tags(t, tag, rt)
        dropped = int(sum(v for k, v in stats["wrench"].items() if k.startswith("dropped")))
    segments, short, skipped = [], [], {}
    counter = {}
    for k, a, b in tag_segments(rtag):
        if k <= 0:
            d = skipped.setdefault(k, {"segments": 0, "messages": 0})
            d["segments"] += 1
            d["messages"] += b - a
            continue
        if b - a < min_rows:
            short.append({"tag": k, "rows": b - a, "t_start": float(rt[a])})
            continue
        j = counter.get(k, 0)
        counter[k] = j + 1
        key = f"{stem}_{j:03d}"
        seqs.setdefault(k, {})[key] = X[a:b].copy()
        segments.append({"key": key, "tag": k, "file": f"tag_{k}.npz", "rows": b - a,
                         "t_start": float(rt[a]), "t_end": float(rt[b - 1])})
    return {"status": "used", "messages": n_msg, "rows": int(len(rt)), "dropped_messages": dropped,
            "t_start": float(rt[0]) if len(rt) else None, "t_end": float(rt[-1]) if len(rt) else None,
            "segments": segments, "short_segments": short,
            "skipped_tags": {str(k): v for k, v in sorted(skipped.items())}}
