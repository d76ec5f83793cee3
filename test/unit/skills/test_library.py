import json
import os

import numpy as np
import pytest

import smach_recovery.io as srio
from smach_recovery.errors import DataError, ModelFileError
from smach_recovery.skills import AdaptiveGoal, CartesianSkill, SkillLibrary
from smach_recovery.skills.library import SCHEMA_VERSION


@pytest.fixture
def library(tmp_path, skill):
    lib = SkillLibrary(tmp_path / "skills", clock=lambda: 1700000000.0)
    lib.save(skill, source_bag="/data/demo_move_to_box.bag", metadata={"seed": 7})
    return lib


def _assert_same(a, b):
    assert a.name == b.name
    arrays_a, arrays_b = a.to_arrays(), b.to_arrays()
    assert sorted(arrays_a) == sorted(arrays_b)
    for key in arrays_a:
        np.testing.assert_array_equal(arrays_a[key], arrays_b[key])


def test_round_trip(library, skill):
    loaded = library.load("move_to_box")
    _assert_same(loaded, skill)
    np.testing.assert_array_equal(loaded.generate()[1], skill.generate()[1])
    assert library.names() == ["move_to_box"]
    assert "move_to_box" in library and "place" not in library


def test_index_contents(library, skill):
    with open(library.index_path) as handle:
        index = json.load(handle)
    assert index["schema_version"] == SCHEMA_VERSION
    record = index["skills"]["move_to_box"]
    assert record["file"] == "move_to_box.npz"
    assert record["sha256"] == srio.sha256_bytes(_read(os.path.join(library.path, "move_to_box.npz")))
    assert record["created"].startswith("2023-11-14T22:13:20")
    assert record["source_bag"] == "/data/demo_move_to_box.bag"
    assert record["demo"]["duration"] == pytest.approx(skill.duration)
    assert record["demo"]["n_samples"] == skill.n_samples
    assert record["metadata"] == {"seed": 7}
    assert "pending_sha256" not in record
    # the npz holds no object arrays
    with np.load(os.path.join(library.path, "move_to_box.npz"), allow_pickle=False) as npz:
        assert all(npz[k].dtype != object for k in npz.files)


def test_overwrite_and_several_skills(library, skill):
    other = CartesianSkill.from_arrays("place", skill.to_arrays())
    library.save(other)
    library.save(skill)  # overwrite
    assert library.names() == ["move_to_box", "place"]
    _assert_same(library.load("place"), other)
    assert "pending_sha256" not in library.info("move_to_box")


def test_adaptive_goal_is_stored(tmp_path, skill):
    arrays = skill.to_arrays()
    adaptive = CartesianSkill.from_arrays("rec_move_to_box_wall_collision", arrays)
    adaptive.adaptive_goal = AdaptiveGoal.from_demonstration(skill.start, skill.goal)
    lib = SkillLibrary(tmp_path / "lib")
    lib.save(adaptive)
    loaded = lib.load("rec_move_to_box_wall_collision")
    assert loaded.adaptive_goal == adaptive.adaptive_goal
    assert lib.info(loaded.name)["adaptive_goal"] == pytest.approx(adaptive.adaptive_goal.to_list())


def test_missing_library(tmp_path):
    lib = SkillLibrary(tmp_path / "nowhere")
    with pytest.raises(ModelFileError, match=r"nowhere.*index\.json"):
        lib.load("move_to_box")
    with pytest.raises(ModelFileError, match="index.json"):
        lib.names()
    assert "move_to_box" not in lib


def test_missing_skill(library):
    with pytest.raises(ModelFileError, match=r"'place' not found.*index\.json.*move_to_box"):
        library.load("place")


def test_missing_npz(library):
    os.unlink(os.path.join(library.path, "move_to_box.npz"))
    with pytest.raises(ModelFileError, match=r"not found: .*move_to_box\.npz"):
        library.load("move_to_box")


def test_tampered_npz(library):
    path = os.path.join(library.path, "move_to_box.npz")
    arrays = dict(np.load(path, allow_pickle=False))
    arrays["weights"] = arrays["weights"] * 1.01
    np.savez(path, **arrays)  # a valid npz, but not the one recorded
    with pytest.raises(ModelFileError, match=r"move_to_box\.npz.*checksum"):
        library.load("move_to_box")


def test_truncated_npz(library):
    path = os.path.join(library.path, "move_to_box.npz")
    with open(path, "rb") as handle:
        data = handle.read()
    with open(path, "wb") as handle:
        handle.write(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match=r"move_to_box\.npz"):
        library.load("move_to_box")


def test_corrupt_npz_with_matching_index(library):
    """A non-npz file whose digest was recorded (e.g. written by a bug) is still reported."""
    path = os.path.join(library.path, "move_to_box.npz")
    with open(path, "wb") as handle:
        handle.write(b"not a zip file")
    index = srio.read_json(library.index_path)
    index["skills"]["move_to_box"]["sha256"] = srio.sha256_bytes(b"not a zip file")
    srio.write_json(library.index_path, index)
    with pytest.raises(ModelFileError, match=r"move_to_box\.npz.*corrupt"):
        library.load("move_to_box")


def test_incompatible_array_layout(library, skill):
    arrays = skill.to_arrays()
    arrays["format_version"] = np.array(2)
    data_path = os.path.join(library.path, "move_to_box.npz")
    digest = srio.write_npz(data_path, arrays)
    index = srio.read_json(library.index_path)
    index["skills"]["move_to_box"]["sha256"] = digest
    srio.write_json(library.index_path, index)
    with pytest.raises(ModelFileError, match=r"move_to_box\.npz.*format_version 2"):
        library.load("move_to_box")


@pytest.mark.parametrize("version", [0, 2, "1", None])
def test_wrong_schema_version(library, version):
    index = srio.read_json(library.index_path)
    index["schema_version"] = version
    srio.write_json(library.index_path, index)
    with pytest.raises(ModelFileError, match=r"index\.json.*schema_version"):
        library.load("move_to_box")


def test_corrupt_index(library):
    with open(library.index_path, "w") as handle:
        handle.write("{ not json")
    with pytest.raises(ModelFileError, match=r"index\.json.*corrupt"):
        library.names()


def test_invalid_names(tmp_path, skill):
    lib = SkillLibrary(tmp_path)
    for bad in ["../evil", "a/b", "", ".hidden", "x.npz"]:
        clone = CartesianSkill.from_arrays("tmp", skill.to_arrays())
        clone.name = bad
        with pytest.raises(DataError, match="not a valid file stem"):
            lib.save(clone)


def _listing(path):
    return sorted(os.listdir(path))


def _read(path):
    with open(path, "rb") as handle:
        return handle.read()


def test_crash_during_write_keeps_old_files(library, skill, monkeypatch):
    path = library.path
    before = {name: _read(os.path.join(path, name)) for name in _listing(path) if name != ".lock"}
    changed = CartesianSkill.from_arrays(skill.name, skill.to_arrays())
    changed.weights = changed.weights + 1.0

    def boom(src, dst):
        raise OSError("simulated crash")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="simulated crash"):
        library.save(changed)
    monkeypatch.undo()
    assert _listing(path) == sorted(list(before) + [".lock"])      # no stray temp files
    for name, data in before.items():
        assert _read(os.path.join(path, name)) == data
    _assert_same(library.load(skill.name), skill)


@pytest.mark.parametrize("crash_at", [1, 2])
def test_crash_between_npz_and_index(library, skill, monkeypatch, crash_at):
    """Overwrite interrupted after the pending index (1) or after the npz (2): still loads."""
    changed = CartesianSkill.from_arrays(skill.name, skill.to_arrays())
    changed.weights = changed.weights + 1.0
    real_replace = os.replace
    calls = []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) > crash_at:
            raise OSError("simulated crash")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OSError):
        library.save(changed)
    monkeypatch.undo()
    assert not [n for n in os.listdir(library.path) if n.endswith(".tmp")]
    loaded = library.load(skill.name)
    expected = skill if crash_at == 1 else changed
    _assert_same(loaded, expected)
    library.save(changed)  # the next save completes normally
    _assert_same(library.load(skill.name), changed)
    assert "pending_sha256" not in library.info(skill.name)


def test_new_skill_is_listed_only_after_its_file(tmp_path, skill, monkeypatch):
    lib = SkillLibrary(tmp_path / "lib")
    real_replace = os.replace

    def replace(src, dst):
        if dst.endswith("index.json"):
            raise OSError("simulated crash")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OSError):
        lib.save(skill)
    monkeypatch.undo()
    assert "move_to_box" not in lib
