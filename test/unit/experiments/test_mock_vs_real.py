"""The mock-vs-real comparison's statistics on arrays with known answers, its trial plan, and
the trial recorder with the real exports' six features (a short batch-simulator trial)."""

import numpy as np
import pytest

from smach_recovery.experiments.mock_vs_real import (HALF, REAL_FEATURES, anomaly_signatures, markdown,
                                                     mock_executions, mock_windows, nominal_stats,
                                                     plan_mock_trials)
from smach_recovery.experiments.realdata import RealWindow
from smach_recovery.experiments.trials import TrialRecord
from smach_recovery.introspection.features import FeatureSpec


def _record(name, tags, X, anomalies=()):
    t = np.arange(len(tags)) / 20.0
    return TrialRecord(name, 0, t, X, np.asarray(tags), list(anomalies), {}, [])


def test_executions_are_tag_runs_of_nominal_trials():
    tags = [0] * 5 + [1] * 12 + [2] * 15 + [0] * 3 + [1] * 11 + [2] * 4      # the last run is too short
    X = np.arange(len(tags) * 6, dtype=float).reshape(-1, 6)
    nominal = _record("n", tags, X)
    anomalous = _record("a", tags, X, [{"onset": 1.0, "label": "HC", "node_id": 1}])
    ex = mock_executions([nominal, anomalous])
    assert sorted(ex) == [1, 2]
    assert [len(x) for x in ex[1]] == [12, 11] and [len(x) for x in ex[2]] == [15]
    np.testing.assert_array_equal(ex[1][0], X[5:17])


def test_windows_are_centred_on_the_onset():
    X = np.zeros((200, 6))
    rec = _record("a", [1] * 200, X, [{"onset": 5.0, "label": "OS", "node_id": 3},
                                      {"onset": 0.5, "label": "HC", "node_id": 1}])   # too early: no window
    X[100:, 0] = 7.0                                   # t = 5.0 s is row 100
    (w,) = mock_windows([rec])
    assert w.label == "OS" and w.skill_tag == 3 and w.experiment == "a" and w.X.shape == (2 * HALF + 1, 6)
    assert w.X[HALF, 0] == 7.0 and w.X[HALF - 1, 0] == 0.0


def test_nominal_statistics():
    rng = np.random.default_rng(0)
    seqs = []
    for level in (1.0, 2.0, 3.0):
        x = np.full((400, 6), level) + rng.normal(0, 0.01, (400, 6))
        x[:100, 5] = 0.0                                # a flat quarter on the last channel
        seqs.append(x)
    st = nominal_stats({1: seqs, 2: seqs})
    a = st["1"]
    assert a["n"] == 3 and st["all"]["n"] == 6
    np.testing.assert_allclose(a["level"][:5], 2.0, atol=0.01)
    np.testing.assert_allclose(a["across"][:5], 1.0, atol=0.01)          # std of 1, 2, 3
    np.testing.assert_allclose(a["noise"][:5], 0.01, rtol=0.15)          # the per-sample noise
    assert a["flat"][5] == pytest.approx(0.25) and max(a["flat"][:5]) == 0.0


def test_anomaly_signature_is_the_post_onset_move():
    X = np.ones((2 * HALF + 1, 6))
    X[HALF + 5, 1] = 4.0
    X[:HALF, 2] = 3.0                                   # moves before the onset do not count as such
    ws = [RealWindow(f"w{i}", X, "TC", "tool_collision", "r", 4) for i in range(3)]
    sig = anomaly_signatures(ws)
    assert sig["TC"]["n"] == 3
    np.testing.assert_allclose(sig["TC"]["move"], [0, 3, 2, 0, 0, 0])


def test_plan_records_the_real_features_and_markdown_has_both_sides():
    specs = plan_mock_trials(0, 1, 10)
    assert len(specs) == 11 and all(FeatureSpec.from_dict(s["features"]) == REAL_FEATURES for s in specs)
    assert REAL_FEATURES.dim == 6 and REAL_FEATURES.tare_seconds == 0.5 and REAL_FEATURES.output_average == 5
    rng = np.random.default_rng(1)
    st = nominal_stats({1: [rng.normal(size=(50, 6)) for _ in range(3)]})
    sig = anomaly_signatures([RealWindow("w", rng.normal(size=(81, 6)), "HC", "HC", "r", 1)])
    md = markdown({"features": ["a", "b", "c", "d", "e", "f"], "nominal": {"mock": st, "real": st},
                   "anomaly": {"mock": sig, "real": {}}})
    assert "| a |" in md and "| HC | 1 / 0 |" in md and " / -" in md


def test_a_trial_records_the_six_real_features():
    from smach_recovery.experiments.plan import trial_configs
    from smach_recovery.experiments.runner import _trial_job
    import os
    import tempfile

    spec = dict(plan_mock_trials(3, 0, 10)[6], stop_after=1.0)     # one short anomaly trial
    with tempfile.TemporaryDirectory() as d:
        name, _ = _trial_job(spec, d, os.path.join(os.path.dirname(__file__), "..", "..", "data", "skills"),
                             None, None)
        rec = TrialRecord.load(d, name)
    assert rec.X.shape[1] == 6 and rec.feature_names == REAL_FEATURES.feature_names
    assert np.all(np.diff(rec.t) == pytest.approx(0.05))
    assert np.median(rec.X[:10, 0]) < 0.5        # ‖F‖ zeroed on the first 0.5 s, hand empty
    assert trial_configs(spec)[0].seed == spec["seed"]


def test_cli_names_bad_input(tmp_path, capsys):
    from smach_recovery.cli import main

    assert main(["evaluate", "mock-vs-real", "--data", str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 2
    assert "is not a directory" in capsys.readouterr().err
    assert main(["evaluate", "mock-vs-real", "--data", str(tmp_path), "--nominal", "0"]) == 2
    assert "--nominal" in capsys.readouterr().err
