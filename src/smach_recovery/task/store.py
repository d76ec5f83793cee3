"""The learned task graph on disk: a versioned store that a robot keeps across runs.

A robot that learned an adaptive node must still have it after a restart (paper, "Adaptive
Policies": the task graph grows).  :class:`GraphStore` keeps, in one directory::

    STORE/graph.json                  the current revision: the graph, its revision number,
                                      when and why it was written, the re-enactment policy
    STORE/history/graph_r000001.json  every revision ever written (the same record)
    STORE/skills/                     a SkillLibrary with the adaptive nodes' DMPs

An update (:meth:`GraphStore.save`) first writes the new revision's history file, then replaces
``graph.json``; both writes are atomic (temp file, fsync, rename), so a kill at any moment
leaves the previous revision or the new one loadable, never a mix.  A learned skill is written
to ``skills/`` *before* the graph that names it, so a graph never references a missing skill
(a kill in between leaves an unreferenced skill, which the next teaching overwrites).

:meth:`GraphStore.load` reads ``graph.json``; if that file is unreadable (a disk fault: the
writes themselves cannot tear it) it falls back to the newest history revision that loads and
says so through ``warn``.  No ROS here.
"""

import datetime
import logging
import os
import re

from ..errors import ModelFileError
from ..io import check_schema_version, read_json, write_json
from .graph import TaskGraph

__all__ = ["GraphStore", "STORE_SCHEMA_VERSION", "LayeredSkills"]

STORE_SCHEMA_VERSION = 1
_CURRENT = "graph.json"
_HISTORY = "history"
_REVISION_RE = re.compile(r"^graph_r(\d{6})\.json$")


class GraphStore:
    """A directory holding the learned graph's revisions (see the module docs).

    ``warn``: where a fallback to an older revision is reported (default: this module's logger).
    """

    def __init__(self, path, warn=None, clock=None):
        self.path = os.path.abspath(os.fspath(path))
        self.current_path = os.path.join(self.path, _CURRENT)
        self.history_path = os.path.join(self.path, _HISTORY)
        self.skills_path = os.path.join(self.path, "skills")
        self.warn = warn or logging.getLogger(__name__).warning
        self._clock = clock or (lambda: datetime.datetime.now(datetime.timezone.utc))

    def __repr__(self):
        return f"GraphStore({self.path!r})"

    # ------------------------------------------------------------------ reading
    def exists(self):
        """True once a revision was written."""
        return os.path.isfile(self.current_path) or bool(self.revisions())

    def revisions(self):
        """Sorted revision numbers in the history."""
        try:
            names = os.listdir(self.history_path)
        except FileNotFoundError:
            return []
        return sorted(int(m.group(1)) for m in map(_REVISION_RE.match, names) if m)

    def _revision_file(self, revision):
        return os.path.join(self.history_path, f"graph_r{revision:06d}.json")

    @staticmethod
    def _parse(data, source):
        check_schema_version(data, STORE_SCHEMA_VERSION, source, "learned graph store")
        revision = data.get("revision")
        if isinstance(revision, bool) or not isinstance(revision, int) or revision < 1:
            raise ModelFileError(f"{source}: 'revision' must be an integer >= 1, got {revision!r}")
        if not isinstance(data.get("graph"), dict):
            raise ModelFileError(f"{source}: no 'graph' object")
        return TaskGraph.from_dict(data["graph"], source=source), data

    def read(self, revision=None):
        """``(TaskGraph, record)`` of the current revision (or of ``revision`` from the history).

        Raises ModelFileError naming the file when nothing loadable is there."""
        if revision is not None:
            path = self._revision_file(int(revision))
            return self._parse(read_json(path, "learned graph revision"), path)
        try:
            return self._parse(read_json(self.current_path, "learned graph"), self.current_path)
        except ModelFileError as exc:
            if not os.path.exists(self.current_path) and not self.revisions():
                raise ModelFileError(f"no learned graph in {self.path} (no {_CURRENT}, no history)") from None
            for rev in reversed(self.revisions()):
                path = self._revision_file(rev)
                try:
                    graph, record = self._parse(read_json(path, "learned graph revision"), path)
                except ModelFileError:
                    continue
                self.warn(f"learned graph store {self.path}: {exc}; using revision {rev} from {path}")
                return graph, record
            raise

    def load(self, default=None):
        """The current graph, or ``default()`` (not written) when the store is empty."""
        if default is not None and not self.exists():
            return default()
        return self.read()[0]

    def read_if_changed(self, known_revision):
        """``(TaskGraph, revision)`` of the current revision when it is not ``known_revision``,
        else None (None too for an empty store): one read, for nodes that follow the store."""
        if not self.exists():
            return None
        graph, record = self.read()
        revision = int(record["revision"])
        return None if revision == known_revision else (graph, revision)

    def revision(self):
        """The current revision number (0 for an empty store)."""
        if not self.exists():
            return 0
        return int(self.read()[1]["revision"])

    # ------------------------------------------------------------------ writing
    def save(self, graph, note="", policy=None):
        """Write ``graph`` as the next revision (atomically, history first); returns its number.

        ``note``: why (e.g. "learned nominal_node_4_anomaly_type_WC"); ``policy``: the
        re-enactment policy in force (a :class:`~smach_recovery.recovery.policy.ReenactmentPolicy`
        or its dict), kept with the revision."""
        if not isinstance(graph, TaskGraph):
            raise ModelFileError(f"GraphStore.save expects a TaskGraph, got {type(graph).__name__}")
        graph.validate()
        revisions = self.revisions()
        try:
            current = self.revision()
        except ModelFileError:
            current = 0
        revision = max([current] + revisions) + 1
        if policy is not None and hasattr(policy, "to_dict"):
            policy = policy.to_dict()
        record = {"schema_version": STORE_SCHEMA_VERSION, "revision": revision,
                  "saved_at": self._clock().isoformat(timespec="seconds"), "note": str(note),
                  "graph": graph.to_dict(), "policy": policy,
                  "adaptive_nodes": sorted(s.name for s in graph.nodes.values() if s.kind == "adaptive"),
                  "skills": os.path.relpath(self.skills_path, self.path)}
        write_json(self._revision_file(revision), record)
        write_json(self.current_path, record)
        return revision


class LayeredSkills:
    """A skill source that looks in ``primary`` (the learned adaptive skills) first and then in
    ``fallback`` (the nominal library): what a node's ``get_dmp_model`` needs."""

    def __init__(self, primary, fallback):
        self.primary = primary
        self.fallback = fallback

    def names(self):
        own = self.primary.names() if self.primary.exists() else []
        return sorted(set(own) | set(self.fallback.names()))

    def __contains__(self, name):
        return name in self.primary or name in self.fallback

    def load(self, name):
        if name in self.primary:
            return self.primary.load(name)
        return self.fallback.load(name)
