"""`python -m smach_recovery hmm fit|score` end to end (in-process main and one subprocess)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from smach_recovery.cli import main

SRC = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", "..", "src"))


@pytest.fixture()
def npz(tmp_path, switching_var):
    tr = tmp_path / "train.npz"
    te = tmp_path / "test.npz"
    np.savez(tr, **{f"s{i}": x for i, x in enumerate(switching_var["train"][:4])})
    np.savez(te, **{f"b{i}": x for i, x in enumerate(switching_var["test"][:2])})
    return tr, te


def test_fit_and_score(npz, tmp_path, capsys):
    tr, te = npz
    out = tmp_path / "model"
    assert main(["hmm", "fit", "--data", str(tr), "--out", str(out), "--folds", "2",
                 "--restarts", "1", "--seed", "3"]) == 0
    fit = json.loads((out / "fit.json").read_text())
    for key in ("wall_time", "final_elbo", "iterations", "n_states"):
        assert key in fit
    assert fit["n_states"] >= 1
    capsys.readouterr()
    assert main(["hmm", "score", "--model", str(out), "--data", str(te), "--per-step"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    recs = [json.loads(x) for x in lines]
    assert [r["key"] for r in recs] == ["b0", "b1"]
    for r in recs:
        assert len(r["L"]) == r["T"] and np.isclose(r["L"][-1], r["loglik"])
    assert main(["hmm", "score", "--model", str(out), "--data", str(te), "--per-step", "--context", "20"]) == 0
    for r in [json.loads(x) for x in capsys.readouterr().out.strip().splitlines()]:
        assert np.isclose(r["loglik_given_context"], r["L"][-1] - r["L"][19])
    assert main(["hmm", "score", "--model", str(out), "--data", str(te), "--context", "100000"]) == 2
    assert "--context 100000" in capsys.readouterr().err


def test_fit_outlier_rate_is_kept_in_the_model(npz, tmp_path, capsys):
    from smach_recovery.hmm import IntrospectionHMM
    tr, _ = npz
    for eps, name in ((None, "default"), ("1e-4", "eps")):
        out = tmp_path / name
        extra = [] if eps is None else ["--outlier-rate", eps]
        assert main(["hmm", "fit", "--data", str(tr), "--out", str(out), "--K", "3"] + extra) == 0
        want = 0.0 if eps is None else 1e-4
        assert json.loads((out / "fit.json").read_text())["outlier_rate"] == want
        assert IntrospectionHMM.load(str(out)).outlier_rate == want
    assert main(["hmm", "fit", "--data", str(tr), "--out", str(tmp_path / "bad"), "--outlier-rate", "1.5"]) == 2
    assert "outlier_rate = 1.5 is out of range" in capsys.readouterr().err


def test_bad_inputs_exit_2(npz, tmp_path, capsys):
    tr, _ = npz
    bad_nan = tmp_path / "nan.npz"
    x = np.ones((10, 3))
    x[4, 1] = np.nan
    np.savez(bad_nan, a=x)
    bad_shape = tmp_path / "shape.npz"
    np.savez(bad_shape, a=np.ones(10))
    bad_d = tmp_path / "d.npz"
    np.savez(bad_d, a=np.ones((10, 3)), b=np.ones((10, 2)))
    for f in (bad_nan, bad_shape, bad_d, tmp_path / "missing.npz"):
        assert main(["hmm", "fit", "--data", str(f), "--out", str(tmp_path / "m")]) == 2
        assert "error:" in capsys.readouterr().err
    out = tmp_path / "model"
    assert main(["hmm", "fit", "--data", str(tr), "--out", str(out), "--folds", "1"]) == 0
    wrong_d = tmp_path / "wd.npz"
    np.savez(wrong_d, a=np.ones((10, 5)))
    assert main(["hmm", "score", "--model", str(out), "--data", str(wrong_d)]) == 2
    assert "expects 3" in capsys.readouterr().err
    assert main(["hmm", "score", "--model", str(tmp_path / "nomodel"), "--data", str(tr)]) == 2


def test_subprocess_without_ros(npz, tmp_path):
    """The documented command line, with a fresh interpreter; rospy/smach must not be imported."""
    tr, te = npz
    out = tmp_path / "m"
    env = dict(os.environ, PYTHONPATH=SRC)
    code = ("import sys, runpy; sys.argv=['smach_recovery','hmm','fit','--data',%r,'--out',%r,"
            "'--folds','1','--K','3','--max-iter','5'];\n"
            "try:\n runpy.run_module('smach_recovery', run_name='__main__')\n"
            "except SystemExit as e:\n assert e.code == 0, e.code\n"
            "assert 'rospy' not in sys.modules and 'smach' not in sys.modules\n") % (str(tr), str(out))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "smach_recovery", "hmm", "score", "--model", str(out),
                        "--data", str(te)], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert len(r.stdout.strip().splitlines()) == 2
