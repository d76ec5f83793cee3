#!/bin/sh
# Introspection evaluation: the sHDP-VAR-HMM, a finite Gaussian HMM and the naive baseline on the
# same seeded batch-simulated trials; writes OUT/metrics*.json, OUT/comparison.md, PNG figures.
#   bench/introspection_eval.sh [SEED] [OUT] [extra args, e.g. --trials 40]
set -e
cd "$(dirname "$0")/.."
SEED=${1:-0}
OUT=${2:-/tmp/introspection_eval_seed$SEED}
[ $# -ge 1 ] && shift
[ $# -ge 1 ] && shift
PY=${PYTHON:-.venv/bin/python}
PYTHONPATH=src exec "$PY" -m smach_recovery evaluate introspection --seed "$SEED" --out "$OUT" --compare "$@"
