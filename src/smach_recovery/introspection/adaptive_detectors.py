"""An adaptive node's own detector, once it has enough nominal executions of its own.

The rule (docs/recovery.md, "Introspection of an adaptive node"): one demonstration is too little
nominal data for a node model, so a new adaptive node is watched by its nominal root's model
with a conservative threshold (:meth:`~.detector.ForwardGradientDetector.conservative`).  Every
*nominal* execution of the node -- it ran to its end without a flag and was not followed by
anomaly handling (:class:`ExecutionCollector`) -- is kept (``STORE/executions/node_<id>/``).
When the node has :data:`~.detector.MIN_NOMINAL_RUNS` (7, the paper's rule for every nominal
model) of them, its own node model is fitted on them with the bundle's detector settings (model
parameters, Algorithm 1 splits and restarts, threshold rule, warm-up, gradient window) and from
then on it is the node's detector, as a nominal node's.  The learned detector is written to the
learned graph's store, next to the adaptive node's skill: ``STORE/detectors/node_<id>/`` (the
model) and then ``STORE/detectors/node_<id>.json`` (threshold, runs), each write atomic -- the JSON
is the marker, so a kill between the two leaves the node with its conservative detector and the
next nominal execution fits again.

No ROS here (the batch runner's :class:`~.inprocess.InProcessIntrospection` and the ROS feature
node feed the same collector).
"""

import glob
import logging
import os
import re

import numpy as np

from ..errors import DataError, ModelFileError
from ..io import read_json, read_npz, write_json, write_npz
from .detector import MIN_NOMINAL_RUNS, ForwardGradientDetector, blind_steps, rule_from_dict

__all__ = ["ExecutionCollector", "AdaptiveDetectorTrainer", "ANOMALY_HANDLING_TAG"]

#: the skill tag while the machine handles an anomaly (task.anomaly.ANOMALY_TAG; no task import here)
ANOMALY_HANDLING_TAG = -1
_RUN_RE = re.compile(r"^run_(\d{4})\.npz$")
_log = logging.getLogger("smach_recovery.introspection")


class ExecutionCollector:
    """Cuts the labelled feature rows into executions of the watched nodes and hands every
    nominal one to ``on_execution(node_id, X)``: the rows of one contiguous run of the node's
    label that raised no flag and was followed by a label other than anomaly handling.

    ``watched(node_id) -> bool`` says which nodes to collect (e.g. the adaptive nodes without a
    detector of their own); ``min_rows``: shorter executions are dropped (too short to score).
    """

    def __init__(self, watched, on_execution, min_rows=20):
        self.watched = watched
        self.on_execution = on_execution
        self.min_rows = int(min_rows)
        self._node = None
        self._rows = []
        self._flagged = False

    def push(self, x, node, flagged=False):
        node = int(node)
        if node != self._node:
            self._close(next_node=node)
            self._node = node
            self._rows, self._flagged = [], False
        if self._rows is not None and self.watched(node):
            self._rows.append(np.asarray(x, float))
        self._flagged = self._flagged or bool(flagged)

    def _close(self, next_node):
        if self._node is None or not self._rows or self._flagged or next_node == ANOMALY_HANDLING_TAG:
            return
        if len(self._rows) >= self.min_rows:
            self.on_execution(self._node, np.vstack(self._rows))


class AdaptiveDetectorTrainer:
    """Keeps adaptive nodes' nominal executions in ``store_dir`` and fits their own detectors
    (module docs).

    Parameters
    ----------
    store_dir : str
        The learned graph's store (:class:`~smach_recovery.task.store.GraphStore` directory).
    bundle : IntrospectionBundle
        Its manifest gives the detector settings (``detector_hmm``, ``detector_fit``, ``rule``);
        its node detectors give the warm-up and gradient window.
    n_required : int
        Nominal executions a node needs before its own detector is fitted (default 7).
    seed : int
        The fit's seed (plus the node id).
    """

    def __init__(self, store_dir, bundle, n_required=MIN_NOMINAL_RUNS, seed=0, warn=None):
        if isinstance(n_required, bool) or not isinstance(n_required, int) or n_required < 2:
            raise DataError(f"n_required must be an integer >= 2, got {n_required!r}")
        self.store_dir = os.path.abspath(os.fspath(store_dir))
        self.bundle = bundle
        self.n_required = n_required
        self.seed = int(seed)
        self.warn = warn or _log.warning
        self.trained = {}                      # node id -> ForwardGradientDetector (own)
        self.log = []                          # one dict per fit
        self._seen = {}                        # marker path -> mtime already loaded

    # ------------------------------------------------------------------ paths
    def _runs_dir(self, node_id):
        return os.path.join(self.store_dir, "executions", f"node_{int(node_id)}")

    def _model_dir(self, node_id):
        return os.path.join(self.store_dir, "detectors", f"node_{int(node_id)}")

    def _marker(self, node_id):
        return os.path.join(self.store_dir, "detectors", f"node_{int(node_id)}.json")

    # ------------------------------------------------------------------ data
    def runs(self, node_id):
        """Paths of the node's stored nominal executions, in order."""
        d = self._runs_dir(node_id)
        try:
            names = sorted(n for n in os.listdir(d) if _RUN_RE.match(n))
        except FileNotFoundError:
            return []
        return [os.path.join(d, n) for n in names]

    def store_execution(self, node_id, X):
        """Keep one nominal execution (``STORE/executions/node_<id>/run_<n>.npz``, atomic); a
        node that has its own detector keeps nothing more.  Returns True when it was kept."""
        X = np.asarray(X, float)
        if X.ndim != 2 or not len(X) or not np.all(np.isfinite(X)):
            raise DataError(f"an execution of node {node_id} must be finite rows (T, D), got shape {X.shape}")
        node_id = int(node_id)
        if node_id in self.trained or os.path.exists(self._marker(node_id)):
            return False
        runs = self.runs(node_id)
        last = int(_RUN_RE.match(os.path.basename(runs[-1])).group(1)) if runs else -1
        write_npz(os.path.join(self._runs_dir(node_id), f"run_{last + 1:04d}.npz"), {"X": X})
        return True

    def ready(self, node_id):
        """The node has ``n_required`` executions and no detector of its own yet."""
        node_id = int(node_id)
        return (node_id not in self.trained and not os.path.exists(self._marker(node_id))
                and len(self.runs(node_id)) >= self.n_required)

    def add_execution(self, node_id, X):
        """:meth:`store_execution`, then :meth:`train` when this one completed the
        ``n_required``; returns the node's new detector then (else None)."""
        if not self.store_execution(node_id, X) or not self.ready(node_id):
            return None
        return self.train(node_id)

    def train(self, node_id):
        """Fit node ``node_id``'s own detector on its stored executions and write it (module docs)."""
        from ..hmm import IntrospectionHMM, fit_algorithm1  # noqa: F401 (IntrospectionHMM: the saved type)

        node_id = int(node_id)
        seqs = [read_npz(p, "adaptive node execution")["X"] for p in self.runs(node_id)]
        if len(seqs) < self.n_required:
            raise DataError(f"node {node_id} has {len(seqs)} nominal executions, its own detector needs "
                            f"{self.n_required}")
        m = self.bundle.manifest
        params = dict(m.get("detector_hmm") or m.get("hmm") or {})
        fit = m.get("detector_fit") or {}
        ref = next(iter(self.bundle.detectors.values()), None)
        warmup = ref.warmup if ref is not None else 5
        window = ref.window if ref is not None else 1
        usable = [s for s in seqs if len(s) > blind_steps(warmup, window) + 1]
        if len(usable) < self.n_required:
            raise DataError(f"node {node_id}: only {len(usable)} executions are longer than the detector's warm-up")
        model, report = fit_algorithm1(usable, params, k_splits=int(fit.get("k_splits", 1)),
                                       n_restarts=int(fit.get("restarts", 1)), seed=self.seed + node_id)
        det = ForwardGradientDetector.fit(model, usable, rule_from_dict(m.get("rule") or {"name": "paper"}), warmup,
                                          min_runs=self.n_required, window=window)
        model.save(self._model_dir(node_id))                 # atomic (a directory swap)
        info = {"node_id": node_id, "threshold": det.threshold, "warmup": warmup, "gradient_window_steps": window,
                "runs": len(usable), "states": int(model.n_states_), "dir": os.path.basename(self._model_dir(node_id)),
                "rule": m.get("rule"), "hmm": params}
        write_json(self._marker(node_id), info)               # the marker, last
        self.trained[node_id] = det
        self.log.append(info)
        return det

    def load_trained(self, only_changed=False):
        """``{node id: detector}`` of every adaptive node whose own detector is in the store (a
        broken one is reported through ``warn`` and skipped: the node keeps its conservative one).
        ``only_changed``: only the ones written since the last call (what a node that follows
        the store -- another process trains them -- polls)."""
        from ..hmm import IntrospectionHMM

        out = {}
        for marker in sorted(glob.glob(os.path.join(self.store_dir, "detectors", "node_*.json"))):
            try:
                mtime = os.stat(marker).st_mtime_ns
            except OSError:
                continue
            if only_changed and self._seen.get(marker) == mtime:
                continue
            self._seen[marker] = mtime
            try:
                info = read_json(marker, "adaptive node detector")
                model = IntrospectionHMM.load(os.path.join(os.path.dirname(marker), info["dir"]))
                det = ForwardGradientDetector(model, float(info["threshold"]), int(info["warmup"]),
                                              int(info["gradient_window_steps"]))
                out[int(info["node_id"])] = det
            except (ModelFileError, KeyError, TypeError, ValueError, OSError) as exc:
                self.warn(f"adaptive node detector {marker}: {exc}; the node keeps its conservative detector")
        self.trained.update(out)
        return out
