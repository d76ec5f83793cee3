"""The fixture bundle's nominal training runs, shared by the fixture tools
(``retrain_fixture_detectors.py``, ``add_gradient_ranges.py``): the seeded nominal trials that
``evaluate introspection --seed SEED`` plans, run on the current mock world (or taken from a
trial cache), and the training share of them."""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))


def add_arguments(ap):
    """The tools' common options: ``--bundle``, ``--skills``, ``--trials``, ``--seed``, ``--nominal``, ``--jobs``."""
    from smach_recovery.experiments import introspection_eval as ev

    ap.add_argument("--bundle", default=os.path.join(HERE, "..", "test", "data", "introspection_bundle"))
    ap.add_argument("--skills", default=os.path.join(HERE, "..", "test", "data", "skills"))
    ap.add_argument("--trials", required=True, help="trial cache directory (reused when the specs match)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--nominal", type=int, default=ev.DEFAULTS["n_nominal"])
    ap.add_argument("--jobs", type=int, default=2)


def training_records(args, cfg, say=print):
    """The :class:`TrialRecord` of every nominal training trial (run into ``args.trials`` if missing)."""
    from smach_recovery.experiments.plan import plan_trials, split_trials
    from smach_recovery.experiments.runner import run_trials
    from smach_recovery.experiments.trials import TrialRecord

    specs = plan_trials(args.seed, 0, args.nominal, cfg["objects"])
    run_trials(specs, args.trials, os.path.abspath(args.skills), jobs=args.jobs, say=say)
    train, _test = split_trials(specs, args.seed, cfg["test_fraction"])
    return [TrialRecord.load(args.trials, n) for n in train]


def nominal_dataset(args, cfg, out_dir, say=print):
    """The training runs' dataset (``build_dataset``, as ``train`` builds it) written to ``out_dir``;
    returns ``(records, dataset manifest)``."""
    from smach_recovery.experiments.datasets import build_dataset

    records = training_records(args, cfg, say)
    return records, build_dataset(records, out_dir, cfg["window"], cfg["max_nominal_runs"], args.seed)


def nominal_runs(dataset_dir):
    """``(node, run names, sequences)`` of each nominal file of a dataset, each file read once."""
    import numpy as np

    from smach_recovery.introspection.bundle import _dataset_files
    from smach_recovery.io import read_npz

    for node, path in _dataset_files(dataset_dir)[0]:
        data = read_npz(path, what="dataset file")
        names = sorted(data)
        yield int(node), names, [np.asarray(data[k], dtype=float) for k in names]


def train_detectors(dataset_dir, out_dir, manifest, cfg, seed, restarts=None, progress=None):
    """The node detectors trained on a dataset exactly as ``train`` trains them (``train_bundle``
    with ``manifest``'s HMM settings, threshold rule and gradient window; ``restarts`` default the
    settings file's); returns the new manifest."""
    from smach_recovery.introspection.bundle import train_bundle

    return train_bundle(dataset_dir, out_dir, hmm_params=manifest["hmm"], rule=manifest["rule"],
                        warmup=cfg["warmup"], folds=cfg["folds"], restarts=restarts or cfg["restarts"], seed=seed,
                        min_nominal_runs=cfg["min_nominal_runs"], window=tuple(cfg["window"]),
                        progress=progress or (lambda _m: None),
                        gradient_window=manifest["gradient_window"]["seconds"], calibrate=False)
