"""Kitting-anomaly dataset extraction (paper, Appendix B), the part that needs no rosbag.

A trial is a folder ``experiment_at_<time>/`` with ``record.bag`` and
``anomaly_labels.txt`` (one label per line).  The bag reader (``smach_recovery.ros``)
turns the bag into aligned feature rows with :mod:`.features`, the skill tag per
row and the ``/anomaly_detection_signal`` stamps; everything after that is here:

1. :func:`dedupe_anomaly_stamps` — one anomaly may publish a burst of stamps.  The
   paper: "ignore a timestamp if its distance to its precursor is less than 1
   second".  *Precursor* is the previous **raw** stamp (default), so a burst of
   stamps each < 1 s apart collapses to its first stamp however long it lasts.
   ``precursor="kept"`` (distance to the previous kept stamp) is available but
   splits a long burst into one anomaly per second.
2. :func:`pair_labels` — stamps and labels are paired in order; a trial whose counts
   differ is discarded (the reason is returned, never guessed around).
3. :func:`cut_anomaly_windows` — rows within ``[stamp - pre, stamp + post]``
   (default ±2 s), per label.
4. :func:`nominal_segments` — maximal runs of one skill tag ``> 0`` (0 idle, < 0
   anomaly handling / rollback / demonstration); runs overlapping an anomaly
   window are not nominal and are left out.
5. :class:`DatasetWriter` — ``nominal_node_<id>.npz`` and ``anomaly_<LABEL>.npz`` in
   the issue-3 format (one 2-D float array ``T_i x D`` per key, sequences taken in
   sorted key order; keys ``<trial>_<k:03d>`` so sorted = chronological) and
   ``manifest.json`` (schema_version, feature names, rate, window, per-trial
   provenance, sha256 of every npz).
"""

import os
import re
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..errors import ConfigError, DataError
from ..io import atomic_directory, write_json, write_npz
from ..labels import ANOMALY_LABELS, LABEL_NAMES

__all__ = [
    "KNOWN_LABELS",
    "normalize_label",
    "parse_anomaly_labels",
    "read_anomaly_labels",
    "dedupe_anomaly_stamps",
    "pair_labels",
    "PairingResult",
    "AnomalyWindow",
    "cut_anomaly_windows",
    "align_tags",
    "nominal_segments",
    "DatasetWriter",
    "MANIFEST_SCHEMA_VERSION",
]

MANIFEST_SCHEMA_VERSION = 1
KNOWN_LABELS = ANOMALY_LABELS              # (the old name)
_ALIASES = {name: label for label, name in LABEL_NAMES.items()}


def normalize_label(label):
    """``'hc'``/``'human_collision'`` -> ``'HC'``; unknown labels are kept verbatim (stripped)."""
    text = str(label).strip()
    low = text.lower().replace(" ", "_").replace("-", "_")
    if text.upper() in KNOWN_LABELS:
        return text.upper()
    return _ALIASES.get(low, text)


def parse_anomaly_labels(text):
    """Labels of an ``anomaly_labels.txt`` (one per line; blank lines ignored)."""
    return [normalize_label(line) for line in text.splitlines() if line.strip()]


def read_anomaly_labels(path):
    try:
        with open(path, "r", encoding="utf-8") as handle:
            return parse_anomaly_labels(handle.read())
    except FileNotFoundError:
        raise DataError(f"anomaly label file not found: {path}") from None
    except UnicodeDecodeError as exc:
        raise DataError(f"anomaly label file {path} is not UTF-8 text: {exc}") from None


def dedupe_anomaly_stamps(stamps, min_gap=1.0, precursor="raw"):
    """Collapse bursts of anomaly-signal stamps.

    Stamps are sorted first.  A stamp is kept if it is the first, or if its distance
    to its precursor is ``>= min_gap`` seconds, where the precursor is the previous
    raw stamp (``precursor='raw'``, default: a burst of any length becomes one
    anomaly at the burst's first stamp) or the previous kept stamp
    (``precursor='kept'``).  Returns a float64 array.
    """
    s = np.sort(np.asarray(stamps, dtype=np.float64).reshape(-1))
    if not np.isfinite(s).all():
        raise DataError(f"dedupe_anomaly_stamps: stamps must be finite, got {s[~np.isfinite(s)][:5]}")
    if not min_gap >= 0:
        raise ConfigError(f"dedupe_anomaly_stamps: min_gap must be >= 0, got {min_gap!r}")
    if len(s) == 0:
        return s
    if precursor == "raw":
        keep = np.concatenate([[True], np.diff(s) >= min_gap])
        return s[keep]
    if precursor == "kept":
        kept = [s[0]]
        for v in s[1:]:
            if v - kept[-1] >= min_gap:
                kept.append(v)
        return np.asarray(kept)
    raise ConfigError(f"dedupe_anomaly_stamps: precursor must be 'raw' or 'kept', got {precursor!r}")


class PairingResult(NamedTuple):
    """``ok``; ``pairs`` [(stamp, label)] when ok; ``reason`` why not otherwise."""
    ok: bool
    pairs: list
    reason: str


def pair_labels(stamps, labels):
    """Pair deduplicated stamps with labels in order; counts must match."""
    stamps = [float(s) for s in np.asarray(stamps, dtype=np.float64).reshape(-1)]
    labels = [normalize_label(x) for x in labels]
    if len(stamps) != len(labels):
        return PairingResult(False, [], f"{len(stamps)} anomaly stamps (after de-duplication) but "
                                        f"{len(labels)} labels")
    return PairingResult(True, list(zip(stamps, labels)), "")


class AnomalyWindow(NamedTuple):
    label: str
    stamp: float
    t: np.ndarray
    X: np.ndarray
    node: int


def _check_seq(t, X, what):
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[0] != len(t):
        raise DataError(f"{what}: expected t (T,) and X (T, D), got {t.shape} and {X.shape}")
    if len(t) > 1 and not (np.diff(t) > 0).all():
        raise DataError(f"{what}: feature stamps must be strictly increasing")
    if not np.isfinite(X).all():
        raise DataError(f"{what}: X contains NaN or inf")
    return t, X


def cut_anomaly_windows(t, X, pairs, pre=2.0, post=2.0, tags=None, require_full=True):
    """Windows ``[stamp - pre, stamp + post]`` of an aligned feature sequence.

    ``pairs``: [(stamp, label)].  ``tags`` (T,) optional: the node active at the
    anomaly stamp is recorded.  ``require_full``: a window that runs past either end
    of the recording is skipped.  Returns ``(windows, skipped)`` with ``skipped`` a
    list of ``(stamp, label, reason)``.
    """
    t, X = _check_seq(t, X, "cut_anomaly_windows")
    if not (pre >= 0 and post >= 0):
        raise ConfigError(f"cut_anomaly_windows: pre and post must be >= 0, got {pre!r}, {post!r}")
    windows, skipped = [], []
    for stamp, label in pairs:
        lo, hi = stamp - pre, stamp + post
        if len(t) == 0 or (require_full and (lo < t[0] or hi > t[-1])):
            span = "empty sequence" if len(t) == 0 else f"data covers [{t[0]:.3f}, {t[-1]:.3f}]"
            skipped.append((stamp, label, f"window [{lo:.3f}, {hi:.3f}] not fully covered ({span})"))
            continue
        a = int(np.searchsorted(t, lo, side="left"))
        b = int(np.searchsorted(t, hi, side="right"))
        if b - a < 2:
            skipped.append((stamp, label, f"window [{lo:.3f}, {hi:.3f}] holds {b - a} rows"))
            continue
        node = 0
        if tags is not None:
            i = max(int(np.searchsorted(t, stamp, side="right")) - 1, 0)
            node = int(np.asarray(tags)[i])
        windows.append(AnomalyWindow(label, float(stamp), t[a:b].copy(), X[a:b].copy(), node))
    return windows, skipped


def align_tags(tag_t, tag_values, ticks, before=0):
    """Skill tag at each tick by zero-order hold (the alignment rule of :mod:`.features`);
    ticks before the first tag get ``before`` (idle)."""
    tag_t = np.asarray(tag_t, dtype=np.float64).reshape(-1)
    vals = np.asarray(tag_values).reshape(-1).astype(np.int64)
    if len(tag_t) != len(vals):
        raise DataError(f"align_tags: {len(tag_t)} stamps but {len(vals)} tag values")
    if len(tag_t) > 1 and (np.diff(tag_t) < 0).any():
        order = np.argsort(tag_t, kind="stable")
        tag_t, vals = tag_t[order], vals[order]
    idx = np.searchsorted(tag_t, np.asarray(ticks, dtype=np.float64), side="right") - 1
    out = np.full(len(idx), before, dtype=np.int64)
    ok = idx >= 0
    out[ok] = vals[idx[ok]]
    return out


def nominal_segments(t, X, tags, exclude=(), min_rows=2):
    """Maximal runs of one tag ``> 0`` as ``{node_id: [(t_seg, X_seg), ...]}``.

    ``exclude``: ``[(t_lo, t_hi)]`` intervals (anomaly windows); a run that overlaps
    one is left out.  Runs shorter than ``min_rows`` are left out.  Also returns
    the list of left-out runs ``(node, t0, t1, reason)``.
    """
    t, X = _check_seq(t, X, "nominal_segments")
    tags = np.asarray(tags).reshape(-1).astype(np.int64)
    if len(tags) != len(t):
        raise DataError(f"nominal_segments: {len(tags)} tags for {len(t)} rows")
    out, dropped = {}, []
    if len(t) == 0:
        return out, dropped
    starts = np.flatnonzero(np.concatenate([[True], tags[1:] != tags[:-1]]))
    ends = np.concatenate([starts[1:], [len(tags)]])
    for a, b in zip(starts, ends):
        node = int(tags[a])
        if node <= 0:
            continue
        t0, t1 = t[a], t[b - 1]
        if b - a < min_rows:
            dropped.append((node, float(t0), float(t1), f"only {b - a} rows"))
            continue
        hit = [(lo, hi) for lo, hi in exclude if lo <= t1 and hi >= t0]
        if hit:
            dropped.append((node, float(t0), float(t1), f"overlaps anomaly window [{hit[0][0]:.3f}, {hit[0][1]:.3f}]"))
            continue
        out.setdefault(node, []).append((t[a:b].copy(), X[a:b].copy()))
    return out, dropped


_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def _safe(name):
    return _SAFE.sub("_", str(name)).strip("_") or "unnamed"


@dataclass
class DatasetWriter:
    """Collect trials, then :meth:`write` the npz files and the manifest.

    Parameters
    ----------
    feature_names : list of D names (``FeatureSpec.feature_names``)
    rate : float, feature rate (Hz)
    pre, post : anomaly window (s)
    min_gap, precursor : stamp de-duplication (see :func:`dedupe_anomaly_stamps`)
    features : optional dict recorded verbatim in the manifest (``FeatureSpec.to_dict()``)
    nominal_after_anomaly : bool, default True
        Keep node executions that start after a trial's first anomaly as nominal.  Right
        for recordings where the robot recovered; trials *without* recovery (the batch
        evaluation) must say False, or a lifted-air grasp or a slipped object would be
        learned as nominal for the following skills.
    """
    feature_names: list
    rate: float
    pre: float = 2.0
    post: float = 2.0
    min_gap: float = 1.0
    precursor: str = "raw"
    features: dict = None
    nominal_after_anomaly: bool = True
    _nominal: dict = field(default_factory=dict, repr=False)
    _anomaly: dict = field(default_factory=dict, repr=False)
    _trials: list = field(default_factory=list, repr=False)

    def add_trial(self, name, t, X, tags, anomaly_stamps, labels, source=None):
        """Process one trial; returns its provenance record (``status`` 'used' or 'discarded')."""
        trial = _safe(os.path.basename(os.path.normpath(str(name))))
        t, X = _check_seq(t, X, f"trial {trial}")
        if X.shape[1] != len(self.feature_names):
            raise DataError(f"trial {trial}: rows have {X.shape[1]} columns, expected "
                            f"{len(self.feature_names)} ({self.feature_names[:3]}...)")
        if any(r["trial"] == trial for r in self._trials):
            raise DataError(f"trial {trial} added twice")
        raw = np.asarray(anomaly_stamps, dtype=np.float64).reshape(-1)
        stamps = dedupe_anomaly_stamps(raw, self.min_gap, self.precursor)
        rec = {"trial": trial, "source": source if source is not None else str(name),
               "rows": int(len(t)), "t_start": float(t[0]) if len(t) else None,
               "t_end": float(t[-1]) if len(t) else None, "raw_anomaly_stamps": int(len(raw)),
               "anomaly_stamps": [float(s) for s in stamps], "labels": [normalize_label(x) for x in labels]}
        pairing = pair_labels(stamps, labels)
        if not pairing.ok:
            rec.update(status="discarded", reason=pairing.reason)
            self._trials.append(rec)
            return rec
        windows, skipped = cut_anomaly_windows(t, X, pairing.pairs, self.pre, self.post, tags=tags)
        rec["anomalies"] = []
        for k, w in enumerate(windows):
            key = f"{trial}_{k:03d}"
            self._anomaly.setdefault(w.label, {})[key] = w.X
            rec["anomalies"].append({"key": key, "label": w.label, "stamp": w.stamp, "node": w.node,
                                     "rows": int(len(w.t)), "file": f"anomaly_{_safe(w.label)}.npz"})
        rec["skipped_anomalies"] = [{"stamp": s, "label": lab, "reason": r} for s, lab, r in skipped]
        exclude = [(s - self.pre, s + self.post) for s, _ in pairing.pairs]
        if not self.nominal_after_anomaly and pairing.pairs and len(t):
            exclude.append((min(s for s, _ in pairing.pairs), float(t[-1]) + 1.0))
        segs, dropped = nominal_segments(t, X, tags, exclude=exclude)
        rec["nominal"] = []
        for node in sorted(segs):
            for k, (ts, xs) in enumerate(segs[node]):
                key = f"{trial}_{k:03d}"
                self._nominal.setdefault(node, {})[key] = xs
                rec["nominal"].append({"key": key, "node": node, "t_start": float(ts[0]),
                                       "t_end": float(ts[-1]), "rows": int(len(ts)),
                                       "file": f"nominal_node_{node}.npz"})
        rec["dropped_nominal"] = [{"node": n, "t_start": a, "t_end": b, "reason": r} for n, a, b, r in dropped]
        rec["status"] = "used"
        self._trials.append(rec)
        return rec

    def write(self, directory, atomic=True):
        """Write every npz plus ``manifest.json`` into ``directory``; returns the manifest.

        ``atomic`` (default): the files form one artifact and replace ``directory`` as a
        unit (:func:`smach_recovery.io.atomic_directory`); ``False``: write into ``directory``
        as it is (e.g. the temporary directory of a caller's own atomic write)."""
        if atomic:
            with atomic_directory(directory, marker="manifest.json") as tmp:
                return self.write(tmp, atomic=False)
        files = {}
        for node, seqs in sorted(self._nominal.items()):
            name = f"nominal_node_{node}.npz"
            files[name] = {"kind": "nominal", "node": node, "sequences": len(seqs),
                           "sha256": write_npz(os.path.join(directory, name), seqs)}
        for label, seqs in sorted(self._anomaly.items()):
            name = f"anomaly_{_safe(label)}.npz"
            files[name] = {"kind": "anomaly", "label": label, "sequences": len(seqs),
                           "sha256": write_npz(os.path.join(directory, name), seqs)}
        manifest = {
            "schema_version": MANIFEST_SCHEMA_VERSION,
            "format": "one 2-D float64 array (T_i x D) per key; sequences in sorted key order",
            "feature_names": list(self.feature_names), "dim": len(self.feature_names), "rate": self.rate,
            "window": {"pre": self.pre, "post": self.post},
            "dedupe": {"min_gap": self.min_gap, "precursor": self.precursor},
            "features": self.features, "files": files, "trials": self._trials,
            "summary": {"trials_used": sum(r["status"] == "used" for r in self._trials),
                        "trials_discarded": sum(r["status"] == "discarded" for r in self._trials)},
        }
        write_json(os.path.join(directory, "manifest.json"), manifest)
        return manifest
