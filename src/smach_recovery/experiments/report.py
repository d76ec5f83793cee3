"""``python -m smach_recovery report``: the paper's recovery experiments as one report.

Every trial of the benchmark is one :class:`~.jobs.Job` (seeded by its spec, cached by content
in ``OUT/jobs``, run in local processes or on a Dask cluster: :mod:`.jobs`).  From the finished
trials the report computes and writes

* ``OUT/metrics.json`` -- every number the page shows;
* ``OUT/run.json`` -- the exact configuration (sizes, seed, skills and bundle with their content
  digests), the command, versions, the git commit, the executor and the time each job took;
* ``OUT/index.html`` with figures as PNG beside it.

What is in it (mock world, the MuJoCo batch simulator; the paper's figures are its real Baxter):

* **Exp. 1 / 2 inside the recovery runs** -- anomaly identification over every node execution of
  the Exp. 3 runs (per node: accuracy, precision, recall) and classification of every flag that
  had a true anomaly (accuracy, confusion matrix);
* **Exp. 3** -- re-enactment success per (behaviour, anomaly) cell and overall, both
  classification modalities;
* **Exp. 4-6** -- adaptation success per experiment (4a1, 4a2, 4b, 4c, 5, 6roa, 6aoa) and modality;
* **overall** -- Exp. 3-6 by counts beside the paper's 96.33 % / 88.33 %;
* **Exp. 2's inference methods** (macro F1 against the fraction of training windows, spread over
  repeats) and **Exp. 7's reactivity contour** (mean per-class accuracy over pre / post windows
  0.5-2 s), both fitted on windows of anomaly trials without recovery (:mod:`.sweeps`).

Every rate carries its Wilson 95 % interval from the trial counts, and each table says in words
where ours is below the paper's figure; the page also shows ∇L curves of a nominal and an
anomalous execution with the threshold and the flag, and the grown task graph of an adaptation
trial.

Sizes: ``quick`` (a smoke run, minutes: one trial per Exp. 3 cell, one Exp. 4a2 trial) and
``default`` (Exp. 3 at 20 trials per cell as the paper's cells, Exp. 4-6 at 8 per experiment).
"""

import datetime
import html
import os
import platform
import subprocess
import sys
import tempfile
import time

from ..io import atomic_write_bytes, atomic_write_text, write_json
from .jobs import Job, digest_path, run_jobs
from .recovery_eval import PAPER_EXP3, plan_recovery_trials, recovery_metrics, wilson

__all__ = ["SIZES", "plan_report_jobs", "build_report", "report_metrics", "exp3_trial", "adaptation_trial",
           "PAPER_OVERALL", "PAPER_EXP1", "PAPER_EXP2"]

REPORT_SCHEMA_VERSION = 1
#: benchmark sizes: Exp. 3 trials per cell / baseline / nominal, and the Exp. 4-6 experiments and trials
SIZES = {
    "quick": {"exp3": {"trials_per_cell": 1, "baseline_per_cell": 0, "nominal": 1},
              "adaptation": {"experiments": ["4a2"], "trials": 1},
              "sweeps": {"window_trials": 10, "step": 4, "exp7_grid": [0.5, 2.0], "exp7_folds": 2,
                         "exp2_fractions": [0.5, 1.0], "exp2_repeats": 1}},
    "default": {"exp3": {"trials_per_cell": 20, "baseline_per_cell": 2, "nominal": 8},
                "adaptation": {"experiments": ["4a1", "4a2", "4b", "4c", "5", "6roa", "6aoa"], "trials": 8},
                "sweeps": {"window_trials": 120, "step": 4, "exp7_grid": [0.5, 1.0, 1.5, 2.0], "exp7_folds": 3,
                           "exp2_fractions": [0.2, 0.4, 0.6, 0.8, 1.0], "exp2_repeats": 5}},
}
#: the paper's Exp. 7 (real Baxter): mean per-class accuracy at +-0.5 s (its 80-85 % band) and +-2 s
PAPER_EXP7 = {(0.5, 0.5): 82.5, (2.0, 2.0): 96.15}
#: the paper's overall success over Exp. 3-6 by counts (%), per modality
PAPER_OVERALL = {"perfect": 96.33, "imperfect": 88.33}
#: the paper's anomaly identification (Exp. 1, %, overall) and classification (Exp. 2, % accuracy)
PAPER_EXP1 = {"accuracy": 93.09, "precision": 94.09, "recall": 97.98}
PAPER_EXP2 = {"accuracy": 96.15}
#: node ids of the nominal kitting graph (1-5); larger ids are adaptive nodes
NOMINAL_NODES = 5


# ---------------------------------------------------------------------- the jobs
_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
#: a job argument path inside this checkout is written relative to it: the keys (and so the
#: cache) do not depend on where the checkout is, and a Dask worker finds the files in its own
ROOT_PREFIX = "@root/"


def portable_path(path):
    """``@root/<relative>`` for a path inside this checkout, else the absolute path."""
    path = os.path.abspath(path)
    rel = os.path.relpath(path, _ROOT)
    return path if rel.startswith("..") else ROOT_PREFIX + rel


def resolve_path(path):
    """A :func:`portable_path` back to a path on this machine."""
    return os.path.join(_ROOT, path[len(ROOT_PREFIX):]) if path.startswith(ROOT_PREFIX) else path


def exp3_trial(spec, skills_dir, skills_digest, bundle_dir, bundle_digest, critic_seed):
    """Job: one Exp. 3 trial (``recovery_eval``'s spec); the record without its wall time."""
    from .recovery_eval import run_spec
    skills_dir, bundle_dir = resolve_path(skills_dir), resolve_path(bundle_dir)
    rec = run_spec(spec, skills_dir, bundle_dir, int(critic_seed) + spec["index"], resume_false_alarms=spec["resume"])
    rec["spec"] = spec
    rec.pop("wall_seconds", None)          # the job's time is in run.json, not in its result
    return rec


def adaptation_trial(spec, skills_dir, skills_digest, bundle_dir, bundle_digest):
    """Job: one Exp. 4-6 trial, learning into a store of its own (a directory named by the spec,
    so the record is the same wherever it runs)."""
    import hashlib
    import json
    import shutil

    from .adaptation_eval import run_adaptation_spec
    skills_dir, bundle_dir = resolve_path(skills_dir), resolve_path(bundle_dir)
    name = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]
    store = os.path.join(tempfile.gettempdir(), "smach_recovery_jobs", f"store_{name}")
    try:
        rec = run_adaptation_spec(spec, skills_dir, bundle_dir, store, critic_seed=spec["index"])
        from ..task.store import GraphStore
        gs = GraphStore(store)
        rec["graph"] = gs.load().to_dict() if gs.exists() else None       # the grown graph, for the picture
    finally:
        shutil.rmtree(store, ignore_errors=True)
    rec["spec"] = spec
    rec.pop("wall_seconds", None)
    return rec


def plan_report_jobs(seed, size, skills_dir, bundle_dir):
    """``[(group, Job)]`` of the whole benchmark (group: ``exp3`` or ``exp<name>``)."""
    from .adaptation_eval import plan_adaptation_trials

    sz = SIZES[size]
    common = {"skills_dir": portable_path(skills_dir), "skills_digest": digest_path(skills_dir),
              "bundle_dir": portable_path(bundle_dir), "bundle_digest": digest_path(bundle_dir)}
    out = []
    for spec in plan_recovery_trials(seed, **sz["exp3"]):
        out.append(("exp3", Job(f"{__name__}:exp3_trial", dict(common, spec=spec, critic_seed=int(seed)),
                                label=spec["name"])))
    for exp in sz["adaptation"]["experiments"]:
        for spec in plan_adaptation_trials(exp, seed, sz["adaptation"]["trials"]):
            out.append((f"exp{exp}", Job(f"{__name__}:adaptation_trial", dict(common, spec=spec), label=spec["name"])))
    out.append(("curves", Job("smach_recovery.experiments.sweeps:gradient_curves",
                              dict(common, seed=int(seed), node_id=4), label="gradient_curves")))
    from .plan import plan_trials
    sw = sz["sweeps"]
    for spec in plan_trials(seed, sw["window_trials"], 0):
        out.append(("windows", Job("smach_recovery.experiments.sweeps:window_trial",
                                   {"spec": spec, "skills_dir": common["skills_dir"],
                                    "skills_digest": common["skills_digest"], "step": int(sw["step"])},
                                   label=spec["name"])))
    return out


def plan_sweep_jobs(seed, size, digest):
    """``[(group, Job)]`` of the Exp. 7 contour and the Exp. 2 comparison over the shared
    windows whose digest is ``digest``."""
    from .sweeps import METHODS

    sw = SIZES[size]["sweeps"]
    out = []
    for pre in sw["exp7_grid"]:
        for post in sw["exp7_grid"]:
            for fold in range(int(sw["exp7_folds"])):
                out.append(("exp7", Job("smach_recovery.experiments.sweeps:exp7_cell",
                                        {"pre": pre, "post": post, "fold": fold, "folds": int(sw["exp7_folds"]),
                                         "seed": int(seed), "windows_digest": digest},
                                        label=f"exp7_{pre}_{post}_{fold}")))
    for method in METHODS:
        for fraction in sw["exp2_fractions"]:
            for repeat in range(int(sw["exp2_repeats"])):
                out.append(("exp2", Job("smach_recovery.experiments.sweeps:exp2_point",
                                        {"method": method, "fraction": fraction, "repeat": repeat, "seed": int(seed),
                                         "pre": 2.0, "post": 2.0, "windows_digest": digest},
                                        label=f"exp2_{method}_{fraction}_{repeat}")))
    return out


# ---------------------------------------------------------------------- the numbers
def _verdict(rate, ci, paper):
    """In words: where ours stands against the paper's figure (rates in [0, 1], paper in %)."""
    if rate is None or paper is None:
        return "no trials"
    p = paper / 100.0
    if ci is not None and ci[1] < p:
        return "worse: the paper's figure is above our 95 % interval"
    if rate < p:
        return "below the paper's figure, within our 95 % interval" if ci is not None else "below the paper's figure"
    return "at or above the paper's figure"


def _rate(k, n, paper=None):
    rate = None if n == 0 else round(k / n, 4)
    ci = wilson(k, n)
    return {"k": int(k), "n": int(n), "rate": rate, "ci95": ci, "paper": paper, "verdict": _verdict(rate, ci, paper)}


def report_metrics(groups):
    """``metrics.json`` from ``{group: [trial records]}``."""
    from .adaptation_eval import adaptation_metrics

    m = {"schema_version": REPORT_SCHEMA_VERSION, "world": "mock world (MuJoCo batch simulator)",
         "exp3": None, "adaptation": {}, "overall": {}, "exp1": None, "exp2": None}
    totals = {"perfect": [0, 0], "imperfect": [0, 0]}
    if groups.get("exp3"):
        e3 = recovery_metrics(groups["exp3"])
        cells = {}
        for mod, mm in e3["modalities"].items():
            if mod not in PAPER_EXP3:
                continue
            paper = PAPER_EXP3[mod]
            rows = {}
            for key, c in mm["cells"].items():
                b, lab = key.split("|")
                rows[key] = _rate(c["success"], c["n"], paper["cells"].get((int(b), lab)))
            t = mm["total"]
            cells[mod] = {"cells": rows, "total": _rate(t["success"], t["n"], paper["total"]),
                          "not_induced": mm["not_induced"], "failures": mm["failures"]}
            totals[mod][0] += t["success"]
            totals[mod][1] += t["n"]
        if "none" in e3["modalities"]:
            t = e3["modalities"]["none"]["total"]
            cells["none"] = {"total": _rate(t["success"], t["n"])}
        m["exp3"] = cells
        # Exp. 1 / 2 inside the runs (imperfect: the classifier's own labels act)
        inside = e3["modalities"].get("imperfect") or next(iter(e3["modalities"].values()))
        ident = inside["identification"]
        m["exp1"] = {"modality": "imperfect" if "imperfect" in e3["modalities"] else "perfect",
                     "overall": _ad(ident), "per_node": {n: _ad(c) for n, c in ident["per_node"].items()}}
        cls = inside["classification"]
        mod = m["exp1"]["modality"]
        per_node = {}
        for r in groups["exp3"]:
            if r["modality"] != mod:
                continue
            for e in r["recoveries"]:
                if e.get("true_label") and e.get("classifier_label"):
                    c = per_node.setdefault(str(e["node_id"]), [0, 0])
                    c[0] += int(e["classifier_label"] == e["true_label"])
                    c[1] += 1
        m["exp2"] = {"accuracy": _rate(cls["correct"], cls["n"], PAPER_EXP2["accuracy"]),
                     "per_node": {n: _rate(k, t, PAPER_EXP2["accuracy"]) for n, (k, t) in sorted(per_node.items())},
                     "confusion": cls["confusion"]}
        m["exp3_nominal"] = {k: e3[k] for k in ("nominal_resume", "nominal_noresume") if k in e3}
    from .adaptation_eval import ADAPTATION_EXPERIMENTS, planned_anomalies_happened
    from .recovery_eval import _inside_metrics
    for group, recs in sorted(groups.items()):
        if not recs or not group.startswith("exp") or group[3:] not in ADAPTATION_EXPERIMENTS:
            continue
        exp = group[3:]
        am = adaptation_metrics(recs, exp)
        # Exp. 1 on the adaptive nodes (ids past the nominal graph's) of the trials that ran, per
        # modality: every execution of them scored like a nominal node's
        for mod in sorted({r["modality"] for r in recs}):
            ran = [r for r in recs if r["modality"] == mod and planned_anomalies_happened(r)]
            if not ran:
                continue
            per_node = _inside_metrics(ran)["identification"]["per_node"]
            c = {k: sum(v.get(k, 0) for n, v in per_node.items() if int(n) > NOMINAL_NODES) for k in ("TP", "FP", "FN", "TN")}
            if sum(c.values()) and m["exp1"] is not None:
                m["exp1"].setdefault("adaptive", {})[f"{exp} {mod}"] = _ad(c)
        rows = {}
        for mod, a in am.items():
            rows[mod] = dict(_rate(a["succeeded"], a["trials"], a["paper_rate"]),
                             teachings=a["teachings"], adapt_dispatches=a["adapt_dispatches"],
                             adaptive_flags=a["adaptive_flags"], adaptive_false_alarms=a["adaptive_false_alarms"],
                             not_run=a["not_run"], failures=a["failures"])
            if mod in totals:
                totals[mod][0] += a["succeeded"]
                totals[mod][1] += a["trials"]
        m["adaptation"][exp] = rows
    m["overall"] = {mod: _rate(k, n, PAPER_OVERALL[mod]) for mod, (k, n) in totals.items()}
    if groups.get("curves"):
        m["gradient_curves"] = groups["curves"][0]
    grown = [r for g, recs in sorted(groups.items()) if g.startswith("exp") for r in recs
             if isinstance(r, dict) and r.get("graph") and r.get("success")]
    if grown:
        best = max(grown, key=lambda r: (len(r.get("adaptive_nodes") or []), r["name"]))
        m["grown_graph"] = {"trial": best["name"], "adaptive_nodes": best.get("adaptive_nodes"), "graph": best["graph"]}
    if groups.get("windows") is not None:
        ws = [w for r in groups["windows"] for w in r["windows"]]
        counts = {}
        for w in ws:
            counts[w["label"]] = counts.get(w["label"], 0) + 1
        m["windows"] = {"trials": len(groups["windows"]), "windows": len(ws), "per_class": dict(sorted(counts.items()))}
    if groups.get("exp7"):
        cells = {}
        for r in groups["exp7"]:
            c = cells.setdefault((r["pre"], r["post"]), {})
            for label, (k, n) in r["per_class"].items():
                acc = c.setdefault(label, [0, 0])
                acc[0] += k
                acc[1] += n
        rows = []
        for (pre, post), per in sorted(cells.items()):
            recalls = [k / n for k, n in per.values() if n]
            k, n = sum(v[0] for v in per.values()), sum(v[1] for v in per.values())
            rows.append({"pre": pre, "post": post, "balanced_accuracy": None if not recalls else round(float(
                sum(recalls) / len(recalls)), 4), "accuracy": _rate(k, n), "per_class": per,
                "paper": PAPER_EXP7.get((pre, post))})
        m["exp7"] = {"cells": rows, "measure": "mean per-class accuracy (the paper's: the average of the "
                                               "confusion matrix's true-positive rates)"}
    if groups.get("exp2"):
        curves = {}
        for r in groups["exp2"]:
            curves.setdefault(r["method"], {}).setdefault(r["fraction"], []).append(r)
        out = {}
        for method, by_f in curves.items():
            pts = []
            for f, rs in sorted(by_f.items()):
                f1 = [x["macro_f1"] for x in rs if x["macro_f1"] is not None]
                acc = [x["accuracy"] for x in rs if x["accuracy"] is not None]
                pts.append({"fraction": f, "repeats": len(rs), "macro_f1_mean": _mean(f1), "macro_f1_sd": _sd(f1),
                            "accuracy_mean": _mean(acc), "accuracy_sd": _sd(acc),
                            "accuracy_pooled": _rate(sum(x["correct"] for x in rs), sum(x["total"] for x in rs),
                                                     PAPER_EXP2["accuracy"] if f == 1.0 else None)})
            out[method] = pts
        m["exp2_methods"] = out
    return m


def _mean(v):
    return None if not v else round(float(sum(v) / len(v)), 4)


def _sd(v):
    if len(v) < 2:
        return None
    mu = sum(v) / len(v)
    return round(float((sum((x - mu) ** 2 for x in v) / (len(v) - 1)) ** 0.5), 4)


def _ad(c):
    tp, fp, fn, tn = (int(c.get(k, 0)) for k in ("TP", "FP", "FN", "TN"))
    return {"TP": tp, "FP": fp, "FN": fn, "TN": tn,
            "accuracy": _rate(tp + tn, tp + fp + fn + tn, PAPER_EXP1["accuracy"]),
            "precision": _rate(tp, tp + fp, PAPER_EXP1["precision"]),
            "recall": _rate(tp, tp + fn, PAPER_EXP1["recall"])}


# ---------------------------------------------------------------------- figures and page
def _savefig(fig, path):
    """PNG written atomically (``io.atomic_write_bytes``)."""
    import io as _io
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    atomic_write_bytes(path, buf.getvalue())


def _finish(fig, plt, out_dir, name, figs, key):
    """Lay out, write (atomically) and close ``fig``; note it in ``figs[key]``."""
    fig.tight_layout()
    _savefig(fig, os.path.join(out_dir, name))
    plt.close(fig)
    figs[key] = name


def figures(m, out_dir):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    figs = {}
    # the main figure: success per experiment and modality, ours with intervals, the paper's marks
    rows = []
    if m["exp3"]:
        rows.append(("Exp. 3", {mod: m["exp3"][mod]["total"] for mod in ("perfect", "imperfect") if mod in m["exp3"]}))
    for exp, r in m["adaptation"].items():
        rows.append((f"Exp. {exp}", r))
    rows.append(("Exp. 3-6", m["overall"]))
    if rows:
        fig, ax = plt.subplots(figsize=(max(6, 1.3 * len(rows)), 3.8))
        x = np.arange(len(rows))
        for j, (mod, color) in enumerate((("perfect", "#3a7"), ("imperfect", "#37a"))):
            vals, lo, hi, paper = [], [], [], []
            for _name, r in rows:
                c = r.get(mod) or {}
                v = c.get("rate")
                vals.append(np.nan if v is None else 100 * v)
                ci = c.get("ci95") or [np.nan, np.nan]
                lo.append(np.nan if v is None else 100 * (v - ci[0]))
                hi.append(np.nan if v is None else 100 * (ci[1] - v))
                paper.append(np.nan if c.get("paper") is None else c["paper"])
            off = (j - 0.5) * 0.38
            ax.bar(x + off, vals, 0.36, yerr=[lo, hi], capsize=3, color=color, label=f"ours, {mod}")
            ax.scatter(x + off, paper, marker="_", s=300, color="k", zorder=3, label="paper (real Baxter)" if j else None)
        ax.set_xticks(x)
        ax.set_xticklabels([n for n, _ in rows])
        ax.set_ylim(0, 105)
        ax.set_ylabel("success %")
        ax.set_title("Recovery success, mock world (95 % intervals) vs the paper")
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        _finish(fig, plt, out_dir, "success.png", figs, "success")
    gc = m.get("gradient_curves")
    if gc and gc.get("nominal") and gc.get("anomalous"):
        fig, ax = plt.subplots(figsize=(6.4, 3.4))
        for kind, color in (("nominal", "#3a7"), ("anomalous", "#c33")):
            c = gc[kind]
            ax.plot(c["t"], np.maximum(c["grad"], -3 * abs(gc["threshold"])), color=color, lw=1, label=f"{kind} execution")
            if c.get("flag") is not None:
                ax.axvline(c["flag"], color=color, ls=":", lw=1)
                ax.annotate("flag", (c["flag"], gc["threshold"]), color=color, fontsize=8)
            if c.get("onset") is not None:
                ax.axvline(c["onset"], color="k", ls="--", lw=0.8)
                ax.annotate("push", (c["onset"], 0), fontsize=8)
        ax.axhline(gc["threshold"], color="k", lw=1, label=f"threshold {gc['threshold']:.0f}")
        ax.set_xlabel(f"s from the start of node {gc['node_id']} (move to box)")
        ax.set_ylabel("windowed ∇L (clipped)")
        ax.set_title("Anomaly identification: ∇L, threshold and flag")
        ax.legend(fontsize=7, loc="lower left")
        _finish(fig, plt, out_dir, "gradients.png", figs, "gradients")
    if m.get("grown_graph"):
        try:
            from ..task.graph import TaskGraph
            from ..task.graph_render import render
            render(TaskGraph.from_dict(m["grown_graph"]["graph"]), os.path.join(out_dir, "graph.png"),
                   title=f"the grown task graph ({m['grown_graph']['trial']})")
            figs["graph"] = "graph.png"
        except Exception as exc:            # noqa: BLE001 -- a missing graphviz costs the picture only
            figs["graph_error"] = f"{type(exc).__name__}: {exc}"
    if m.get("exp7"):
        cells = m["exp7"]["cells"]
        pres = sorted({c["pre"] for c in cells})
        posts = sorted({c["post"] for c in cells})
        Z = np.full((len(posts), len(pres)), np.nan)
        for c in cells:
            if c["balanced_accuracy"] is not None:
                Z[posts.index(c["post"]), pres.index(c["pre"])] = 100 * c["balanced_accuracy"]
        fig, ax = plt.subplots(figsize=(4.8, 3.9))
        if len(pres) > 1 and len(posts) > 1 and np.isfinite(Z).sum() >= 4:
            cs = ax.contourf(pres, posts, Z, levels=np.arange(0, 105, 5), cmap="viridis")
            fig.colorbar(cs, ax=ax, label="mean per-class accuracy %")
        for c in cells:
            if c["balanced_accuracy"] is not None:
                ax.text(c["pre"], c["post"], f"{100 * c['balanced_accuracy']:.0f}", ha="center", va="center",
                        color="w", fontsize=8)
        ax.set_xlabel("pre-window (s)")
        ax.set_ylabel("post-window (s)")
        ax.set_title("Exp. 7: classification reactivity")
        _finish(fig, plt, out_dir, "exp7_contour.png", figs, "exp7")
    if m.get("exp2_methods"):
        fig, ax = plt.subplots(figsize=(5.6, 3.6))
        for method, pts in m["exp2_methods"].items():
            f = [p["fraction"] for p in pts]
            y = [np.nan if p["macro_f1_mean"] is None else 100 * p["macro_f1_mean"] for p in pts]
            e = [0.0 if p["macro_f1_sd"] is None else 100 * p["macro_f1_sd"] for p in pts]
            ax.errorbar(f, y, yerr=e, marker="o", capsize=3, label=method)
        ax.set_xlabel("fraction of the training windows")
        ax.set_ylabel("macro F1 % (mean, sd over repeats)")
        ax.set_ylim(0, 105)
        ax.set_title("Exp. 2: inference methods")
        ax.legend(fontsize=7, loc="lower right")
        _finish(fig, plt, out_dir, "exp2_methods.png", figs, "exp2_methods")
    if m["exp2"] and m["exp2"]["confusion"]:
        pairs = m["exp2"]["confusion"]
        labels = sorted({k.split("->")[0] for k in pairs} | {k.split("->")[1] for k in pairs})
        mat = np.zeros((len(labels), len(labels)))
        for k, n in pairs.items():
            t, p = k.split("->")
            mat[labels.index(t), labels.index(p)] = n
        fig, ax = plt.subplots(figsize=(4.2, 3.6))
        ax.imshow(mat, cmap="Blues")
        for i in range(len(labels)):
            for j in range(len(labels)):
                ax.text(j, i, int(mat[i, j]), ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(labels)))
        ax.set_xticklabels(labels, rotation=45)
        ax.set_yticks(range(len(labels)))
        ax.set_yticklabels(labels)
        ax.set_xlabel("classifier")
        ax.set_ylabel("true")
        ax.set_title("Exp. 2 inside the runs")
        _finish(fig, plt, out_dir, "confusion.png", figs, "confusion")
    return figs


def _pct(c):
    if not c or c.get("rate") is None:
        return "–"
    ci = c.get("ci95")
    if c.get("k") is None:
        return f"{100 * c['rate']:.1f} % ({c['n']} windows)"
    s = f"{100 * c['rate']:.1f} % ({c['k']}/{c['n']})"
    return s + (f" [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]" if ci else "")


def _paper(c):
    return "–" if not c or c.get("paper") is None else f"{c['paper']:.2f} %"


def _table(title, rows, note=""):
    e = html.escape
    out = [f"<h3>{e(title)}</h3>"]
    if note:
        out.append(f"<p class='note'>{e(note)}</p>")
    out.append("<table><tr><th>row</th><th>ours (95 % interval)</th><th>paper</th><th>where ours stands</th></tr>")
    for name, c in rows:
        cls = "worse" if c and c.get("verdict", "").startswith("worse") else ""
        out.append(f"<tr class='{cls}'><td>{e(name)}</td><td>{e(_pct(c))}</td><td>{e(_paper(c))}</td>"
                   f"<td>{e((c or {}).get('verdict', ''))}</td></tr>")
    out.append("</table>")
    return "\n".join(out)


def page(m, run, figs):
    e = html.escape
    parts = [f"""<!doctype html><html><head><meta charset="utf-8"><title>smach_recovery report, seed {run['seed']}</title>
<style>body{{font-family:sans-serif;max-width:980px;margin:2em auto;color:#222}} table{{border-collapse:collapse;margin:.5em 0 1.5em}}
td,th{{border:1px solid #ccc;padding:3px 8px;font-size:14px}} tr.worse td{{background:#fde8e8}} .note{{color:#555;font-size:14px}}
img{{max-width:100%}}</style></head><body>
<h1>smach_recovery: the paper's recovery experiments</h1>
<p>Seed {run['seed']}, size <b>{e(run['size'])}</b>, {run['jobs']['planned']} trials ({run['jobs']['cached']} from the cache),
executor {e(run['jobs']['executor'])}, {run['wall_seconds']:.0f} s, commit {e(str(run['git'].get('commit')))}.
<b>All our figures are from the mock world</b> (MuJoCo batch simulator, scripted co-worker and operator); the paper's are from its
real Baxter. Rows where the paper's figure is above our 95 % interval are marked red.</p>"""]
    if "success" in figs:
        parts.append(f"<img src='{figs['success']}' alt='recovery success per experiment'>")
    parts.append(_table("Overall, Exp. 3-6 by counts",
                        [(mod, m["overall"].get(mod)) for mod in ("perfect", "imperfect")]))
    if m["exp3"]:
        for mod in ("perfect", "imperfect"):
            if mod not in m["exp3"]:
                continue
            rows = [(f"behaviour {k.replace('|', ', ')}", c) for k, c in m["exp3"][mod]["cells"].items()]
            rows.append(("total", m["exp3"][mod]["total"]))
            parts.append(_table(f"Exp. 3, re-enactment, {mod} classification", rows,
                                f"{m['exp3'][mod]['not_induced']} trial(s) whose anomaly did not happen are not counted."))
        if "none" in m["exp3"]:
            parts.append(_table("Exp. 3 without recovery (baseline)", [("total", m["exp3"]["none"]["total"])]))
    for exp, r in m["adaptation"].items():
        parts.append(_table(f"Exp. {exp}, adaptation", [(mod, c) for mod, c in r.items()],
                            "; ".join(f"{mod}: {c['teachings']} teaching(s), {c['adapt_dispatches']} adapt dispatch(es), "
                                      f"{c['adaptive_false_alarms']} false alarm(s) on adaptive nodes, "
                                      f"{len(c['not_run'])} not run" for mod, c in r.items())))
    if m["exp1"]:
        o = m["exp1"]["overall"]
        parts.append(_table(f"Exp. 1 inside the Exp. 3 runs ({m['exp1']['modality']}), anomaly identification",
                            [("accuracy", o["accuracy"]), ("precision", o["precision"]), ("recall", o["recall"])]
                            + [(f"node {n} accuracy", c["accuracy"]) for n, c in m["exp1"]["per_node"].items()],
                            "Every node execution of the runs, re-enactments included; the paper's figure is its overall one."))
        if m["exp1"].get("adaptive"):
            parts.append(_table("Exp. 1 on adaptive nodes (the Exp. 4-6 runs; 6roa, 6aoa: the paper's ROA, AOA)",
                                [(f"{k}: accuracy", v["accuracy"]) for k, v in m["exp1"]["adaptive"].items()]
                                + [(f"{k}: precision", v["precision"]) for k, v in m["exp1"]["adaptive"].items()],
                                "Every execution of an adaptive node: flagged with a true anomaly in it (TP), "
                                "flagged without (FP), not flagged with one (FN), neither (TN)."))
        parts.append(_table("Exp. 2 inside the Exp. 3 runs, anomaly classification",
                            [("accuracy", m["exp2"]["accuracy"])]
                            + [(f"node {n}", c) for n, c in m["exp2"].get("per_node", {}).items()],
                            "Every flag with a true anomaly behind it, the classifier's label against the truth."))
        if "confusion" in figs:
            parts.append(f"<img src='{figs['confusion']}' alt='confusion matrix'>")
    if "gradients" in figs:
        gc = m["gradient_curves"]
        parts.append(f"<h3>Anomaly identification: the detector statistic</h3><p class='note'>Node {gc['node_id']}'s "
                     f"windowed ∇L over a nominal execution and one with a push on the arm (no recovery), its "
                     f"threshold (the paper's rule, min ∇L − range/2 over the training executions) and the first "
                     f"flag.</p><img src='{figs['gradients']}' alt='gradient curves'>")
    if "graph" in figs:
        g = m["grown_graph"]
        parts.append(f"<h3>The grown task graph</h3><p class='note'>The learned graph of trial {e(g['trial'])} "
                     f"(adaptive nodes: {e(', '.join(g['adaptive_nodes'] or []))}): milestones as boxes, nominal "
                     f"nodes blue, adaptive nodes orange on a dashed edge from their parent.</p>"
                     f"<img src='{figs['graph']}' alt='task graph'>")
    if m.get("exp2_methods"):
        w = m.get("windows") or {}
        parts.append(f"<h3>Exp. 2, inference methods against the training fraction</h3><p class='note'>"
                     f"{w.get('windows')} windows of ±2 s around the true onsets of {w.get('trials')} anomaly trials "
                     f"without recovery (per class {e(str(w.get('per_class')))}), thinned to 50 Hz for the sweep; a "
                     f"seeded stratified 70/30 split per repeat. The paper's 96.15 % is its sHDP-VAR-HMM at ±2 s on its "
                     f"real data.</p>")
        if "exp2_methods" in figs:
            parts.append(f"<img src='{figs['exp2_methods']}' alt='inference methods'>")
        rows = [(f"{method}, all training windows", pts[-1]["accuracy_pooled"])
                for method, pts in m["exp2_methods"].items() if pts]
        parts.append(_table("Exp. 2, accuracy with all training windows (pooled over repeats)", rows))
    if m.get("exp7"):
        parts.append("<h3>Exp. 7, classification reactivity</h3><p class='note'>Mean per-class accuracy (the "
                     "paper's measure) of class models fitted and tested on windows cropped to [-pre, +post] s, "
                     "stratified folds. The paper: 80-85 % at ±0.5 s, 96.15 % at ±2 s, above 90 % beyond 1 s.</p>")
        if "exp7" in figs:
            parts.append(f"<img src='{figs['exp7']}' alt='reactivity contour'>")
        rows = []
        for c in m["exp7"]["cells"]:
            if c["paper"] is None:
                continue
            b = c["balanced_accuracy"]
            ours = {"rate": b, "k": None, "n": c["accuracy"]["n"], "ci95": None,
                    "paper": c["paper"], "verdict": _verdict(b, None, c["paper"])}
            rows.append((f"pre {c['pre']} s, post {c['post']} s", ours))
        if rows:
            parts.append(_table("Exp. 7 at the paper's marked windows", rows,
                                "Ours: mean per-class accuracy (no interval: a mean of per-class rates)."))
    parts.append(f"<p class='note'>Numbers: metrics.json; configuration and versions: run.json. "
                 f"Written {e(run['finished'])}.</p></body></html>")
    return "\n".join(parts)


# ---------------------------------------------------------------------- the command
def _versions():
    out = {"python": platform.python_version()}
    for mod in ("numpy", "scipy", "mujoco", "smach", "movement_primitives", "matplotlib", "distributed"):
        try:
            m = __import__(mod)
            out[mod] = getattr(m, "__version__", "?")
        except Exception:                   # noqa: BLE001 -- a version is information, never a failure
            out[mod] = None
    return out


def _git(root):
    try:
        commit = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10).stdout.strip() or None
        dirty = bool(subprocess.run(["git", "-C", root, "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": dirty}


def build_report(seed, out_dir, size="default", workers=2, scheduler=None, skills_dir=None, bundle_dir=None,
                 say=print, progress_stream=None):
    """Run (or reuse) every job and write the report; returns ``(metrics, run)``."""
    if size not in SIZES:
        raise ValueError(f"size must be one of {sorted(SIZES)}, got {size!r}")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    skills_dir = skills_dir or os.path.join(root, "test", "data", "skills")
    bundle_dir = bundle_dir or os.path.join(root, "test", "data", "introspection_bundle")
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    planned = plan_report_jobs(seed, size, skills_dir, bundle_dir)
    os.makedirs(out_dir, exist_ok=True)
    say(f"report: {len(planned)} trials ({size}), seed {seed}, "
        f"{'Dask ' + scheduler if scheduler else str(workers) + ' local process(es)'}")
    jobs = [j for _g, j in planned]
    cache = os.path.join(out_dir, "jobs")
    results, info = run_jobs(jobs, cache, workers=workers, scheduler=scheduler, what="trials", stream=progress_stream)
    groups = {}
    for (group, _job), rec in zip(planned, results):
        groups.setdefault(group, []).append(rec)
    # the sweeps: model fits on the windows of the window trials (shared by every sweep job)
    from .sweeps import shared_windows
    import hashlib
    import json as _json
    shared = shared_windows(groups.get("windows", []))
    digest = hashlib.sha256(_json.dumps(shared, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    sweep = plan_sweep_jobs(seed, size, digest) if shared["labels"] else []
    sjobs = [j for _g, j in sweep]
    say(f"report: {len(sjobs)} model fits of the Exp. 2 / Exp. 7 sweeps on {len(shared['labels'])} windows")
    s_results, s_info = run_jobs(sjobs, cache, workers=workers, scheduler=scheduler, shared=shared,
                                 what="fits", stream=progress_stream)
    for (group, _job), rec in zip(sweep, s_results):
        groups.setdefault(group, []).append(rec)
    info = dict(info, sweeps={k: v for k, v in s_info.items()}, windows_digest=digest)
    metrics = report_metrics(groups)
    run = {"schema_version": REPORT_SCHEMA_VERSION, "seed": int(seed), "size": size, "sizes": SIZES[size],
           "command": sys.argv, "scheduler": scheduler, "workers": workers,
           "skills": {"path": os.path.abspath(skills_dir), "digest": digest_path(skills_dir)},
           "bundle": {"path": os.path.abspath(bundle_dir), "digest": digest_path(bundle_dir)},
           "world": metrics["world"], "versions": _versions(), "git": _git(root),
           "host": {"machine": platform.machine(), "system": platform.platform(), "cpus": os.cpu_count()},
           "jobs": info, "started": started,
           "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "wall_seconds": round(time.perf_counter() - t0, 1)}
    figs = figures(metrics, out_dir)
    write_json(os.path.join(out_dir, "metrics.json"), metrics)
    write_json(os.path.join(out_dir, "run.json"), run)
    atomic_write_text(os.path.join(out_dir, "index.html"), page(metrics, run, figs))
    return metrics, run


def summary_line(metrics, run):
    o = metrics["overall"]

    def f(c):
        return "–" if c["rate"] is None else f"{100 * c['rate']:.1f} % ({c['k']}/{c['n']})"
    return (f"report: Exp. 3-6 success {f(o['perfect'])} perfect / {f(o['imperfect'])} imperfect "
            f"(paper {PAPER_OVERALL['perfect']} / {PAPER_OVERALL['imperfect']} %, real Baxter; ours: mock world), "
            f"{run['jobs']['planned']} trials ({run['jobs']['cached']} cached) in {run['wall_seconds']:.0f} s")
