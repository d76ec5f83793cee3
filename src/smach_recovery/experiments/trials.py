"""One seeded kitting trial on the batch simulator, recorded as features + tags + ground truth.

A trial is an independent job (world seed, anomaly plan, skill library in; a
:class:`TrialRecord` out), so many run in parallel processes and every later
figure is computed from the stored records (``trial_<name>.npz`` + ``.json``).
"""

import os
import time
from dataclasses import dataclass, field
from typing import List

import numpy as np

from ..io import check_schema_version, read_json, read_npz, write_json, write_npz

__all__ = ["TrialRecord", "run_trial", "TRIAL_SCHEMA_VERSION"]

TRIAL_SCHEMA_VERSION = 1


@dataclass
class TrialRecord:
    name: str
    seed: int
    t: np.ndarray                 # (T,) feature tick stamps (sim seconds)
    X: np.ndarray                 # (T, D) aligned raw-unit features
    tags: np.ndarray              # (T,) active node id per tick (0 idle)
    anomalies: List[dict]         # ground truth: onset, label, node_id, params
    summary: dict = field(default_factory=dict)
    feature_names: List[str] = field(default_factory=list)

    @property
    def labels(self):
        return [a["label"] for a in self.anomalies]

    @property
    def onsets(self):
        return np.array([a["onset"] for a in self.anomalies], dtype=float)

    def save(self, directory):
        base = os.path.join(directory, f"trial_{self.name}")
        sha = write_npz(base + ".npz", {"t": self.t, "X": self.X, "tags": self.tags})
        write_json(base + ".json", {"schema_version": TRIAL_SCHEMA_VERSION, "name": self.name, "seed": self.seed,
                                    "anomalies": self.anomalies, "summary": self.summary,
                                    "feature_names": self.feature_names, "npz_sha256": sha})

    @classmethod
    def load(cls, directory, name):
        base = os.path.join(directory, f"trial_{name}")
        meta = read_json(base + ".json", "trial record")
        check_schema_version(meta, TRIAL_SCHEMA_VERSION, f"{base}.json", "trial")
        arrays = read_npz(base + ".npz", "trial arrays", expected_sha256=meta["npz_sha256"])
        return cls(meta["name"], meta["seed"], arrays["t"], arrays["X"], arrays["tags"], meta["anomalies"],
                   meta["summary"], meta["feature_names"])


def run_trial(sim_cfg, task_cfg, skills_dir, name, objects_total=None, feature_rate=None, stop_after=None,
              features=None):
    """Run the kitting machine once on the batch simulator and record it.

    ``sim_cfg`` carries the world seed and the anomaly plan (``anomalies`` section).
    ``stop_after`` (s, optional): once an anomaly has happened, no further node is
    started after ``onset + stop_after`` (the running node finishes), and the
    recording is extended to at least ``last onset + stop_after`` — enough for the
    ±2 s windows of evaluation, at a fraction of the cost of the whole task.
    ``feature_rate`` (Hz): default the settings file's ``features.rate``.  ``features``: a
    :meth:`~smach_recovery.introspection.features.FeatureSpec.to_dict` mapping to record other
    features than the paper's 17 (e.g. the real recordings' six, :mod:`.mock_vs_real`).
    """
    from ..introspection import FeatureSpec, FeatureStream, default_spec
    from ..introspection.dataset import align_tags
    from ..sim import SimFrames, SimRobot, Simulator
    from ..skills import SkillLibrary
    from ..task.kitting import kitting_graph
    from ..task.runner import run_graph, runtime_from_config

    spec = default_spec(feature_rate) if features is None else FeatureSpec.from_dict(features, "trial features")
    stream = FeatureStream(spec)
    rows_t, rows_X = [], []

    def on_batch(batch, _tag):
        stream.push_batch(batch)
        rows = stream.poll()
        if len(rows.t):
            rows_t.append(rows.t)
            rows_X.append(rows.X)

    sim = Simulator(sim_cfg)
    robot = SimRobot(sim, on_batch=on_batch)
    frames = SimFrames(sim, robot)
    def stop_requested():
        log = sim.anomaly_log
        return stop_after is not None and bool(log) and sim.time > log[0].onset + float(stop_after)

    runtime, _cell, total = runtime_from_config(task_cfg, robot, frames, SkillLibrary(skills_dir),
                                                clock=lambda: sim.time, sleep=robot.wait,
                                                shutdown_requested=stop_requested)
    wall0 = time.perf_counter()
    robot.start_up()                         # the task node comes up after the robot (as over ROS)
    outcome, ctx = run_graph(kitting_graph(), runtime, objects_total or total)
    robot.wait(0.5)                          # let the last rows complete
    if stop_after is not None and sim.anomaly_log:
        rest = max(r.onset for r in sim.anomaly_log) + float(stop_after) + 0.1 - sim.time
        if rest > 0:
            robot.wait(rest)
    t = np.concatenate(rows_t) if rows_t else np.empty(0)
    X = np.concatenate(rows_X) if rows_X else np.empty((0, spec.dim))
    tag_t, tag_v = zip(*robot.tag_log)
    tags = align_tags(np.array(tag_t), np.array(tag_v), t)
    anomalies = [r.to_dict() for r in sim.anomaly_log]
    summary = {"outcome": outcome, "objects_packed": ctx.objects_packed, "objects_total": ctx.objects_total,
               "error": ctx.error, "stopped_early": bool(stop_requested()), "sim_seconds": round(sim.time, 3),
               "wall_seconds": round(time.perf_counter() - wall0, 3), "feature_rate": spec.rate,
               "world": sim.world_summary(), "nodes": [h.node_id for h in ctx.history]}
    return TrialRecord(str(name), int(sim_cfg.seed), t, X, tags, anomalies, summary, spec.feature_names)
