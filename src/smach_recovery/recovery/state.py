"""The recovery critic's memory: unresolved attempts per (node, anomaly), as a JSON state file.

A respawned critic must continue where it was: a pair that failed to re-enact once before the
crash is one failure from persistent after it.  :class:`PairCounts` is one pair's bookkeeping;
:func:`save_state` writes all of them atomically (``io.write_json``: the old file or the new
one, never half of one) and :func:`load_state` reads them back, checking every field.

File format (``schema_version`` 1)::

    {"schema_version": 1, "graph": "kitting",
     "pairs": [{"node": "move_to_box", "label": "HC", "failures": 1, "pending": true, "rounds": 2}]}

A corrupt file is a :class:`~smach_recovery.errors.ModelFileError` naming the file and the
cause; :func:`move_aside` renames it out of the way (``<name>.corrupt-<utc time>``) for a caller
that prefers to start afresh with a warning (the ROS node does: a respawned node that refused
to start would never come back).
"""

import os
import time
from dataclasses import asdict, dataclass

from ..errors import ModelFileError
from ..io import check_schema_version, read_json, write_json

__all__ = ["PairCounts", "STATE_SCHEMA_VERSION", "save_state", "load_state", "move_aside"]

STATE_SCHEMA_VERSION = 1


@dataclass
class PairCounts:
    """One (node, anomaly) pair since it was last resolved.

    ``failures``: consecutive re-enactments that did not resolve it; ``pending``: the last
    decision was a re-enactment whose outcome is not known yet; ``rounds``: recovery decisions
    made for it (the halt cap counts these).
    """

    failures: int = 0
    pending: bool = False
    rounds: int = 0


def save_state(path, graph_name, pairs):
    """Write ``{(node name, label): PairCounts}`` to ``path`` atomically (pairs with nothing to
    remember are left out)."""
    rows = [dict(node=node, label=label, **asdict(c)) for (node, label), c in sorted(pairs.items())
            if c.failures or c.pending or c.rounds]
    write_json(path, {"schema_version": STATE_SCHEMA_VERSION, "graph": graph_name, "pairs": rows})


def _count(row, key, where):
    value = row.get(key, 0)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ModelFileError(f"{where}: '{key}' must be an integer >= 0, got {value!r}")
    return value


def load_state(path, graph, labels):
    """``{(node name, label): PairCounts}`` from ``path``; ``{}`` if the file does not exist.

    Every node must be in ``graph`` and every label in ``labels``; anything else (not JSON,
    another schema version, another graph, a malformed row) raises ModelFileError naming it.
    """
    if not os.path.exists(path):
        return {}
    data = check_schema_version(read_json(path, "recovery critic state"), STATE_SCHEMA_VERSION, str(path),
                                "recovery critic state")
    if data.get("graph") != graph.name:
        raise ModelFileError(f"{path}: state of graph {data.get('graph')!r}, but the critic runs graph "
                             f"{graph.name!r}")
    rows = data.get("pairs")
    if not isinstance(rows, list):
        raise ModelFileError(f"{path}: 'pairs' must be a list, got {type(rows).__name__}")
    pairs = {}
    for i, row in enumerate(rows):
        where = f"{path}: pairs[{i}]"
        if not isinstance(row, dict):
            raise ModelFileError(f"{where}: expected a mapping, got {type(row).__name__}")
        unknown = sorted(set(row) - {"node", "label", "failures", "pending", "rounds"})
        if unknown:
            raise ModelFileError(f"{where}: unknown key(s) {unknown}")
        node, label = row.get("node"), row.get("label")
        if node not in graph.nodes:
            raise ModelFileError(f"{where}: node {node!r} is not in graph '{graph.name}' "
                                 f"(nodes: {sorted(graph.nodes)})")
        if label not in labels:
            raise ModelFileError(f"{where}: label {label!r} is not an anomaly label {list(labels)}")
        if (node, label) in pairs:
            raise ModelFileError(f"{where}: repeats the pair ({node}, {label})")
        pending = row.get("pending", False)
        if not isinstance(pending, bool):
            raise ModelFileError(f"{where}: 'pending' must be true/false, got {pending!r}")
        pairs[(node, label)] = PairCounts(_count(row, "failures", where), pending, _count(row, "rounds", where))
    return pairs


def move_aside(path):
    """Rename ``path`` to ``<path>.corrupt-<UTC time>`` (kept for a post-mortem); returns the new path."""
    target = f"{path}.corrupt-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}"
    n = 1
    while os.path.exists(target):
        n += 1
        target = f"{path}.corrupt-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}-{n}"
    os.replace(path, target)
    return target
