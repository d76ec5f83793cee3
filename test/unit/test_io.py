"""smach_recovery.io: atomic files and directories, checked reads."""

import errno
import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from smach_recovery import io as srio
from smach_recovery.errors import ModelFileError

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SEED = 20261217


# ----------------------------------------------------------------------------- single files
def test_atomic_write_bytes_writes_and_replaces(tmp_path):
    path = tmp_path / "sub" / "f.bin"
    srio.atomic_write_bytes(path, b"one")
    srio.atomic_write_bytes(path, b"two")
    assert path.read_bytes() == b"two"
    assert os.listdir(path.parent) == ["f.bin"]


def test_atomic_write_bytes_failure_keeps_old_and_leaves_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "f.bin"
    srio.atomic_write_bytes(path, b"old")

    def boom(src, dst):
        raise OSError("simulated crash")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="simulated crash"):
        srio.atomic_write_bytes(path, b"new")
    monkeypatch.undo()
    assert path.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["f.bin"]


def test_read_json_errors_name_the_file(tmp_path):
    with pytest.raises(ModelFileError, match=r"thing not found: .*nope\.json"):
        srio.read_json(tmp_path / "nope.json", what="thing")
    bad = tmp_path / "bad.json"
    bad.write_text('{"a": ')
    with pytest.raises(ModelFileError, match=r"bad\.json is corrupt \(not valid JSON"):
        srio.read_json(bad)
    srio.write_json(tmp_path / "ok.json", {"b": [1, 2]})
    assert srio.read_json(tmp_path / "ok.json") == {"b": [1, 2]}


def test_read_npz_checksum_corrupt_missing_and_no_pickle(tmp_path):
    path = tmp_path / "a.npz"
    digest = srio.write_npz(path, {"x": np.arange(3.0)})
    assert digest == srio.sha256_bytes(path.read_bytes())
    np.testing.assert_array_equal(srio.read_npz(path, expected_sha256=digest)["x"], np.arange(3.0))
    with pytest.raises(ModelFileError, match="does not match its recorded checksum"):
        srio.read_npz(path, expected_sha256="0" * 64)
    path.write_bytes(path.read_bytes()[:20])
    with pytest.raises(ModelFileError, match="corrupt or not an .npz"):
        srio.read_npz(path)
    with pytest.raises(ModelFileError, match="not found"):
        srio.read_npz(tmp_path / "missing.npz")
    objects = tmp_path / "o.npz"
    np.savez(objects, x=np.array([{"a": 1}], dtype=object))     # needs pickle to read
    with pytest.raises(ModelFileError, match="corrupt or not an .npz"):
        srio.read_npz(objects)


def test_check_schema_version():
    assert srio.check_schema_version({"schema_version": 2}, 2, "f.json", "graph") == {"schema_version": 2}
    with pytest.raises(ModelFileError, match=r"f\.json: unsupported graph schema_version 3 \(this version reads 2\)"):
        srio.check_schema_version({"schema_version": 3}, 2, "f.json", "graph")
    with pytest.raises(ModelFileError, match="schema_version 'list'"):
        srio.check_schema_version([], 2, "f.json", "graph")


# ----------------------------------------------------------------------------- directories
def _write_version(directory, version, n_files=4):
    """A multi-file artifact: n files and a manifest listing their contents."""
    for i in range(n_files):
        srio.atomic_write_text(os.path.join(directory, f"part_{i}.txt"), f"{version}:{i}")
    srio.write_json(os.path.join(directory, "manifest.json"), {"version": version, "n": n_files})


def _read_version(directory):
    """The version of a complete artifact; AssertionError on a mixed or partial one."""
    manifest = srio.read_json(os.path.join(directory, "manifest.json"))
    v = manifest["version"]
    for i in range(manifest["n"]):
        with open(os.path.join(directory, f"part_{i}.txt")) as handle:
            assert handle.read() == f"{v}:{i}", f"mixed artifact in {directory}"
    return v


def _no_leftovers(parent):
    return [n for n in os.listdir(parent) if ".tmp-" in n or ".old-" in n]


def test_atomic_directory_creates_and_replaces(tmp_path):
    target = tmp_path / "art"
    with srio.atomic_directory(target) as tmp:
        assert os.path.isdir(tmp) and os.path.dirname(tmp) == str(tmp_path)
        _write_version(tmp, 1)
    assert _read_version(target) == 1
    with srio.atomic_directory(target, marker="manifest.json") as tmp:
        _write_version(tmp, 2, n_files=2)
    assert _read_version(target) == 2
    assert sorted(os.listdir(target)) == ["manifest.json", "part_0.txt", "part_1.txt"]   # old files gone
    assert _no_leftovers(tmp_path) == []


def test_atomic_directory_exception_discards_new_version(tmp_path):
    target = tmp_path / "art"
    with srio.atomic_directory(target) as tmp:
        _write_version(tmp, 1)
    with pytest.raises(RuntimeError, match="writer failed"):
        with srio.atomic_directory(target) as tmp:
            _write_version(tmp, 2)
            raise RuntimeError("writer failed")
    assert _read_version(target) == 1
    assert _no_leftovers(tmp_path) == []


@pytest.mark.parametrize("k", range(6))          # 4 parts + manifest: fail before each file, and none
def test_failure_after_kth_file_keeps_old_version(tmp_path, monkeypatch, fail_after_files, k):
    target = tmp_path / "art"
    with srio.atomic_directory(target) as tmp:
        _write_version(tmp, 1)
    calls = fail_after_files(k)
    if k < 5:
        with pytest.raises(OSError, match="simulated crash"):
            with srio.atomic_directory(target) as tmp:
                _write_version(tmp, 2)
        assert _read_version(target) == 1
    else:
        with srio.atomic_directory(target) as tmp:
            _write_version(tmp, 2)
        assert _read_version(target) == 2
    assert _no_leftovers(tmp_path) == []


def test_target_that_is_a_file_or_a_foreign_directory_is_refused(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ModelFileError, match="exists and is not a directory"):
        with srio.atomic_directory(f):
            pass
    assert f.read_text() == "x"
    foreign = tmp_path / "home"
    foreign.mkdir()
    (foreign / "precious.txt").write_text("keep")
    with pytest.raises(ModelFileError, match="non-empty directory without manifest.json"):
        with srio.atomic_directory(foreign, marker="manifest.json"):
            pass
    assert (foreign / "precious.txt").read_text() == "keep"
    assert _no_leftovers(tmp_path) == []


def _dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_leftovers_of_this_target_are_cleaned(tmp_path):
    target = tmp_path / "art"
    with srio.atomic_directory(target) as tmp:
        _write_version(tmp, 1)
    dead = _dead_pid()
    stale = [tmp_path / f".art.tmp-{dead}-abc123", tmp_path / f".art.old-{dead}-def456"]
    others = [tmp_path / f".art.tmp-5.tmp-{dead}-abc",         # a leftover of target "art.tmp-5"
              tmp_path / f".artx.tmp-{dead}-abc", tmp_path / "unrelated"]
    young_live = tmp_path / f".art.tmp-{os.getpid()}-young1"   # just made by a live writer
    for d in stale + others + [young_live]:
        d.mkdir()
        (d / "f").write_text("x")
    with srio.atomic_directory(target) as tmp:
        _write_version(tmp, 2)
    assert _read_version(target) == 2
    assert not any(d.exists() for d in stale)
    assert all(d.exists() for d in others + [young_live])


def test_locked_leftover_of_a_live_writer_is_kept(tmp_path):
    import fcntl
    target = tmp_path / "art"
    busy = tmp_path / f".art.tmp-{_dead_pid()}-busy01"            # pid dead, but the dir is locked
    busy.mkdir()
    fd = os.open(busy, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        with srio.atomic_directory(target) as tmp:
            _write_version(tmp, 1)
        assert busy.exists()
    finally:
        os.close(fd)
    with srio.atomic_directory(target) as tmp:
        _write_version(tmp, 2)
    assert not busy.exists()


def _no_exchange(monkeypatch):
    def unsupported(a, b):
        raise OSError(errno.EINVAL, "RENAME_EXCHANGE not supported (simulated)")
    monkeypatch.setattr(srio, "exchange_paths", unsupported)


def test_fallback_without_rename_exchange(tmp_path, monkeypatch):
    _no_exchange(monkeypatch)
    target = tmp_path / "art"
    for v in (1, 2, 3):
        with srio.atomic_directory(target) as tmp:
            _write_version(tmp, v)
        assert _read_version(target) == v
    assert _no_leftovers(tmp_path) == []


def test_fallback_killed_between_the_renames_is_recovered(tmp_path, monkeypatch):
    _no_exchange(monkeypatch)
    target = tmp_path / "art"
    with srio.atomic_directory(target) as tmp:
        _write_version(tmp, 1)
    real_rename = os.rename
    # a kill between the renames: the old version moved aside, the new one not yet in place;
    # the dead writer's pid is in the names
    dead = _dead_pid()

    def rename(src, dst):
        if os.path.basename(str(src)).startswith(".art.tmp-"):
            raise KeyboardInterrupt("killed")
        if str(src) == str(target):
            dst = os.path.join(tmp_path, f".art.old-{dead}-k1ll3d")
        real_rename(src, dst)

    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(KeyboardInterrupt):
        with srio.atomic_directory(target) as tmp:
            _write_version(tmp, 2)
    monkeypatch.setattr(os, "rename", real_rename)
    assert not target.exists()
    srio.restore_missing(target)                     # what a reader does
    assert _read_version(target) == 1
    with srio.atomic_directory(target) as tmp:       # and the next writer works
        _write_version(tmp, 2)
    assert _read_version(target) == 2
    assert _no_leftovers(tmp_path) == []


_CHILD = textwrap.dedent("""
    import os, sys
    sys.path.insert(0, {src!r})
    from smach_recovery.io import atomic_directory, atomic_write_text, write_json
    target, start = sys.argv[1], int(sys.argv[2])
    v = start
    while True:
        with atomic_directory(target) as tmp:
            for i in range(8):
                atomic_write_text(os.path.join(tmp, f"part_{{i}}.txt"), f"{{v}}:{{i}}")
            write_json(os.path.join(tmp, "manifest.json"), {{"version": v, "n": 8}})
        print(v, flush=True)
        v += 1
""")


def sigkill_writer(script, args, rng, ready, min_delay=0.0, max_delay=0.3):
    """Start ``script`` with ``args``, wait until it printed ``ready`` lines, SIGKILL it after a
    random delay; returns the number of lines it printed."""
    with subprocess.Popen([sys.executable, "-c", script, *args], stdout=subprocess.PIPE, text=True) as proc:
        try:
            for _ in range(ready):
                assert proc.stdout.readline(), "the writer died before it was ready"
            time.sleep(rng.uniform(min_delay, max_delay))
            proc.send_signal(signal.SIGKILL)
            rest = proc.stdout.read()
        finally:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    return ready + len(rest.split())


@pytest.mark.parametrize("exchange", [True, False], ids=["rename_exchange", "fallback"])
def test_sigkill_mid_write_leaves_a_complete_version(tmp_path, exchange):
    rng = random.Random(SEED)
    print(f"seed {SEED}")
    target = str(tmp_path / "art")
    script = _CHILD.format(src=os.path.join(ROOT, "src"))
    if not exchange:
        script = script.replace("from smach_recovery.io import", "import errno, smach_recovery.io as m\n"
                                "def _no(a, b): raise OSError(errno.ENOSYS, 'no exchange')\n"
                                "m.exchange_paths = _no\nfrom smach_recovery.io import")
    last = 0
    for trial in range(10):
        done = sigkill_writer(script, [target, str(last + 1)], rng, ready=1)
        srio.restore_missing(target)
        v = _read_version(target)                    # complete, never mixed
        assert last + done <= v <= last + done + 1, (trial, v, last, done)
        last = v
    with srio.atomic_directory(target) as tmp:       # the next write cleans the leftovers
        _write_version(tmp, last + 1)
    assert _no_leftovers(tmp_path) == []
