"""``python -m smach_recovery <command> …``

Each command lives in ``smach_recovery.cli.<command>`` and is imported only
when it is used, so ``hmm`` runs with plain numpy/scipy (no ROS, no smach).
A command module provides ``add_parser(subparsers)`` and ``run(args) -> int``.
"""

import argparse
import importlib
import sys

__all__ = ["main", "COMMANDS"]

# command -> one-line help (the module is imported only when the command runs)
COMMANDS = {
    "hmm": "fit and score sticky HDP-HMM / HMM models with VAR(1) or Gaussian emissions",
    "skills": "learn DMP skills from recorded demonstrations; list or check a skill library",
    "sim": "run kitting trials on the batch simulator (no ROS), much faster than real time",
    "graph": "show or validate a task graph",
    "dataset": "build training datasets (npz + manifest) from recorded rosbags",
    "train": "train per-node anomaly detectors and per-class anomaly models from a dataset",
    "evaluate": "evaluate anomaly identification and classification on seeded simulated trials",
    "report": "run the paper's recovery benchmark and write an HTML report (local processes or a Dask cluster)",
}


def _build_parser(command=None):
    parser = argparse.ArgumentParser(
        prog="python3 -m smach_recovery",
        description="smach_recovery: introspection and recovery for SMACH manipulation tasks.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        if name == command:
            module = importlib.import_module(f"smach_recovery.cli.{name}")
            module.add_parser(sub)
        else:
            sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    command = argv[0] if argv and argv[0] in COMMANDS else None
    parser = _build_parser(command)
    if command is None:
        if argv and not argv[0].startswith("-"):
            parser.error(f"unknown command {argv[0]!r}; choose from {', '.join(COMMANDS)}")
        args = parser.parse_args(argv)
        parser.print_help()
        return 0 if "-h" in argv or "--help" in argv else 2
    args = parser.parse_args(argv)
    module = importlib.import_module(f"smach_recovery.cli.{command}")
    return int(module.run(args) or 0)
