"""``evaluate recovery --exp 4a1|4a2|4b|4c|5|6roa|6aoa``: adaptation to persistent anomalies in the batch world
(paper, Exp. 4; its sub-experiment names).

* **4a1** (paper 4a.1, "@2TC": two objects placed so close that a finger keeps hitting the
  neighbour at pick; the operator teaches turning the wrist by pi/2 about the approach axis): the
  co-worker puts a neighbour where a finger of the first object's pick descends
  (pre-pick-to-pick visit 0) and leaves it standing (``anomalies.tc_transient: false``), so every
  re-enacted descent -- the re-enacted pre-pick goes back to the same object -- lands on it again;
  the second object gets its own close neighbour (visit 3, or 4 after a misread label), which
  the learned node avoids at once.  The cell holds only objects the turned grasp can hold
  (:func:`turnable_objects`: not the soap box, longer than the opening allows).
* **4a2** (paper 4a.2, "@3WC": a tall object that keeps hitting the box wall during move-to-box;
  the operator teaches lifting over the wall): the co-worker raises a box flap where the first
  object crosses the wall (move-to-box visit 0; it stays while the robot re-enacts and is folded
  back when the arm leaves for the next object) and raises it again for the second object (visit
  3 or 4: the first object's re-enactments before the teaching are visits 1-2, or 1-3 after a
  misread label).  A flap left standing for the whole run (``anomalies.wc_flap_stays``) also
  blocks the way out of the box after place, which the operator has no demonstration for.
* **4b** (paper 4b, "@2TC, @3WC": two adaptations learned incrementally in one run): both of the
  above for each of the two objects -- the first object's pick and move-to-box each need a
  teaching, the second object's are dispatched to the two adaptive nodes by key.
* **4c** (paper 4c, "@2TC, @3WC, @4TC": three adaptations): 4b and an object standing in the
  place slot (the co-worker has put it where the held object is to go, and leaves it; for the
  second object it moves it into that object's slot); the operator teaches moving across to a
  clear slot of the other row, and the learned displacement is applied to the second object's
  slot.
* **5** (paper Exp. 5, "@2TC-RE @3HC-RE @3WC-AD @4TC-AD": both policies in one run): the
  first object meets an accidental TC at pick (the neighbour is taken away once the robot backs
  off: re-enacted), an accidental HC at move-to-box (re-enacted) and an object left in its place
  slot (persistent: taught); the second object meets a raised flap at move-to-box (taught) and an
  object in its slot (dispatched to the adaptive node).  The paper ran Exp. 5 with the
  adaptations of Exp. 4 already learned; here they are learned inside the run.
* **6roa** (paper Exp. 6 ROA, "@3WC-AD1, @HC->OS-RE": a re-enactment over an adaptation): 4a2,
  and a person pushing the held object (30 N, 0.3 s) while the second object is carried over
  the flap by the adaptive node -- an anomaly during an adaptive node, often knocking the
  object out (OS); the adaptive node's inherited policies re-enact (a re-pick after an OS).
* **6aoa** (paper Exp. 6 AOA, "@2TC-AD1, @2TC-AD2": an adaptation over an adaptation): 4a1, and
  a second neighbour where the adaptive pick's turned, fully open fingers land; node 6's TC
  persists and the operator teaches a sideways slide with the fingers held just open enough
  (node 7, a child of node 6); the second object runs pick -> 6 -> 7 by key.  Only the slim
  bottles are picked (``AOA_OBJECTS``: the narrowed fingers need room beside the second
  neighbour); docs/recovery.md, "Exp. 6 AOA".

The robot starts with the nominal graph (a store of its own per trial), so each trial must: flag
the collision, re-enact it twice (it persists), pause and learn an adaptive node from the scripted
operator's one demonstration, run it, and -- for the second object -- dispatch to it by key.  A
trial succeeds when the task ends ``task_done`` with both objects really in the box (the
simulator's ground truth).

Per modality (``perfect`` / ``imperfect`` classification) ``metrics.json`` holds the success
count with its Wilson 95 % interval, how many teachings were needed (and refused
demonstrations), how often a later collision went to an adaptive node (``adapt``), the adaptive
nodes' executions and flags (identification on adaptive nodes: a flag there with no true
anomaly is a false alarm), and the failures with their reasons.  Trials are cached in
``OUT/trials`` (one JSON per trial, keyed by its spec).

Visits count a node's runs (a node going on after its own transit back onto its path is the
same run).
"""

import dataclasses
import os
import shutil
import time

from ..io import read_json, write_json
from .plan import COWORKERS, trial_configs, trial_seed
from .recovery_eval import wilson

__all__ = ["plan_adaptation_trials", "evaluate_adaptation", "adaptation_metrics", "planned_anomalies_happened",
           "PAPER_EXP4", "ADAPTATION_EXPERIMENTS", "turnable_objects"]

#: the paper's Exp. 4 adaptive recovery success (real Baxter, %): 4a.1 as its text gives it, the
#: other sub-experiments by the average over 4a-4c the text gives (85.0 / 77.5 %)
PAPER_EXP4 = {"4a1": {"perfect": 90.0, "imperfect": 95.0}, "average": {"perfect": 85.0, "imperfect": 77.5},
              # Exp. 5 (re-enactment and adaptation in one run) and Exp. 6 ROA (re-enactment over an
              # adaptation), as the paper's text gives them
              "5": {"perfect": 90.0, "imperfect": 80.0}, "6roa": {"perfect": 100.0, "imperfect": 70.0},
              "6aoa": {"perfect": 80.0, "imperfect": 90.0}}
_TC_AT_PICK = (("TC", 2, 0), ("TC", 2, 3), ("TC", 2, 4))
_WC_AT_BOX = (("WC", 4, 0), ("WC", 4, 3), ("WC", 4, 4))
_TC_AT_PLACE = (("TC", 5, 0), ("TC", 5, 3), ("TC", 5, 4))
# Exp. 6 AOA: the first object's pick runs visits 0-2 (taught: node 6), then 3-4 (each time on to
# node 6, whose TC is re-enacted twice and taught: node 7); the second object's pick is visit 5
# (6 after a misread label).  The neighbours stand on the same side of the grasp both times (the
# taught slide comes in from the free side: the paper's Exp. 6 spatial relations, kept); the
# second stands where the turned open finger descends, its edge on the finger's centre line at
# the grasp (so fingers held just open enough pass it) and lower than the palm at the grasp.  Once the robot
# holds the object the co-worker takes both back (they are not the robot's to pack).
_TC_AT_PICK_AOA = tuple(("TC", 2, v, {"side": 1, "cleared_after_pick": True}) for v in (0, 5, 6))
_TC_AT_TURNED_PICK = tuple(("TC", 6, v, {"side": 1, "overlap": 0.0, "below_palm": True, "at": 0.45,
                                         "at_grasp": True, "cleared_after_pick": True}) for v in (0, 3, 4))
#: Exp. 6 AOA's objects: the slim bottles, whose width leaves the narrowed fingers room beside
#: the second neighbour (the co-worker puts these two in the bin and keeps the others at hand)
AOA_OBJECTS = ("water_bottle", "spray_bottle")
#: experiments this module runs: name -> (anomaly entries (kind, node, visit), objects, anomaly settings)
ADAPTATION_EXPERIMENTS = {
    # a neighbour so close that a finger lands on it, left standing: every pick descent meets it
    "4a1": (_TC_AT_PICK, 2, {"tc_transient": False}),
    # a box flap raised where the held object crosses the wall, standing while the robot re-enacts
    "4a2": (_WC_AT_BOX, 2, {}),
    "4b": (_TC_AT_PICK + _WC_AT_BOX, 2, {"tc_transient": False}),
    # and an object standing in the place slot, left there
    "4c": (_TC_AT_PICK + _WC_AT_BOX + _TC_AT_PLACE, 2, {"tc_transient": False}),
    # paper Exp. 5, "@2TC-RE @3HC-RE @3WC-AD @4TC-AD": the first object meets an accidental TC
    # at pick (the co-worker takes the neighbour away), an accidental HC at move-to-box and an
    # object left in its place slot (persistent: taught); the second object meets a flap at
    # move-to-box (its visit 2: persistent, taught) and an object in its slot (to the adaptive node)
    "5": ((("TC", 2, 0, {"stays": False}), ("HC", 4, 0), ("WC", 4, 2)) + _TC_AT_PLACE, 2, {"tc_transient": False}),
    # paper Exp. 6 ROA, "@3WC-AD1, @HC->OS-RE": a person pushes the held object while the
    # second object is carried over the flap by the adaptive node (node 6 run 1; a push this
    # hard often knocks it out of the fingers: an OS), which the inherited policies re-enact
    "6roa": (_WC_AT_BOX + (("HC", 6, 1, {"link": "held_object", "force": 30.0, "duration": 0.3}),), 2, {}),
    # paper Exp. 6 AOA, "@2TC-AD1, @2TC-AD2": 4a1's neighbour, and a second one where the turned
    # fingers of the adaptive pick (node 6) descend, both left standing: node 6's TC persists
    # and is taught as node 7 (a sideways slide); the second object meets both again
    "6aoa": (_TC_AT_PICK_AOA + _TC_AT_TURNED_PICK, 2, {"tc_transient": False}),
}
SCHEMA_VERSION = 1


def turnable_objects(sim_cfg, clearance=0.01):
    """The objects the gripper can also grasp turned by pi/2 about the approach axis: round ones,
    and boxes whose longer side leaves ``clearance`` each side in the open gripper (the soap box,
    0.095 m long in a 0.10 m opening, does not).  Exp. 4a.1's demonstration turns the wrist; the
    paper's trials used objects that allow it, and the robot picks whatever is next in the bin."""
    width = float(sim_cfg.gripper.max_width)
    return tuple(o.name for o in sim_cfg.objects
                 if o.shape == "bottle" or max(o.size[:2]) + 2 * clearance <= width + 1e-9)


def plan_adaptation_trials(exp, seed, trials=8, modalities=("perfect", "imperfect")):
    if exp not in ADAPTATION_EXPERIMENTS:
        raise ValueError(f"adaptation experiment must be one of {sorted(ADAPTATION_EXPERIMENTS)}, got {exp!r}")
    entries, objects, settings = ADAPTATION_EXPERIMENTS[exp]
    specs = []
    for i in range(int(trials)):
        base = {"kind": "anomaly", "exp": exp, "scenario_index": 6, "coworker": i % len(COWORKERS),
                "seed": trial_seed(seed, 40, i), "index": i, "objects": objects,
                "entries": [list(e) for e in entries]}
        if settings:
            base["anomalies"] = dict(settings)
        transient = settings.get("tc_transient", True)
        if exp == "6aoa":
            base["world_objects"] = "aoa"           # the slim bottles; the rest stand in the way
        elif any(e[0] == "TC" and e[1] == 2 and (e[3] if len(e) > 3 else {}).get("stays", not transient)
               for e in entries):
            base["world_objects"] = "turnable"      # a persistent TC at pick: see turnable_objects
        for m in modalities:
            specs.append(dict(base, name=f"exp{exp}_{i:03d}_{m}", modality=m))
    return specs


def run_adaptation_spec(spec, skills_dir, bundle_dir, store_dir, critic_seed=0, keep_store=False,
                        adaptive_own_detectors=False):
    """One trial of ``spec`` in this process, quietly, learning into ``store_dir`` (emptied first,
    unless ``keep_store``: a robot that goes on with what it learned in earlier trials)."""
    import logging

    from ..introspection.bundle import IntrospectionBundle
    from ..recovery import load_recovery_settings
    from ..task.runner import quiet_smach
    from .recovery_trials import run_recovery_trial

    logging.getLogger("smach_recovery").setLevel(logging.CRITICAL)
    quiet_smach()
    sim_cfg, task_cfg = trial_configs(spec)
    plan = dataclasses.replace(sim_cfg.anomalies, enabled=True, scenario="list",
                               entries=[tuple(e) for e in spec["entries"]], **spec.get("anomalies", {}))
    sim_cfg = dataclasses.replace(sim_cfg, anomalies=plan)
    if spec.get("world_objects") == "turnable":
        # only objects the taught wrist turn can grasp the other way are in the cell
        keep = set(turnable_objects(sim_cfg))
        sim_cfg = dataclasses.replace(sim_cfg, objects=tuple(o for o in sim_cfg.objects if o.name in keep))
    elif spec.get("world_objects") == "aoa":
        sim_cfg = dataclasses.replace(sim_cfg, coworker=dataclasses.replace(sim_cfg.coworker, places=AOA_OBJECTS))
    if not keep_store:
        shutil.rmtree(store_dir, ignore_errors=True)
    return run_recovery_trial(sim_cfg, task_cfg, skills_dir, IntrospectionBundle.load(bundle_dir), spec["modality"],
                              load_recovery_settings(), spec["name"], objects_total=spec["objects"],
                              critic_seed=critic_seed, sim_limit=150.0 + 60.0 * spec["objects"],
                              store_dir=store_dir, teach=True, adaptive_own_detectors=adaptive_own_detectors)


def planned_anomalies_happened(record):
    """Did the trial meet what it was planned for?  Every visit-0 entry of its plan (the first
    object's conditions) must be in its anomaly log: the world may find no room for a condition
    (no neighbour fits beside the target, say) -- such a trial tests nothing and is not counted."""
    entries = (record.get("spec") or {}).get("entries") or []
    seen = {(a["label"], a["node_id"]) for a in record.get("anomalies", [])}
    return all((e[0], e[1]) in seen for e in entries if e[2] == 0)


def adaptation_metrics(records, exp="average"):
    """Per modality: success, teachings, adapt dispatches, adaptive-node flags, failures; trials
    whose planned anomalies did not happen (:func:`planned_anomalies_happened`) are listed as
    ``not_run`` and not counted."""
    out = {}
    for m in sorted({r["modality"] for r in records}):
        every = [r for r in records if r["modality"] == m]
        ran = [planned_anomalies_happened(r) for r in every]
        rs = [r for r, ok in zip(every, ran) if ok]
        not_run = [r["name"] for r, ok in zip(every, ran) if not ok]
        ok = sum(1 for r in rs if r["success"])
        taught = [t for r in rs for t in r.get("teachings", [])]
        adaptive_ids = {}
        for r in rs:
            for t in r.get("teachings", []):
                if t.get("node_id"):
                    adaptive_ids.setdefault(r["name"], set()).add(int(t["node_id"]))
        executions = sum(sum(1 for e in r["executions"] if e[0] in adaptive_ids.get(r["name"], ())) for r in rs)
        flags = [f for r in rs for f in r["flags"] if int(f["node_id"]) in adaptive_ids.get(r["name"], ())]
        out[m] = {
            "trials": len(rs), "succeeded": ok, "success_rate": round(ok / len(rs), 4) if rs else None,
            "wilson95": wilson(ok, len(rs)),
            "teachings": len(taught), "learned": sum(1 for t in taught if t.get("node")),
            "refused_demonstrations": sum(len(t.get("refused") or []) for t in taught),
            "trials_that_taught": sum(1 for r in rs if r.get("teachings")),
            "adapt_dispatches": sum(1 for r in rs for e in r["recoveries"] if e.get("decision") == "adapt"),
            "adaptive_executions": executions,
            "adaptive_flags": len(flags),
            "adaptive_false_alarms": sum(1 for f in flags if f.get("true_label") is None),
            "adaptive_true_flags": sum(1 for f in flags if f.get("true_label") is not None),
            "paper_rate": PAPER_EXP4.get(exp, PAPER_EXP4["average"]).get(m),
            "failures": [{"name": r["name"], "error": r["error"], "objects_in_box": r["objects_in_box"]}
                         for r in rs if not r["success"]],
            "not_run": not_run,
        }
    return out


def evaluate_adaptation(exp, seed, out_dir, trials=8, skills_dir=None, bundle_dir=None, modalities=("perfect", "imperfect"),
                        log=print):
    """Run (or reuse from ``OUT/trials``) every planned trial; writes and returns ``metrics.json``."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    skills_dir = skills_dir or os.path.join(root, "test", "data", "skills")
    bundle_dir = bundle_dir or os.path.join(root, "test", "data", "introspection_bundle")
    trials_dir = os.path.join(out_dir, "trials")
    os.makedirs(trials_dir, exist_ok=True)
    t0 = time.perf_counter()
    records = []
    for spec in plan_adaptation_trials(exp, seed, trials, modalities):
        path = os.path.join(trials_dir, f"{spec['name']}.json")
        rec = read_json(path, "trial record") if os.path.exists(path) else None
        if rec is None or rec.get("spec") != spec:
            rec = run_adaptation_spec(spec, skills_dir, bundle_dir, os.path.join(out_dir, "stores", spec["name"]),
                                      critic_seed=spec["index"])
            rec["spec"] = spec
            write_json(path, rec)
        records.append(rec)
        log(f"{spec['name']}: {'ok' if rec['success'] else 'FAILED'} ({rec['objects_in_box']}/{spec['objects']} in the box, "
            f"{len(rec.get('teachings', []))} teaching(s), decisions "
            f"{[e.get('decision') for e in rec['recoveries']]}){'' if rec['success'] else ': ' + str(rec['error'])}")
    metrics = {"schema_version": SCHEMA_VERSION, "experiment": f"exp{exp}", "seed": int(seed), "trials": int(trials),
               "world": "mock world (batch simulator, MuJoCo)", "skills": skills_dir, "bundle": bundle_dir,
               "wall_seconds": round(time.perf_counter() - t0, 1), "modalities": adaptation_metrics(records, exp)}
    write_json(os.path.join(out_dir, "metrics.json"), metrics)
    return metrics
