"""``python -m smach_recovery train …``: a dataset directory -> an introspection bundle.

The dataset is what ``dataset extract`` (recorded trials) or the batch simulator
writes: ``nominal_node_<id>.npz`` (>= 7 nominal runs per node, the paper's rule) and
``anomaly_<LABEL>.npz`` (±window anomaly sequences).  The bundle holds one nominal
sHDP-VAR-HMM per node with its forward-gradient threshold, and one model per class.

Every default comes from the settings file (``--settings``, default
``config/introspection.yaml``); a flag overrides its value.
"""

import sys
import time

__all__ = ["add_parser", "run", "train_kwargs"]

_FROM = "default: the settings file"


def add_parser(sub):
    p = sub.add_parser("train", help="train per-node detectors and per-class models from a dataset")
    p.add_argument("--dataset", required=True, help="dataset directory (nominal_node_*.npz, anomaly_*.npz)")
    p.add_argument("--out", required=True, help="bundle directory to write (replaced atomically)")
    p.add_argument("--settings", default=None,
                   help="introspection settings YAML overlaid on config/introspection.yaml (default: that file)")
    p.add_argument("--alloc", choices=["shdp", "hmm"], default=None, help=f"allocation model ({_FROM}, model.hmm)")
    p.add_argument("--obs", choices=["ar1", "gauss"], default=None, help=f"emissions ({_FROM}, model.hmm)")
    p.add_argument("--algo", choices=["memovb", "vb"], default=None, help=f"inference ({_FROM}, model.hmm)")
    p.add_argument("--K", type=int, default=None,
                   help=f"truncation / number of states of the node (detector) models ({_FROM}, model.hmm)")
    p.add_argument("--class-K", type=int, default=None,
                   help="truncation / states of the class models (default model.class_overrides for shdp, "
                        "--K for a finite hmm)")
    p.add_argument("--folds", type=int, default=None, help=f"Algorithm 1 splits / calibration folds ({_FROM})")
    p.add_argument("--restarts", type=int, default=None, help=f"fits per split ({_FROM})")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rule", choices=["paper", "quantile"], default=None,
                   help=f"threshold rule: the paper's grad_min - range/2, or a nominal quantile ({_FROM})")
    p.add_argument("--warmup", type=int, default=None, help=f"steps ignored at the start of a node ({_FROM})")
    p.add_argument("--gradient-window", type=float, default=None,
                   help=f"s over which the detectors average the forward gradient (0 = one step, the paper's; "
                        f"{_FROM})")
    p.add_argument("--pre", type=float, default=None, help=f"s of the class window before the anomaly ({_FROM})")
    p.add_argument("--post", type=float, default=None, help=f"s of the class window after it ({_FROM})")
    p.add_argument("--class-splits", type=int, default=None,
                   help="Algorithm 1 splits of the class fits (1: each class on all its windows; 3: the paper's "
                        f"best of 3 splits on 2/3 of them; {_FROM})")
    p.add_argument("--no-calibration", action="store_true",
                   help="skip the cross-fitted calibration of the classifier (plain arg-max, training-window floors)")
    return p


def _pick(flag, default):
    return default if flag is None else flag


def train_kwargs(args):
    """``train_bundle`` keyword arguments: the settings file's values, overridden by the flags given."""
    from ..introspection.settings import load_settings

    s = load_settings(args.settings)
    m = s.model
    hmm = dict(m.hmm)
    for key, flag in (("alloc", args.alloc), ("obs", args.obs), ("algo", args.algo), ("n_states", args.K)):
        if flag is not None:
            hmm[key] = flag
    if args.class_K is not None:
        class_params = {"obs": "gauss", "n_states": args.class_K}
    elif hmm.get("alloc") == "hmm":
        class_params = {"obs": "gauss"}      # a finite HMM keeps its K for the classes too
    else:
        class_params = dict(m.class_overrides)
    return {"hmm_params": hmm, "class_hmm_params": class_params,
            "rule": {"name": _pick(args.rule, s.detector.rule)}, "warmup": _pick(args.warmup, s.detector.warmup),
            "gradient_window": _pick(args.gradient_window, s.detector.gradient_window),
            "folds": _pick(args.folds, m.folds), "restarts": _pick(args.restarts, m.restarts),
            "window": (_pick(args.pre, s.window.pre), _pick(args.post, s.window.post)),
            "class_fit_splits": _pick(args.class_splits, m.class_fit_splits),
            "calibrate": not args.no_calibration, "seed": args.seed, "settings": s}


def run(args):
    from ..errors import SmachRecoveryError
    from ..introspection.bundle import train_bundle

    t0 = time.monotonic()

    def progress(msg):
        print(f"[{time.monotonic() - t0:6.1f} s] {msg}", flush=True)

    try:
        manifest = train_bundle(args.dataset, args.out, progress=progress, **train_kwargs(args))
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
