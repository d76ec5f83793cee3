#!/usr/bin/env python3
"""Add the nominal gradient range (``gradient_range``: min and max ∇L of the nominal runs the
paper's rule set each node's threshold from) to the manifest of an introspection bundle trained
before bundles recorded it, without refitting anything.

The range is measured with the bundle's own node models on the nominal training runs that
``tools/retrain_fixture_detectors.py`` uses (the same seeded trials, re-run or taken from the
``--trials`` cache), and each node's stored threshold must come out of it by the rule
(``min - range / 2``) within ``--tolerance`` nats, else nothing is written.  With the range a
detector can re-apply the rule after a false alarm (``ForwardGradientDetector.relaxed``).  The
manifest is replaced atomically.

    source tools/env.sh
    python3 tools/add_gradient_ranges.py --trials /tmp/fixture_trials      # ~4 min on 2 cores with no cache
"""

import argparse
import os
import sys
import tempfile
import shutil

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)                 # fixture_runs (which puts src/ on the path too)


def main():
    import numpy as np

    import fixture_runs
    from smach_recovery.experiments import introspection_eval as ev
    from smach_recovery.introspection.bundle import IntrospectionBundle
    from smach_recovery.introspection.detector import PaperRule, nominal_gradients
    from smach_recovery.io import read_json, write_json

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    fixture_runs.add_arguments(ap)
    ap.add_argument("--tolerance", type=float, default=0.05, help="nats the rule may miss a stored threshold by")
    args = ap.parse_args()
    cfg = ev.evaluation_config()
    manifest_path = os.path.join(args.bundle, "manifest.json")
    manifest = read_json(manifest_path, "introspection bundle manifest")
    rule = manifest.get("rule") or {}
    if rule.get("name", "paper") != "paper":
        print(f"error: the bundle's threshold rule is {rule.get('name')!r}; only the paper's rule has a range",
              file=sys.stderr)
        return 2
    bundle = IntrospectionBundle.load(args.bundle)
    work = tempfile.mkdtemp(prefix="gradient_ranges.")
    try:
        fixture_runs.nominal_dataset(args, cfg, work)
        ranges = {}
        for node, _names, seqs in fixture_runs.nominal_runs(work):
            det = bundle.detectors.get(node)
            info = manifest["nodes"].get(str(node))
            if det is None or info is None:
                continue
            g = np.concatenate(nominal_gradients(det.model, seqs, det.warmup, det.window))
            lo, hi = float(g.min()), float(g.max())
            again = PaperRule().threshold([g])
            miss = abs(again - float(info["threshold"]))
            print(f"node {node}: range [{lo:.3f}, {hi:.3f}] -> threshold {again:.4f} (stored {info['threshold']:.4f}, "
                  f"{miss:.2g} nats apart)")
            if miss > args.tolerance:
                print(f"error: node {node}: these runs do not give the stored threshold (off by {miss:.3g} nats > "
                      f"--tolerance {args.tolerance}): not the bundle's training runs; nothing written", file=sys.stderr)
                return 1
            ranges[str(node)] = [lo, hi]
    finally:
        shutil.rmtree(work, ignore_errors=True)
    for node, span in ranges.items():
        manifest["nodes"][node]["gradient_range"] = span
    write_json(manifest_path, manifest)
    IntrospectionBundle.load(args.bundle)
    print(f"wrote gradient_range for nodes {sorted(ranges, key=int)} into {manifest_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
