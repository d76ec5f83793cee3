"""The skill library: a directory of DMP skills.

Layout::

    <library>/index.json     schema_version + one record per skill
    <library>/<name>.npz     the skill's arrays (CartesianSkill.to_arrays), read with allow_pickle=False
    <parent>/.<library>.lock advisory lock taken while saving (one writer at a time)

An index record::

    {"file": "<name>.npz", "sha256": "...", "created": "2024-01-01T00:00:00+00:00",
     "source_bag": "/path/to/demo.bag" | null,
     "demo": {"duration": ..., "n_samples": ..., "start": [7], "goal": [7]},
     "dmp": {"n_weights_per_dim": ..., "goal_phase": ..., "alpha_y": [6], "beta_y": [6]},
     "fit": {"pos_rmse": ..., ...}, "adaptive_goal": [7] | null, "metadata": {...}}

The library changes as one unit: :meth:`SkillLibrary.save_all` writes the
next version of the whole directory (the skills it keeps, the new ones, the
index) next to it and swaps it in atomically
(:func:`smach_recovery.io.atomic_directory`), so a crash (even SIGKILL) leaves
the old library or the new one, never skills of two recordings under one
index.  :meth:`SkillLibrary.verify` checks every listed file against the
index's checksum (``skills check``).  Libraries written by earlier versions,
whose interrupted overwrite left a ``pending_sha256`` in a record, still load.
"""

import datetime
import io as _io
import json
import os
import re
import time

import numpy as np

from ..errors import DataError, ModelFileError
from ..io import (atomic_directory, atomic_write_bytes, read_json, read_npz, restore_missing, sha256_bytes,
                  write_json, writer_lock)
from .dmp import CartesianSkill

__all__ = ["SkillLibrary", "SCHEMA_VERSION", "INDEX_NAME"]

SCHEMA_VERSION = 1
INDEX_NAME = "index.json"
_KIND = "smach_recovery.skill_library"
_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}$")


def _check_name(name):
    if not isinstance(name, str) or not _NAME_RE.match(name) or name.endswith(".npz"):
        raise DataError(f"skill name {name!r} is not a valid file stem "
                        f"(letters, digits, '_', '.', '-'; at most 128 characters)")
    return name


def _npz_bytes(arrays):
    buf = _io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


class SkillLibrary:
    """A skill library directory (see the module docstring for the layout).

    ``SkillLibrary(path)`` touches nothing; :meth:`save` creates the directory.
    :meth:`names` / :meth:`load` on a directory without an index raise
    :class:`ModelFileError`; ``name in library`` is False there.
    """

    def __init__(self, path, clock=time.time):
        self.path = os.path.abspath(os.fspath(path))
        self.index_path = os.path.join(self.path, INDEX_NAME)
        self._clock = clock

    def __repr__(self):
        return f"SkillLibrary({self.path!r})"

    # ------------------------------------------------------------------ index
    def exists(self):
        restore_missing(self.path)
        return os.path.isfile(self.index_path)

    def _empty_index(self):
        return {"schema_version": SCHEMA_VERSION, "kind": _KIND, "skills": {}}

    def _read_index(self, missing_ok=False):
        if not self.exists():
            if missing_ok:
                return self._empty_index()
            raise ModelFileError(f"skill library index not found: {self.index_path} "
                                 f"(no skill library at {self.path})")
        index = read_json(self.index_path, "skill library index")
        if not isinstance(index, dict):
            raise ModelFileError(f"skill library index {self.index_path} is corrupt "
                                 f"(expected a JSON object, got {type(index).__name__})")
        version = index.get("schema_version")
        if version != SCHEMA_VERSION:
            raise ModelFileError(f"skill library index {self.index_path} has schema_version {version!r}; "
                                 f"this code reads schema_version {SCHEMA_VERSION}")
        skills = index.get("skills")
        if not isinstance(skills, dict) or not all(
                isinstance(r, dict) and isinstance(r.get("file"), str) and isinstance(r.get("sha256"), str)
                for r in skills.values()):
            raise ModelFileError(f"skill library index {self.index_path} is corrupt "
                                 f"('skills' must map names to records with 'file' and 'sha256')")
        return index

    def names(self):
        """Sorted names of the skills in the library."""
        return sorted(self._read_index()["skills"])

    def __contains__(self, name):
        if not self.exists():
            return False
        return name in self._read_index()["skills"]

    def info(self, name):
        """The index record of ``name`` (a copy)."""
        return json.loads(json.dumps(self._record(self._read_index(), name)))

    def _record(self, index, name):
        try:
            return index["skills"][name]
        except KeyError:
            raise ModelFileError(f"skill {name!r} not found in skill library {self.index_path} "
                                 f"(it has: {sorted(index['skills'])})") from None

    # ------------------------------------------------------------------- read
    def load(self, name):
        """Load skill ``name``; :class:`ModelFileError` naming the file on any problem."""
        index = self._read_index()
        record = self._record(index, name)
        filename = record["file"]
        if os.path.basename(filename) != filename or not filename.endswith(".npz"):
            raise ModelFileError(f"skill library index {self.index_path}: record of {name!r} "
                                 f"names an invalid file {filename!r}")
        path = os.path.join(self.path, filename)
        expected = record["sha256"]
        pending = record.get("pending_sha256")
        if pending:  # an interrupted overwrite: the file is either version
            try:
                with open(path, "rb") as handle:
                    digest = sha256_bytes(handle.read())
            except FileNotFoundError:
                raise ModelFileError(f"skill file not found: {path} (listed in {self.index_path})") from None
            if digest == pending:
                expected = pending
        try:
            arrays = read_npz(path, what=f"skill file of {name!r}", expected_sha256=expected)
        except ModelFileError as exc:
            if not os.path.exists(path):
                raise ModelFileError(f"skill file not found: {path} (listed in {self.index_path})") from None
            raise ModelFileError(f"{exc} [index: {self.index_path}]") from None
        try:
            return CartesianSkill.from_arrays(name, arrays)
        except DataError as exc:
            raise ModelFileError(f"skill file {path} is incompatible or corrupt: {exc}") from None

    def verify(self):
        """Problems of the library as a list of messages (empty: every file listed in the index
        is there with the checksum the index records, and no unlisted skill file is present)."""
        index = self._read_index()
        problems, listed = [], set()
        for name, record in sorted(index["skills"].items()):
            path = os.path.join(self.path, os.path.basename(record["file"]))
            listed.add(os.path.basename(record["file"]))
            try:
                with open(path, "rb") as handle:
                    digest = sha256_bytes(handle.read())
            except FileNotFoundError:
                problems.append(f"skill {name!r}: file {path} is missing")
                continue
            if digest not in (record["sha256"], record.get("pending_sha256")):
                problems.append(f"skill {name!r}: {path} has sha256 {digest}, the index records "
                                f"{record['sha256']} (a file from another version of the library)")
        for extra in sorted(set(os.listdir(self.path)) - listed):
            if extra.endswith(".npz"):
                problems.append(f"{os.path.join(self.path, extra)} is not listed in {self.index_path}")
        return problems

    # ------------------------------------------------------------------ write
    def _new_record(self, skill, digest, source_bag, metadata):
        return {
            "file": skill.name + ".npz",
            "sha256": digest,
            "created": datetime.datetime.fromtimestamp(self._clock(), datetime.timezone.utc).isoformat(),
            "source_bag": None if source_bag is None else os.fspath(source_bag),
            "demo": {
                "duration": skill.duration,
                "n_samples": skill.n_samples,
                "start": skill.start.tolist(),
                "goal": skill.goal.tolist(),
            },
            "dmp": {
                "n_weights_per_dim": skill.n_weights_per_dim,
                "goal_phase": skill.goal_phase,
                "alpha_y": skill.alpha_y.tolist(),
                "beta_y": skill.beta_y.tolist(),
                "int_dt": skill.int_dt,
            },
            "fit": dict(skill.fit),
            "adaptive_goal": None if skill.adaptive_goal is None else skill.adaptive_goal.to_list(),
            "metadata": metadata,
        }

    def save(self, skill, source_bag=None, metadata=None):
        """Write ``skill`` as ``<name>.npz`` and list it in the index; returns its record.

        ``source_bag``: path of the recording it was learned from (or None);
        ``metadata``: extra JSON-serialisable demo metadata (e.g. seed, context).
        """
        return self.save_all([skill], source_bag=source_bag, metadata=metadata)[0]

    def save_all(self, skills, source_bag=None, metadata=None):
        """Add or replace ``skills`` (CartesianSkill objects) in one atomic change of the library;
        the other skills are kept.  Returns their records."""
        skills = list(skills)
        for skill in skills:
            if not isinstance(skill, CartesianSkill):
                raise DataError(f"SkillLibrary.save expects a CartesianSkill, got {type(skill).__name__}")
            _check_name(skill.name)
        names = [s.name for s in skills]
        if len(set(names)) != len(names):
            raise DataError(f"SkillLibrary.save_all: skill names must be distinct, got {names}")
        try:
            metadata = json.loads(json.dumps(metadata if metadata is not None else {}))
        except (TypeError, ValueError) as exc:
            raise DataError(f"metadata of skills {names} is not JSON-serialisable: {exc}") from None
        blobs = [_npz_bytes(s.to_arrays()) for s in skills]
        records = [self._new_record(s, sha256_bytes(b), source_bag, metadata) for s, b in zip(skills, blobs)]
        with writer_lock(self.path), atomic_directory(self.path, marker=INDEX_NAME) as tmp:
            index = self._read_index(missing_ok=True)
            for name, old in sorted(index["skills"].items()):
                if name not in names:          # kept: copied into the next version as it is
                    index["skills"][name] = self._copy_kept(name, old, tmp)
            for skill, data, record in zip(skills, blobs, records):
                atomic_write_bytes(os.path.join(tmp, record["file"]), data)
                index["skills"][skill.name] = record
            write_json(os.path.join(tmp, INDEX_NAME), index)
        return json.loads(json.dumps(records))

    def _copy_kept(self, name, record, tmp):
        src = os.path.join(self.path, os.path.basename(record["file"]))
        try:
            with open(src, "rb") as handle:
                data = handle.read()
        except FileNotFoundError:
            raise ModelFileError(f"skill file not found: {src} (listed in {self.index_path}); "
                                 f"not writing a library that lists a missing file") from None
        digest = sha256_bytes(data)
        record = dict(record)
        if record.pop("pending_sha256", None) == digest:       # an old interrupted overwrite
            record["sha256"] = digest
        atomic_write_bytes(os.path.join(tmp, os.path.basename(record["file"])), data)
        return record
