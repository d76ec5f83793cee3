"""Real Baxter recordings in the development-split format (``../shared/realdata-dev``): loading,
and the anomaly-classification protocol on them (issue 12).

Folder format (read its README): ``ac_windows.npz`` + ``.json`` (±2 s windows at 20 Hz, six
features, one label each), ``ad_trials.npz`` + ``.json`` (the unsuccessful skill executions) and
``nominal_skill_<tag>.npz`` + ``nominal.json`` (successful executions by skill tag).  JSON files
are lists with one object per array key.

Classification protocol (:func:`classify_cv`): per-class models, the label of a window is the
class whose model gives it the highest log-likelihood (the paper's rule); stratified k-fold
cross-validation *by recording* (every window of one recording is in the same fold, so a model
never sees its test window's neighbours); features scaled by the training fold's max-abs.

Identification protocol (:func:`identify`): a nominal model per skill from N of its successful
executions, the paper's threshold, and the detector run over the other executions.
"""

import os
import time
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from ..errors import ConfigError, DataError
from ..io import read_json, read_npz
from ..introspection.classifier import score_from
from .metrics import ratios

__all__ = ["RealWindow", "RealData", "load_realdata", "LABEL_CODES", "folds_by_recording", "classify_cv",
           "window_score_start", "window_score", "SCORE_LEAD_S", "RATE_HZ",
           "identify", "pool_runs", "MaxAbsScaler", "HmmlearnPeer", "DEFAULT_MODEL", "DEFAULT_THRESHOLD_CURVES"]

#: the recordings' label names -> the paper's class codes (HC with or without a held object is HC)
LABEL_CODES = {"human_collision": "HC", "human_collision_with_object": "HC", "tool_collision": "TC",
               "object_slip": "OS", "no_object": "NO", "wall_collision": "WC", "false_positive": "FP"}


#: the exports' row rate (Hz)
RATE_HZ = 20.0
#: classification scores a window from this many seconds before its alarm on, given the rows
#: before (docs/realdata.md, "Scoring the anomaly, not the skill"): the alarm follows the onset,
#: 0.5 s is the protocol's own "early" margin
SCORE_LEAD_S = 0.5


@dataclass
class RealWindow:
    key: str
    X: np.ndarray
    label: str              # class code (LABEL_CODES) or the raw label when unknown
    raw_label: str
    experiment: str          # recording id
    skill_tag: int
    anomaly_row: Optional[int] = None    # the original system's alarm row (unsuccessful executions)


@dataclass
class RealData:
    root: str
    ac: List[RealWindow] = field(default_factory=list)
    ad: List[RealWindow] = field(default_factory=list)
    nominal: Dict[int, List[RealWindow]] = field(default_factory=dict)

    def describe(self):
        return {"ac_windows": dict(Counter(w.label for w in self.ac)), "ad_trials": len(self.ad),
                "nominal": {int(k): len(v) for k, v in sorted(self.nominal.items())},
                "recordings": len({w.experiment for w in self.ac + self.ad})}


def _pairs(root, stem, what):
    npz, js = os.path.join(root, stem + ".npz"), os.path.join(root, stem + ".json")
    for p in (npz, js):
        if not os.path.exists(p):
            raise DataError(f"{root}: {what} needs {os.path.basename(p)} (is this a real-data folder? see its README)")
    return read_npz(npz, what), read_json(js, what)


def _windows(arrays, meta, source, dim=None):
    if not isinstance(meta, list):
        raise DataError(f"{source}: the JSON must be a list of objects, got {type(meta).__name__}")
    out = []
    for i, m in enumerate(meta):
        if not isinstance(m, dict) or "key" not in m:
            raise DataError(f"{source}: entry {i} has no 'key'")
        k = str(m["key"])
        if k not in arrays:
            raise DataError(f"{source}: entry {k!r} has no array in the .npz")
        X = np.asarray(arrays[k], dtype=float)
        if X.ndim != 2 or len(X) < 2 or (dim is not None and X.shape[1] != dim):
            raise DataError(f"{source}: array {k!r} must be (T >= 2, {dim or 'D'}), got shape {X.shape}")
        if not np.all(np.isfinite(X)):
            raise DataError(f"{source}: array {k!r} has non-finite values")
        raw = str(m.get("label", "nominal"))
        try:
            tag = int(m.get("skill_tag", -1))
        except (TypeError, ValueError):
            raise DataError(f"{source}: entry {k!r} has a non-integer skill_tag {m.get('skill_tag')!r}") from None
        row = m.get("anomaly_row")
        row = int(row) if isinstance(row, (int, float)) and not isinstance(row, bool) else None
        out.append(RealWindow(k, X, LABEL_CODES.get(raw, raw), raw, str(m.get("experiment", k)), tag, row))
        dim = X.shape[1]
    return out


def load_realdata(root):
    """Load a folder in the development-split format; raises DataError naming what is wrong."""
    if not os.path.isdir(root):
        raise DataError(f"real-data folder {root!r} is not a directory")
    arrays, meta = _pairs(root, "ac_windows", "classification windows")
    data = RealData(os.path.abspath(root), ac=_windows(arrays, meta, "ac_windows"))
    dim = data.ac[0].X.shape[1] if data.ac else None
    if os.path.exists(os.path.join(root, "ad_trials.npz")):
        arrays, meta = _pairs(root, "ad_trials", "identification trials")
        data.ad = _windows(arrays, meta, "ad_trials", dim)
    nom_path = os.path.join(root, "nominal.json")
    if os.path.exists(nom_path):
        meta = read_json(nom_path, "nominal executions")
        by_file = defaultdict(list)
        for i, m in enumerate(meta if isinstance(meta, list) else []):
            if not isinstance(m, dict) or "file" not in m:
                raise DataError(f"nominal.json: entry {i} has no 'file'")
            by_file[str(m["file"])].append(m)
        for fname, entries in sorted(by_file.items()):
            path = os.path.join(root, os.path.basename(fname))
            if not os.path.exists(path):
                raise DataError(f"nominal.json names {fname!r}, which is not in {root}")
            for w in _windows(read_npz(path, "nominal executions"), entries, fname, dim):
                data.nominal.setdefault(w.skill_tag, []).append(w)
    return data


class MaxAbsScaler:
    """Per-feature scale by the training data's max |x| (a dead channel keeps scale 1)."""

    def __init__(self, seqs):
        m = np.max(np.abs(np.vstack(seqs)), axis=0)
        self.scale = np.where(m > 0, m, 1.0)

    def __call__(self, X):
        return np.asarray(X, float) / self.scale


def folds_by_recording(windows, k=3, seed=0):
    """Fold index per window: recordings are dealt to ``k`` folds (seeded, largest first) so that
    each fold's per-class counts stay close to 1/k of the class -- stratified by recording."""
    if k < 2:
        raise DataError(f"cross-validation needs k >= 2 folds, got {k}")
    groups = defaultdict(list)
    for i, w in enumerate(windows):
        groups[w.experiment].append(i)
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(12,)))
    names = sorted(groups)
    order = [names[i] for i in rng.permutation(len(names))]
    order.sort(key=lambda g: -len(groups[g]))                    # stable: ties keep the seeded order
    labels = sorted({w.label for w in windows})
    total = Counter(w.label for w in windows)
    target = np.array([total[l] for l in labels]) / k
    counts = np.zeros((k, len(labels)))
    fold = np.empty(len(windows), int)
    for g in order:
        c = np.zeros(len(labels))
        for i in groups[g]:
            c[labels.index(windows[i].label)] += 1
        cost = [np.sum(np.maximum(counts[f] + c - target, 0.0)) + 1e-3 * counts[f].sum() for f in range(k)]
        f = int(np.argmin(cost))
        counts[f] += c
        fold[groups[g]] = f
    return fold


def window_score_start(w, lead=SCORE_LEAD_S, rate=RATE_HZ):
    """The first scored row of a classification window: ``lead`` seconds before its alarm row
    (the README's row 40 of a ±2 s window when the entry names none); ``lead=None``: row 0, the
    whole window."""
    if lead is None:
        return 0
    lead = float(lead)
    if not np.isfinite(lead) or lead < 0:
        raise DataError(f"the score lead must be a finite number of seconds >= 0, got {lead!r}")
    alarm = w.anomaly_row if w.anomaly_row is not None else (len(w.X) - 1) // 2
    if not 0 <= alarm < len(w.X):
        raise DataError(f"window {w.key!r}: its alarm row {alarm} is outside its {len(w.X)} rows")
    return int(max(0, alarm - int(round(lead * float(rate)))))


#: a class model's score of a window from row ``start`` on, given the rows before (the
#: classifier's own helper: one rule for the mock-world bundle and the real-data protocol)
window_score = score_from


def classify_cv(windows, fit, k=3, seed=0, min_per_class=None, say=None, lead=SCORE_LEAD_S, rate=RATE_HZ):
    """``fit(seqs, label, fold) -> model with score(X)``.  Classes with fewer than ``min_per_class``
    windows (default ``k``) are left out (listed in the result).  A window's score under a class
    is the log-likelihood of its rows from ``lead`` s before its alarm on, given the rows before
    (:func:`window_score_start`; ``lead=None``: the whole window).  Returns a dict: accuracy,
    per-class recall, confusion (true -> predicted counts), per-window predictions (with every
    class's score, in ``labels`` order), fit seconds."""
    min_per_class = k if min_per_class is None else int(min_per_class)
    counts = Counter(w.label for w in windows)
    left_out = {l: n for l, n in counts.items() if n < min_per_class}
    use = [w for w in windows if w.label not in left_out]
    labels = sorted({w.label for w in use})
    if len(labels) < 2:
        raise DataError(f"classification needs >= 2 classes with >= {min_per_class} windows, got {dict(counts)}")
    fold = folds_by_recording(use, k, seed)
    preds, scores = [None] * len(use), [None] * len(use)
    fit_s = 0.0
    for f in range(k):
        train = [w for w, a in zip(use, fold) if a != f]
        missing = [l for l in labels if not any(w.label == l for w in train)]
        if missing:
            raise DataError(f"fold {f}: no training window of class(es) {missing} (too few recordings)")
        scale = MaxAbsScaler([w.X for w in train])
        models = {}
        for l in labels:
            t0 = time.perf_counter()
            models[l] = fit([scale(w.X) for w in train if w.label == l], l, f)
            fit_s += time.perf_counter() - t0
        for i, (w, a) in enumerate(zip(use, fold)):
            if a != f:
                continue
            X = scale(w.X)
            start = window_score_start(w, lead, rate)
            ll = [window_score(models[l], X, start) for l in labels]
            preds[i] = labels[int(np.argmax([v if np.isfinite(v) else -np.inf for v in ll]))]
            scores[i] = [round(v, 4) if np.isfinite(v) else None for v in ll]
        if say:
            say(f"  fold {f}: {sum(1 for a in fold if a == f)} test windows")
    conf = {t: {p: 0 for p in labels} for t in labels}
    for w, p in zip(use, preds):
        conf[w.label][p] += 1
    correct = sum(conf[l][l] for l in labels)
    return {"n": len(use), "k": k, "seed": int(seed), "labels": labels, "left_out": left_out,
            "score_lead_s": lead,
            "accuracy": round(correct / len(use), 4),
            "recall": {l: round(conf[l][l] / max(1, sum(conf[l].values())), 4) for l in labels},
            "confusion": conf, "fit_seconds": round(fit_s, 2),
            "predictions": [{"key": w.key, "experiment": w.experiment, "skill_tag": w.skill_tag, "true": w.label,
                             "pred": p, "fold": int(a), "scores": sc}
                            for w, p, a, sc in zip(use, preds, fold, scores)]}


#: where the identification threshold's nominal ∇L curves come from
THRESHOLD_CURVES = ("train", "loo")

#: the real-data protocols' default model beside IntrospectionHMM's own defaults (sHDP, VAR(1),
#: memoVB, robust): K = 10 and the one-step increments, and the identification threshold from
#: held-out curves (``evaluate real``, ``evaluate mock-vs-real``; docs/realdata.md, "Held-out
#: threshold curves": measured on the development split and on perturbed copies of it)
DEFAULT_MODEL = {"n_states": 10, "increments": True}
DEFAULT_THRESHOLD_CURVES = "loo"


def identify(data, fit, train_runs=7, min_runs=2, warmup=5, window=1, seed=0, say=None, curves=DEFAULT_THRESHOLD_CURVES):
    """Anomaly identification per skill (the paper's protocol): a nominal model per skill tag
    from ``train_runs`` of its successful executions (seeded choice; fewer when the skill has
    fewer, down to ``min_runs``, said in the result), the paper's threshold (min ∇L − range/2 over
    the training executions), then every other nominal execution of the skill and every
    unsuccessful one (``data.ad``) run through the detector.  Execution level: an unsuccessful
    execution flagged anywhere is TP (``early`` counts those flagged before its alarm row), not
    flagged FN; a held-out nominal one flagged is FP, else TN.  ``fit(seqs, tag) -> model``.
    Executions of skills without enough nominal runs are counted in ``skipped``.

    ``window``: rows of the gradient window (1: the paper's one-step gradient).  ``curves``:
    ``"loo"`` (the default, :data:`DEFAULT_THRESHOLD_CURVES`) takes each training execution's
    curve under a model fitted on the others (leave-one-out: held-out curves, ``n_train`` more
    fits per skill); ``"train"`` (the paper) the training executions' curves under the model
    fitted on them."""
    from ..introspection.detector import ForwardGradientDetector, PaperRule, blind_steps, nominal_gradients

    if curves not in THRESHOLD_CURVES:
        raise ConfigError(f"identify: curves must be one of {THRESHOLD_CURVES}, got {curves!r}")

    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(13,)))
    tags = sorted(set(data.nominal) | {w.skill_tag for w in data.ad})
    per, skipped = {}, {}
    for tag in tags:
        nominal = list(data.nominal.get(tag, []))
        anomalous = [w for w in data.ad if w.skill_tag == tag]
        n_train = min(int(train_runs), len(nominal) - 1)
        if n_train < int(min_runs):
            skipped[str(tag)] = {"nominal": len(nominal), "anomalous": len(anomalous)}
            continue
        pick = set(rng.choice(len(nominal), n_train, replace=False).tolist())
        train = [w.X for i, w in enumerate(nominal) if i in pick]
        held = [w for i, w in enumerate(nominal) if i not in pick]
        scale = MaxAbsScaler(train)
        train = [scale(x) for x in train]
        t0 = time.perf_counter()
        model = fit(train, tag)
        fit_s = time.perf_counter() - t0
        if curves == "loo":
            grads = [g for j in range(n_train)
                     for g in nominal_gradients(fit([x for i, x in enumerate(train) if i != j], tag), [train[j]],
                                                warmup, window)]
        else:
            grads = nominal_gradients(model, train, warmup, window)
        det = ForwardGradientDetector(model, PaperRule().threshold(grads), warmup, window)
        c = Counter()
        low_anomalous, low_held = [], []      # each test execution's lowest ∇L (for the bound)
        skip = blind_steps(warmup, window)
        for w in anomalous:
            g, at = det.run(scale(w.X))
            low_anomalous.append(float(np.min(g[skip:])) if len(g) > skip else np.inf)
            c["TP" if at is not None else "FN"] += 1
            if at is not None and w.anomaly_row is not None and at < w.anomaly_row - 10:
                c["early"] += 1
        for w in held:
            g, at = det.run(scale(w.X))
            low_held.append(float(np.min(g[skip:])) if len(g) > skip else np.inf)
            c["FP" if at is not None else "TN"] += 1
        bound_thr, bound = best_threshold(low_anomalous, low_held)
        bound_thr = round(bound_thr, 4) if np.isfinite(bound_thr) else None
        per[str(tag)] = dict(_ad_ratios(c), trained_on=n_train, below_paper_runs=n_train < 7,
                             threshold=round(float(det.threshold), 4), fit_seconds=round(fit_s, 2),
                             bound=dict(_ad_ratios(bound), threshold=bound_thr))
        if say:
            say(f"  skill {tag}: trained on {n_train}, {dict(c)}")
    total, bound = Counter(), Counter()
    for v in per.values():
        for k in ("TP", "FP", "FN", "TN", "early"):
            total[k] += v[k]
            bound[k] += v["bound"][k]
    return {"per_skill": per, "total": _ad_ratios(total), "bound": _ad_ratios(bound), "skipped": skipped,
            "train_runs": int(train_runs),
            "seed": int(seed), "warmup": int(warmup), "window": int(window), "threshold_curves": curves}


def best_threshold(positive, negative):
    """The separability bound of a per-execution score (lower = more anomalous): the threshold
    ``thr`` flagging ``score < thr`` with the fewest errors on these very executions (candidates:
    the executions' own scores and +inf; ties: the lowest candidate), and its counts
    ``Counter(TP, FP, FN, TN)``.  Chosen on the test executions themselves, it is not a
    detector: it says how much any threshold rule on this score could give, i.e. whether the
    model or the rule limits identification."""
    pos = np.sort(np.asarray(positive, dtype=float))
    neg = np.sort(np.asarray(negative, dtype=float))
    cands = np.unique(np.concatenate([pos, neg, [np.inf]]))
    best = None
    for thr in cands:                      # flag score < thr: every distinct split is one of these
        tp = int(np.searchsorted(pos, thr, side="left"))
        fp = int(np.searchsorted(neg, thr, side="left"))
        err = (len(pos) - tp) + fp
        if best is None or err < best[0]:
            best = (err, float(thr), Counter(TP=tp, FP=fp, FN=len(pos) - tp, TN=len(neg) - fp))
    return best[1], best[2]


def pool_runs(protocol, runs):
    """Several seeds' results of one protocol: ``ac`` -> per-seed accuracies, their mean and the
    summed confusion; ``ad`` -> per-seed totals and the mean of accuracy / precision / recall (of
    the paper's rule and of the bound)."""
    if protocol == "ad":
        def mean_of(part):
            vals = {k: [r[part][k] for r in runs] for k in ("accuracy", "precision", "recall")}
            return {k: round(float(np.mean(v)), 4) if all(x is not None for x in v) else None
                    for k, v in vals.items()}
        return {"totals": [r["total"] for r in runs], "mean": mean_of("total"), "bound_mean": mean_of("bound")}
    labels = runs[0]["labels"]
    if any(r["labels"] != labels for r in runs):
        raise DataError("the seeds' runs have different class sets; pool only runs on the same data")
    conf = {t: {p: sum(r["confusion"][t][p] for r in runs) for p in labels} for t in labels}
    acc = [r["accuracy"] for r in runs]
    return {"labels": labels, "accuracy": acc, "mean_accuracy": round(float(np.mean(acc)), 4), "confusion": conf}


def _ad_ratios(c):
    """Counts plus :func:`~smach_recovery.experiments.metrics.ratios` (rounded for the report)."""
    out = {k: int(c.get(k, 0)) for k in ("TP", "FP", "FN", "TN", "early")}
    out.update({k: None if v is None else round(v, 4) for k, v in ratios(c).items()})
    return out


class HmmlearnPeer:
    """hmmlearn's ``GaussianHMM`` (the peer of the benchmark): ``n_states`` states, full
    covariances, best of ``restarts`` seeded EM fits by training log-likelihood; ``score(X)`` is
    its log-likelihood.  A small diagonal floor (``min_covar``) keeps a dead channel finite."""

    def __init__(self, seqs, n_states=5, restarts=3, seed=0, n_iter=100, covariance_type="full"):
        try:
            from hmmlearn.hmm import GaussianHMM
        except ImportError as exc:          # tools/setup.sh installs it (requirements.txt)
            raise DataError(f"the hmmlearn peer needs the hmmlearn package ({exc}); run tools/setup.sh") from None
        X = np.vstack(seqs)
        lengths = [len(s) for s in seqs]
        n = int(min(n_states, max(1, len(X) // 10)))
        best, best_ll = None, -np.inf
        for r in range(int(restarts)):
            m = GaussianHMM(n_components=n, covariance_type=covariance_type, n_iter=int(n_iter),
                            random_state=int(seed) * 100 + r, min_covar=1e-4)
            try:
                m.fit(X, lengths)
                ll = float(m.score(X, lengths))
            except (ValueError, np.linalg.LinAlgError):
                continue
            if np.isfinite(ll) and ll > best_ll:
                best, best_ll = m, ll
        if best is None:
            raise DataError(f"hmmlearn GaussianHMM: no restart of {restarts} converged on {len(seqs)} sequences")
        self.model = best

    def score(self, X):
        try:
            return float(self.model.score(np.asarray(X, float)))
        except (ValueError, np.linalg.LinAlgError):
            return -np.inf

    def online_filter(self):
        """The project's :class:`~smach_recovery.hmm.forward.OnlineFilter` over the peer's
        parameters (its ``L_t`` is hmmlearn's forward log-likelihood)."""
        from ..hmm.forward import OnlineFilter
        m = self.model
        with np.errstate(divide="ignore"):
            return OnlineFilter(np.log(m.startprob_), m.transmat_, _FullGaussKernel(m.means_, m.covars_))

    def forward_gradient(self, X, lengths=None):
        """``[L_t - L_{t-1}]`` of one sequence (the detector's statistic)."""
        f = self.online_filter()
        g = np.empty(len(X))
        for i, x in enumerate(np.asarray(X, float)):
            f.step(x)
            g[i] = f.grad
        return [g]


class _FullGaussKernel:
    """Per-state full-covariance Gaussian log densities for :class:`OnlineFilter` (no memory)."""

    def __init__(self, means, covars, floor=1e-4):
        self.means = np.asarray(means, float)
        covars = np.asarray(covars, float)
        covars = 0.5 * (covars + np.swapaxes(covars, 1, 2))
        try:
            chol = np.linalg.cholesky(covars)
        except np.linalg.LinAlgError:
            # a state EM left without data can come back singular to rounding (seen: an eigenvalue
            # of -3e-16); the peer's own diagonal floor (min_covar) makes it a proper density
            chol = np.linalg.cholesky(covars + float(floor) * np.eye(covars.shape[-1]))
        self.chol_inv = np.linalg.inv(chol)
        D = self.means.shape[1]
        self.const = -0.5 * D * np.log(2 * np.pi) - np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)

    def reset(self):
        pass

    def step_log_b(self, x, out):
        z = np.einsum("kij,kj->ki", self.chol_inv, np.asarray(x, float)[None, :] - self.means)
        out[:] = self.const - 0.5 * np.einsum("ki,ki->k", z, z)
        return out
