#!/usr/bin/env bash
# Every pytest (libraries, no ROS) and every rostest (test/ros/*.test).
# Usage: tools/run_tests.sh [unit|ros|all]   — exits non-zero on any failure.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
# shellcheck disable=SC1091
source tools/env.sh
what="${1:-all}"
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

echo "=== tests finished in $(( $(date +%s) - start )) s ==="
if [ "${#failed[@]}" -gt 0 ]; then
  echo "FAILED: ${failed[*]}"
  exit 1
fi
echo "ALL PASSED"
