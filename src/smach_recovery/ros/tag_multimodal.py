"""The original stack's ``/tag_multimodal`` recordings -> ``tag_<k>.npz`` per skill tag.

``birl_baxter_tasks/Tag_MultiModal`` messages are read from the message definitions
stored in the bag (no birl/baxter packages needed); their twist and wrench become the
features of :func:`tag_multimodal_spec`, and every run of one skill tag a sequence
(:func:`import_tag_multimodal`, which also writes ``manifest.json``).
"""

import os
import re
import time

import numpy as np
import rosbag

from ..errors import DataError, SmachRecoveryError
from ..introspection.dataset import align_tags
from ..introspection.features import Components, FeatureSpec, Norm
from ..introspection.resample import accept_mask
from ..io import atomic_directory, write_json, write_npz
from .bag_reading import open_bag, topic_types
from .trial_extract import features_from_streams

__all__ = ["TAG_MULTIMODAL_TOPIC", "TAG_MULTIMODAL_TYPE", "IMPORT_SCHEMA_VERSION", "tag_multimodal_spec",
           "read_tag_multimodal", "tag_segments", "import_tag_multimodal", "spread_repeated_stamps",
           "REPEATED_STAMPS_RULE"]

TAG_MULTIMODAL_TOPIC = "/tag_multimodal"
TAG_MULTIMODAL_TYPE = "birl_baxter_tasks/Tag_MultiModal"
IMPORT_SCHEMA_VERSION = 1


def tag_multimodal_spec(rate=100.0):
    """Force, torque, linear and angular velocity plus their norms (D = 16, the paper's
    features without the tactile block: these recordings have no tactile sensor)."""
    sig = ("force", "torque", "linear_velocity", "angular_velocity")
    return FeatureSpec(blocks=[Components(s) for s in sig] + [Norm(s) for s in sig], rate=rate,
                       tare_seconds=0.0)      # the original stack used its FT readings as recorded


def _read_messages(bag, topic):
    """Messages of ``topic`` (in the bag's receive order) as objects of classes that rosbag
    generates (genpy.dynamic) from the definitions stored in the bag's connection headers: the
    original packages (birl_baxter_tasks, baxter_core_msgs) need not be installed.  (``raw=True``
    would not help if that failed: this rosbag builds the class for raw reads too.)"""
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
    topics = topic_types(bag)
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


#: what the import does with messages that share a header stamp (kept in the manifest)
REPEATED_STAMPS_RULE = ("messages sharing a header stamp are real samples (the original stack stamped at "
                        "0.02 s, two or three messages per stamp): kept in the bag's receive order and "
                        "spread evenly over the interval to the next distinct stamp")


def spread_repeated_stamps(t):
    """Stamps with every run of equal consecutive stamps ``s`` (``n`` messages, next distinct stamp
    ``s'``) spread to ``s + k (s' - s) / n``, k = 0..n-1 (the last run uses the median step between
    distinct stamps); the order of the messages is kept.  Returns ``(stamps, n_restamped)``.
    Non-finite or backward stamps are left as they are (the import drops them, and says so)."""
    t = np.asarray(t, dtype=np.float64).copy()
    n = len(t)
    if n < 2:
        return t, 0
    starts = np.flatnonzero(np.concatenate([[True], t[1:] != t[:-1]]))
    ends = np.concatenate([starts[1:], [n]])
    distinct = t[starts]
    steps = np.diff(distinct)
    steps = steps[np.isfinite(steps) & (steps > 0)]
    default = float(np.median(steps)) if len(steps) else 0.0
    restamped = 0
    for j, (a, b) in enumerate(zip(starts, ends)):
        if b - a < 2 or not np.isfinite(t[a]):
            continue
        nxt = t[b] if b < n else t[a] + default
        gap = nxt - t[a] if np.isfinite(nxt) and nxt > t[a] else default
        if gap <= 0:
            continue
        t[a:b] = t[a] + gap * np.arange(b - a) / (b - a)
        restamped += int(b - a - 1)
    return t, restamped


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
    log = log or (lambda *_a, **_k: None)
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
            # rosbag reads in receive order: messages sharing a stamp keep it, spread over the stamp's interval
            t, rec["restamped_messages"] = spread_repeated_stamps(t)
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
            + (f"; {rec['restamped_messages']} messages shared a stamp (kept, spread)"
               if rec["restamped_messages"] else "")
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
            "repeated_stamps": REPEATED_STAMPS_RULE,
            "rate": 100.0 if rate is None else float(rate),
            "features": spec.to_dict(),
            "tags": {"0": "idle", "-1": "anomaly handling", "-2": "rollback", "-3": "human demonstration",
                     ">0": "skill id", ">=1000": "recovery skill"},
            "files": files, "bags": bag_recs,
            "summary": {"bags": len(bags), "bags_used": sum(r.get("status") == "used" for r in bag_recs),
                        "bags_failed": sum(r.get("status") == "failed" for r in bag_recs),
                        "restamped_messages": sum(r.get("restamped_messages", 0) for r in bag_recs),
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
