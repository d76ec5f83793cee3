"""Running planned trials as independent processes, with ``<trials dir>`` as a cache.

Each worker gets plain arguments, runs one trial (:func:`~.trials.run_trial`) and writes its
:class:`~.trials.TrialRecord`; a record whose stored spec equals the planned one is reused.
"""

import os
import time

from ..io import read_json
from .plan import trial_configs
from .trials import run_trial

__all__ = ["run_trials", "LEGACY_TRIAL_RATE"]

#: trial records cached before the feature rate was part of a trial's spec were made at this rate
LEGACY_TRIAL_RATE = 200.0


def _trial_job(spec, trials_dir, skills_dir, world_path, task_path):
    """Worker: run one trial and write its record; returns (name, wall seconds)."""
    from ..task.runner import quiet_smach
    import logging

    logging.getLogger("smach_recovery").setLevel(logging.CRITICAL)
    quiet_smach()
    t0 = time.perf_counter()
    sim_cfg, task_cfg = trial_configs(spec, world_path, task_path)
    rec = run_trial(sim_cfg, task_cfg, skills_dir, spec["name"], spec["objects"], stop_after=spec["stop_after"],
                    feature_rate=spec.get("feature_rate", LEGACY_TRIAL_RATE), features=spec.get("features"))
    rec.summary["spec"] = spec
    rec.save(trials_dir)
    return spec["name"], time.perf_counter() - t0



def _cached(trials_dir, spec):
    path = os.path.join(trials_dir, f"trial_{spec['name']}.json")
    if not os.path.exists(path):
        return False
    try:
        meta = read_json(path, "trial record")
    except Exception:          # a broken cache file is simply re-run
        return False
    stored = meta.get("summary", {}).get("spec")
    if isinstance(stored, dict) and "feature_rate" not in stored:          # cached before the rate was planned
        stored = dict(stored, feature_rate=LEGACY_TRIAL_RATE)
    return stored == spec and os.path.exists(path[:-5] + ".npz")


def run_trials(specs, trials_dir, skills_dir, jobs=2, world_path=None, task_path=None, say=print):
    """Run the specs not yet cached (in ``jobs`` processes); returns timing info."""
    import multiprocessing as mp

    os.makedirs(trials_dir, exist_ok=True)
    todo = [s for s in specs if not _cached(trials_dir, s)]
    info = {"planned": len(specs), "cached": len(specs) - len(todo), "ran": len(todo)}
    t0 = time.perf_counter()
    if todo:
        say(f"trials: {len(specs) - len(todo)} cached, running {len(todo)} in {jobs} process(es)")
        args = [(s, trials_dir, skills_dir, world_path, task_path) for s in todo]
        done = 0
        if jobs <= 1:
            results = (_trial_job(*a) for a in args)
            pool = None
        else:
            pool = mp.get_context("spawn").Pool(jobs)
            results = pool.imap_unordered(_star_job, args)
        try:
            for name, _wall in results:
                done += 1
                el = time.perf_counter() - t0
                eta = el / done * (len(todo) - done)
                if done == len(todo) or done % max(1, len(todo) // 20) == 0:
                    say(f"trials {done}/{len(todo)} done, {el:.0f} s elapsed, ETA {eta:.0f} s")
        finally:
            if pool is not None:
                pool.close()
                pool.join()
    info["wall_seconds"] = round(time.perf_counter() - t0, 2)
    return info


def _star_job(a):
    return _trial_job(*a)
