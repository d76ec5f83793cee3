"""Datasets from real rosbags written here: our kitting trials (dataset extract) and the
original stack's /tag_multimodal recordings (dataset import-tag-multimodal).  No roscore."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

rosbag = pytest.importorskip("rosbag")
import genpy.dynamic  # noqa: E402
import rospy  # noqa: E402
from geometry_msgs.msg import Point, Pose, Quaternion, Twist, Vector3, Wrench, WrenchStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from smach_recovery.cli import main  # noqa: E402
from smach_recovery.errors import DataError  # noqa: E402
from smach_recovery.introspection.features import compute_features, default_spec  # noqa: E402
from smach_recovery.io import read_json, read_npz  # noqa: E402
from smach_recovery.ros import names  # noqa: E402
from smach_recovery.ros.bag_dataset import (extract_trials, features_from_streams,  # noqa: E402
                                            import_tag_multimodal, open_bag, read_trial_streams)

msgs = pytest.importorskip("smach_recovery.msg", reason="needs the catkin devel space (source tools/env.sh)")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
T0 = 1000.0
DURATION = 25.0
# (start, tag) relative to T0; the last run lasts until DURATION
SCHEDULE = [(0.0, 0), (1.0, 1), (4.0, 2), (7.0, 3), (13.0, -1), (14.0, 1), (17.0, 4), (24.0, 0)]
# 10.0 plus a burst 0.3 s apart (one anomaly), then 20.5
ANOMALIES = [10.0, 10.3, 10.6, 20.5]
W_RATE, TAC_RATE, EP_RATE = 250.0, 250.0, 100.0


def _wrench(t):
    return np.array([np.sin(t), np.cos(0.5 * t), 0.1 * t, 0.01 * np.sin(3 * t), 0.02, -0.03 * t])


def _twist(t):
    return np.array([0.1 * np.sin(t), 0.05, -0.02 * t, 0.0, 0.3 * np.cos(t), 0.01])


def _taxels(t):
    base = np.arange(56, dtype=np.float64) * (1.0 + 0.1 * np.sin(t))
    return base.astype(np.float32).astype(np.float64)      # float32 on the wire


def _stamp(t):
    return rospy.Time.from_sec(T0 + t)


def _trial_messages(duration=DURATION, schedule=SCHEDULE, anomalies=ANOMALIES):
    out = []
    for i in range(int(duration * W_RATE) + 1):
        t = i / W_RATE
        m = WrenchStamped()
        m.header.stamp = _stamp(t)
        w = _wrench(t)
        m.wrench.force = Vector3(*w[:3])
        m.wrench.torque = Vector3(*w[3:])
        out.append((t, names.WRENCH, m))
    for i in range(int(duration * TAC_RATE) + 1):
        t = i / TAC_RATE
        v = _taxels(t)
        m = msgs.StaticData(taxels=[msgs.TaxelArray(values=list(v[:28])), msgs.TaxelArray(values=list(v[28:]))])
        m.header.stamp = _stamp(t)
        out.append((t, names.TACTILE_STATIC, m))
    for i in range(int(duration * EP_RATE) + 1):
        t = i / EP_RATE
        m = msgs.EndpointState()
        m.header.stamp = _stamp(t)
        m.pose = Pose(Point(0.5, 0.1 * t, 0.2), Quaternion(0.0, 0.0, 0.0, 1.0))
        tw = _twist(t)
        m.twist = Twist(Vector3(*tw[:3]), Vector3(*tw[3:]))
        out.append((t, names.ENDPOINT_STATE, m))
    for t, tag in schedule:
        m = msgs.SkillTag(tag=tag, node_name=f"node{tag}")
        m.header.stamp = _stamp(t)
        out.append((t, names.SKILL_TAG, m))
    for t in anomalies:
        m = msgs.AnomalySignal(node_id=3, node_name="x", score=5.0, threshold=1.0)
        m.header.stamp = _stamp(t)
        out.append((t, names.ANOMALY_SIGNAL, m))
    out.sort(key=lambda x: x[0])
    return out


def _write_bag(path, messages, close=True):
    bag = rosbag.Bag(path, "w", chunk_threshold=256 * 1024)
    for _t, topic, m in messages:
        bag.write(topic, m, m.header.stamp)
    if close:
        bag.close()
    return bag


_CACHE = {}


def make_trial(root, name, labels="hc\nTC\n\n", bag="indexed"):
    """A trial folder; ``bag``: 'indexed', 'active' (writer killed after a flush: record.bag.active),
    'cut-index' (record.bag whose index was cut off), 'garbage'."""
    d = os.path.join(str(root), name)
    os.makedirs(d)
    with open(os.path.join(d, "anomaly_labels.txt"), "w") as f:
        f.write(labels)
    if "bag" not in _CACHE:                     # write the synthetic bag once per session
        src = os.path.join(str(root), ".template.bag")
        _write_bag(src, _trial_messages())
        with open(src, "rb") as f:
            _CACHE["bag"] = f.read()
    path = os.path.join(d, "record.bag")
    if bag == "indexed":
        with open(path, "wb") as f:
            f.write(_CACHE["bag"])
    elif bag == "active":
        w = _write_bag(os.path.join(str(root), name + ".writing.bag"), _trial_messages(), close=False)
        w.flush()                               # chunk written, python's file buffer not: what a
        #                                         killed writer leaves on disk
        shutil.copyfile(w.filename, path + ".active")
        w.close()
    elif bag == "cut-index":
        with open(path, "wb") as f:
            f.write(_CACHE["bag"])
        with rosbag.Bag(path) as b:
            index_pos = b._index_data_pos
        with open(path, "r+b") as f:
            f.truncate(index_pos + 7)
    elif bag == "garbage":
        with open(path, "wb") as f:
            f.write(b"#ROSBAG V2.0\n" + b"\x00\x01" * 100)
    return d


def expected_rows():
    """The batch feature path on exactly what the bag holds."""
    m = _trial_messages()
    wt = np.array([x.header.stamp.to_sec() for _t, tp, x in m if tp == names.WRENCH])
    wv = np.array([_wrench(t) for t, tp, _x in m if tp == names.WRENCH])
    tt = np.array([x.header.stamp.to_sec() for _t, tp, x in m if tp == names.TACTILE_STATIC])
    tv = np.array([_taxels(t) for t, tp, _x in m if tp == names.TACTILE_STATIC])
    et = np.array([x.header.stamp.to_sec() for _t, tp, x in m if tp == names.ENDPOINT_STATE])
    etw = np.array([_twist(t) for t, tp, _x in m if tp == names.ENDPOINT_STATE])
    pose = np.array([[0.5, 0.1 * t, 0.2, 1.0, 0.0, 0.0, 0.0] for t, tp, _x in m if tp == names.ENDPOINT_STATE])
    return compute_features(default_spec(200.0), wrench=(wt, wv), tactile=(tt, tv),
                            endpoint=(et, pose, etw, np.zeros((len(et), 6))))


# ----------------------------------------------------------------- extract
def test_extract_windows_segments_and_manifest(tmp_path, capsys):
    trial = make_trial(tmp_path, "experiment_at_2024-05-01_10-00-00")
    out = tmp_path / "ds"
    code = main(["dataset", "extract", trial, "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "used" in printed and "total: 1 trials: 1 used" in printed
    files = sorted(os.listdir(out))
    assert files == ["anomaly_HC.npz", "anomaly_TC.npz", "manifest.json", "nominal_node_1.npz",
                     "nominal_node_2.npz"]
    man = read_json(out / "manifest.json")
    assert man["schema_version"] == 1 and man["dim"] == 17 and man["rate"] == 200.0
    assert man["feature_names"][-1] == "tactile_std_max"
    rec = man["trials"][0]
    assert rec["status"] == "used" and rec["raw_anomaly_stamps"] == 4
    np.testing.assert_allclose(rec["anomaly_stamps"], [T0 + 10.0, T0 + 20.5], atol=1e-6)   # burst deduped
    assert [a["label"] for a in rec["anomalies"]] == ["HC", "TC"]
    assert [a["node"] for a in rec["anomalies"]] == [3, 4]
    # nodes 3 and 4 overlap the windows -> not nominal; node 1 twice, node 2 once
    assert sorted((s["node"], s["rows"]) for s in rec["nominal"]) == [(1, 600), (1, 600), (2, 600)]
    assert sorted(d["node"] for d in rec["dropped_nominal"]) == [3, 4]
    assert rec["bag"]["note"] is None and rec["bag"]["malformed_tactile"] == 0
    assert man["failed_trials"] == [] and man["summary"]["anomaly_windows"] == {"HC": 1, "TC": 1}

    ref_t, ref_X = expected_rows()
    hc = read_npz(out / "anomaly_HC.npz", expected_sha256=man["files"]["anomaly_HC.npz"]["sha256"])
    (key, X), = hc.items()
    assert key == "experiment_at_2024-05-01_10-00-00_000"
    assert abs(len(X) - (2 + 2) * 200) <= 2 and X.shape[1] == 17
    a = int(np.searchsorted(ref_t, T0 + 10.0 - 2.0 - 1e-9))
    np.testing.assert_array_equal(X, ref_X[a:a + len(X)])       # exactly the batch feature path
    # and the features are what was written: force at the anomaly stamp (ZOH of 250 Hz samples)
    i = a + 400
    np.testing.assert_allclose(ref_t[i], T0 + 10.0, atol=1e-9)
    # the wrist FT is tared on its first 0.5 s (the default feature spec)
    wt = np.array([t for t, tp, _x in _trial_messages() if tp == names.WRENCH])     # trial time
    tare = np.mean([_wrench(t) for t in wt[wt < wt[0] + 0.5]], axis=0)
    np.testing.assert_allclose(X[400, :3], _wrench(10.0)[:3] - tare[:3], atol=1e-6)
    np.testing.assert_allclose(X[400, 12], np.linalg.norm(_wrench(10.0)[:3] - tare[:3]), atol=1e-6)
    tx = _taxels(10.0)
    np.testing.assert_allclose(X[400, 16], max(tx[:28].std(), tx[28:].std()), rtol=1e-9)
    n1 = read_npz(out / "nominal_node_1.npz")
    assert sorted(n1) == ["experiment_at_2024-05-01_10-00-00_000", "experiment_at_2024-05-01_10-00-00_001"]
    first = n1["experiment_at_2024-05-01_10-00-00_000"]
    b = int(np.searchsorted(ref_t, T0 + 1.0 - 1e-9))
    np.testing.assert_array_equal(first, ref_X[b:b + 600])


def test_mismatched_labels_and_unreadable_bags_are_reported_and_skipped(tmp_path, capsys):
    good = make_trial(tmp_path, "experiment_at_a")
    short = make_trial(tmp_path, "experiment_at_b", labels="HC\n")        # 2 anomalies, 1 label
    broken = make_trial(tmp_path, "experiment_at_c", bag="garbage")
    nolabels = make_trial(tmp_path, "experiment_at_d")
    os.remove(os.path.join(nolabels, "anomaly_labels.txt"))
    out = tmp_path / "ds"
    code = main(["dataset", "extract", good, short, broken, nolabels, str(tmp_path / "nope"), "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    assert "experiment_at_b: DISCARDED: 2 anomaly stamps (after de-duplication) but 1 labels" in printed
    assert "experiment_at_c: FAILED: cannot read bag" in printed
    assert "experiment_at_d: FAILED: anomaly label file not found" in printed
    assert "nope: FAILED: trial folder not found" in printed
    man = read_json(out / "manifest.json")
    status = {r["trial"]: r["status"] for r in man["trials"] + man["failed_trials"]}
    assert status == {"experiment_at_a": "used", "experiment_at_b": "discarded", "experiment_at_c": "failed",
                      "experiment_at_d": "failed", "nope": "failed"}
    assert "1 labels" in [r for r in man["trials"] if r["trial"] == "experiment_at_b"][0]["reason"]
    assert man["summary"]["trials_used"] == 1 and man["summary"]["trials_failed"] == 3
    assert list(read_npz(out / "anomaly_HC.npz")) == ["experiment_at_a_000"]     # nothing from b


def test_no_usable_trial_exits_2(tmp_path, capsys):
    bad = make_trial(tmp_path, "experiment_at_x", labels="HC\n")
    assert main(["dataset", "extract", bad, "--out", str(tmp_path / "ds")]) == 2
    assert "no trial could be used" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["active", "cut-index"])
def test_interrupted_recordings_are_reindexed_on_a_copy(tmp_path, kind):
    d = make_trial(tmp_path, f"experiment_at_{kind}", bag=kind)
    bag_file = os.path.join(d, "record.bag.active" if kind == "active" else "record.bag")
    with open(bag_file, "rb") as f:
        before = f.read()
    with pytest.raises(rosbag.ROSBagUnindexedException):
        rosbag.Bag(bag_file)
    logs = []
    man = extract_trials([d], str(tmp_path / "ds"), log=logs.append)
    with open(bag_file, "rb") as f:
        assert f.read() == before                                    # the original is untouched
    rec = man["trials"][0]
    assert rec["status"] == "used", rec
    assert "reindexed a temporary copy" in rec["bag"]["note"]
    assert any("note: unindexed bag" in line for line in logs)
    assert [a["label"] for a in rec["anomalies"]] == ["HC", "TC"]
    if kind == "active":
        # what had not reached the disk when the writer died is lost (here the last chunk);
        # what the complete chunks hold is read exactly as from the complete bag
        ref = make_trial(tmp_path, "experiment_at_ref")
        man_ref = extract_trials([ref], str(tmp_path / "ref"), log=None)
        assert 20 * 200 < rec["rows"] <= man_ref["trials"][0]["rows"]
        a = read_npz(tmp_path / "ds" / "anomaly_TC.npz")[f"experiment_at_{kind}_001"]
        b = read_npz(tmp_path / "ref" / "anomaly_TC.npz")["experiment_at_ref_001"]
        np.testing.assert_array_equal(a, b)


def test_unrecoverable_bag_is_named(tmp_path):
    p = tmp_path / "x.bag"
    p.write_bytes(b"not a bag at all")
    with pytest.raises(DataError, match="cannot read bag .*x.bag"):
        with open_bag(str(p)):
            pass
    with pytest.raises(DataError, match="bag not found"):
        with open_bag(str(tmp_path / "missing.bag")):
            pass


def test_chunked_feed_equals_batch_and_survives_long_recordings(tmp_path):
    bag_path = os.path.join(make_trial(tmp_path, "experiment_at_e"), "record.bag")
    with open_bag(bag_path) as (bag, _note):
        streams = read_trial_streams(bag)
    (t, X), stats = features_from_streams(default_spec(200.0), streams, chunk_seconds=0.37)
    ref_t, ref_X = expected_rows()
    np.testing.assert_array_equal(t, ref_t)
    np.testing.assert_array_equal(X, ref_X)
    # 40 s of 1 kHz wrench: one push would overflow the 30 s buffer, the chunked feed does not
    n = 40000
    wt = T0 + np.arange(n) / 1000.0
    s = {"wrench": (wt, np.tile(np.arange(n)[:, None], (1, 6)).astype(float)),
         "endpoint": (wt[::10], np.zeros((n // 10, 7)), np.ones((n // 10, 6)), np.zeros((n // 10, 6))),
         "tactile": (wt, np.zeros((n, 56)))}
    (t, X), stats = features_from_streams(default_spec(200.0), s)
    assert stats["wrench"]["overflow"] == 0
    assert abs(len(t) - 39.99 * 200) <= 2
    # tared on the first 0.5 s: samples 0..499, mean 249.5
    np.testing.assert_allclose(X[:, 0], np.round((t - T0) * 1000.0) - 249.5, atol=1e-6)


def test_feature_spec_file_and_missing_stream(tmp_path, capsys):
    trial = make_trial(tmp_path, "experiment_at_f")
    spec = tmp_path / "spec.yaml"
    spec.write_text("rate: 50\nblocks:\n  - {kind: components, source: force}\n"
                    "  - {kind: tactile_std, reduce: none}\n")
    assert main(["dataset", "extract", trial, "--out", str(tmp_path / "ds"), "--features", str(spec),
                 "--rate", "100"]) == 0
    man = read_json(tmp_path / "ds" / "manifest.json")
    assert man["feature_names"] == ["force_x", "force_y", "force_z", "tactile_std_f0", "tactile_std_f1"]
    assert man["rate"] == 100.0 and man["features"]["rate"] == 100.0
    spec.write_text("blocks:\n  - {kind: components, source: dynamic}\n")
    assert main(["dataset", "extract", trial, "--out", str(tmp_path / "ds2"), "--features", str(spec)]) == 2
    assert "no samples for ['dynamic'] (topics ['/TactileSensor4/Dynamic'])" in capsys.readouterr().out


def test_cli_runs_as_a_module(tmp_path):
    trial = make_trial(tmp_path, "experiment_at_cli")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.join(ROOT, "src"), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-m", "smach_recovery", "dataset", "extract", trial, "--out",
                          str(tmp_path / "ds"), "--pre", "1", "--post", "1.5", "--rate", "100"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    man = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert man["window"] == {"pre": 1.0, "post": 1.5} and man["rate"] == 100.0
    assert abs(man["trials"][0]["anomalies"][0]["rows"] - 250) <= 2
    bad = subprocess.run([sys.executable, "-m", "smach_recovery", "dataset", "extract", trial, "--out",
                          str(tmp_path / "x"), "--rate", "0"], capture_output=True, text=True, env=env, timeout=60)
    assert bad.returncode == 2 and "--rate must be > 0" in bad.stderr


# ------------------------------------------------------- original recordings
SEP = "=" * 80 + "\n"
TAG_MULTIMODAL_MSG = """std_msgs/Header header
baxter_core_msgs/EndpointState endpoint_state
sensor_msgs/JointState joint_state
geometry_msgs/WrenchStamped wrench_stamped
int32 tag
"""
BAXTER_ENDPOINT_STATE_MSG = """Header header
geometry_msgs/Pose pose
geometry_msgs/Twist twist
geometry_msgs/Wrench wrench
"""


def tag_multimodal_class():
    """The original type, from its full definition text (the packages are not installed)."""
    def section(name, text):
        return SEP + "MSG: " + name + "\n" + text
    full = TAG_MULTIMODAL_MSG + "\n" + section("std_msgs/Header", "uint32 seq\ntime stamp\nstring frame_id\n")
    full += section("baxter_core_msgs/EndpointState", BAXTER_ENDPOINT_STATE_MSG)
    for cls in (Pose, Point, Quaternion, Twist, Vector3, Wrench, JointState, WrenchStamped):
        full += section(cls._type, cls._full_text.split("\n" + SEP)[0] + "\n")
    return genpy.dynamic.generate_dynamic("birl_baxter_tasks/Tag_MultiModal", full)[
        "birl_baxter_tasks/Tag_MultiModal"]


TAG_RUNS = [(0, 50), (1, 100), (2, 80), (-1, 30), (1, 60)]


def _tm_values(i):
    wrench = np.array([0.1 * i, -0.2 * i, 1.0, 0.01 * i, 0.0, -0.5])
    twist = np.array([0.001 * i, 0.002, -0.003 * i, 0.1, 0.0, 0.01 * (i % 7)])
    return wrench, twist


def write_tag_multimodal_bag(path, runs=TAG_RUNS, t0=1500000000.0, quantum=None):
    """100 Hz messages; ``quantum``: header stamps floored to multiples of it (the original
    stack's 0.02 s), the bag's receive time the true one."""
    cls = tag_multimodal_class()
    i = 0
    with rosbag.Bag(path, "w") as bag:
        for tag, n in runs:
            for _ in range(n):
                m = cls()
                rx = rospy.Time.from_sec(t0 + i / 100.0)
                st = rx if quantum is None else rospy.Time.from_sec(quantum * np.floor((i / 100.0) / quantum + 1e-9) + t0)
                m.header.stamp = m.endpoint_state.header.stamp = m.wrench_stamped.header.stamp = st
                w, tw = _tm_values(i)
                m.wrench_stamped.wrench.force = Vector3(*w[:3])
                m.wrench_stamped.wrench.torque = Vector3(*w[3:])
                m.endpoint_state.twist = Twist(Vector3(*tw[:3]), Vector3(*tw[3:]))
                m.endpoint_state.wrench.force.x = 99.0           # not used (the FT sensor is)
                m.joint_state.name = ["right_s0", "right_s1"]
                m.joint_state.position = [0.1, 0.2]
                m.tag = tag
                bag.write("/tag_multimodal", m, rx)
                i += 1


def test_import_tag_multimodal_without_the_original_packages(tmp_path, capsys):
    with pytest.raises(ImportError):
        __import__("birl_baxter_tasks.msg")
    bag = tmp_path / "demo_01.bag"
    write_tag_multimodal_bag(str(bag))
    out = tmp_path / "tm"
    code = main(["dataset", "import-tag-multimodal", str(bag), "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert sorted(os.listdir(out)) == ["manifest.json", "tag_1.npz", "tag_2.npz"]
    man = read_json(out / "manifest.json")
    names_ = ["force_x", "force_y", "force_z", "torque_x", "torque_y", "torque_z",
              "linear_velocity_x", "linear_velocity_y", "linear_velocity_z",
              "angular_velocity_x", "angular_velocity_y", "angular_velocity_z",
              "force_norm", "torque_norm", "linear_velocity_norm", "angular_velocity_norm"]
    assert man["schema_version"] == 1 and man["feature_names"] == names_ and man["dim"] == 16
    assert man["alignment"] == "per_message"
    assert man["summary"]["skipped_tags"] == {"-1": {"segments": 1, "messages": 30},
                                              "0": {"segments": 1, "messages": 50}}
    t1 = read_npz(out / "tag_1.npz", expected_sha256=man["files"]["tag_1.npz"]["sha256"])
    t2 = read_npz(out / "tag_2.npz")
    assert sorted(t1) == ["demo_01_000", "demo_01_001"] and list(t2) == ["demo_01_000"]
    assert [len(t1["demo_01_000"]), len(t1["demo_01_001"]), len(t2["demo_01_000"])] == [100, 60, 80]
    # values: message index i of the first tag-1 run starts at 50, of the second at 260
    for X, i0 in ((t1["demo_01_000"], 50), (t1["demo_01_001"], 260), (t2["demo_01_000"], 150)):
        for r in (0, len(X) - 1):
            w, tw = _tm_values(i0 + r)
            expect = np.concatenate([w, tw, [np.linalg.norm(w[:3]), np.linalg.norm(w[3:]),
                                             np.linalg.norm(tw[:3]), np.linalg.norm(tw[3:])]])
            np.testing.assert_allclose(X[r], expect, rtol=1e-12, atol=1e-12)
    seg = man["bags"][0]["segments"]
    assert [(s["tag"], s["rows"]) for s in seg] == [(1, 100), (2, 80), (1, 60)]
    assert "sequences per tag {'1': 2, '2': 1}" in printed


def test_import_tag_multimodal_resampled_and_failures(tmp_path, capsys):
    bag = tmp_path / "demo_02.bag"
    write_tag_multimodal_bag(str(bag))
    other = tmp_path / "other.bag"
    with rosbag.Bag(str(other), "w") as b:
        b.write("/chatter", WrenchStamped(), rospy.Time(1))
    man = import_tag_multimodal([str(bag), str(other)], str(tmp_path / "tm"), rate=50.0, log=None)
    assert man["alignment"] == "zero_order_hold" and man["rate"] == 50.0
    rows = {s["tag"]: s["rows"] for s in man["bags"][0]["segments"][:2]}
    assert abs(rows[1] - 50) <= 1 and abs(rows[2] - 40) <= 1
    assert man["bags"][1]["status"] == "failed" and "has no topic /tag_multimodal" in man["bags"][1]["reason"]
    assert main(["dataset", "import-tag-multimodal", str(other), "--out", str(tmp_path / "x")]) == 2
    assert "no bag could be imported" in capsys.readouterr().err


def test_import_tag_multimodal_keeps_messages_that_share_a_quantized_stamp(tmp_path):
    from smach_recovery.ros.tag_multimodal import spread_repeated_stamps

    bag = tmp_path / "quantized.bag"
    write_tag_multimodal_bag(str(bag), quantum=0.02)          # two messages per stamp
    man = import_tag_multimodal([str(bag)], str(tmp_path / "tm"), log=None)
    rec = man["bags"][0]
    assert rec["messages"] == 320 and rec["rows"] == 320 and rec["dropped_messages"] == 0
    assert rec["restamped_messages"] == 160 and man["summary"]["restamped_messages"] == 160
    assert "receive order" in man["repeated_stamps"]
    t1 = read_npz(tmp_path / "tm" / "tag_1.npz")
    assert [len(t1["quantized_000"]), len(t1["quantized_001"])] == [100, 60]
    w, tw = _tm_values(51)                                    # row 1 is message 51: order kept
    np.testing.assert_allclose(t1["quantized_000"][1][:6], w, rtol=1e-12)
    resampled = import_tag_multimodal([str(bag)], str(tmp_path / "tm50"), rate=50.0, log=None)
    assert resampled["bags"][0]["dropped_messages"] == 0
    t, n = spread_repeated_stamps([0.0, 0.0, 0.02, 0.02, 0.02, 0.04, 0.04])
    np.testing.assert_allclose(t, [0.0, 0.01, 0.02, 0.02 + 0.02 / 3, 0.02 + 0.04 / 3, 0.04, 0.05])
    assert n == 4
    t, n = spread_repeated_stamps([0.0, float("nan"), float("nan"), 0.1])
    assert n == 0 and np.isnan(t[1:3]).all()
