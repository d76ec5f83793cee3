"""``python -m smach_recovery report --seed S --out DIR [--quick] [--scheduler tcp://HOST:PORT]``:
the paper's recovery benchmark on the batch simulator as ``DIR/index.html`` + ``metrics.json`` +
``run.json`` (smach_recovery.experiments.report, docs/report.md)."""

import sys

__all__ = ["add_parser", "run"]


def add_parser(sub):
    p = sub.add_parser("report", help="run the benchmark and write DIR/index.html, metrics.json, run.json")
    p.add_argument("--seed", type=int, required=True, help="root seed of every trial")
    p.add_argument("--out", required=True, help="output directory (finished trials are cached in OUT/jobs)")
    p.add_argument("--quick", action="store_true", help="the small size (a smoke run of a few minutes)")
    p.add_argument("--jobs", type=int, default=2, help="local worker processes (default 2; ignored with --scheduler)")
    p.add_argument("--scheduler", default=None, help="a running Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--skills", default=None, help="skill library (default test/data/skills)")
    p.add_argument("--bundle", default=None, help="introspection bundle (default test/data/introspection_bundle)")


def run(args):
    from ..errors import SmachRecoveryError
    from ..experiments.report import build_report, summary_line

    if args.jobs < 1:
        print("report: --jobs must be >= 1", file=sys.stderr)
        return 2
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://", "inproc://")):
        print(f"report: --scheduler must be an address like tcp://HOST:PORT, got {args.scheduler!r}", file=sys.stderr)
        return 2
    try:
        metrics, run_info = build_report(args.seed, args.out, size="quick" if args.quick else "default",
                                         workers=args.jobs, scheduler=args.scheduler, skills_dir=args.skills,
                                         bundle_dir=args.bundle, say=lambda m: print(m, file=sys.stderr))
    except SmachRecoveryError as exc:
        print(f"report: {exc}", file=sys.stderr)
        return 2
    print(summary_line(metrics, run_info))
    print(f"report: {args.out}/index.html")
    return 0
