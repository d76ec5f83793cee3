"""The in-loop class dataset: recording plan, window labels, caps, and the dataset files."""

import json
import os

import numpy as np
import pytest

from smach_recovery.errors import DataError
from smach_recovery.experiments.loop_dataset import (LOOP_KINDS, plan_loop_trials, window_label,
                                                     write_loop_dataset)
from smach_recovery.experiments.plan import trial_configs
from smach_recovery.experiments.recovery_eval import plan_recovery_trials
from smach_recovery.io import read_npz, write_json, write_npz


def test_plan_covers_every_cell_with_bait_only_in_nominal_trials_and_worlds_of_its_own():
    specs = plan_loop_trials(0, per_cell=2, nominal=3, bait=0.25)
    anomaly = [s for s in specs if s["kind"] == "anomaly"]
    assert len(anomaly) == 2 * 10 and {s["modality"] for s in anomaly} == {"perfect"}
    assert {(s["label"], s["node"]) for s in anomaly} >= {("WC", 4), ("TC", 2), ("OS", 3)}
    nominal = [s for s in specs if s["kind"] == "nominal"]
    assert len(nominal) == 3 and all(s["bait"] == 0.25 for s in nominal)
    assert not any("bait" in s for s in anomaly)
    assert plan_loop_trials(0, 2, 3, 0.25) == specs
    evaluation = {s["seed"] for seed in (0, 2) for s in plan_recovery_trials(seed, 2, 1, 3)}
    assert evaluation.isdisjoint({s["seed"] for s in specs})
    assert LOOP_KINDS == (5, 6)
    with pytest.raises(DataError, match="bait"):
        plan_loop_trials(0, 1, 1, bait=float("nan"))


def test_bait_turns_the_nominal_disturbances_on_and_injects_nothing():
    spec = plan_loop_trials(0, per_cell=0, nominal=1, bait=0.4)[0]
    sim_cfg, _ = trial_configs(spec)
    a = sim_cfg.anomalies
    assert a.enabled and a.scenario == "none" and a.brush_rate == 0.0 and a.glitch_rate == 0.4
    sim_cfg, _ = trial_configs(dict(spec, bait=0.0))
    assert not sim_cfg.anomalies.enabled and sim_cfg.anomalies.brush_rate == 0.0


def test_window_labels():
    assert window_label("anomaly", "OS") == "OS"
    assert window_label("nominal", None) == "FP"
    assert window_label("anomaly", None) is None       # a recovery phase's flag: left out


def _trial(d, name, kind, windows):
    arrays, meta = {}, []
    for k, (label, rows) in enumerate(windows):
        arrays[f"w{k:03d}_t"] = np.arange(rows) / 200.0
        arrays[f"w{k:03d}_X"] = np.full((rows, 3), float(k))
        meta.append({"key": f"w{k:03d}", "stamp": 1.0, "node_id": 2, "true_label": label, "rows": rows})
    write_npz(os.path.join(d, f"{name}.windows.npz"), arrays)
    write_json(os.path.join(d, f"{name}.json"), {"spec": {"kind": kind}, "windows": meta})


def test_dataset_files_labels_caps_and_what_was_left_out(tmp_path):
    d = tmp_path / "trials"
    d.mkdir()
    _trial(str(d), "a", "anomaly", [("HC", 100), (None, 100), ("HC", 10)])
    _trial(str(d), "n", "nominal", [(None, 100)] * 5)
    m = write_loop_dataset([str(d)], str(tmp_path / "ds"), max_per_class=3, seed=1)
    assert m["recorded"] == {"HC": 1, "FP": 5}
    assert m["files"]["anomaly_FP.npz"]["sequences"] == 3 and m["files"]["anomaly_HC.npz"]["sequences"] == 1
    assert m["left_out"] == {"unlabelled flag in an anomaly trial (a recovery phase)": 1,
                             "shorter than 40 rows": 1}
    assert m["rate"] == pytest.approx(200.0) and m["dim"] == 3
    fp = read_npz(str(tmp_path / "ds" / "anomaly_FP.npz"))
    assert len(fp) == 3 and all(v.shape == (100, 3) for v in fp.values())
    again = write_loop_dataset([str(d)], str(tmp_path / "ds2"), max_per_class=3, seed=1)
    assert again["files"] == m["files"]                 # the draw is seeded
    assert json.loads((tmp_path / "ds" / "manifest.json").read_text())["files"] == m["files"]


def test_an_empty_recording_is_refused(tmp_path):
    with pytest.raises(DataError, match="no class windows"):
        write_loop_dataset([str(tmp_path)], str(tmp_path / "ds"))
