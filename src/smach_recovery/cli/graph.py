"""``python -m smach_recovery graph …``: show, export or validate a task graph."""

import sys

__all__ = ["add_parser", "run", "show_text"]


def show_text(graph, record=None):
    """The printed form of ``graph`` (``record``: its store revision record, if any)."""
    head = f"graph '{graph.name}', start: {graph.start}"
    if record:
        head += f"; revision {record['revision']} ({record.get('saved_at', '?')}: {record.get('note') or '-'})"
    lines = [head]
    for spec in sorted(graph.nodes.values(), key=lambda s: s.node_id):
        extra = f", parent {spec.parent}" if spec.parent else ""
        lines.append(f"  [{spec.node_id}] {spec.name!s:18s} {spec.kind!s:8s} skill {spec.skill!s:18s} "
                     f"goal {spec.goal_rule!s:9s} behaviour {spec.behavior} -> {', '.join(spec.successors)}"
                     f" ({spec.successor_rule}{extra})")
    adaptive = sum(1 for s in graph.nodes.values() if s.kind == "adaptive")
    lines.append(f"  {len(graph.nodes)} nodes ({adaptive} adaptive)")
    return "\n".join(lines)


def add_parser(sub):
    p = sub.add_parser("graph", help="show, export or validate a task graph")
    s = p.add_subparsers(dest="graph_command", metavar="SUBCOMMAND", required=True)
    show = s.add_parser("show", help="print the nodes and transitions (and draw them with --picture)")
    show.add_argument("--graph", default=None, help="task graph JSON (default: the nominal kitting graph)")
    show.add_argument("--store", default=None, help="a learned-graph store directory (its current revision)")
    show.add_argument("--picture", default=None, metavar="FILE",
                      help="also draw the graph with graphviz (FILE.png | .svg | .pdf | .dot)")
    export = s.add_parser("export", help="write the nominal kitting graph as JSON")
    export.add_argument("--out", required=True)
    val = s.add_parser("validate", help="check a graph (and, with --skills, that its skills load)")
    val.add_argument("--graph", default=None)
    val.add_argument("--skills", default=None, help="skill library directory")
    return p


def _load(path, store=None):
    from ..task.graph import TaskGraph
    from ..task.kitting import kitting_graph
    if store:
        from ..task.store import GraphStore
        return GraphStore(store, warn=lambda m: print(f"warning: {m}", file=sys.stderr)).read()
    return (TaskGraph.load(path) if path else kitting_graph()), None


def run(args):
    from ..errors import SmachRecoveryError
    from ..task.goals import default_rules

    try:
        if args.graph_command == "export":
            _load(None)[0].save(args.out)
            print(f"wrote {args.out}")
            return 0
        if getattr(args, "store", None) and args.graph:
            print("error: give --graph or --store, not both", file=sys.stderr)
            return 2
        graph, record = _load(args.graph, getattr(args, "store", None))
        if args.graph_command == "show":
            graph.validate(goal_rules=default_rules())     # an invalid graph: its errors, exit 2
            print(show_text(graph, record))
            if args.picture:
                from ..task.graph_render import render
                title = f"{graph.name}" + (f" (revision {record['revision']})" if record else "")
                print(f"wrote {render(graph, args.picture, title=title)}")
            return 0
        skills = None
        if args.skills:
            from ..skills import SkillLibrary
            lib = SkillLibrary(args.skills)
            skills = lib.names()
            for spec in graph.nodes.values():
                if spec.skill in skills:
                    lib.load(spec.skill)
        graph.validate(skills=skills, goal_rules=default_rules())
        print(f"graph '{graph.name}' is valid ({len(graph.nodes)} nodes)")
        return 0
    except SmachRecoveryError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
