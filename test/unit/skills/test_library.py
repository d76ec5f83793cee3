import json
import os

import numpy as np
import pytest

import smach_recovery.io as srio
from smach_recovery.errors import DataError, ModelFileError
from smach_recovery.skills import AdaptiveGoal, CartesianSkill, SkillLibrary
from smach_recovery.skills.library import SCHEMA_VERSION

pytestmark = pytest.mark.filterwarnings("error")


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


def _snapshot(path):
    return {name: _read(os.path.join(path, name)) for name in _listing(path)}


def _variant(skill, name=None, shift=1.0):
    out = CartesianSkill.from_arrays(name or skill.name, skill.to_arrays())
    out.weights = out.weights + shift
    return out


def test_crash_during_write_keeps_old_files(library, skill, monkeypatch):
    path = library.path
    before = _snapshot(path)
    changed = _variant(skill)

    def boom(src, dst):
        raise OSError("simulated crash")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="simulated crash"):
        library.save(changed)
    monkeypatch.undo()
    assert _snapshot(path) == before                                     # untouched, no stray temp files
    assert sorted(os.listdir(os.path.dirname(path))) == [".skills.lock", "skills"]
    _assert_same(library.load(skill.name), skill)


@pytest.mark.parametrize("crash_at", range(5))
def test_crash_after_any_file_keeps_the_whole_old_library(library, skill, monkeypatch, crash_at):
    """Learning a recording (three skills: two replaced, one kept, one new) interrupted after
    file ``crash_at``: the library is the old one, every file as it was."""
    library.save(_variant(skill, "place", 2.0))
    library.save(_variant(skill, "pick", 3.0))
    before = _snapshot(library.path)
    real, calls = srio.atomic_write_bytes, []

    def failing(path, data):
        calls.append(path)
        if len(calls) > crash_at:
            raise OSError("simulated crash")
        real(path, data)

    import smach_recovery.skills.library as library_module
    monkeypatch.setattr(srio, "atomic_write_bytes", failing)              # write_json's
    monkeypatch.setattr(library_module, "atomic_write_bytes", failing)    # the skill files'
    with pytest.raises(OSError, match="simulated crash"):      # 1 kept + 3 new files + the index
        library.save_all([_variant(skill), _variant(skill, "place", 5.0), _variant(skill, "new", 6.0)])
    monkeypatch.undo()
    assert _snapshot(library.path) == before
    assert library.verify() == []
    _assert_same(library.load("place"), _variant(skill, "place", 2.0))


def test_save_all_replaces_several_skills_in_one_step(library, skill):
    library.save(_variant(skill, "place", 2.0), source_bag="/a.bag")
    records = library.save_all([_variant(skill, shift=4.0), _variant(skill, "place", 5.0)], source_bag="/b.bag")
    assert [r["source_bag"] for r in records] == ["/b.bag", "/b.bag"]
    assert {library.info(n)["source_bag"] for n in library.names()} == {"/b.bag"}
    _assert_same(library.load("place"), _variant(skill, "place", 5.0))
    assert library.verify() == []
    with pytest.raises(DataError, match="distinct"):
        library.save_all([skill, skill])


def test_a_mixed_library_is_detected(library, skill, tmp_path):
    """A skill file of another version (here: of another library) under this index."""
    other = SkillLibrary(tmp_path / "other")
    other.save(_variant(skill))
    with open(os.path.join(library.path, "move_to_box.npz"), "wb") as handle:
        handle.write(_read(os.path.join(other.path, "move_to_box.npz")))
    problems = library.verify()
    assert len(problems) == 1 and "'move_to_box'" in problems[0] and "another version" in problems[0]
    with open(os.path.join(library.path, "stray.npz"), "wb") as handle:
        handle.write(b"x")
    assert any("stray.npz is not listed" in p for p in library.verify())


def test_library_with_an_interrupted_old_style_overwrite_still_loads(library, skill):
    """Libraries written before the atomic swap could hold a ``pending_sha256`` record."""
    changed = _variant(skill)
    srio.write_npz(os.path.join(library.path, "move_to_box.npz"), changed.to_arrays())
    index = srio.read_json(library.index_path)
    data = _read(os.path.join(library.path, "move_to_box.npz"))
    index["skills"]["move_to_box"]["pending_sha256"] = srio.sha256_bytes(data)
    srio.write_json(library.index_path, index)
    _assert_same(library.load(skill.name), changed)
    assert library.verify() == []
    library.save(_variant(skill, "place"))                  # the next save finalises the record
    assert "pending_sha256" not in library.info(skill.name)
    _assert_same(library.load(skill.name), changed)


_LEARN_LOOP = """
import sys
sys.path.insert(0, {src!r})
from smach_recovery.skills import CartesianSkill, SkillLibrary
from smach_recovery.io import read_npz
base = CartesianSkill.from_arrays("base", read_npz(sys.argv[2]))
lib = SkillLibrary(sys.argv[1])
def variant(name, shift):
    s = CartesianSkill.from_arrays(name, base.to_arrays())
    s.weights = s.weights + shift
    return s
print("ready", flush=True)
i = 0
while True:
    lib.save_all([variant(n, i) for n in ("a", "b", "c", "d", "e")], source_bag=f"/rec_{{i}}.bag")
    i += 1
"""


def test_sigkill_during_learn_never_mixes_recordings(tmp_path, skill):
    """A child learns 'recordings' in a loop (five skills each) and is SIGKILLed at a seeded
    random moment, ten times: every skill of the library always comes from one recording."""
    import random
    from test.unit.test_io import ROOT, sigkill_writer
    base = tmp_path / "base.npz"
    srio.write_npz(base, skill.to_arrays())
    target = tmp_path / "lib"
    script = _LEARN_LOOP.format(src=os.path.join(ROOT, "src"))
    rng = random.Random(99)
    for _ in range(10):
        sigkill_writer(script, [str(target), str(base)], rng, ready=1, max_delay=0.2)
        lib = SkillLibrary(target)
        if not lib.exists():
            continue
        assert lib.verify() == []
        sources = {lib.info(n)["source_bag"] for n in lib.names()}
        assert len(sources) == 1 and lib.names() == ["a", "b", "c", "d", "e"], sources
        i = int(sources.pop()[len("/rec_"):-len(".bag")])
        for n in lib.names():
            _assert_same(lib.load(n), _variant(CartesianSkill.from_arrays(n, skill.to_arrays()), shift=i))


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


def test_skills_check_detects_a_mixed_library(tmp_path, capsys):
    """``skills check``: the fixture library passes; with one file of another library it exits 2."""
    import shutil
    from smach_recovery.cli import main
    from test.unit.test_io import ROOT
    lib = tmp_path / "skills"
    shutil.copytree(os.path.join(ROOT, "test", "data", "skills"), lib)
    assert main(["skills", "check", str(lib)]) == 0
    assert "every file matches index.json" in capsys.readouterr().out
    other = SkillLibrary(tmp_path / "other")
    other.save(_variant(SkillLibrary(lib).load("place")))
    (lib / "place.npz").write_bytes(_read(tmp_path / "other" / "place.npz"))
    assert main(["skills", "check", str(lib)]) == 2
    err = capsys.readouterr().err
    assert "error: skill library" in err and "'place'" in err and "another version" in err
