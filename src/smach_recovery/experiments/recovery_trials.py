"""One kitting trial with the recovery loop on the batch simulator (paper, Exp. 3).

The machine is the ROS node's (:func:`~smach_recovery.task.runner.run_graph` over the same
graph, with :class:`~smach_recovery.task.recovery_state.RecoveryRuntime`); the introspection is
the feature node's and the classification service's code in-process
(:class:`~smach_recovery.introspection.inprocess.InProcessIntrospection`) and the critic is the
critic node's :class:`~smach_recovery.recovery.RecoveryCritic`.  A trial returns a plain dict:
the true anomalies (the simulator's log), every flag, every recovery round (label, source,
decision, result), the node executions, and whether the task succeeded -- judged by the
simulator's ground truth (the objects really in the box), not by the task's own count.

Modalities: ``imperfect`` (the classifier's label), ``perfect`` (the true class for a flag
that has one), ``none`` (no recovery: flags are raised and recorded but nothing acts on them --
the world without the recovery loop).
"""

import time

import numpy as np

from ..task.anomaly import EARLY, LATE, true_label_of, true_label_of_flag

__all__ = ["run_recovery_trial", "true_label_of", "RECOVERY_MODALITIES", "EARLY", "LATE"]

RECOVERY_MODALITIES = ("perfect", "imperfect", "none")


def _executions(tag_log, t_end):
    """``[(node, start, end)]`` of every run of one tag > 0 in the robot's tag log."""
    out = []
    for (t, tag), nxt in zip(tag_log, list(tag_log[1:]) + [(t_end, 0)]):
        if tag > 0 and nxt[0] > t:
            if out and out[-1][0] == tag and abs(out[-1][2] - t) < 1e-9:
                out[-1] = (tag, out[-1][1], nxt[0])
            else:
                out.append((int(tag), float(t), float(nxt[0])))
    return out


def run_recovery_trial(sim_cfg, task_cfg, skills_dir, bundle, modality, critic_settings, name,
                       objects_total=None, critic_seed=0, resume_false_alarms=True, max_rounds_per_object=4,
                       hold_timeout=30.0, sim_limit=None, keep_false_alarm_windows=False, keep_windows=False,
                       store_dir=None, teach=False, operator_seed=None, adaptive_detector_factor=0.5,
                       adaptive_own_detectors=False, relax_on_false_alarm=None):
    """Run the kitting machine once with recovery (see the module docs); returns a dict.

    ``keep_windows``: the dict gains ``windows``, one entry per classified flag -- its stamp,
    node, true label (None: no true anomaly near it) and the ±window ``t`` / ``X`` arrays exactly
    as the classifier saw them (arm holding after the flag): the training windows of
    :mod:`.loop_dataset`.

    ``teach``: a persistent anomaly is taught by the mock world's scripted operator
    (:class:`~smach_recovery.sim.operator.ScriptedOperator`) and the learned adaptive node runs;
    ``store_dir``: the learned graph's :class:`~smach_recovery.task.store.GraphStore` (read at
    start: a robot keeps what it learned; written by teaching).  The dict gains ``teachings``
    and ``graph_revisions``.  ``adaptive_own_detectors`` (with a store; off by default -- measured
    worse, docs/recovery.md): adaptive nodes collect
    their nominal executions into the store and get a detector of their own after 7
    (:mod:`~smach_recovery.introspection.adaptive_detectors`); the dict gains
    ``adaptive_detectors`` (fits in this run) and ``adaptive_detectors_in_use``.

    ``relax_on_false_alarm`` (None: ``detector.relax_on_false_alarm`` of config/introspection.yaml):
    a resumed false alarm relaxes its node's detector by the paper's rule
    (:meth:`~smach_recovery.introspection.inprocess.InProcessIntrospection.accept_false_alarm`);
    each entry of ``false_alarms`` then says ``threshold`` [old, new] (None: not relaxed)."""
    from ..introspection.inprocess import InProcessIntrospection
    from ..sim import SimFrames, SimRobot, Simulator
    from ..skills import SkillLibrary
    from ..task.adaptation import TEACHING_TAG, conservative_detectors, conservative_reference
    from ..task.anomaly import FlagWatch
    from ..task.graph import TASK_DONE
    from ..task.kitting import kitting_graph
    from ..task.recovery_state import RecoveryRuntime
    from ..task.runner import run_graph, runtime_from_config

    if modality not in RECOVERY_MODALITIES:
        raise ValueError(f"modality must be one of {RECOVERY_MODALITIES}, got {modality!r}")
    sim = Simulator(sim_cfg)
    robot = SimRobot(sim, chunk=0.01)
    watch = FlagWatch(grace=0.5, clock=lambda: sim.time)
    intro = InProcessIntrospection(bundle, robot, watch)
    robot.on_batch = intro.on_batch
    frames = SimFrames(sim, robot)
    skills = SkillLibrary(skills_dir)

    def conservative_watch(_request, _demo, spec):
        root = graph.nominal_root(spec.name).node_id
        threshold = intro.adopt(spec.node_id, root, adaptive_detector_factor, demonstration=intro.rows_of(TEACHING_TAG))
        return None if threshold is None else conservative_reference(root, threshold)

    gstore = None
    if store_dir is not None:
        from ..task.store import GraphStore, LayeredSkills
        gstore = GraphStore(store_dir)
        graph = gstore.load(default=kitting_graph)
        skills = LayeredSkills(SkillLibrary(gstore.skills_path), skills)
    else:
        graph = kitting_graph()
    t_start = sim.time
    wall0 = time.perf_counter()

    def stop_requested():
        return sim_limit is not None and sim.time - t_start > sim_limit

    runtime, _cell, total = runtime_from_config(task_cfg, robot, frames, skills, clock=lambda: sim.time,
                                                sleep=robot.wait, shutdown_requested=stop_requested)
    total = int(objects_total or total)
    false_alarms = []
    critic = None
    if modality != "none":
        watch.on_trip(lambda _flag: robot.hold())
        critic = critic_settings.critic(graph, seed=critic_seed)
        critic.resume_false_alarms = bool(resume_false_alarms)

        if relax_on_false_alarm is None:
            from ..introspection.settings import IntrospectionSettings
            relax_on_false_alarm = IntrospectionSettings.load_default().detector.relax_on_false_alarm

        def store(flag, c):
            entry = {"stamp": round(float(flag.stamp), 6), "node_id": int(flag.node_id), "rows": c.window_rows}
            if relax_on_false_alarm:
                change = intro.accept_false_alarm(flag)
                entry["threshold"] = None if change is None else [round(v, 6) for v in change]
            if keep_false_alarm_windows and c.window is not None:
                entry["window"] = c.window
            false_alarms.append(entry)

        runtime.recovery = RecoveryRuntime(
            watch=watch, classifier=intro, critic=critic, modality="perfect" if modality == "perfect" else "imperfect",
            oracle=lambda flag: true_label_of_flag(flag, sim.anomaly_log),
            max_rounds_per_object=max_rounds_per_object, hold_timeout=hold_timeout,
            clock=lambda: sim.time, sleep=robot.wait, store_false_alarm=store)
        from ..sim.operator import ScriptedOperator
        seed = int(sim_cfg.seed) if operator_seed is None else int(operator_seed)
        operator = ScriptedOperator(sim, robot, rng=seed)
        runtime.recovery.asking = operator.answer          # a pair without a policy: the operator names it
        if teach:
            from ..task.adaptation import Teaching
            runtime.recovery.teaching = Teaching(graph, operator, store=gstore,
                                                 policy=getattr(critic, "policy", None),
                                                 introspection=conservative_watch,
                                                 open_width=runtime.gripper_open_width)
    # adaptive nodes of a stored graph: their root's model, their stored conservative threshold
    # (a node taught in this run gets its detector at teaching, conservative_watch)
    intro.detector.detectors.update(conservative_detectors(graph, bundle.detectors))
    trainer = None
    if gstore is not None and adaptive_own_detectors:
        # an adaptive node gets a detector of its own after 7 nominal executions (kept in the store)
        from ..introspection.adaptive_detectors import AdaptiveDetectorTrainer
        trainer = AdaptiveDetectorTrainer(gstore.path, bundle, seed=int(critic_seed or 0))
        intro.learn_adaptive_detectors(trainer, lambda n: any(
            s.node_id == n and s.kind == "adaptive" for s in graph.nodes.values()))
    robot.start_up()
    outcome, ctx = run_graph(graph, runtime, total)
    robot.wait(0.5)
    world = sim.world_summary()
    # what the robot packed: an object the co-worker stood in a place slot (a TC at place) is in
    # the box too, but not the robot's doing
    in_box = len([n for n in world.get("objects_in_box", []) if n not in sim.anomalies.slot_obstacles])
    anomalies = [r.to_dict() for r in sim.anomaly_log]
    flags = [dict(f.to_dict(), true_label=true_label_of(f.stamp, sim.anomaly_log)) for f in intro.flags]
    holds = list(robot.hold_log)
    for f in flags:        # flag -> arm holding, in sim time (the first hold at or after the flag)
        later = [h for h in holds if h >= f["stamp"] - 1e-9]
        f["hold_delay"] = round(later[0] - f["stamp"], 4) if later and modality != "none" else None
    out = {
        "name": str(name), "seed": int(sim_cfg.seed), "modality": modality, "outcome": outcome,
        "success": bool(outcome == TASK_DONE and in_box >= total), "objects_total": total,
        "objects_packed": ctx.objects_packed, "objects_in_box": in_box, "error": ctx.error,
        "anomalies": anomalies, "missed_injections": list(sim.anomalies.missed), "flags": flags,
        "recoveries": ctx.summary()["recoveries"], "false_alarms": false_alarms,
        "executions": _executions(robot.tag_log, sim.time),
        "critic_counts": {f"{k[0]}|{k[1]}": vars(v) for k, v in (critic.counts().items() if critic else [])},
        "sim_seconds": round(sim.time, 3), "wall_seconds": round(time.perf_counter() - wall0, 3),
        "nodes": [h.node_id for h in ctx.history], "world": world,
        "disturbances": list(sim.anomalies.disturbances),
        "graph_revisions": ctx.graph_revisions,
        "teachings": (list(runtime.recovery.teaching.log) if runtime.recovery is not None
                      and runtime.recovery.teaching is not None else []),
        "adaptive_nodes": sorted(s.name for s in graph.nodes.values() if s.kind == "adaptive"),
        "answers": list(operator.answered) if critic is not None else [],
        "adaptive_detectors": list(trainer.log) if trainer is not None else [],
        "adaptive_detectors_in_use": sorted(trainer.trained) if trainer is not None else [],
    }
    if keep_windows:
        out["windows"] = [{"stamp": float(f.stamp), "node_id": int(f.node_id),
                           "true_label": true_label_of(float(f.stamp), sim.anomaly_log),
                           "t": c.window[0], "X": c.window[1]} for f, c in intro.classified if c.window is not None]
    return out
