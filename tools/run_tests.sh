#!/usr/bin/env bash
# Every pytest (libraries, no ROS), every rostest (test/ros/*.test) and the install-space check
# (tools/check_install.sh: catkin_make install, imports and a launch file from the install space).
# Usage: tools/run_tests.sh [unit|ros|install|all]   — exits non-zero on any failure.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
# shellcheck disable=SC1091
source tools/env.sh
what="${1:-all}"
case "$what" in
  unit|ros|install|all) ;;
  *) echo "usage: tools/run_tests.sh [unit|ros|install|all] (got '$what')" >&2; exit 2 ;;
esac
failed=()
start=$(date +%s)

if [ "$what" = all ] || [ "$what" = unit ]; then
  echo "=== pytest test/unit ==="
  python3 -m pytest test/unit -q -p no:cacheprovider || failed+=("pytest")
fi

if [ "$what" = all ] || [ "$what" = ros ]; then
  export ROS_LOG_DIR="$ROOT/.catkin_ws/test_logs"
  for t in test/ros/*.test; do
    [ -e "$t" ] || continue
    echo "=== rostest $t ==="
    if ! timeout 900 rostest smach_recovery "$(basename "$t")"; then
      failed+=("rostest $(basename "$t")")
    fi
  done
fi

if [ "$what" = all ] || [ "$what" = install ]; then
  echo "=== install space (tools/check_install.sh) ==="
  tools/check_install.sh || failed+=("install")
fi

echo "=== tests finished in $(( $(date +%s) - start )) s ==="
if [ "${#failed[@]}" -gt 0 ]; then
  echo "FAILED: ${failed[*]}"
  exit 1
fi
echo "ALL PASSED"
