"""Bad input to ``python3 -m smach_recovery`` prints ``error: <cause>`` and exits 2, never a traceback."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from smach_recovery.io import write_npz

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def run_cli(*args):
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "src"))
    return subprocess.run([sys.executable, "-m", "smach_recovery", *map(str, args)], capture_output=True,
                          text=True, env=env, cwd=ROOT, timeout=300)


def assert_error(out, *fragments):
    assert out.returncode == 2, (out.returncode, out.stdout, out.stderr)
    assert "Traceback" not in out.stderr, out.stderr
    assert out.stderr.startswith("error: "), out.stderr
    for f in fragments:
        assert f in out.stderr, (f, out.stderr)


@pytest.fixture
def data(tmp_path):
    rng = np.random.default_rng(0)
    path = tmp_path / "train.npz"
    write_npz(path, {"a": rng.normal(size=(20, 2)), "b": rng.normal(size=(10, 2))})
    return path


def test_hmm_fit_huge_K(data, tmp_path):
    assert_error(run_cli("hmm", "fit", "--data", data, "--out", tmp_path / "m", "--K", 100000),
                 "--K 100000 is too large: at most 1000 states")
    assert_error(run_cli("hmm", "fit", "--data", data, "--out", tmp_path / "m", "--K", 31),
                 "n_states = 31 is more than the 30 training rows")
    assert not (tmp_path / "m").exists()


def test_hmm_fit_out_is_a_regular_file(data, tmp_path):
    out = tmp_path / "model"
    out.write_text("not a model")
    assert_error(run_cli("hmm", "fit", "--data", data, "--out", out, "--K", 2, "--max-iter", 3),
                 f"--out {out} exists and is not a directory")
    assert out.read_text() == "not a model"


def test_hmm_fit_data_is_a_directory(tmp_path):
    assert_error(run_cli("hmm", "fit", "--data", tmp_path, "--out", tmp_path / "m"),
                 f"data file {tmp_path} cannot be read", "expected a readable .npz file")


def test_hmm_fit_writes_model_and_fit_json_as_one_directory(data, tmp_path):
    out = tmp_path / "m"
    assert run_cli("hmm", "fit", "--data", data, "--out", out, "--K", 2, "--max-iter", 3,
                   "--folds", 1).returncode == 0
    assert sorted(os.listdir(out)) == ["fit.json", "model.json", "model.npz"]
    assert sorted(os.listdir(tmp_path)) == ["m", "train.npz"]


def test_train_with_an_unparsable_node_file(tmp_path):
    ds = tmp_path / "ds"
    write_npz(ds / "nominal_node_abc.npz", {"a": np.zeros((5, 2))})
    assert_error(run_cli("train", "--dataset", ds, "--out", tmp_path / "b"),
                 "nominal_node_abc.npz: expected a name nominal_node_<integer node id>.npz")


def test_train_missing_dataset_is_not_found(tmp_path):
    out = run_cli("train", "--dataset", tmp_path / "nowhere", "--out", tmp_path / "b")
    assert_error(out, "dataset directory not found:", "nowhere")
    assert "nothing to train" not in out.stderr


def test_graph_show_deeply_nested_json(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text("[" * 100000 + "]" * 100000)
    assert_error(run_cli("graph", "show", "--graph", path), "nested too deeply")


def test_graph_show_invalid_graph_exits_2_with_the_errors(tmp_path):
    path = tmp_path / "g.json"
    assert run_cli("graph", "export", "--out", path).returncode == 0
    g = json.loads(path.read_text())
    g["nodes"][0]["successors"] = ["nowhere"]
    g["start"] = "missing_start"
    path.write_text(json.dumps(g))
    assert_error(run_cli("graph", "show", "--graph", path), "is invalid",
                 "names unknown successor 'nowhere'", "start node 'missing_start' does not exist")
    assert run_cli("graph", "show").returncode == 0                    # the nominal graph is valid


def test_evaluate_recovery_bad_bait_or_nothing_to_run(tmp_path):
    out = tmp_path / "rec"
    for bait in ("-1", "nan"):
        assert_error(run_cli("evaluate", "recovery", "--exp", 3, "--seed", 0, "--out", out, "--bait", bait),
                     "--bait must be in [0, 100]")
    assert_error(run_cli("evaluate", "recovery", "--exp", 3, "--seed", 0, "--out", out, "--trials-per-cell", 0,
                         "--nominal", 0), "nothing to run")
    assert_error(run_cli("evaluate", "recovery", "--exp", "4b", "--seed", 0, "--out", out, "--trials", 0),
                 "--trials must be >= 1")
    assert not out.exists()
