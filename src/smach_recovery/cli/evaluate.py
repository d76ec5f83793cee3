"""``python -m smach_recovery evaluate introspection …``: generate seeded batch trials,
train the introspection models on a split of them and score online anomaly
identification and classification (see docs/evaluation.md).

``python -m smach_recovery evaluate recovery --exp 3 …``: the recovery loop's re-enactment success
on batch trials (smach_recovery.experiments.recovery_eval, docs/recovery.md)."""

import os
import sys
import time

__all__ = ["add_parser", "run"]


def add_parser(sub):
    p = sub.add_parser("evaluate", help="evaluate anomaly identification + classification on simulated trials")
    s = p.add_subparsers(dest="evaluate_command", metavar="SUBCOMMAND", required=True)
    q = s.add_parser("introspection", help="AD/AC metrics (paper Exp. 1-3) on batch-simulated trials")
    q.add_argument("--seed", type=int, required=True, help="root seed (trial seeds, split, model fits)")
    q.add_argument("--out", required=True, help="output directory (trials cached in OUT/trials)")
    q.add_argument("--trials", type=int, default=None,
                   help="number of anomaly trials (default 200); nominal trials = max(2, trials/5) "
                        "unless --nominal-trials is given")
    q.add_argument("--nominal-trials", type=int, default=None, help="number of nominal trials")
    q.add_argument("--objects", type=int, default=None, help="objects per nominal trial (default 6)")
    q.add_argument("--anomaly-objects", type=int, default=None, help="objects per anomaly trial (default 1)")
    q.add_argument("--jobs", type=int, default=2, help="parallel trial processes (default 2)")
    q.add_argument("--model", choices=["shdp-gauss", "shdp-ar1", "hmm-gauss", "naive"], default="shdp-gauss")
    q.add_argument("--compare", action="store_true", help="run all three models on the same trials")
    q.add_argument("--skills", default=None, help="skill library (default test/data/skills)")
    q.add_argument("--min-nominal-runs", type=int, default=None,
                   help="nominal runs a node model needs (default 7, the paper's rule; lower only for smoke tests)")
    q.add_argument("--test-fraction", type=float, default=None, help="share of trials held out (default 0.3)")
    q.add_argument("--rule", choices=["paper", "quantile"], default=None,
                   help="detector threshold rule (default paper: grad_min - range/2; quantile: q=1e-3 - IQR)")
    q.add_argument("--settings", default=None,
                   help="introspection settings YAML overlaid on config/introspection.yaml (rate, window, detector, "
                        "training; default: that file)")
    q.add_argument("--world-config", default=None)
    q.add_argument("--task-config", default=None)
    r = s.add_parser("recovery", help="re-enactment success with the recovery loop (paper Exp. 3) on batch trials")
    r.add_argument("--exp", choices=["3", "4a1", "4a2", "4b", "4c", "5", "6roa", "6aoa", "all"], required=True,
                   help="the paper's experiment: 3 re-enactment of accidental anomalies; adaptation to persistent "
                        "anomalies, the scripted operator teaching inside each trial: 4a1 a tool collision at pick "
                        "(a neighbour too close), 4a2 a wall collision at move-to-box (a raised flap), 4b both, 4c "
                        "both and a tool collision at place (the slot taken); 5 re-enactments and adaptations "
                        "in one run; 6roa a push during an adaptive node; 6aoa a second neighbour where the adaptive pick's "
                        "turned fingers descend (an adaptation over an adaptation, taught as a sideways slide); all: each of them into OUT/exp<name>, and "
                        "the success by counts over Exp. 3-6 beside the paper's (OUT/summary.json)")
    r.add_argument("--trials", type=int, default=8, help="--exp 4a1 ... 6aoa: trials per modality (default 8)")
    r.add_argument("--seed", type=int, required=True, help="root seed (world seeds, the critic's draws)")
    r.add_argument("--out", required=True, help="output directory (metrics.json; trials cached in OUT/trials)")
    r.add_argument("--trials-per-cell", type=int, default=8,
                   help="trials per (node, anomaly) cell of the exp3 scenario and modality (default 8; 9 cells)")
    r.add_argument("--baseline-per-cell", type=int, default=2,
                   help="of them, trials also run without recovery (default 2)")
    r.add_argument("--nominal", type=int, default=4,
                   help="nominal trials, each run with and without resuming false alarms (default 4)")
    r.add_argument("--bait", type=float, default=None,
                   help="false-alarm bait in the nominal trials: FT noise bursts per s of a node "
                        "(default 0.02, experiments.recovery_eval.NOMINAL_BAIT; 0: none)")
    r.add_argument("--jobs", type=int, default=2, help="parallel trial processes (default 2)")
    r.add_argument("--skills", default=None, help="skill library (default test/data/skills)")
    r.add_argument("--bundle", default=None,
                   help="introspection bundle (default test/data/introspection_bundle, trained on seed 0)")
    e = s.add_parser("real", help="classification on real Baxter recordings (a real-data folder; issue 12)")
    e.add_argument("--data", required=True, help="folder in the real-data format (e.g. ../shared/realdata-dev)")
    e.add_argument("--protocol", choices=["ac", "ad"], default="ac",
                   help="ac: per-class models, max log-likelihood, stratified k-fold by recording; "
                        "ad: a nominal model per skill from --train-runs executions, the paper's threshold")
    e.add_argument("--train-runs", type=int, default=7, help="ad: nominal executions per skill model (default 7)")
    e.add_argument("--warmup", type=int, default=5, help="ad: steps not flagged at an execution's start")
    e.add_argument("--gradient-window", type=int, default=1, metavar="W",
                   help="ad: rows of the log-likelihood gradient window (default 1: the paper's one-step gradient)")
    e.add_argument("--threshold-curves", choices=("train", "loo"), default=None,
                   help="ad: the threshold's nominal curves: each training execution under a model fitted on the "
                        "others (loo, the default since 2026-12-25) or under the model fitted on all of them "
                        "(train, the paper); docs/realdata.md, \"Held-out threshold curves\"")
    e.add_argument("--peer", choices=["ours", "hmmlearn"], default="ours",
                   help="ours: the project's HMM (the flags below); hmmlearn: GaussianHMM, full covariance, "
                        "--K states (default 5 for it), --restarts seeded restarts")
    e.add_argument("--alloc", choices=("shdp", "hmm"), default="shdp")
    e.add_argument("--obs", choices=("ar1", "gauss"), default="ar1")
    e.add_argument("--algo", choices=("memovb", "vb"), default="memovb")
    e.add_argument("--K", type=int, default=None, help="(initial/truncation) number of states (default 10; 5 for hmmlearn)")
    e.add_argument("--restarts", type=int, default=3, help="restarts per class fit (default 3)")
    e.add_argument("--no-robust", action="store_true", help="no dead-sensor handling (stuck channels)")
    e.add_argument("--prior-cov", choices=("covdata", "firstdiff"), default=None,
                   help="the prior's scatter (default: ar1 firstdiff, gauss covdata; docs/realdata.md)")
    e.add_argument("--var-floor", type=float, default=None, metavar="V",
                   help="the scoring variance floor in standardised units (default: the model's, 1e-6; docs/realdata.md)")
    e.add_argument("--outlier-rate", type=float, default=None, metavar="EPS",
                   help="the scoring's outlier contamination (default: the model's, 0 = none; the default until "
                        "2026-12-25 was 1e-4; docs/realdata.md, \"The outlier floor\")")
    lv = e.add_mutually_exclusive_group()
    lv.add_argument("--increments", dest="levels", action="store_false", default=None,
                    help="model the one-step increments x_t - x_{t-1} (IntrospectionHMM(increments=True); the "
                         "default since 2026-12-25: docs/realdata.md, \"Held-out threshold curves\")")
    lv.add_argument("--levels", dest="levels", action="store_true", default=None,
                    help="model the levels x_t (the default until 2026-12-25)")
    e.add_argument("--score-lead", type=float, default=None, metavar="S",
                   help="ac: score a window from S s before its alarm on, given the rows before (default 0.5: "
                        "docs/realdata.md)")
    e.add_argument("--whole-window", action="store_true",
                   help="ac: score the whole window (the log-likelihood of all its rows)")
    e.add_argument("--folds", type=int, default=3, help="cross-validation folds (default 3)")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--seeds", type=int, nargs="+", default=None,
                   help="several seeds in one run (folds and fits per seed): per-seed results, their mean and, "
                        "for ac, the pooled confusion")
    e.add_argument("--out", default=None, help="write the result here (JSON)")
    c = s.add_parser("mock-vs-real", help="the mock world's nominal variability and anomaly signatures beside a "
                                          "real-data folder's, and the classification protocol on both (issue 12)")
    c.add_argument("--data", required=True, help="folder in the real-data format (e.g. ../shared/realdata-dev)")
    c.add_argument("--out", default="mock_vs_real", help="output folder (trials cache, comparison.md, .json)")
    c.add_argument("--nominal", type=int, default=5, help="nominal mock trials, 6 objects each (default 5)")
    c.add_argument("--anomaly", type=int, default=40, help="anomaly mock trials over the exp3_wc cells (default 40)")
    c.add_argument("--no-classify", action="store_true", help="statistics only (no class models)")
    c.add_argument("--restarts", type=int, default=3, help="restarts per class fit (default 3)")
    c.add_argument("--jobs", type=int, default=2)
    c.add_argument("--skills", default=None, help="skill library (default test/data/skills)")
    c.add_argument("--seed", type=int, default=0)
    v = s.add_parser("vision", help="the AprilTag goal chain on rendered hand-camera scenes against the mock "
                                    "world's ground truth (issue 15)")
    v.add_argument("--scenes", type=int, default=100, help="random scenes, one frame each (default 100)")
    v.add_argument("--seed", type=int, default=0)
    v.add_argument("--out", default="vision_eval", help="output folder (metrics.json, errors.csv)")
    return p


def run(args):
    if args.evaluate_command == "vision":
        return _run_vision(args)
    if args.evaluate_command == "real":
        return _run_real(args)
    if args.evaluate_command == "mock-vs-real":
        return _run_mock_vs_real(args)
    if args.evaluate_command == "recovery":
        return _run_recovery(args)
    return _run_introspection(args)


def _run_vision(args):
    from ..experiments.vision_eval import TARGETS, evaluate_vision

    if args.scenes < 1:
        print("error: --scenes must be >= 1", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    m = evaluate_vision(args.out, seed=args.seed, scenes=args.scenes,
                        log=lambda msg: print(f"[{time.monotonic() - t0:7.1f} s] {msg}", flush=True))
    print(f"AprilTag goals on {m['scenes']} rendered scenes (mock world, seed {m['seed']}; targets "
          f"<= {TARGETS['position_mm']:g} mm, <= {TARGETS['rotation_deg']:g} deg):")
    print("| where | objects | position median / p95 / max (mm) | rotation median / p95 / max (deg) |")
    print("|---|---|---|---|")
    for w, e in m["pose_error"].items():
        p, r = e["position_mm"], e["rotation_deg"]
        if p is None:
            continue
        print(f"| {w} | {p['n']} | {p['median']} / {p['p95']} / {p['max']} | {r['median']} / {r['p95']} / {r['max']} |")
    wt = m["within_targets"]
    print(f"within both targets: {wt['n']}/{wt['of']} ({100 * wt['share']:.1f} %)")
    print(f"unoccluded visible tags detected: {m['unoccluded_detection_rate']}; by covered share: "
          + ", ".join(f"{k} {v['detected']}/{v['tags']}" for k, v in m["detection_rate_by_occlusion"].items()))
    print(f"false detections: {m['false_detections']['ids']} ids, {m['false_detections']['objects']} objects")
    tw, tc = m["time_per_frame_ms"]["wall"], m["time_per_frame_ms"]["cpu"]
    print(f"time per frame: {tw['median']} ms wall (p95 {tw['p95']}), {tc['median']} ms CPU; "
          f"{100 * m['cpu_share_at_rate']:.1f} % of a core at {m['camera']['rate_hz']:g} fps")
    print(f"wrote {args.out}/metrics.json ({m['wall_seconds']} s)")
    return 0


def _run_adaptation(args, say):
    from ..errors import SmachRecoveryError
    from ..experiments.adaptation_eval import evaluate_adaptation

    if args.trials < 1:
        print("error: --trials must be >= 1", file=sys.stderr)
        return 2
    try:
        m = evaluate_adaptation(args.exp, args.seed, args.out, trials=args.trials, skills_dir=args.skills,
                                bundle_dir=args.bundle, log=say)
    except (SmachRecoveryError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"Exp. {args.exp} (mock world, batch simulator; the paper's column is its real Baxter):")
    print("| modality | succeeded | 95 % interval | paper | teachings (learned / refused demos) | adapt dispatches "
          "| adaptive executions | adaptive-node flags (false alarms) |")
    print("|---|---|---|---|---|---|---|---|")
    for mod, v in m["modalities"].items():
        lo, hi = v["wilson95"] or (None, None)
        if not v["trials"]:
            print(f"| {mod} | no trial ran its planned anomalies | | {v['paper_rate']} % | | | | |")
            continue
        print(f"| {mod} | {v['succeeded']}/{v['trials']} = {100 * v['success_rate']:.1f} % | "
              f"[{100 * lo:.0f}, {100 * hi:.0f}] | {v['paper_rate']} % | {v['teachings']} ({v['learned']} / "
              f"{v['refused_demonstrations']}) | {v['adapt_dispatches']} | {v['adaptive_executions']} | "
              f"{v['adaptive_flags']} ({v['adaptive_false_alarms']}) |")
        for f in v["failures"]:
            print(f"  FAILED {f['name']}: {f['error']} ({f['objects_in_box']} in the box)")
        if v["not_run"]:
            print(f"  not counted ({len(v['not_run'])}: the world found no room for a planned anomaly): "
                  f"{', '.join(v['not_run'])}")
    print(f"wrote {args.out}/metrics.json ({m['wall_seconds']} s)")
    return 0


#: the paper's success over Exp. 3-6 by counts (real Baxter, %)
PAPER_EXP3_6 = {"perfect": 96.33, "imperfect": 88.33}


def _run_all(args, say):
    """``--exp all``: Exp. 3 and every adaptation experiment, each into ``OUT/exp<name>`` (their
    trial caches make a re-run resume), then the success by counts over all of them."""
    import argparse
    import os

    from ..experiments.adaptation_eval import ADAPTATION_EXPERIMENTS
    from ..experiments.recovery_eval import wilson
    from ..io import read_json, write_json

    totals = {m: [0, 0] for m in PAPER_EXP3_6}
    rows = []
    for exp in ["3"] + list(ADAPTATION_EXPERIMENTS):
        sub = argparse.Namespace(**dict(vars(args), exp=exp, out=os.path.join(args.out, f"exp{exp}")))
        say(f"Exp. {exp} -> {sub.out}")
        rc = _run_recovery(sub)
        if rc != 0:
            return rc
        m = read_json(os.path.join(sub.out, "metrics.json"), "metrics")
        for mod in PAPER_EXP3_6:
            v = m["modalities"].get(mod)
            if v is None:
                continue
            ok, n = (v["total"]["success"], v["total"]["n"]) if exp == "3" else (v["succeeded"], v["trials"])
            totals[mod][0] += ok
            totals[mod][1] += n
            rows.append({"experiment": exp, "modality": mod, "succeeded": ok, "trials": n})
    summary = {"seed": int(args.seed), "world": "mock world (batch simulator, MuJoCo)", "experiments": rows,
               "by_counts": {m: {"succeeded": k, "trials": n, "rate": round(k / n, 4) if n else None,
                                 "wilson95": wilson(k, n), "paper_percent": PAPER_EXP3_6[m]}
                             for m, (k, n) in totals.items()}}
    write_json(os.path.join(args.out, "summary.json"), summary)
    print("Exp. 3-6 by counts (mock world, batch simulator; the paper's column is its real Baxter):")
    for mod, v in summary["by_counts"].items():
        rate = "-" if v["rate"] is None else f"{100 * v['rate']:.1f} %"
        print(f"  {mod}: {v['succeeded']}/{v['trials']} = {rate} (paper {v['paper_percent']} %)")
    print(f"wrote {args.out}/summary.json")
    return 0


def _run_recovery(args):
    import json
    import os

    from ..config import repo_root
    from ..errors import SmachRecoveryError
    from ..experiments.recovery_eval import evaluate_recovery

    t0 = time.monotonic()

    def say(msg):
        print(f"[{time.monotonic() - t0:7.1f} s] {msg}", flush=True)

    if args.exp == "all":
        return _run_all(args, say)
    if args.exp != "3":
        return _run_adaptation(args, say)
    if args.trials_per_cell < 0 or args.baseline_per_cell < 0 or args.nominal < 0 or args.jobs < 1:
        print("error: --jobs must be >= 1, --trials-per-cell, --baseline-per-cell and --nominal >= 0",
              file=sys.stderr)
        return 2
    if args.trials_per_cell + args.nominal == 0:
        print("error: nothing to run: --trials-per-cell and --nominal are both 0", file=sys.stderr)
        return 2
    if args.bait is not None and not (0.0 <= args.bait <= 100.0):
        print(f"error: --bait must be in [0, 100] events per s, got {args.bait}", file=sys.stderr)
        return 2
    root = repo_root()
    skills = args.skills or os.path.join(root, "test", "data", "skills")
    bundle = args.bundle or os.path.join(root, "test", "data", "introspection_bundle")
    for what, path in (("skill library", skills), ("introspection bundle", bundle)):
        if not os.path.isdir(path):
            print(f"error: {what} {path!r} is not a directory", file=sys.stderr)
            return 2
    try:
        kw = {} if args.bait is None else {"bait": args.bait}
        m = evaluate_recovery(args.out, args.seed, skills, bundle, args.trials_per_cell, args.baseline_per_cell,
                              args.nominal, jobs=args.jobs, say=say, **kw)
    except SmachRecoveryError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for mod, mm in sorted(m["modalities"].items()):
        say(f"{mod}: success {mm['total']['success']}/{mm['total']['n']} "
            f"({json.dumps(mm['total']['rate'])}); AC inside {json.dumps(mm['classification']['accuracy'])}")
    say(f"wrote {args.out}/metrics.json")
    return 0


def _run_introspection(args):
    from ..errors import SmachRecoveryError
    from ..experiments.introspection_eval import DEFAULTS, evaluate
    from ..introspection.settings import load_settings

    t0 = time.monotonic()

    def say(msg):
        print(f"[{time.monotonic() - t0:7.1f} s] {msg}", flush=True)

    n_anom = DEFAULTS["n_anomaly"] if args.trials is None else args.trials
    n_nom = args.nominal_trials
    if n_nom is None:
        n_nom = DEFAULTS["n_nominal"] if args.trials is None else max(2, args.trials // 5)
    if n_anom < 0 or n_nom < 0 or args.jobs < 1:
        print("error: --trials, --nominal-trials must be >= 0 and --jobs >= 1", file=sys.stderr)
        return 2
    try:
        evaluate(args.out, seed=args.seed, model=args.model, n_anomaly=n_anom, n_nominal=n_nom,
                     jobs=args.jobs, skills_dir=args.skills, objects=args.objects,
                     anomaly_objects=args.anomaly_objects, min_nominal_runs=args.min_nominal_runs,
                     test_fraction=args.test_fraction, compare=args.compare, world_path=args.world_config,
                     task_path=args.task_config, rule=args.rule, say=say,
                     settings=load_settings(args.settings))
    except SmachRecoveryError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    say(f"wrote {args.out}/metrics.json")
    return 0


def _run_real(args):
    import json

    from ..errors import SmachRecoveryError
    import numpy as np

    from ..experiments.realdata import (DEFAULT_MODEL, DEFAULT_THRESHOLD_CURVES, SCORE_LEAD_S, classify_cv, identify,
                                        load_realdata, pool_runs)
    from ..io import write_json

    if args.K is None:
        args.K = 5 if args.peer == "hmmlearn" else DEFAULT_MODEL["n_states"]
    if args.threshold_curves is None:
        args.threshold_curves = DEFAULT_THRESHOLD_CURVES
    if args.K < 1 or args.restarts < 1 or args.folds < 2:
        print("error: --K and --restarts must be >= 1 and --folds >= 2", file=sys.stderr)
        return 2
    if args.protocol == "ad" and (args.train_runs < 2 or args.warmup < 0 or args.gradient_window < 1):
        print("error: --train-runs must be >= 2, --warmup >= 0 and --gradient-window >= 1", file=sys.stderr)
        return 2
    if args.whole_window and args.score_lead is not None:
        print("error: --whole-window and --score-lead exclude each other", file=sys.stderr)
        return 2
    lead = None if args.whole_window else (SCORE_LEAD_S if args.score_lead is None else args.score_lead)
    if lead is not None and not (np.isfinite(lead) and lead >= 0):
        print(f"error: --score-lead must be a number of seconds >= 0, got {lead}", file=sys.stderr)
        return 2
    seeds = list(args.seeds) if args.seeds else [args.seed]
    if len(set(seeds)) != len(seeds):
        print(f"error: --seeds must be distinct, got {seeds}", file=sys.stderr)
        return 2
    if args.peer == "hmmlearn":
        ours_only = [flag for flag, given in (("--no-robust", args.no_robust), ("--prior-cov", args.prior_cov is not None),
                                              ("--var-floor", args.var_floor is not None),
                                              ("--outlier-rate", args.outlier_rate is not None),
                                              ("--increments" if args.levels is False else "--levels",
                                               args.levels is not None)) if given]
        if ours_only:
            print(f"error: {', '.join(ours_only)} configure the project's HMM; --peer hmmlearn fits hmmlearn's "
                  f"GaussianHMM (only --K and --restarts apply to it)", file=sys.stderr)
            return 2
        params = {"peer": "hmmlearn GaussianHMM", "covariance_type": "full", "n_states": args.K}
    else:
        params = {"alloc": args.alloc, "obs": args.obs, "algo": args.algo, "n_states": args.K,
                  "robust": not args.no_robust, "prior_cov": args.prior_cov}
        if args.var_floor is not None:
            if not (np.isfinite(args.var_floor) and args.var_floor > 0):
                print(f"error: --var-floor must be a number > 0, got {args.var_floor}", file=sys.stderr)
                return 2
            params["var_floor"] = args.var_floor
        if args.outlier_rate is not None:
            if not (np.isfinite(args.outlier_rate) and 0 <= args.outlier_rate < 1):
                print(f"error: --outlier-rate must be a number in [0, 1), got {args.outlier_rate}", file=sys.stderr)
                return 2
            params["outlier_rate"] = args.outlier_rate
        params["increments"] = DEFAULT_MODEL["increments"] if args.levels is None else not args.levels

    t0 = time.monotonic()
    runs = []
    try:
        data = load_realdata(args.data)
        print(f"{args.data}: {json.dumps(data.describe())}", flush=True)
        for seed in seeds:
            fit = _class_fitter(params, args.restarts, seed, peer_states=args.K if args.peer == "hmmlearn" else None)
            if args.protocol == "ad":
                res = identify(data, lambda seqs, tag: fit(seqs, tag, 0), train_runs=args.train_runs,
                               warmup=args.warmup, window=args.gradient_window, curves=args.threshold_curves,
                               seed=seed, say=lambda m: print(m, flush=True))
            else:
                res = classify_cv(data.ac, fit, k=args.folds, seed=seed, lead=lead, say=lambda m: print(m, flush=True))
            _print_real(args, res, seed)
            runs.append(res)
    except SmachRecoveryError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = runs[0] if len(runs) == 1 else {"seeds": seeds, "runs": runs, "pooled": pool_runs(args.protocol, runs)}
    out.update(model=params, restarts=args.restarts, data=data.root, wall_seconds=round(time.monotonic() - t0, 1))
    if args.protocol == "ac":
        out["score_lead_s"] = lead
    if len(runs) > 1:
        p = out["pooled"]
        if args.protocol == "ad":
            print(f"seeds {seeds}: AD accuracy / precision / recall mean {p['mean']['accuracy']} / "
                  f"{p['mean']['precision']} / {p['mean']['recall']}; bound {p['bound_mean']['accuracy']} / "
                  f"{p['bound_mean']['precision']} / {p['bound_mean']['recall']}")
        else:
            print(f"seeds {seeds}: AC accuracy " + " / ".join(f"{100 * a:.1f}" for a in p["accuracy"])
                  + f" %, mean {100 * p['mean_accuracy']:.1f} %; pooled confusion (rows true): " + " ".join(p["labels"]))
            for t in p["labels"]:
                print(f"  {t:>3} " + " ".join(f"{p['confusion'][t][q]:3d}" for q in p["labels"]))
    if args.out:
        write_json(args.out, out)
        print(f"wrote {args.out}")
    return 0


def _class_fitter(params, restarts, seed, peer_states=None):
    """``fit(seqs, label, fold) -> model`` of the real-data protocols: the project's HMM with
    ``params`` (best of ``restarts`` by ELBO, all sequences) or, with ``peer_states``, hmmlearn's
    GaussianHMM; seeded by ``seed`` and the fold."""
    from ..experiments.realdata import HmmlearnPeer
    from ..hmm.train import fit_algorithm1

    def fit(seqs, label, fold):
        if peer_states is not None:
            return HmmlearnPeer(seqs, n_states=peer_states, restarts=restarts, seed=seed * 1000 + fold)
        return fit_algorithm1(seqs, params, k_splits=1, n_restarts=restarts, seed=seed * 1000 + fold)[0]
    return fit


def _print_real(args, res, seed):
    if args.protocol == "ad":
        t = res["total"]
        print(f"seed {seed}: AD accuracy / precision / recall {t['accuracy']} / {t['precision']} / {t['recall']} "
              f"(TP {t['TP']} FP {t['FP']} FN {t['FN']} TN {t['TN']}; flagged before the alarm {t['early']}); "
              f"skipped skills {res['skipped'] or 'none'}")
        b = res["bound"]
        print(f"  bound (the best threshold per skill chosen on these test executions -- not a detector: "
              f"what any threshold on this model's lowest ∇L could give): "
              f"{b['accuracy']} / {b['precision']} / {b['recall']}")
        for tag, v in res["per_skill"].items():
            print(f"  skill {tag}: trained on {v['trained_on']}{' (< 7)' if v['below_paper_runs'] else ''}, "
                  f"acc {v['accuracy']} prec {v['precision']} rec {v['recall']} "
                  f"(TP {v['TP']} FP {v['FP']} FN {v['FN']} TN {v['TN']}), fit {v['fit_seconds']} s")
    else:
        labels = res["labels"]
        lead = res.get("score_lead_s")
        scored = "the whole window" if lead is None else f"scored from {lead:g} s before the alarm"
        print(f"seed {seed}: AC accuracy {100 * res['accuracy']:.1f} % over {res['n']} windows ({args.folds}-fold by "
              f"recording; {scored}; left out {res['left_out'] or 'none'}); class fits {res['fit_seconds']:.1f} s")
        print("recall: " + ", ".join(f"{l} {100 * res['recall'][l]:.0f} %" for l in labels))
        print("confusion (rows true, columns predicted): " + " ".join(labels))
        for t in labels:
            print(f"  {t:>3} " + " ".join(f"{res['confusion'][t][p]:3d}" for p in labels))


def _run_mock_vs_real(args):
    from ..errors import SmachRecoveryError
    from ..experiments.mock_vs_real import compare, markdown
    from ..experiments.realdata import DEFAULT_MODEL, load_realdata
    from ..io import atomic_write_text, write_json

    if args.nominal < 1 or args.anomaly < 1 or args.restarts < 1 or args.jobs < 1:
        print("error: --nominal, --anomaly, --restarts and --jobs must be >= 1", file=sys.stderr)
        return 2
    fit = _class_fitter(dict(DEFAULT_MODEL), args.restarts, args.seed)     # the default model, as evaluate real
    try:
        real = load_realdata(args.data)
        res = compare(real, args.out, seed=args.seed, n_nominal=args.nominal, n_anomaly=args.anomaly,
                      jobs=args.jobs, skills_dir=args.skills, fit=None if args.no_classify else fit,
                      say=lambda m: print(m, flush=True))
    except SmachRecoveryError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    table = markdown(res)
    write_json(os.path.join(args.out, "comparison.json"), res)
    atomic_write_text(os.path.join(args.out, "comparison.md"), table)
    print(table)
    print(f"wrote {os.path.join(args.out, 'comparison.md')} and comparison.json")
    return 0
