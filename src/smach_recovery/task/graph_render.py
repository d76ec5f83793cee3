"""A picture of the task graph, as in the paper's framework figure (graphviz ``dot``).

Milestones (the behaviours: 1 move to pick, 2 pick, 3 move to box, 4 place) are boxed
clusters; nominal nodes are blue boxes, adaptive nodes orange ellipses hanging off their parent
by a dashed edge labelled with the anomaly that made them; solid edges are the transitions a run
takes.  :func:`to_dot` gives the DOT text; :func:`render` runs Debian's ``dot`` and replaces the
output file atomically.
"""

import os
import re
import shutil
import subprocess
import tempfile

from ..errors import ConfigError, DataError
from .graph import TASK_DONE

__all__ = ["to_dot", "render", "MILESTONES"]

#: the kitting task's behaviours (paper: milestones)
MILESTONES = {1: "move to pick", 2: "pick", 3: "move to box", 4: "place"}
_FORMATS = ("png", "svg", "pdf", "dot")


def _q(text):
    """A DOT string; ``\\n`` in ``text`` stays a line break (node names are identifiers)."""
    return '"' + str(text).replace('"', '\\"') + '"'


def _label_of(spec):
    m = re.match(r"^nominal_node_(\d+)_anomaly_type_(\w+)$", spec.name)
    if spec.kind == "adaptive" and m:
        return f"N{spec.node_id}: adaptive\\n(node {m.group(1)}, {m.group(2)})"
    return f"N{spec.node_id}: {spec.name}"


def to_dot(graph, title=None):
    """DOT source of ``graph``."""
    lines = [f"digraph {_q(graph.name)} {{", "  rankdir=LR; compound=true; newrank=true;",
             '  node [fontname="Helvetica", fontsize=11]; edge [fontname="Helvetica", fontsize=9];']
    if title:
        lines.append(f"  labelloc=t; label={_q(title)};")
    by_behaviour = {}
    for spec in sorted(graph.nodes.values(), key=lambda s: s.node_id):
        by_behaviour.setdefault(spec.behavior, []).append(spec)
    for b, specs in sorted(by_behaviour.items()):
        name = MILESTONES.get(b, f"behaviour {b}")
        lines.append(f"  subgraph cluster_b{b} {{ label={_q(f'milestone {b}: {name}')}; style=rounded; color=gray50;")
        for spec in specs:
            if spec.kind == "adaptive":
                style = 'shape=ellipse, style=filled, fillcolor="#f6b26b"'
            else:
                style = 'shape=box, style="rounded,filled", fillcolor="#9fc5e8"'
            lines.append(f"    {_q(spec.name)} [label={_q(_label_of(spec))}, {style}];")
        lines.append("  }")
    lines.append(f'  {_q(TASK_DONE)} [shape=doublecircle, label="done", style=filled, fillcolor="#b6d7a8"];')
    lines.append(f'  start [shape=point]; start -> {_q(graph.start)};')
    for spec in sorted(graph.nodes.values(), key=lambda s: s.node_id):
        for i, succ in enumerate(spec.successors):
            extra = ""
            if spec.successor_rule == "until_all_packed":
                extra = ' [label="more objects"]' if i == 0 else ' [label="all packed"]'
            lines.append(f"  {_q(spec.name)} -> {_q(succ)}{extra};")
        if spec.parent is not None:
            m = re.match(r"^nominal_node_\d+_anomaly_type_(\w+)$", spec.name)
            label = m.group(1) if m else "anomaly"
            lines.append(f"  {_q(spec.parent)} -> {_q(spec.name)} [style=dashed, color=\"#e69138\", "
                         f"label={_q(label + ' persists')}];")
    lines.append("}")
    return "\n".join(lines) + "\n"


def render(graph, out_path, title=None, fmt=None):
    """Write ``graph``'s picture to ``out_path`` (format from ``fmt`` or the file's extension:
    png, svg, pdf, or dot for the source).  Raises ConfigError without graphviz."""
    out_path = os.fspath(out_path)
    fmt = (fmt or os.path.splitext(out_path)[1].lstrip(".") or "png").lower()
    if fmt not in _FORMATS:
        raise DataError(f"graph picture format must be one of {_FORMATS}, got {fmt!r} ({out_path})")
    source = to_dot(graph, title)
    directory = os.path.dirname(os.path.abspath(out_path))
    os.makedirs(directory, exist_ok=True)
    if fmt == "dot":
        from ..io import atomic_write_text
        atomic_write_text(out_path, source)
        return out_path
    dot = shutil.which("dot")
    if dot is None:
        raise ConfigError("graphviz's 'dot' is not installed (Debian package graphviz; tools/setup.sh installs it)")
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(out_path) + ".", suffix=".tmp", dir=directory)
    os.close(fd)
    try:
        proc = subprocess.run([dot, f"-T{fmt}", "-o", tmp], input=source.encode(), capture_output=True, timeout=60)
        if proc.returncode != 0:
            raise DataError(f"dot failed on graph '{graph.name}': {proc.stderr.decode(errors='replace').strip()}")
        os.replace(tmp, out_path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out_path
