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
    return p


def run(args):
    from ..errors import SmachRecoveryError
    try:
        if args.skills_command == "learn":
            return _learn(args)
        return _list(args)
    except SmachRecoveryError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _learn(args):
    from ..ros.bagio import read_endpoint_and_tags
    from ..skills import CartesianSkill, SkillLibrary
    from ..skills.demonstration import segment_by_tag
    from ..task.graph import TaskGraph
    from ..task.kitting import kitting_graph

    graph = TaskGraph.load(args.graph) if args.graph else kitting_graph()
    stamps, poses, tag_stamps, tags = read_endpoint_and_tags(args.bag)
    segments = segment_by_tag(stamps, poses, tag_stamps, tags)
    library = SkillLibrary(args.out)
    kwargs = {} if args.n_weights is None else {"n_weights_per_dim": args.n_weights}
    learned = 0
    for tag, demos in sorted(segments.items()):
        spec = graph.node(int(tag))
        times, demo = demos[-1]          # the latest demonstration of this skill
        skill = CartesianSkill.learn(spec.skill, times - times[0], demo, **kwargs)
        library.save(skill, source_bag=args.bag)
        err = skill.reproduction_error(times - times[0], demo)
        print(f"learned {spec.skill:18s} (node {spec.node_id}) from {len(times)} samples, "
              f"{times[-1] - times[0]:.2f} s; reproduction error {_fmt(err)}")
        learned += 1
    missing = sorted(set(s.skill for s in graph.nodes.values()) - set(library.names()))
    if missing:
        print(f"error: the bag holds no demonstration for {missing}", file=sys.stderr)
        return 2
    print(f"skill library {args.out}: {learned} skills learned from {args.bag}")
    return 0


def _fmt(err):
    if isinstance(err, dict):
        return ", ".join(f"{k} {v:.4g}" for k, v in err.items())
    return str(err)


def _list(args):
    from ..skills import SkillLibrary
    lib = SkillLibrary(args.library)
    for name in lib.names():
        skill = lib.load(name)
        print(f"{name:20s} duration {skill.duration:.2f} s")
    return 0
