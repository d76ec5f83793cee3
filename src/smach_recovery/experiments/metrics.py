"""Scoring online anomaly identification and classification against ground truth.

A *node execution* is a maximal run of one skill tag ``> 0`` in a trial.  Each
execution gets at most one flag (the detector's first, as online), and the ground
truth anomalies whose onset lies inside it:

* anomaly execution, flag in ``[onset - early, onset + late]`` of one of its onsets -> TP
* anomaly execution without such a flag -> FN (and, if it has a flag elsewhere, also FP)
* nominal execution with a flag -> FP; without -> TN

Per trial (:func:`score_trial`), two rules follow from the batch trials having no
recovery: an anomaly the detector misses in its own execution is still a TP when the
*next* execution's flag falls in its window (a no-object grasp is only visible once
the lift starts: paper node 2 is our nodes 2 + 3), and executions after an anomaly's
execution are not scored at all (without recovery the world is no longer nominal;
the robot would be recovering).  Both are counted in the summary.

``accuracy = (TP + TN) / (TP + TN + FP + FN)``, ``precision = TP / (TP + FP)``,
``recall = TP / (TP + FN)`` (``None`` when the denominator is 0).
"""

from collections import Counter

import numpy as np

__all__ = ["node_executions", "score_execution", "score_trial", "IdentificationCounts", "ratios", "classification_summary",
           "EARLY", "LATE"]

EARLY = 0.25     # s a flag may precede the ground-truth onset
LATE = 2.0       # s a flag may follow it


def node_executions(tags):
    """``[(node, a, b)]``: rows ``a:b`` of each maximal run of one tag ``> 0``."""
    tags = np.asarray(tags).reshape(-1).astype(np.int64)
    if len(tags) == 0:
        return []
    starts = np.flatnonzero(np.concatenate([[True], tags[1:] != tags[:-1]]))
    ends = np.concatenate([starts[1:], [len(tags)]])
    return [(int(tags[a]), int(a), int(b)) for a, b in zip(starts, ends) if tags[a] > 0]


def score_execution(flag_time, onsets, early=EARLY, late=LATE):
    """Outcome of one node execution.

    ``flag_time``: the first flag (s) or None; ``onsets``: ground-truth onsets (s) of the
    anomalies that happened in this execution.  Returns ``(kind, matched, delay, extra_fp)``:
    ``kind`` in TP/FN/FP/TN, ``matched`` the index of the onset the flag matched (TP) else
    None, ``delay = flag - onset`` (TP) else None, ``extra_fp`` True for an anomaly execution
    whose flag was too far from every onset (counted as FN *and* FP).
    """
    onsets = [float(o) for o in onsets]
    if not onsets:
        return ("TN" if flag_time is None else "FP"), None, None, False
    if flag_time is None:
        return "FN", None, None, False
    best = None
    for i, o in enumerate(onsets):
        if o - early <= flag_time <= o + late:
            if best is None or abs(flag_time - o) < abs(flag_time - onsets[best]):
                best = i
    if best is None:
        return "FN", None, None, True
    return "TP", best, float(flag_time - onsets[best]), False


def score_trial(executions, onsets, early=EARLY, late=LATE, eps=1e-9):
    """Score one trial's node executions.

    ``executions``: ``[(node, t_start, t_end, flag_time or None)]`` in time order;
    ``onsets``: ``[(onset, label)]``.  Returns one dict per execution with ``outcome``
    TP/FN/FP/TN or ``"unscored"`` (after an anomaly), ``anomalies`` (those inside it),
    and for TP ``matched`` (the onset), ``delay``, ``flag`` (the matching flag, maybe
    the next execution's) and ``flag_in_next`` (bool).
    """
    onsets = sorted((float(o), lab) for o, lab in onsets)
    first = onsets[0][0] if onsets else float("inf")
    out = []
    for i, (node, t0, t1, flag) in enumerate(executions):
        mine = [o for o in onsets if t0 - eps <= o[0] <= t1 + 0.005]
        ev = {"node": int(node), "t_start": float(t0), "t_end": float(t1), "flag": flag,
              "anomalies": [{"onset": o[0], "label": o[1]} for o in mine]}
        if not mine:
            if t0 > first:        # (this covers an execution whose flag was credited to the previous one)
                ev["outcome"] = "unscored"
            else:
                ev["outcome"] = "TN" if flag is None else "FP"
            out.append(ev)
            continue
        kind, matched, delay, extra = score_execution(flag, [o[0] for o in mine], early, late)
        ev.update(outcome=kind, extra_fp=bool(extra), flag_in_next=False)
        if kind == "FN" and flag is None and i + 1 < len(executions):
            nxt = executions[i + 1][3]
            if nxt is not None and executions[i + 1][1] <= max(o[0] for o in mine) + late:
                k2, m2, d2, _ = score_execution(nxt, [o[0] for o in mine], early, late)
                if k2 == "TP":
                    kind, matched, delay = k2, m2, d2
                    ev.update(outcome="TP", flag=nxt, flag_in_next=True)
        if kind == "TP":
            ev.update(matched=mine[matched][0], label=mine[matched][1], delay=delay)
        out.append(ev)
    return out


def ratios(c):
    """accuracy, precision, recall from a dict with TP FP FN TN."""
    tp, fp, fn, tn = (int(c.get(k, 0)) for k in ("TP", "FP", "FN", "TN"))
    n = tp + fp + fn + tn
    return {"accuracy": (tp + tn) / n if n else None,
            "precision": tp / (tp + fp) if tp + fp else None,
            "recall": tp / (tp + fn) if tp + fn else None}


class IdentificationCounts:
    """TP/FP/FN/TN overall and per node, plus detection delays."""

    def __init__(self):
        self.total = Counter()
        self.per_node = {}
        self.delays = []
        self.delays_per_node = {}

    def add(self, node, kind, delay=None, extra_fp=False):
        node = int(node)
        per = self.per_node.setdefault(node, Counter())
        for c in (self.total, per):
            c[kind] += 1
            if extra_fp:
                c["FP"] += 1
        if delay is not None:
            self.delays.append(float(delay))
            self.delays_per_node.setdefault(node, []).append(float(delay))

    def summary(self):
        out = {"counts": {k: int(self.total.get(k, 0)) for k in ("TP", "FP", "FN", "TN")}}
        out.update(ratios(self.total))
        out["median_delay_s"] = float(np.median(self.delays)) if self.delays else None
        out["per_node"] = {}
        for node in sorted(self.per_node):
            c = self.per_node[node]
            d = self.delays_per_node.get(node, [])
            entry = {"counts": {k: int(c.get(k, 0)) for k in ("TP", "FP", "FN", "TN")}}
            entry.update(ratios(c))
            entry["median_delay_s"] = float(np.median(d)) if d else None
            out["per_node"][str(node)] = entry
        return out


def classification_summary(results, labels):
    """``results``: [(node, true_label, predicted_label)] -> accuracy, per node, confusion matrix.

    The matrix rows are the true labels, the columns ``labels`` (which should include
    ``unknown``); a prediction outside ``labels`` is added as a column.
    """
    cols = list(labels)
    for _, _, p in results:
        if p not in cols:
            cols.append(p)
    rows = sorted({t for _, t, _ in results} | {c for c in cols if c != "unknown"})
    M = np.zeros((len(rows), len(cols)), dtype=int)
    per_node = {}
    for node, t, p in results:
        M[rows.index(t), cols.index(p)] += 1
        pn = per_node.setdefault(str(int(node)), [0, 0])
        pn[0] += int(t == p)
        pn[1] += 1
    n = len(results)
    correct = sum(int(t == p) for _, t, p in results)
    return {"accuracy": correct / n if n else None, "n": n, "correct": correct,
            "per_node": {k: {"accuracy": v[0] / v[1], "n": v[1]} for k, v in sorted(per_node.items(),
                                                                             key=lambda kv: int(kv[0]))},
            "confusion": {"rows_true": rows, "cols_pred": cols, "matrix": M.tolist()}}
