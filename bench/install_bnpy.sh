#!/usr/bin/env bash
# Install bnpy 0.1.7 into a scratch venv OUTSIDE the repo, for bench/hmm_vs_bnpy.py only.
# bnpy is never a runtime dependency of smach_recovery.
#   bash bench/install_bnpy.sh            # -> ~/.cache/smach_recovery_bench/{venv,bnpy-0.1.7}
# Recipe from /work/shared/PLATFORM.md: `pip install bnpy` fails on Python 3.11, so the
# sdist is downloaded without deps, unpacked, and put on PYTHONPATH (pure-Python paths).
set -euo pipefail
ROOT="${BNPY_BENCH_DIR:-$HOME/.cache/smach_recovery_bench}"
PY=/usr/bin/python3
mkdir -p "$ROOT"
if [ ! -x "$ROOT/venv/bin/python" ]; then
  "$PY" -m venv "$ROOT/venv"
fi
# An isolated venv: Debian's compiled packages (matplotlib, scipy) would break against the
# NumPy 2 that scikit-learn pulls in, so everything comes from PyPI here.
"$ROOT/venv/bin/python" -m pip install -q numpy scipy scikit-learn pandas six numexpr joblib munkres psutil matplotlib
if [ ! -d "$ROOT/bnpy-0.1.7" ]; then
  (cd "$ROOT" && "$ROOT/venv/bin/python" -m pip download -q --no-deps --no-binary :all: bnpy==0.1.7 \
     && tar xzf bnpy-0.1.7.tar.gz)
fi
"$ROOT/venv/bin/python" -c "import numpy; print('numpy', numpy.__version__)"
echo "BNPY_PYTHON=$ROOT/venv/bin/python"
echo "BNPY_PATH=$ROOT/bnpy-0.1.7"
