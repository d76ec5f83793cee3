#!/usr/bin/env bash
# Run every rostest (test/ros/*.test) N times in a row on a clean clone of this repository's
# HEAD, optionally while CPU-heavy busy loops run alongside, and count the results.
#
#   tools/repeat_ros_tests.sh [-n RUNS] [--hogs K] [--keep] [--only NAME.test]
#
# The clone is made in a temporary directory and set up from scratch with tools/setup.sh
# (Debian packages already installed are not re-installed).  Prints one line per run and a
# summary (passes per test); exits non-zero if any run failed.  Logs: <clone>/.catkin_ws/test_logs.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
RUNS=10
HOGS=0
KEEP=0
ONLY=""
while [ $# -gt 0 ]; do
  case "$1" in
    -n) RUNS="$2"; shift 2 ;;
    --hogs) HOGS="$2"; shift 2 ;;
    --keep) KEEP=1; shift ;;
    --only) ONLY="$2"; shift 2 ;;
    *) echo "usage: $0 [-n RUNS] [--hogs K] [--keep] [--only NAME.test]" >&2; exit 2 ;;
  esac
done

CLONE="$(mktemp -d /tmp/smach_recovery_repeat.XXXXXX)"
hog_pids=()
cleanup() {
  for p in "${hog_pids[@]}"; do kill "$p" 2>/dev/null; done
  if [ "$KEEP" = 0 ]; then rm -rf "$CLONE"; else echo "clone kept: $CLONE"; fi
}
trap cleanup EXIT

git clone -q "$ROOT" "$CLONE/repo" || { echo "git clone failed" >&2; exit 1; }
cd "$CLONE/repo"
echo "clone of $(git rev-parse --short HEAD) in $CLONE/repo"
tools/setup.sh || { echo "set-up failed" >&2; exit 1; }
# shellcheck disable=SC1091
source tools/env.sh
export ROS_LOG_DIR="$CLONE/repo/.catkin_ws/test_logs"

for _ in $(seq 1 "$HOGS"); do
  /usr/bin/python3 -c 'while True: pass' &
  hog_pids+=($!)
done
[ "$HOGS" -gt 0 ] && echo "$HOGS CPU hog(s) running: ${hog_pids[*]}"

tests=()
for t in test/ros/*.test; do
  name="$(basename "$t")"
  [ -n "$ONLY" ] && [ "$name" != "$ONLY" ] && continue
  tests+=("$name")
done
declare -A passed
for name in "${tests[@]}"; do passed[$name]=0; done
failures=0
start=$(date +%s)
for run in $(seq 1 "$RUNS"); do
  line="run $run/$RUNS:"
  for name in "${tests[@]}"; do
    t0=$(date +%s)
    if timeout 900 rostest smach_recovery "$name" > "$CLONE/last_${name}.log" 2>&1; then
      passed[$name]=$(( ${passed[$name]} + 1 ))
      line+=" $name ok ($(( $(date +%s) - t0 )) s)"
    else
      failures=$(( failures + 1 ))
      cp "$CLONE/last_${name}.log" "/tmp/repeat_ros_fail_${run}_${name}.log"
      line+=" $name FAILED (log /tmp/repeat_ros_fail_${run}_${name}.log)"
    fi
  done
  echo "$line [$(( $(date +%s) - start )) s]"
done
echo "=== summary: $RUNS runs, $HOGS CPU hog(s), $(( $(date +%s) - start )) s"
for name in "${tests[@]}"; do echo "  $name: ${passed[$name]}/$RUNS passed"; done
[ "$failures" -eq 0 ]
