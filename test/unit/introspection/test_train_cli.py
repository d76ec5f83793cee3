"""``python -m smach_recovery train``: calibration on by default, ``--no-calibration``, ``--class-K`` and ``--class-splits``."""

import json
import shutil

import numpy as np

from smach_recovery.cli import main
from smach_recovery.hmm.synth import random_var_params, sample_switching_var
from smach_recovery.io import write_npz


def _dataset(path, rng, D=3):
    A, S = random_var_params(1, D, rng, radius=0.7, noise=(0.05, 0.1))
    write_npz(path / "nominal_node_1.npz", {f"n{i:02d}": sample_switching_var(A, S, 60, rng)[0] for i in range(7)})
    for label, shift in (("HC", 0.0), ("TC", 2.0)):
        write_npz(path / f"anomaly_{label}.npz",
                  {f"w{i:02d}": sample_switching_var(A, S, 40, rng)[0] + shift for i in range(4)})


def test_train_calibrates_by_default_and_obeys_no_calibration_and_class_k(tmp_path, capsys):
    rng = np.random.default_rng(4)
    ds = tmp_path / "ds"
    _dataset(ds, rng)
    assert main(["train", "--dataset", str(ds), "--out", str(tmp_path / "b1"), "--K", "3", "--class-K", "2",
                 "--folds", "2"]) == 0
    out = capsys.readouterr().out
    m = json.loads((tmp_path / "b1" / "manifest.json").read_text())
    assert m["class_hmm"]["n_states"] == 2 and all(c["states"] <= 2 for c in m["classes"].values())
    assert m["calibration"]["folds"] == 2 and "classifier calibration (2-fold held-out)" in out
    assert m["class_fit"]["k_splits"] == 1                       # classes fitted on all their windows
    assert main(["train", "--dataset", str(ds), "--out", str(tmp_path / "b2"), "--K", "3", "--class-K", "2",
                 "--no-calibration", "--class-splits", "2"]) == 0
    out = capsys.readouterr().out
    m = json.loads((tmp_path / "b2" / "manifest.json").read_text())
    assert m["calibration"] == {"skipped": "calibration off"} and "calibration skipped: calibration off" in out
    assert all(c["floor_from"] == "training windows" for c in m["classes"].values())
    assert m["class_fit"]["k_splits"] == 2


def test_bundle_records_the_dataset_by_name_and_content_not_by_path(tmp_path):
    from smach_recovery.introspection.bundle import _dataset_record

    rng = np.random.default_rng(5)
    ds = tmp_path / "ds"
    _dataset(ds, rng)
    assert main(["train", "--dataset", str(ds), "--out", str(tmp_path / "b"), "--K", "2", "--class-K", "2",
                 "--no-calibration"]) == 0
    text = (tmp_path / "b" / "manifest.json").read_text()
    assert str(tmp_path) not in text                             # no absolute (temporary) path
    record = json.loads(text)["dataset"]
    assert record["name"] == "ds" and len(record["sha256"]) == 64
    moved = tmp_path / "elsewhere" / "ds"                        # the same files elsewhere: same record
    shutil.copytree(ds, moved)
    assert _dataset_record(str(moved), sorted(moved.glob("*.npz"))) == record
    write_npz(moved / "anomaly_HC.npz", {"w00": np.zeros((40, 3))})   # other contents: another digest
    assert _dataset_record(str(moved), sorted(moved.glob("*.npz")))["sha256"] != record["sha256"]
