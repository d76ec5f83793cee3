import numpy as np
import pytest

from smach_recovery.experiments.metrics import (IdentificationCounts, classification_summary, node_executions,
                                                ratios, score_execution, score_trial)


def test_node_executions_runs_of_positive_tags():
    tags = [0, 1, 1, 2, 2, 2, 0, 0, 2, 5]
    assert node_executions(tags) == [(1, 1, 3), (2, 3, 6), (2, 8, 9), (5, 9, 10)]
    assert node_executions([]) == []
    assert node_executions([0, 0, -1]) == []


@pytest.mark.parametrize("flag, kind, delay, extra", [
    (None, "FN", None, False),
    (10.0, "TP", 0.0, False),
    (9.75, "TP", -0.25, False),          # earliest allowed
    (12.0, "TP", 2.0, False),            # latest allowed
    (9.7, "FN", None, True),             # too early: a miss and a false alarm
    (12.01, "FN", None, True),           # too late
])
def test_score_anomaly_execution_edges(flag, kind, delay, extra):
    k, matched, d, x = score_execution(flag, [10.0])
    assert (k, x) == (kind, extra)
    if delay is None:
        assert d is None and matched is None
    else:
        assert d == pytest.approx(delay) and matched == 0


def test_score_nominal_execution():
    assert score_execution(None, [])[0] == "TN"
    assert score_execution(3.0, [])[0] == "FP"


def test_score_matches_nearest_onset():
    k, matched, d, _ = score_execution(11.5, [10.0, 11.2])
    assert (k, matched) == ("TP", 1) and d == pytest.approx(0.3)


def test_counts_and_ratios():
    c = IdentificationCounts()
    c.add(1, "TP", 0.1)
    c.add(1, "TN")
    c.add(2, "FN", extra_fp=True)
    c.add(2, "TP", 0.3)
    c.add(2, "FP")
    s = c.summary()
    assert s["counts"] == {"TP": 2, "FP": 2, "FN": 1, "TN": 1}
    assert s["accuracy"] == pytest.approx(3 / 6)
    assert s["precision"] == pytest.approx(2 / 4)
    assert s["recall"] == pytest.approx(2 / 3)
    assert s["median_delay_s"] == pytest.approx(0.2)
    assert s["per_node"]["1"]["accuracy"] == 1.0 and s["per_node"]["1"]["median_delay_s"] == pytest.approx(0.1)
    assert s["per_node"]["2"]["counts"] == {"TP": 1, "FP": 2, "FN": 1, "TN": 0}


def test_ratios_empty_denominators():
    assert ratios({}) == {"accuracy": None, "precision": None, "recall": None}
    assert ratios({"TN": 3}) == {"accuracy": 1.0, "precision": None, "recall": None}


def test_classification_summary_confusion():
    res = [(1, "HC", "HC"), (2, "TC", "HC"), (2, "NO", "unknown"), (4, "WC", "WC")]
    s = classification_summary(res, ["HC", "NO", "TC", "WC", "unknown"])
    assert s["accuracy"] == pytest.approx(0.5) and s["n"] == 4
    assert s["per_node"]["2"] == {"accuracy": 0.0, "n": 2}
    conf = s["confusion"]
    M = np.array(conf["matrix"])
    assert conf["rows_true"] == ["HC", "NO", "TC", "WC"]
    assert M[conf["rows_true"].index("NO"), conf["cols_pred"].index("unknown")] == 1
    assert M.sum() == 4 and np.trace(M[:, :4]) == 2
    assert classification_summary([], ["unknown"])["accuracy"] is None


def test_score_trial_pre_anomaly_scored_post_anomaly_unscored():
    execs = [(1, 0.0, 4.0, None), (2, 4.0, 7.0, 5.1), (3, 7.0, 9.0, 7.5), (4, 9.0, 12.0, None)]
    ev = score_trial(execs, [(5.0, "HC")])
    assert [e["outcome"] for e in ev] == ["TN", "TP", "unscored", "unscored"]
    assert ev[1]["delay"] == pytest.approx(0.1) and ev[1]["label"] == "HC" and not ev[1]["flag_in_next"]


def test_score_trial_false_alarm_before_the_anomaly_counts():
    ev = score_trial([(1, 0.0, 4.0, 1.0), (2, 4.0, 7.0, 5.1)], [(5.0, "HC")])
    assert [e["outcome"] for e in ev] == ["FP", "TP"]


def test_score_trial_flag_in_next_execution_within_the_window():
    # a no-object grasp: onset late in node 2, seen when node 3 lifts
    execs = [(2, 4.0, 7.0, None), (3, 7.0, 9.0, 7.2), (4, 9.0, 12.0, None)]
    ev = score_trial(execs, [(6.5, "NO")])
    assert [e["outcome"] for e in ev] == ["TP", "unscored", "unscored"]
    assert ev[0]["flag_in_next"] and ev[0]["flag"] == 7.2 and ev[0]["delay"] == pytest.approx(0.7)
    # too late for the window: a miss
    ev = score_trial([(2, 4.0, 7.0, None), (3, 7.0, 9.5, 8.6)], [(6.5, "NO")])
    assert [e["outcome"] for e in ev] == ["FN", "unscored"]


def test_score_trial_nominal_trial():
    ev = score_trial([(1, 0.0, 4.0, None), (2, 4.0, 7.0, 6.0)], [])
    assert [e["outcome"] for e in ev] == ["TN", "FP"]
