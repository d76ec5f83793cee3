"""The bundle is one artifact: a failed or killed ``train`` leaves the old bundle, leftovers are
cleaned, and bad dataset directories are errors naming the cause."""

import os

import numpy as np
import pytest

import smach_recovery.io as srio
from smach_recovery.errors import DataError
from smach_recovery.hmm.synth import random_var_params, sample_switching_var
from smach_recovery.introspection.bundle import IntrospectionBundle, train_bundle

FAST = {"n_states": 2, "max_iter": 10}


def _dataset(path, seed, D=2):
    rng = np.random.default_rng(seed)
    A, S = random_var_params(1, D, rng, radius=0.7, noise=(0.05, 0.1))
    srio.write_npz(path / "nominal_node_1.npz", {f"n{i:02d}": sample_switching_var(A, S, 50, rng)[0]
                                                 for i in range(7)})
    return path


def _train(ds, out):
    return train_bundle(str(ds), str(out), hmm_params=FAST, folds=1)


@pytest.fixture
def trained(tmp_path):
    ds = _dataset(tmp_path / "ds_a", 1)
    out = tmp_path / "bundle"
    manifest = _train(ds, out)
    return tmp_path, out, manifest


@pytest.mark.parametrize("k", [0, 1, 2])        # node model.npz, node model.json, manifest.json
def test_failure_after_kth_file_keeps_the_old_bundle(trained, monkeypatch, fail_after_files, k):
    tmp_path, out, manifest = trained
    ds_b = _dataset(tmp_path / "ds_b", 2)
    calls = fail_after_files(k)
    with pytest.raises(OSError, match="simulated crash"):
        _train(ds_b, out)
    monkeypatch.undo()
    bundle = IntrospectionBundle.load(str(out))
    assert bundle.manifest["dataset"] == manifest["dataset"]
    assert bundle.detectors[1].threshold == pytest.approx(manifest["nodes"]["1"]["threshold"])
    assert sorted(os.listdir(tmp_path)) == ["bundle", "ds_a", "ds_b"]


def test_leftovers_of_a_killed_train_are_cleaned(trained):
    tmp_path, out, _ = trained
    import subprocess
    import sys
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    stale = tmp_path / f".bundle.tmp-{p.pid}-abcd1234"
    (stale / "nodes" / "node_1").mkdir(parents=True)
    _train(tmp_path / "ds_a", out)
    assert not stale.exists()
    assert sorted(os.listdir(tmp_path)) == ["bundle", "ds_a"]


def test_missing_dataset_is_not_found(tmp_path):
    with pytest.raises(DataError, match=r"dataset directory not found: .*nowhere"):
        train_bundle(str(tmp_path / "nowhere"), str(tmp_path / "out"))
    (tmp_path / "file").write_text("x")
    with pytest.raises(DataError, match="is not a directory"):
        train_bundle(str(tmp_path / "file"), str(tmp_path / "out"))
    assert sorted(os.listdir(tmp_path)) == ["file"]


def test_unparsable_node_file_name_is_named(tmp_path):
    ds = _dataset(tmp_path / "ds", 1)
    (ds / "nominal_node_abc.npz").write_bytes((ds / "nominal_node_1.npz").read_bytes())
    with pytest.raises(DataError, match=r"nominal_node_abc\.npz: expected a name nominal_node_<integer node id>"):
        _train(ds, tmp_path / "out")
