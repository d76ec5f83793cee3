"""``evaluate recovery --exp 3``: re-enactment of accidental anomalies in the batch world (paper, Exp. 3).

Plan (all seeded from ``--seed``; a trial's world seed is ``trial_seed(seed, 3, cell * 1000 + i)``):

* **anomaly trials** -- for every entry of the ``exp3`` scenario (the paper's "Node" lists: 1 HC;
  2 HC, TC, OS, NO; 3 HC, OS; 4 HC -- paper node = behaviour, our nodes 1 | 2 + 3 | 4 | 5),
  ``trials_per_cell`` trials, the co-worker inducing the anomaly at the first visit of the node
  (the last of every fourth trial's two objects), each run under every modality on the same
  world seed: ``perfect`` and ``imperfect`` classification, and ``none`` (no recovery) for the
  first ``baseline_per_cell`` trials of a cell;
* **nominal trials** (anomalies off) under ``imperfect`` with and without resuming false alarms.

A trial counts for its cell when its anomaly really happened (the simulator's log); it succeeds
when the task ends ``task_done`` with every object really in the box.  ``metrics.json`` holds per
modality the success per cell and overall (counts and Wilson 95 % intervals), identification and
classification inside the runs (every node execution, re-enactments included), the
self-corrections, the false alarms and how many were resumed, and the flag -> hold and flag ->
dispatch delays (sim time).  Trials are cached in ``OUT/trials`` (one JSON per trial and
modality, keyed by its spec).
"""

import math
import os
import time
from collections import Counter

import numpy as np

from ..io import read_json, write_json
from .metrics import score_execution
from .plan import COWORKERS, trial_configs, trial_seed

__all__ = ["plan_recovery_trials", "evaluate_recovery", "recovery_metrics", "wilson", "PAPER_EXP3", "BEHAVIOUR_OF_NODE"]

#: our node id -> the paper's Exp. 3 "Node" (the behaviour)
BEHAVIOUR_OF_NODE = {1: 1, 2: 2, 3: 2, 4: 3, 5: 4}
#: the paper's Exp. 3 success rates (%, real Baxter): modality -> {(paper node, label): rate}, "total"
PAPER_EXP3 = {
    "perfect": {"cells": {(1, "HC"): 100.0, (2, "HC"): 100.0, (2, "TC"): 100.0, (2, "OS"): 100.0, (2, "NO"): 100.0,
                          (3, "HC"): 100.0, (3, "OS"): 90.0, (4, "HC"): 100.0}, "total": 98.75},
    "imperfect": {"cells": {(1, "HC"): 95.0, (2, "HC"): 85.0, (2, "TC"): 98.3, (2, "OS"): 88.3, (2, "NO"): 80.0,
                            (3, "HC"): 91.7, (3, "OS"): 95.0, (4, "HC"): 95.0}, "total": 92.8},
}
EVAL_SCHEMA_VERSION = 1
#: false-alarm bait of the nominal trials: FT noise bursts per s of a node (``sim.anomalies``;
#: ``experiments.plan.trial_configs``).  Without it the mock world's nominal executions raise no
#: flag, while the real detector fired on 2 of the ~127 non-anomalous executions of the real
#: development split (its two ``false_positive`` windows)
NOMINAL_BAIT = 0.02


def wilson(k, n, z=1.96):
    """Wilson score interval (lo, hi) of k successes in n trials (None for n = 0)."""
    if n == 0:
        return None
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return [round(max(0.0, c - h), 4), round(min(1.0, c + h), 4)]


def plan_recovery_trials(seed, trials_per_cell=8, baseline_per_cell=2, nominal=4, modalities=("perfect", "imperfect"),
                         bait=NOMINAL_BAIT):
    from ..sim.anomalies import SCENARIOS

    specs = []
    for e, (label, node) in enumerate(SCENARIOS["exp3"]):
        for i in range(int(trials_per_cell)):
            visit = 1 if i % 4 == 3 else 0
            base = {"kind": "anomaly", "scenario_index": e, "label": label, "node": node, "visit": visit,
                    "objects": visit + 1, "coworker": i % len(COWORKERS), "seed": trial_seed(seed, 3, e * 1000 + i),
                    "index": i}
            mods = list(modalities) + (["none"] if i < int(baseline_per_cell) else [])
            for m in mods:
                specs.append(dict(base, name=f"exp3_{label}{node}_{i:03d}_{m}", modality=m, resume=True))
    for i in range(int(nominal)):
        base = {"kind": "nominal", "scenario_index": -1, "label": None, "node": None, "visit": 0, "objects": 2,
                "coworker": i % len(COWORKERS), "seed": trial_seed(seed, 4, i), "index": i}
        if bait:
            base.update(bait=float(bait), bait_kinds=["ft_glitch"])
        for resume in (True, False):
            specs.append(dict(base, name=f"nominal_{i:03d}_{'resume' if resume else 'noresume'}",
                              modality="imperfect", resume=resume))
    return specs


def run_spec(spec, skills_dir, bundle_dir, critic_seed, **kw):
    """One recovery trial of a planned ``spec`` (this module's or ``loop_dataset``'s) in this
    process, quietly; ``kw`` goes to :func:`~.recovery_trials.run_recovery_trial`.  Returns its dict."""
    import logging

    from ..introspection.bundle import IntrospectionBundle
    from ..recovery import load_recovery_settings
    from ..task.runner import quiet_smach
    from .recovery_trials import run_recovery_trial

    logging.getLogger("smach_recovery").setLevel(logging.CRITICAL)
    quiet_smach()
    sim_cfg, task_cfg = trial_configs(spec)
    if spec["kind"] == "anomaly":
        sim_cfg = _with_visit(sim_cfg, spec["visit"])
    return run_recovery_trial(sim_cfg, task_cfg, skills_dir, IntrospectionBundle.load(bundle_dir), spec["modality"],
                              load_recovery_settings(), spec["name"], objects_total=spec["objects"],
                              critic_seed=critic_seed, sim_limit=120.0 + 60.0 * spec["objects"], **kw)


def _job(spec, out_dir, skills_dir, bundle_dir, critic_seed):
    rec = run_spec(spec, skills_dir, bundle_dir, critic_seed + spec["index"], resume_false_alarms=spec["resume"])
    rec["spec"] = spec
    write_json(os.path.join(out_dir, f"{spec['name']}.json"), rec)
    return spec["name"], rec["wall_seconds"]


def _with_visit(sim_cfg, visit):
    from dataclasses import replace
    return replace(sim_cfg, anomalies=replace(sim_cfg.anomalies, visit=int(visit)))


def _cached(out_dir, spec):
    path = os.path.join(out_dir, f"{spec['name']}.json")
    if not os.path.exists(path):
        return None
    try:
        rec = read_json(path, "recovery trial")
    except Exception:             # a broken cache file is simply re-run
        return None
    return rec if rec.get("spec") == spec else None


def evaluate_recovery(out_dir, seed, skills_dir, bundle_dir, trials_per_cell=8, baseline_per_cell=2, nominal=4,
                      jobs=2, say=print, bait=NOMINAL_BAIT):
    trials_dir = os.path.join(out_dir, "trials")
    os.makedirs(trials_dir, exist_ok=True)
    specs = plan_recovery_trials(seed, trials_per_cell, baseline_per_cell, nominal, bait=bait)
    done = {s["name"]: _cached(trials_dir, s) for s in specs}
    todo = [s for s in specs if done[s["name"]] is None]
    say(f"recovery trials: {len(specs) - len(todo)} cached, running {len(todo)} in {jobs} process(es)")
    t0 = time.perf_counter()
    run_jobs(_star_job, [(s, trials_dir, skills_dir, bundle_dir, int(seed)) for s in todo], jobs, say)
    records = [read_json(os.path.join(trials_dir, f"{s['name']}.json"), "recovery trial") for s in specs]
    metrics = recovery_metrics(records)
    metrics.update(schema_version=EVAL_SCHEMA_VERSION, seed=int(seed), bundle=os.path.abspath(bundle_dir),
                   skills=os.path.abspath(skills_dir), trials_per_cell=int(trials_per_cell),
                   world="mock Baxter (batch simulator)", wall_seconds=round(time.perf_counter() - t0, 1))
    write_json(os.path.join(out_dir, "metrics.json"), metrics)
    return metrics


def _star_job(a):
    return _job(*a)


def run_jobs(star, args, jobs, say, every=10):
    """``star(a)`` for every ``a`` of ``args``: in ``jobs`` spawned processes (in this one for
    ``jobs == 1``), saying every ``every`` trials how many are done."""
    import multiprocessing as mp

    t0 = time.perf_counter()

    def progress(n):
        if n % every == 0 or n == len(args):
            say(f"  {n}/{len(args)} trials ({time.perf_counter() - t0:.0f} s)")

    if not args:
        return
    if int(jobs) > 1:
        with mp.get_context("spawn").Pool(int(jobs)) as pool:
            for n, _ in enumerate(pool.imap_unordered(star, args), 1):
                progress(n)
    else:
        for n, a in enumerate(args, 1):
            star(a)
            progress(n)


def _rate(k, n):
    return {"success": k, "n": n, "rate": None if n == 0 else round(k / n, 4), "ci95": wilson(k, n)}


def recovery_metrics(records):
    """The metrics of :mod:`this module's docs <smach_recovery.experiments.recovery_eval>` from trial dicts."""
    out = {"modalities": {}, "paper": {m: {"cells": {f"{b}|{lab}": v for (b, lab), v in p["cells"].items()},
                                           "total": p["total"]} for m, p in PAPER_EXP3.items()}}
    by_mod = {}
    for r in records:
        by_mod.setdefault((r["spec"]["kind"], r["modality"], r["spec"].get("resume", True)), []).append(r)
    for (kind, mod, resume), recs in sorted(by_mod.items(), key=lambda kv: str(kv[0])):
        if kind == "anomaly":
            out["modalities"][mod] = _anomaly_metrics(recs)
        else:
            key = "nominal_resume" if resume else "nominal_noresume"
            out[key] = _nominal_metrics(recs)
    return out


def _induced(r):
    """The trial's planned anomaly happened (is in the simulator's log)."""
    return any(a["label"] == r["spec"]["label"] for a in r["anomalies"])


def _anomaly_metrics(recs):
    cells, total, not_induced = {}, [0, 0], 0
    failures = []
    for r in recs:
        if not _induced(r):
            not_induced += 1
            continue
        key = f"{BEHAVIOUR_OF_NODE[r['spec']['node']]}|{r['spec']['label']}"
        c = cells.setdefault(key, [0, 0])
        c[0] += int(r["success"])
        c[1] += 1
        total[0] += int(r["success"])
        total[1] += 1
        if not r["success"]:
            failures.append({"trial": r["name"], "error": r["error"], "in_box": r["objects_in_box"],
                             "objects": r["objects_total"]})
    m = {"cells": {k: _rate(*v) for k, v in sorted(cells.items())}, "total": _rate(*total),
         "trials": len(recs), "not_induced": not_induced, "failures": failures[:50]}
    m.update(_inside_metrics(recs))
    return m


def _nominal_metrics(recs):
    ok = sum(int(r["success"]) for r in recs)
    events = [e for r in recs for e in r["recoveries"]]
    return {"trials": len(recs), "failed": len(recs) - ok, "success": _rate(ok, len(recs)),
            "flags": sum(len(r["flags"]) for r in recs),
            "decisions": dict(Counter(e["decision"] for e in events)),
            "failures": [{"trial": r["name"], "error": r["error"]} for r in recs if not r["success"]][:20]}


def _inside_metrics(recs):
    """AD over every node execution of the runs, AC over every classified true-positive flag,
    self-corrections, false alarms and the delays."""
    ad = Counter()
    ad_node = {}
    for r in recs:
        flags = sorted(f["stamp"] for f in r["flags"])
        onsets_all = [a["onset"] for a in r["anomalies"]]
        for node, a, b in r["executions"]:
            if not 0 < node < 1000:
                continue
            inside = [f for f in flags if a <= f <= b + 1e-9]
            first = inside[0] if inside else None
            onsets = [o for o in onsets_all if a - 0.25 <= o <= b]
            kind, _m, _d, extra = score_execution(first, onsets)
            ad[kind] += 1
            ad[("FP" if extra else None)] += int(extra)
            ad_node.setdefault(node, Counter())[kind] += 1
    ad.pop(None, None)
    events = [e for r in recs for e in r["recoveries"]]
    classified = [e for e in events if e.get("true_label") and e.get("classifier_label")]
    correct = sum(e["classifier_label"] == e["true_label"] for e in classified)
    confusion = Counter(f"{e['true_label']}->{e['classifier_label']}" for e in classified)
    false_alarms = [e for e in events if not e.get("true_label")]
    self_corr = 0
    for r in recs:
        ev = r["recoveries"]
        wrong = [i for i, e in enumerate(ev) if e.get("true_label") and e.get("label") != e["true_label"]]
        if r["success"] and wrong and wrong[0] < len(ev) - 1:
            self_corr += 1
    holds = [f["hold_delay"] for r in recs for f in r["flags"] if f.get("hold_delay") is not None]
    dispatch = [e["dispatch_delay"] for e in events if e.get("dispatch_delay") is not None]
    return {
        "identification": dict(_ratios(ad), per_node={str(n): _ratios(c) for n, c in sorted(ad_node.items())}),
        "classification": {"n": len(classified), "correct": correct,
                           "accuracy": None if not classified else round(correct / len(classified), 4),
                           "confusion": dict(sorted(confusion.items()))},
        "self_corrections": self_corr,
        "false_alarms": {"n": len(false_alarms), "decisions": dict(Counter(e["decision"] for e in false_alarms))},
        "rounds": dict(Counter(len(r["recoveries"]) for r in recs)),
        "flag_to_hold_s": _quantiles(holds), "flag_to_dispatch_s": _quantiles(dispatch),
    }


def _ratios(c):
    tp, fp, fn, tn = (c.get(k, 0) for k in ("TP", "FP", "FN", "TN"))
    n = tp + fp + fn + tn

    def div(a, b):
        return None if b == 0 else round(a / b, 4)
    return {"TP": tp, "FP": fp, "FN": fn, "TN": tn, "accuracy": div(tp + tn, n), "precision": div(tp, tp + fp),
            "recall": div(tp, tp + fn)}


def _quantiles(x):
    if not x:
        return None
    x = np.asarray(x, float)
    return {"n": int(len(x)), "median": round(float(np.median(x)), 4), "p90": round(float(np.quantile(x, 0.9)), 4),
            "max": round(float(x.max()), 4)}
