"""Runs the kitting task graph as a SMACH state machine against a (mock) Baxter.

Parameters
----------
~config : str, default ``config/task.yaml``   task YAML (cell geometry, speeds, goal rules)
~skills_dir : str          skill library directory (required)
~summary_path : str        where to write the run summary JSON (default: none)
~graph_path : str          a stored task graph JSON (default: the nominal kitting graph)
~objects_total : int       objects to pack before the task is done (default from YAML)
~wait_for_object : float   seconds pre-pick waits for an object in the bin
~recovery : bool           run the recovery loop (default: task YAML ``recovery.enabled``): flags on
                           /anomaly_detection_signal preempt the running node, /anomaly_classification
                           classifies them, /recovery_critic/decide decides (task.recovery_state)
~modality : str            imperfect (the classifier's label) | perfect (the mock Baxter's ground truth,
                           /mock_baxter/anomaly_log, for flags that have one)
~store_dir : str           the learned task graph's store (task.store.GraphStore): its current revision
                           is the graph (else ~graph_path / the kitting graph), its skills join the
                           library, and teaching writes there (default: none)
~teach : bool              a persistent anomaly pauses the task for a demonstration through the teaching
                           services (ros.teaching_service) and the learned adaptive node runs; needs
                           ~store_dir (default false: teach halts, as before)
~teach_timeout : float     s to wait for a demonstration (default 600)
~ask_timeout : float       s to wait for the operator's answer when the critic asks about a pair without a
                           re-enactment policy (ros.ask_service: /smach_recovery/ask/request, /answer; default 600)
~models_dir : str          the introspection bundle, for the new node's conservative detector threshold
                           from its demonstration (default: none)
~vision : bool             the object and box frames come from the camera (the AprilTag goal node): frames
                           older than the task YAML's ``vision.max_age`` are no goal, and a missing one is
                           re-scanned for from ``vision.look_pose`` (default false: ground-truth frames)

Uses: the trajectory action, the gripper service, /robot/limb/right/endpoint_state,
tf2 object frames; publishes /smach_recovery/skill_tag.  With recovery: the flag topic, the
classification and critic services.  The run summary gains ``anomalies`` (the mock's ground
truth), ``flags`` and ``recoveries``, and every recovery round is logged as one timeline line.
"""

import json
import os
import time

import rospy

from smach_recovery.srv import GetJson

from ..config import ConfigReader
from ..errors import SmachRecoveryError
from ..io import write_json
from ..skills import SkillLibrary
from ..task.graph import TASK_DONE, TaskGraph
from ..task.kitting import kitting_graph
from ..task.anomaly import FlagWatch, true_label_of, true_label_of_flag
from ..task.recovery_state import RecoveryRuntime, timeline_line
from ..task.runner import recovery_options, run_graph, runtime_from_config
from . import names
from .logbridge import bridge_logging
from .params import load_node_config
from .recovery_clients import ClassificationClient, CriticClient, FlagSubscriber
from .robot_client import RosRobot
from .tf_frames import TfFrameSource

__all__ = ["main", "run_kitting"]


def run_kitting(cfg, skills_dir, graph_path=None, objects_total=None, recovery=None, modality=None,
                store_dir=None, teach=False, teach_timeout=600.0, models_dir=None, vision=False, ask_timeout=600.0):
    r = ConfigReader(cfg, "task config")
    skills = SkillLibrary(skills_dir)
    default = (lambda: TaskGraph.load(graph_path)) if graph_path else kitting_graph
    store = None
    if store_dir:
        from ..task.store import GraphStore, LayeredSkills
        store = GraphStore(store_dir, warn=rospy.logwarn)
        reused = store.exists()
        graph = store.load(default=default)
        skills = LayeredSkills(SkillLibrary(store.skills_path), skills)
        adaptive = sorted(s.name for s in graph.nodes.values() if s.kind == "adaptive")
        print(f"[graph] {'reusing the learned graph' if reused else 'a new learned-graph store'} {store.path}"
              f" (revision {store.revision()}, {len(graph.nodes)} nodes, adaptive: {adaptive or 'none'})", flush=True)
    else:
        graph = default()
    robot = RosRobot(connect_timeout=r.float("connect_timeout", 30.0, min=0.1))
    frames = TfFrameSource(base_frame=r.str("base_frame", "base"),
                           max_age=r.float("vision.max_age", 2.0, min=0.0) if vision else None)
    runtime, _cell, total = runtime_from_config(cfg, robot, frames, skills, clock=rospy.get_time,
                                                sleep=rospy.sleep, shutdown_requested=rospy.is_shutdown,
                                                vision=vision)
    opts = recovery_options(cfg, enabled=recovery, modality=modality)
    flags = None
    if opts["enabled"]:
        flags = _attach_recovery(runtime, robot, opts)
        runtime.verify_grasp = False     # the paper's stack: an empty grasp is the introspection's (NO)
        from .ask_service import RosAskOperator
        runtime.recovery.asking = RosAskOperator(timeout=ask_timeout)
        if teach:
            if store is None:
                raise SmachRecoveryError("~teach needs ~store_dir: the learned node must be kept somewhere")
            from ..task.adaptation import Teaching
            from .teaching_service import RosTeachingOperator
            operator = RosTeachingOperator(os.path.join(store.path, "demonstrations"), timeout=teach_timeout)
            runtime.recovery.teaching = Teaching(graph, operator, store=store,
                                                 introspection=_conservative_hook(graph, models_dir),
                                                 open_width=runtime.gripper_open_width)
    wall0 = time.monotonic()
    outcome, ctx = run_graph(graph, runtime, objects_total or total)
    wall = time.monotonic() - wall0
    summary = ctx.summary()
    summary.update({"outcome": outcome, "task_seconds": round(wall, 2), "graph": graph.name,
                    "history": [vars(h) for h in ctx.history]})
    summary["topic_rates"] = _get_json(names.RATE_MONITOR_RATES)   # None without a monitor
    summary["world"] = _get_json(names.WORLD_SUMMARY)             # None on a real robot
    summary["goals"] = {"source": "camera" if vision else "ground_truth",
                        "rescans": [{"time": round(float(t), 3), "why": why} for t, why in runtime.goals.rescans]}
    if vision:
        summary["vision"] = _get_json(names.VISION_STATS)
    summary["recovery"] = {"enabled": opts["enabled"], "modality": opts["modality"]}
    summary["anomalies"] = _get_json(names.ANOMALY_GROUND_TRUTH) if opts["enabled"] else None
    summary["flags"] = flags.snapshot() if flags is not None else []
    # false alarms (resumed): their ±window is nominal data for the next detector training; the
    # rows are in the trial's recording (trial_recorder) at these stamps
    summary["false_alarms"] = list(flags.false_alarms) if flags is not None else []
    truth = [{"onset": a["stamp"], "label": a["label"]} for a in (summary["anomalies"] or [])]
    for item in summary["flags"] + summary.get("recoveries", []):
        stamp = item["stamp"] if "stamp" in item else (item.get("flag") or {}).get("stamp")
        if stamp is not None and item.get("true_label") is None:
            item["true_label"] = true_label_of(float(stamp), truth)
    if flags is not None:
        summary["flag_watch"] = dict(runtime.recovery.watch.stats, rejected_malformed=flags.rejected)
    teaching = runtime.recovery.teaching if runtime.recovery is not None else None
    summary["teachings"] = list(teaching.log) if teaching is not None else []
    summary["adaptive_nodes"] = sorted(s.name for s in graph.nodes.values() if s.kind == "adaptive")
    summary["graph_revision"] = store.revision() if store is not None else None
    summary["graph_store"] = store.path if store is not None else None
    return summary


def _conservative_hook(graph, models_dir):
    """Teaching's introspection hook: the new node's conservative threshold under its nominal
    root's detector, placed on the demonstration bag's features (None without a bundle)."""
    if not models_dir:
        return None
    from ..introspection.bundle import IntrospectionBundle
    from ..introspection.features import default_spec
    from ..task.adaptation import conservative_reference
    from .bag_reading import open_bag, read_trial_streams
    from .trial_extract import features_from_streams

    bundle = IntrospectionBundle.load(os.path.expanduser(models_dir))

    def hook(_request, demo, spec):
        root = graph.nominal_root(spec.name).node_id
        det = bundle.detectors.get(root)
        if det is None:
            return None
        rows = None
        try:
            with open_bag(demo.source) as (bag, _note):
                streams = read_trial_streams(bag)
            (_t, rows), _stats = features_from_streams(default_spec(), streams)
        except (SmachRecoveryError, OSError, AttributeError, KeyError, ValueError) as exc:
            rospy.logwarn("teaching: no features from %s (%s): the threshold is set without them", demo.source, exc)
        threshold = det.conservative(0.5, rows).threshold
        rospy.loginfo("teaching: adaptive node %d watched by node %d's model, threshold %.1f", spec.node_id, root,
                      threshold)
        return conservative_reference(root, threshold)
    return hook


def _attach_recovery(runtime, robot, opts):
    """The recovery loop over ROS: flags -> watch (-> robot.hold), the services' clients."""
    watch = FlagWatch(grace=opts["flag_grace"], clock=rospy.get_time)
    watch.on_trip(lambda _flag: robot.hold())
    flags = FlagSubscriber(watch)
    oracle = None
    if opts["modality"] == "perfect":
        def oracle(flag):
            truth = _get_json(names.ANOMALY_GROUND_TRUTH) or []
            return true_label_of_flag(flag, [{"onset": a["stamp"], "label": a["label"]} for a in truth])
    runtime.recovery = RecoveryRuntime(
        watch=watch, classifier=ClassificationClient(), critic=CriticClient(), modality=opts["modality"],
        oracle=oracle, max_rounds_per_object=opts["max_rounds_per_object"],
        max_resumes_in_a_row=opts["max_resumes_in_a_row"],
        reenact_after_false_alarms=opts["reenact_after_false_alarms"], hold_timeout=opts["hold_timeout"],
        retry_period=opts["retry_period"], clock=rospy.get_time, sleep=rospy.sleep, on_event=_log_event,
        store_false_alarm=lambda flag, c: flags.report_false_alarm(flag, c.window_rows))
    return flags


def _log_event(event):
    """One timeline line per recovery round (and one when it is resolved)."""
    line = timeline_line(event)
    rospy.loginfo("recovery: %s", line)
    print(f"[timeline] {line}", flush=True)


def _get_json(service, timeout=2.0):
    try:
        rospy.wait_for_service(service, timeout=timeout)
        return json.loads(rospy.ServiceProxy(service, GetJson)().json)
    except (rospy.ROSException, rospy.ServiceException, ValueError):
        return None


def main():
    rospy.init_node("kitting_task")
    bridge_logging()
    try:
        cfg, path = load_node_config("task.yaml", overlay_keys=("wait_for_object",))
        skills_dir = rospy.get_param("~skills_dir")
        summary_path = rospy.get_param("~summary_path", "")
        graph_path = rospy.get_param("~graph_path", "") or None
        objects_total = rospy.get_param("~objects_total", None)
        recovery = rospy.get_param("~recovery", None)
        modality = rospy.get_param("~modality", "") or None
        store_dir = os.path.expanduser(rospy.get_param("~store_dir", "") or "") or None
        summary = run_kitting(cfg, os.path.expanduser(skills_dir), graph_path, objects_total, recovery, modality,
                              store_dir=store_dir, teach=bool(rospy.get_param("~teach", False)),
                              teach_timeout=float(rospy.get_param("~teach_timeout", 600.0)),
                              models_dir=rospy.get_param("~models_dir", "") or None,
                              vision=bool(rospy.get_param("~vision", False)),
                              ask_timeout=float(rospy.get_param("~ask_timeout", 600.0)))
    except KeyError as exc:
        rospy.logfatal("kitting_task: missing required parameter %s", exc)
        raise SystemExit(2)
    except (SmachRecoveryError, RuntimeError, LookupError) as exc:
        rospy.logfatal("kitting_task: %s", exc)
        raise SystemExit(2)
    if summary_path:
        write_json(os.path.expanduser(summary_path), summary)
    rospy.loginfo("kitting_task: %s — packed %d/%d objects in %.1f s",
                  summary["outcome"], summary["objects_packed"], summary["objects_total"], summary["task_seconds"])
    print(json.dumps({k: summary[k] for k in ("outcome", "objects_total", "objects_packed", "task_seconds")}),
          flush=True)
    raise SystemExit(0 if summary["outcome"] == TASK_DONE else 1)
