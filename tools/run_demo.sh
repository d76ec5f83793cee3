#!/usr/bin/env bash
# The main job: teach the 5 kitting skills on the mock Baxter (first run only:
# recorded as a real rosbag, DMPs learned from it), then run the nominal kitting
# task through roslaunch and write demo_output/summary.json.
# Usage: tools/run_demo.sh [--reteach] [--seed N]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
# shellcheck disable=SC1091
source tools/env.sh
OUT="$ROOT/demo_output"
SKILLS="$OUT/skills"
BAG="$OUT/demonstrations/kitting_demonstration.bag"
SEED=0
RETEACH=0
while [ $# -gt 0 ]; do
  case "$1" in
    --reteach) RETEACH=1 ;;
    --seed) SEED="$2"; shift ;;
    *) echo "usage: $0 [--reteach] [--seed N]" >&2; exit 2 ;;
  esac
  shift
done
mkdir -p "$OUT/demonstrations"
# a private ROS master port, so the demo never collides with another roscore
PORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export ROS_MASTER_URI="http://127.0.0.1:$PORT"
export ROS_LOG_DIR="$OUT/ros_logs"
start=$(date +%s)

if [ "$RETEACH" = 1 ] || ! python3 -m smach_recovery skills check "$SKILLS" > /dev/null 2>&1; then
  echo "[demo] teaching the 5 kitting skills on the mock Baxter (recording $BAG)"
  rm -f "$BAG" "$OUT/teach_status.json"
  roslaunch --port "$PORT" smach_recovery teach.launch bag:="$BAG" status_path:="$OUT/teach_status.json" \
    > "$OUT/teach.log" 2>&1 || { tail -30 "$OUT/teach.log"; exit 1; }
  grep -q '"outcome": "task_done"' "$OUT/teach_status.json" 2>/dev/null \
    || { echo "[demo] the teaching run failed:" >&2; cat "$OUT/teach_status.json" >&2 2>/dev/null; tail -20 "$OUT/teach.log"; exit 1; }
  [ -f "$BAG" ] || { echo "[demo] no bag was recorded; see $OUT/teach.log" >&2; tail -30 "$OUT/teach.log"; exit 1; }
  python3 -m smach_recovery skills learn --bag "$BAG" --out "$SKILLS"
fi

echo "[demo] running the kitting task (seed $SEED)"
rm -f "$OUT/summary.json"
roslaunch --port "$PORT" smach_recovery kitting_demo.launch skills_dir:="$SKILLS" \
  summary_path:="$OUT/summary.json" seed:="$SEED" > "$OUT/kitting.log" 2>&1 \
  || { tail -30 "$OUT/kitting.log"; exit 1; }
[ -f "$OUT/summary.json" ] || { echo "[demo] the task wrote no summary; see $OUT/kitting.log" >&2; tail -40 "$OUT/kitting.log"; exit 1; }
python3 - "$OUT/summary.json" "$(( $(date +%s) - start ))" <<'PYEOF'
import json, sys
s = json.load(open(sys.argv[1]))
print(f"[demo] outcome: {s['outcome']} — packed {s['objects_packed']} of {s['objects_total']} objects "
      f"in {s['task_seconds']:.1f} s of task time ({sys.argv[2]} s wall incl. start-up)")
if s.get("world"):
    print(f"[demo] ground truth: {len(s['world'].get('objects_in_box', []))} objects in the box")
for topic, r in sorted((s.get("topic_rates") or {}).items()):
    print(f"[demo]   {topic:45s} {r['hz']:8.1f} Hz  ({r['messages']} msgs)")
print(f"[demo] summary: {sys.argv[1]}")
sys.exit(0 if s["objects_packed"] == s["objects_total"] else 1)
PYEOF
