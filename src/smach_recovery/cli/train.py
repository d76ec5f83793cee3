"""``python -m smach_recovery train …``: a dataset directory -> an introspection bundle.

The dataset is what ``dataset extract`` (recorded trials) or the batch simulator
writes: ``nominal_node_<id>.npz`` (>= 7 nominal runs per node, the paper's rule) and
``anomaly_<LABEL>.npz`` (±window anomaly sequences).  The bundle holds one nominal
sHDP-VAR-HMM per node with its forward-gradient threshold, and one model per class.
"""

import sys
import time

__all__ = ["add_parser", "run"]


def add_parser(sub):
    p = sub.add_parser("train", help="train per-node detectors and per-class models from a dataset")
    p.add_argument("--dataset", required=True, help="dataset directory (nominal_node_*.npz, anomaly_*.npz)")
    p.add_argument("--out", required=True, help="bundle directory to write (replaced atomically)")
    p.add_argument("--alloc", choices=["shdp", "hmm"], default="shdp")
    p.add_argument("--obs", choices=["ar1", "gauss"], default="gauss")
    p.add_argument("--algo", choices=["memovb", "vb"], default="memovb")
    p.add_argument("--K", type=int, default=10, help="truncation / number of states of the node (detector) models")
    p.add_argument("--class-K", type=int, default=None,
                   help="truncation / states of the class models (default 20 for shdp, --K for a finite hmm)")
    p.add_argument("--folds", type=int, default=3)
    p.add_argument("--restarts", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rule", choices=["paper", "quantile"], default="paper",
                   help="threshold rule: the paper's grad_min - range/2, or a nominal quantile")
    p.add_argument("--warmup", type=int, default=5, help="steps ignored at the start of a node")
    p.add_argument("--gradient-window", type=float, default=0.1,
                   help="s over which the detectors average the forward gradient (0 = one step, the paper's)")
    p.add_argument("--pre", type=float, default=2.0)
    p.add_argument("--post", type=float, default=2.0)
    p.add_argument("--class-splits", type=int, default=1,
                   help="Algorithm 1 splits of the class fits (1: each class on all its windows; 3: the paper's "
                        "best of 3 splits on 2/3 of them)")
    p.add_argument("--no-calibration", action="store_true",
                   help="skip the cross-fitted calibration of the classifier (plain arg-max, training-window floors)")
    return p


def _class_params(args):
    if args.class_K is not None:
        return {"obs": "gauss", "n_states": args.class_K}
    if args.alloc == "hmm":
        return {"obs": "gauss"}
    return None                     # bundle.CLASS_OVERRIDES


def run(args):
    from ..errors import SmachRecoveryError
    from ..introspection.bundle import train_bundle

    t0 = time.monotonic()

    def progress(msg):
        print(f"[{time.monotonic() - t0:6.1f} s] {msg}", flush=True)

    try:
        manifest = train_bundle(
            args.dataset, args.out,
            hmm_params={"alloc": args.alloc, "obs": args.obs, "algo": args.algo, "n_states": args.K},
            rule={"name": args.rule}, warmup=args.warmup, folds=args.folds, restarts=args.restarts,
            seed=args.seed, window=(args.pre, args.post), progress=progress,
            gradient_window=args.gradient_window, calibrate=not args.no_calibration,
            class_hmm_params=_class_params(args), class_fit_splits=args.class_splits)
    except SmachRecoveryError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for node, info in sorted(manifest["nodes"].items(), key=lambda kv: int(kv[0])):
        print(f"node {node}: {info['runs']} runs, {info['states']} states, threshold {info['threshold']:.2f}")
    for label, info in sorted(manifest["classes"].items()):
        print(f"class {label}: {info['windows']} windows, {info['states']} states")
    cal = manifest.get("calibration") or {}
    if "scale" in cal:
        print(f"classifier calibration ({cal['folds']}-fold held-out): accuracy {100 * cal['heldout_accuracy_raw']:.1f} % "
              f"plain -> {100 * cal['heldout_accuracy']:.1f} % calibrated")
    elif cal:
        print(f"classifier calibration skipped: {cal.get('skipped')}")
    for what, why in sorted(manifest["skipped"].items()):
        print(f"skipped {what}: {why}")
    print(f"wrote {args.out} in {time.monotonic() - t0:.1f} s")
    return 0
