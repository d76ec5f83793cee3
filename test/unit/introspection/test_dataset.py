"""Dataset extraction (Appendix B): stamp bursts, pairing, windows, nominal segments, files."""

import json

import numpy as np
import pytest

from smach_recovery.cli.hmm import load_sequences
from smach_recovery.io import read_npz
from smach_recovery.introspection import (DatasetWriter, align_tags, cut_anomaly_windows,
                                          dedupe_anomaly_stamps, nominal_segments, pair_labels,
                                          parse_anomaly_labels)


def test_burst_collapses_to_its_first_stamp():
    burst = 10.0 + 0.3 * np.arange(10)          # 10 stamps 0.3 s apart spanning 2.7 s
    stamps = np.concatenate([[3.0, 3.5], burst, [20.0, 20.99, 22.0]])
    np.testing.assert_array_equal(dedupe_anomaly_stamps(stamps), [3.0, 10.0, 20.0, 22.0])
    # "previous kept" alternative splits the long burst once per second
    np.testing.assert_array_equal(dedupe_anomaly_stamps(stamps, precursor="kept"),
                                  [3.0, 10.0, 11.2, 12.4, 20.0, 22.0])
    np.testing.assert_array_equal(dedupe_anomaly_stamps([5.0, 1.0, 1.2]), [1.0, 5.0])   # sorted first
    assert dedupe_anomaly_stamps([]).shape == (0,)
    np.testing.assert_array_equal(dedupe_anomaly_stamps([1.0, 2.0]), [1.0, 2.0])        # exactly 1 s: kept


def test_labels_are_parsed_normalized_and_paired():
    labels = parse_anomaly_labels("hc\n\n TC \nobject_slip\nNO\nwc\nsomething_new\n")
    assert labels == ["HC", "TC", "OS", "NO", "WC", "something_new"]
    ok = pair_labels([1.0, 5.0], ["HC", "OS"])
    assert ok.ok and ok.pairs == [(1.0, "HC"), (5.0, "OS")]
    bad = pair_labels([1.0, 5.0, 9.0], ["HC", "OS"])
    assert not bad.ok and "3 anomaly stamps" in bad.reason and "2 labels" in bad.reason


def test_windows_cover_pre_post_and_skip_partial_ones():
    t = np.arange(0, 2000) / 200.0            # 10 s at 200 Hz
    X = np.stack([t, -t], axis=1)
    tags = np.where(t < 5, 1, 2)
    w, skipped = cut_anomaly_windows(t, X, [(4.0, "HC"), (1.0, "TC"), (9.5, "OS")], pre=2.0, post=2.0, tags=tags)
    assert [x.label for x in w] == ["HC"] and w[0].node == 1
    assert w[0].t[0] == 2.0 and w[0].t[-1] == 6.0 and len(w[0].t) == 801
    assert [s[1] for s in skipped] == ["TC", "OS"]
    w2, _ = cut_anomaly_windows(t, X, [(1.0, "TC")], require_full=False)
    assert w2[0].t[0] == 0.0 and w2[0].t[-1] == 3.0


def test_nominal_segments_follow_tags_and_exclude_anomalies():
    t = np.arange(100) / 10.0
    X = t[:, None] * np.ones((1, 2))
    tags = align_tags([0.0, 1.0, 3.0, 5.0, 6.0, 8.0], [0, 1, 2, 0, 1, -1], t)
    segs, dropped = nominal_segments(t, X, tags, exclude=[(5.5, 6.5)])
    assert sorted(segs) == [1, 2]
    assert len(segs[1]) == 1 and segs[1][0][0][0] == 1.0 and segs[1][0][0][-1] == pytest.approx(2.9)
    assert segs[2][0][0][0] == 3.0 and len(segs[2][0][0]) == 20
    assert dropped[0][0] == 1 and "anomaly" in dropped[0][3]
    assert align_tags([1.0], [4], [0.5, 1.0])[0] == 0


def test_writer_produces_issue3_npz_and_manifest(tmp_path):
    rate = 100.0
    names = ["a", "b", "c"]
    writer = DatasetWriter(feature_names=names, rate=rate, pre=1.0, post=1.0, features={"rate": rate})
    t = np.arange(0, 3000) / rate              # 30 s
    X = np.stack([np.sin(t), np.cos(t), t], axis=1)
    tags = align_tags([0.0, 2.0, 8.0, 14.0, 20.0, 26.0], [0, 1, 2, 1, 2, 0], t)
    # one burst at 10 s (node 2), one at 22 s (node 2): both node-2 segments are anomalous
    stamps = [10.0, 10.2, 10.5, 22.0]
    rec = writer.add_trial("/data/experiment_at_2018-01-01-10-00", t, X, tags, stamps, ["hc", "TC"])
    assert rec["status"] == "used" and rec["raw_anomaly_stamps"] == 4 and rec["anomaly_stamps"] == [10.0, 22.0]
    bad = writer.add_trial("experiment_at_2018-01-01-11-00", t, X, tags, [10.0, 22.0], ["HC"])
    assert bad["status"] == "discarded" and "2 anomaly stamps" in bad["reason"]
    writer.add_trial("experiment_at_2018-01-01-12-00", t, X, tags, [], [])
    m = writer.write(tmp_path)
    assert sorted(m["files"]) == ["anomaly_HC.npz", "anomaly_TC.npz", "nominal_node_1.npz", "nominal_node_2.npz"]
    on_disk = json.loads((tmp_path / "manifest.json").read_text())
    assert on_disk["schema_version"] == 1 and on_disk["feature_names"] == names and on_disk["rate"] == rate
    assert on_disk["window"] == {"pre": 1.0, "post": 1.0} and on_disk["summary"]["trials_discarded"] == 1
    hc = read_npz(tmp_path / "anomaly_HC.npz", expected_sha256=m["files"]["anomaly_HC.npz"]["sha256"])
    assert list(hc) == ["experiment_at_2018-01-01-10-00_000"]
    np.testing.assert_array_equal(hc["experiment_at_2018-01-01-10-00_000"], X[900:1101])
    keys, seqs = load_sequences(str(tmp_path / "nominal_node_1.npz"))     # the issue-3 reader
    assert keys == sorted(keys) and len(keys) == 4 and all(s.shape[1] == 3 for s in seqs)
    keys2, seqs2 = load_sequences(str(tmp_path / "nominal_node_2.npz"))
    assert keys2 == ["experiment_at_2018-01-01-12-00_000", "experiment_at_2018-01-01-12-00_001"]
    first = on_disk["trials"][0]
    assert first["anomalies"][0]["node"] == 2 and len(first["dropped_nominal"]) == 2


def test_writer_without_recovery_keeps_no_nominal_run_after_the_first_anomaly(tmp_path):
    rate = 100.0
    t = np.arange(0, 3000) / rate
    X = np.stack([np.sin(t), np.cos(t), t], axis=1)
    tags = align_tags([0.0, 2.0, 8.0, 14.0, 20.0, 26.0], [0, 1, 2, 1, 2, 0], t)
    kept = {}
    for after in (True, False):
        w = DatasetWriter(feature_names=["a", "b", "c"], rate=rate, pre=1.0, post=1.0, nominal_after_anomaly=after)
        rec = w.add_trial("trial", t, X, tags, [10.0], ["HC"])          # anomaly in the first node-2 run
        kept[after] = [(n["node"], round(n["t_start"])) for n in rec["nominal"]]
    assert kept[True] == [(1, 2), (1, 14), (2, 20)]                  # after recovery: later runs are nominal
    assert kept[False] == [(1, 2)]                                    # no recovery: only what came before


@pytest.mark.parametrize("k", range(3))       # nominal_node_1.npz, nominal_node_2.npz, manifest.json
def test_writer_replaces_the_dataset_as_one_unit(tmp_path, monkeypatch, k):
    import os
    import smach_recovery.io as srio
    rate = 100.0
    t = np.arange(0, 3000) / rate
    tags = align_tags([0.0, 2.0, 8.0, 14.0, 20.0, 26.0], [0, 1, 2, 1, 2, 0], t)

    def writer(offset):
        w = DatasetWriter(feature_names=["a", "b"], rate=rate, pre=1.0, post=1.0)
        w.add_trial("trial", t, np.stack([np.sin(t), np.cos(t)], axis=1) + offset, tags, [], [])
        return w

    out = tmp_path / "ds"
    old = writer(0.0).write(out)
    before = {n: (out / n).read_bytes() for n in os.listdir(out)}
    real, calls = srio.atomic_write_bytes, []

    def failing(path, data):
        calls.append(path)
        if len(calls) > k:
            raise OSError("simulated crash")
        real(path, data)

    monkeypatch.setattr(srio, "atomic_write_bytes", failing)
    with pytest.raises(OSError, match="simulated crash"):
        writer(1.0).write(out)
    monkeypatch.undo()
    assert {n: (out / n).read_bytes() for n in os.listdir(out)} == before
    assert sorted(os.listdir(tmp_path)) == ["ds"]
    assert sorted(old["files"]) == ["nominal_node_1.npz", "nominal_node_2.npz"]
