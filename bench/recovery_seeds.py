#!/usr/bin/env python3
"""Exp. 3 over several seeds: pool the trials of ``evaluate recovery --exp 3`` output folders and
print the per-cell table beside the paper's (mock world vs the paper's real Baxter), the totals,
classification and identification inside the runs, false alarms and the failures.

    for s in 2 3 4; do python3 -m smach_recovery evaluate recovery --exp 3 --seed $s --out /tmp/rec_s$s \\
        --trials-per-cell 8 --jobs 2; done
    python3 bench/recovery_seeds.py /tmp/rec_s2 /tmp/rec_s3 /tmp/rec_s4 --out /tmp/rec_pooled.json

A cell is marked ``below paper`` when it has >= 20 trials and its rate is under the paper's.
"""

import argparse
import glob
import json
import os
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, os.path.join(ROOT, "src"))

from smach_recovery.experiments.recovery_eval import PAPER_EXP3, recovery_metrics  # noqa: E402
from smach_recovery.io import read_json, write_json  # noqa: E402


def load(dirs):
    records = []
    for d in dirs:
        paths = sorted(glob.glob(os.path.join(d, "trials", "*.json")))
        if not paths:
            raise SystemExit(f"error: {d!r} holds no trials/*.json (an `evaluate recovery` output folder?)")
        records += [read_json(p, "recovery trial") for p in paths]
    return records


def pct(c):
    if not c or not c["n"]:
        return "–"
    lo, hi = c["ci95"]
    return f"{c['success']}/{c['n']} = {100 * c['rate']:.1f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


def table(m):
    mods = m["modalities"]
    cells = sorted({k for mm in mods.values() for k in mm["cells"]})
    lines = ["| paper node \\| class | perfect: ours | paper | imperfect: ours | paper | no recovery: ours |",
             "|---|---|---|---|---|---|"]
    below = []
    for k in cells:
        row = [k.replace("|", " \\| ")]
        for mod in ("perfect", "imperfect"):
            c = mods.get(mod, {}).get("cells", {}).get(k)
            paper = PAPER_EXP3[mod]["cells"].get(tuple([int(k.split("|")[0]), k.split("|")[1]]))
            row += [pct(c), "–" if paper is None else f"{paper:.1f} %"]
            if c and c["n"] >= 20 and paper is not None and 100 * c["rate"] < paper - 1e-9:
                below.append(f"{mod} {k}: {100 * c['rate']:.1f} % < {paper:.1f} %")
        row.append(pct(mods.get("none", {}).get("cells", {}).get(k)))
        lines.append("| " + " | ".join(row) + " |")
    tot = ["**total**"]
    for mod in ("perfect", "imperfect"):
        tot += [f"**{pct(mods.get(mod, {}).get('total'))}**", f"{PAPER_EXP3[mod]['total']} %"]
    tot.append(f"**{pct(mods.get('none', {}).get('total'))}**")
    lines.append("| " + " | ".join(tot) + " |")
    return "\n".join(lines), below


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+", help="`evaluate recovery` output folders (one per seed)")
    ap.add_argument("--out", help="write the pooled metrics here (JSON)")
    a = ap.parse_args(argv)
    records = load(a.dirs)
    m = recovery_metrics(records)
    m["seeds"] = sorted({int(read_json(os.path.join(d, "metrics.json"), "metrics")["seed"])
                         for d in a.dirs if os.path.exists(os.path.join(d, "metrics.json"))})
    text, below = table(m)
    print(f"{len(records)} trial runs from {len(a.dirs)} folder(s) (mock world: the batch simulator)\n")
    print(text)
    print()
    for mod, mm in sorted(m["modalities"].items()):
        cl, idn, fa = mm["classification"], mm["identification"], mm["false_alarms"]
        print(f"{mod}: {mm['total']['n']} induced anomalies, not induced {mm['not_induced']}; "
              f"AC inside {cl['correct']}/{cl['n']} = {cl['accuracy']}; AD acc/prec/rec "
              f"{idn['accuracy']}/{idn['precision']}/{idn['recall']} (TP {idn['TP']} FP {idn['FP']} "
              f"FN {idn['FN']} TN {idn['TN']}); false alarms {fa['n']} {fa['decisions']}; "
              f"self-corrections {mm['self_corrections']}; rounds {mm['rounds']}")
        print(f"   confusion {cl['confusion']}")
        print(f"   flag->hold {mm['flag_to_hold_s']}; flag->dispatch {mm['flag_to_dispatch_s']}")
        for f in mm["failures"]:
            print(f"   FAILED {f['trial']}: {f['error']}")
    for key in ("nominal_resume", "nominal_noresume"):
        if key in m:
            n = m[key]
            print(f"{key}: {n['success']['success']}/{n['trials']} succeeded, {n['flags']} flags, "
                  f"decisions {n['decisions']}")
    print("cells with >= 20 trials below the paper:", "; ".join(below) if below else "none")
    if a.out:
        write_json(a.out, m)
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
