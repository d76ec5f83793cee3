"""``python -m smach_recovery skills …``: learn DMP skills from a demonstration bag; list a library."""

import sys

__all__ = ["add_parser", "run"]


def add_parser(sub):
    p = sub.add_parser("skills", help="learn DMP skills from recorded demonstrations; list a skill library")
    s = p.add_subparsers(dest="skills_command", metavar="SUBCOMMAND", required=True)
    learn = s.add_parser("learn", help="learn one DMP per skill tag from a demonstration rosbag")
    learn.add_argument("--bag", required=True, help="rosbag with endpoint_state and skill_tag topics")
    learn.add_argument("--out", required=True, help="skill library directory (created if missing)")
    learn.add_argument("--graph", default=None, help="task graph JSON mapping tags (node ids) to skills "
                                                      "(default: the nominal kitting graph)")
    learn.add_argument("--n-weights", type=int, default=None, help="basis functions per dimension")
    ls = s.add_parser("list", help="list the skills of a library")
    ls.add_argument("library")
    ck = s.add_parser("check", help="exit 0 only if every file of the library matches the checksum of its "
                                    "index and every skill of the graph loads")
    ck.add_argument("library")
    ck.add_argument("--graph", default=None, help="task graph JSON (default: the nominal kitting graph)")
    return p


def run(args):
    from ..errors import SmachRecoveryError
    try:
        if args.skills_command == "learn":
            return _learn(args)
        if args.skills_command == "check":
            return _check(args)
        return _list(args)
    except SmachRecoveryError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _learn(args):
    from ..ros.bagio import read_endpoint_and_tags
    from ..skills import SkillLibrary
    from ..task.graph import TaskGraph
    from ..task.kitting import kitting_graph
    from ..task.teaching import learn_skills_from_recording

    graph = TaskGraph.load(args.graph) if args.graph else kitting_graph()
    stamps, poses, tag_stamps, tags = read_endpoint_and_tags(args.bag)
    kwargs = {} if args.n_weights is None else {"n_weights_per_dim": args.n_weights}
    report = learn_skills_from_recording(stamps, poses, tag_stamps, tags, graph,
                                         SkillLibrary(args.out), source=args.bag, **kwargs)
    print_report(report)
    print(f"skill library {args.out}: {len(report)} skills learned from {args.bag}")
    return 0


def print_report(report):
    for name, node_id, n, seconds, err in report:
        print(f"learned {name:18s} (node {node_id}) from {n} samples, {seconds:.2f} s; "
              f"reproduction error {_fmt(err)}")


def _fmt(err):
    if isinstance(err, dict):
        return f"pos rmse {err['pos_rmse'] * 1000:.2f} mm, rot rmse {err['rot_rmse'] * 1000:.2f} mrad"
    return str(err)


def _list(args):
    from ..skills import SkillLibrary
    lib = SkillLibrary(args.library)
    for name in lib.names():
        skill = lib.load(name)
        print(f"{name:20s} duration {skill.duration:.2f} s")
    return 0


def _check(args):
    from ..errors import ModelFileError
    from ..skills import SkillLibrary
    from ..task.graph import TaskGraph
    from ..task.kitting import kitting_graph

    graph = TaskGraph.load(args.graph) if args.graph else kitting_graph()
    lib = SkillLibrary(args.library)
    problems = lib.verify()           # every listed file against the index's checksum
    if problems:
        raise ModelFileError(f"skill library {args.library} is inconsistent: " + "; ".join(problems))
    for spec in graph.nodes.values():
        lib.load(spec.skill)          # ModelFileError names the file and the cause
    print(f"{args.library}: all {len(graph.nodes)} skills of graph '{graph.name}' load, "
          f"every file matches index.json")
    return 0
