"""An adaptive node's own detector after its nominal executions (introspection.adaptive_detectors)."""

import json
import os

import numpy as np
import pytest

from smach_recovery.errors import DataError
from smach_recovery.introspection.adaptive_detectors import AdaptiveDetectorTrainer, ExecutionCollector
from smach_recovery.introspection.bundle import IntrospectionBundle

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))


def test_the_collector_keeps_only_nominal_executions_of_watched_nodes():
    got = []
    c = ExecutionCollector(lambda n: n == 6, lambda n, X: got.append((n, len(X))), min_rows=3)
    rows = ([6] * 5 + [5] * 2            # a nominal run of 6 (then place): kept
            + [6] * 4 + [-1] * 2          # ended by anomaly handling: not nominal
            + [6] * 2 + [5]               # too short
            + [4] * 3 + [6] * 6 + [5])    # a flag inside: dropped (below)
    flags = [False] * len(rows)
    flags[-3] = True
    for i, (n, f) in enumerate(zip(rows, flags)):
        c.push(np.full(2, float(i)), n, f)
    assert got == [(6, 5)]


@pytest.fixture(scope="module")
def bundle():
    return IntrospectionBundle.load(os.path.join(ROOT, "test", "data", "introspection_bundle"))


def _executions(n, dim, rng):
    return [rng.normal(0.0, 0.05, size=(60 + 5 * i, dim)) + np.linspace(0, 1, 60 + 5 * i)[:, None]
            for i in range(n)]


def test_the_node_gets_its_own_detector_at_n_executions_and_keeps_it(tmp_path, bundle):
    rng = np.random.default_rng(0)
    dim = int(bundle.manifest["dim"])
    trainer = AdaptiveDetectorTrainer(tmp_path, bundle, n_required=3, seed=1)
    runs = _executions(3, dim, rng)
    assert trainer.add_execution(6, runs[0]) is None and trainer.add_execution(6, runs[1]) is None
    det = trainer.add_execution(6, runs[2])
    assert det is not None and np.isfinite(det.threshold)
    info = json.loads((tmp_path / "detectors" / "node_6.json").read_text())
    assert info["runs"] == 3 and info["threshold"] == det.threshold and info["rule"] == {"name": "paper"}
    assert len(trainer.runs(6)) == 3
    assert trainer.add_execution(6, runs[0]) is None            # trained: nothing more is kept
    assert len(trainer.runs(6)) == 3
    # its own executions are nominal for it; a sudden jump is not
    _g, flagged = det.run(runs[1])
    assert flagged is None
    jump = runs[1].copy()
    jump[40:] += 5.0
    assert det.run(jump)[1] is not None
    # a restarted robot loads it from the store
    again = AdaptiveDetectorTrainer(tmp_path, bundle, n_required=3)
    loaded = again.load_trained()
    assert set(loaded) == {6} and loaded[6].threshold == det.threshold


def test_a_kill_before_the_marker_leaves_the_conservative_detector_and_bad_input_is_refused(tmp_path, bundle):
    rng = np.random.default_rng(1)
    dim = int(bundle.manifest["dim"])
    trainer = AdaptiveDetectorTrainer(tmp_path, bundle, n_required=2)
    for X in _executions(2, dim, rng):
        trainer.add_execution(7, X)
    os.remove(tmp_path / "detectors" / "node_7.json")            # as if killed before the marker
    warnings = []
    assert AdaptiveDetectorTrainer(tmp_path, bundle, n_required=2, warn=warnings.append).load_trained() == {}
    (tmp_path / "detectors" / "node_7.json").write_text("{broken")
    assert AdaptiveDetectorTrainer(tmp_path, bundle, n_required=2, warn=warnings.append).load_trained() == {}
    assert "keeps its conservative detector" in warnings[0]
    with pytest.raises(DataError, match="finite rows"):
        trainer.add_execution(8, np.full((5, dim), np.nan))
    with pytest.raises(DataError, match="n_required"):
        AdaptiveDetectorTrainer(tmp_path, bundle, n_required=1)
    with pytest.raises(DataError, match="needs 2"):
        AdaptiveDetectorTrainer(tmp_path / "empty", bundle, n_required=2).train(9)
