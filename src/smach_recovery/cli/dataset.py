"""``python -m smach_recovery dataset …``: build training datasets from recorded rosbags.

* ``extract TRIAL_DIR... --out DIR`` — kitting trials (``experiment_at_<time>/record.bag`` +
  ``anomaly_labels.txt``) -> ``nominal_node_<id>.npz``, ``anomaly_<LABEL>.npz``, manifest.
* ``import-tag-multimodal BAG... --out DIR`` — the original stack's ``/tag_multimodal`` bags
  -> ``tag_<k>.npz`` per skill tag, manifest.
"""

import sys

__all__ = ["add_parser", "run"]


def add_parser(sub):
    p = sub.add_parser("dataset", help="build training datasets (npz + manifest) from recorded rosbags")
    s = p.add_subparsers(dest="dataset_command", metavar="SUBCOMMAND", required=True)
    ex = s.add_parser("extract", help="kitting trial folders -> per-node nominal and per-class "
                                      "anomaly-window npz files (paper, Appendix B)")
    ex.add_argument("trials", nargs="+", metavar="TRIAL_DIR",
                    help="trial folder experiment_at_<time>/ with record.bag and anomaly_labels.txt "
                         "(a folder of such folders is expanded)")
    ex.add_argument("--out", required=True, help="output directory (created if missing)")
    ex.add_argument("--settings", default=None,
                    help="introspection settings YAML overlaid on config/introspection.yaml (default: that file)")
    ex.add_argument("--rate", type=float, default=None, help="feature rate, Hz (default: the settings file's)")
    ex.add_argument("--pre", type=float, default=None,
                    help="seconds before an anomaly stamp (default: the settings file's window.pre)")
    ex.add_argument("--post", type=float, default=None,
                    help="seconds after an anomaly stamp (default: the settings file's window.post)")
    ex.add_argument("--min-gap", type=float, default=1.0,
                    help="anomaly stamps closer than this to their precursor are one anomaly (default 1 s)")
    ex.add_argument("--precursor", choices=("raw", "kept"), default="raw",
                    help="precursor of the de-duplication: previous raw stamp (default) or previous kept one")
    ex.add_argument("--features", default=None,
                    help="feature spec file (YAML/JSON mapping, see docs/introspection.md); "
                         "its rate is overridden by --rate")
    im = s.add_parser("import-tag-multimodal",
                      help="original /tag_multimodal recordings -> one npz per skill tag")
    im.add_argument("bags", nargs="+", metavar="BAG")
    im.add_argument("--out", required=True, help="output directory (created if missing)")
    im.add_argument("--rate", type=float, default=None,
                    help="resample onto a k/RATE grid (zero-order hold); default: one row per message")
    im.add_argument("--topic", default="/tag_multimodal", help="topic (default /tag_multimodal)")
    return p


def run(args):
    from ..errors import SmachRecoveryError
    try:
        if args.dataset_command == "extract":
            return _extract(args)
        return _import(args)
    except SmachRecoveryError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _log(msg):
    print(msg, flush=True)


def _load_spec(path, rate):
    from ..errors import ConfigError
    from ..introspection.features import FeatureSpec, default_spec
    if path is None:
        return default_spec(rate)
    try:
        with open(path, "r", encoding="utf-8") as handle:
            text = handle.read()
    except OSError as exc:
        raise ConfigError(f"cannot read feature spec {path}: {exc}") from None
    try:
        import yaml
        d = yaml.safe_load(text)
    except ImportError:
        import json
        d = json.loads(text)
    except Exception as exc:
        raise ConfigError(f"feature spec {path} is not valid YAML/JSON: {exc}") from None
    d = dict(d or {}, rate=rate) if isinstance(d, dict) else d
    return FeatureSpec.from_dict(d, source=path)


def extract_defaults(args):
    """Fill ``--rate``/``--pre``/``--post`` left unset from the settings file (returns ``args``)."""
    from ..introspection.settings import load_settings
    s = load_settings(args.settings)
    for name, value in (("rate", s.features.rate), ("pre", s.window.pre), ("post", s.window.post)):
        if getattr(args, name) is None:
            setattr(args, name, value)
    return args


def _extract(args):
    from ..errors import ConfigError
    from ..ros.bag_dataset import extract_trials
    extract_defaults(args)
    for name in ("rate", "pre", "post", "min_gap"):
        v = getattr(args, name)
        if not v >= 0 or (name == "rate" and not v > 0):
            raise ConfigError(f"--{name.replace('_', '-')} must be {'> 0' if name == 'rate' else '>= 0'}, got {v}")
    spec = _load_spec(args.features, args.rate)
    manifest = extract_trials(args.trials, args.out, spec=spec, pre=args.pre, post=args.post,
                              min_gap=args.min_gap, precursor=args.precursor, log=_log)
    if manifest["summary"]["trials_used"] == 0:
        print("error: no trial could be used (see the reasons above and in manifest.json)", file=sys.stderr)
        return 2
    return 0


def _import(args):
    from ..errors import ConfigError
    from ..ros.bag_dataset import import_tag_multimodal
    if args.rate is not None and not args.rate > 0:
        raise ConfigError(f"--rate must be > 0, got {args.rate}")
    manifest = import_tag_multimodal(args.bags, args.out, rate=args.rate, topic=args.topic, log=_log)
    if manifest["summary"]["bags_used"] == 0:
        print("error: no bag could be imported (see the reasons above and in manifest.json)", file=sys.stderr)
        return 2
    return 0
