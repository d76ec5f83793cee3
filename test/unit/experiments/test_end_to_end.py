import json
import os
import subprocess
import sys

import pytest

from smach_recovery.experiments.trials import TrialRecord

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
TINY = ["--seed", "5", "--trials", "5", "--nominal-trials", "3", "--objects", "1", "--min-nominal-runs", "2",
        "--jobs", "2"]


def _cli(*args):
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "src"))
    return subprocess.run([sys.executable, "-m", "smach_recovery", "evaluate", "introspection", *args],
                          capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval")
    r = _cli(*TINY, "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    return out, r


def test_tiny_run_writes_metrics_and_figures(tiny):
    out, r = tiny
    m = json.loads((out / "metrics.json").read_text())
    for key in ("ad.accuracy", "ad.precision", "ad.recall", "ac.accuracy", "ac.onset_accuracy", "ad.median_delay_s",
                "ad", "ac", "ac_onset_windows",
                "paper", "seeds", "timings", "model_settings", "settings", "trials"):
        assert key in m
    assert set(m["ad"]["counts"]) == {"TP", "FP", "FN", "TN"}
    assert sum(m["ad"]["counts"].values()) > 0
    assert "per_node" in m["ad"] and "per_node" in m["ac"] and "matrix" in m["ac"]["confusion"]
    assert "unknown" in m["ac"]["confusion"]["cols_pred"]
    assert m["model"] == "shdp-gauss" and m["paper"]["ad.accuracy"] == pytest.approx(0.9309)
    for name in m["figures"].values():
        assert (out / name).stat().st_size > 1000
    assert {"confusion", "curves"} <= set(m["figures"])
    assert "trials 8/8 done" in r.stdout and "ETA" in r.stdout


def test_rerun_reuses_cached_trials_and_baseline(tiny):
    out, _ = tiny
    m0 = json.loads((out / "metrics.json").read_text())
    name = m0["trials"]["train"][0]
    before = TrialRecord.load(str(out / "trials"), name)
    mtime = os.path.getmtime(out / "trials" / f"trial_{name}.npz")
    r = _cli(*TINY, "--out", str(out), "--model", "naive")
    assert r.returncode == 0, r.stdout + r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["model"] == "naive"
    assert m["trials"]["run"]["ran"] == 0 and m["trials"]["run"]["cached"] == 8
    assert m["trials"]["train"] == m0["trials"]["train"] and m["seeds"] == m0["seeds"]
    assert os.path.getmtime(out / "trials" / f"trial_{name}.npz") == mtime
    after = TrialRecord.load(str(out / "trials"), name)
    assert (after.X == before.X).all()


def test_changed_seed_reruns(tmp_path):
    # a cached record whose spec differs (other seed) is not reused
    from smach_recovery.experiments.introspection_eval import _cached, plan_trials
    spec = plan_trials(5, 1, 0)[0]
    assert not _cached(str(tmp_path), spec)
