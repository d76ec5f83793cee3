#!/usr/bin/env bash
# The main job: teach the 5 kitting skills on the mock Baxter (first run only:
# recorded as a real rosbag, DMPs learned from it into demo_output/skills), then run the
# kitting task with the recovery loop through roslaunch -- the co-worker induces a few
# accidental anomalies, the introspection flags and classifies them, the critic re-enacts --
# print the timeline and write demo_output/summary.json.
# The recovery run uses the shipped skill library test/data/skills together with the
# introspection bundle trained on it (test/data/introspection_bundle): detectors only fit the
# skills they were trained on.  --nominal runs the taught skills without recovery instead.
# A flap left standing on the box wall makes one wall collision persistent: the task pauses, the
# scripted operator demonstrates lifting over it, the adaptive node is learned into
# demo_output/learned_graph (the task graph grows; drawn to demo_output/task_graph.png) and handles
# the next such collision.  A second `make demo` reuses that learned graph (--forget starts afresh).
# Usage: tools/run_demo.sh [--reteach] [--seed N] [--nominal] [--modality imperfect|perfect] [--forget]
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
NOMINAL=0
MODALITY=imperfect
STORE="$OUT/learned_graph"
FORGET=0
while [ $# -gt 0 ]; do
  case "$1" in
    --forget) FORGET=1 ;;
    --reteach) RETEACH=1 ;;
    --seed) SEED="$2"; shift ;;
    --nominal) NOMINAL=1 ;;
    --modality) MODALITY="$2"; shift ;;
    *) echo "usage: $0 [--reteach] [--seed N] [--nominal] [--modality imperfect|perfect] [--forget]" >&2; exit 2 ;;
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

rm -f "$OUT/summary.json" "$OUT/critic_state.json"
if [ "$NOMINAL" = 1 ]; then
  echo "[demo] running the nominal kitting task with the taught skills (seed $SEED)"
  roslaunch --port "$PORT" smach_recovery kitting_demo.launch skills_dir:="$SKILLS" \
    summary_path:="$OUT/summary.json" seed:="$SEED" > "$OUT/kitting.log" 2>&1 \
    || { tail -30 "$OUT/kitting.log"; exit 1; }
else
  REDIS_PORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
  [ "$FORGET" = 1 ] && rm -rf "$STORE"
  if [ -f "$STORE/graph.json" ]; then
    echo "[demo] reusing the learned task graph of an earlier run: $STORE (--forget starts afresh)"
  else
    echo "[demo] a new learned task graph: $STORE"
  fi
  echo "[demo] running the kitting task with anomalies and the recovery loop (seed $SEED, $MODALITY classification)"
  roslaunch --port "$PORT" smach_recovery kitting_demo.launch skills_dir:="$ROOT/test/data/skills" \
    models_dir:="$ROOT/test/data/introspection_bundle" recovery:=true modality:="$MODALITY" \
    world_overlay:="$ROOT/config/demo_anomalies.yaml" redis_port:="$REDIS_PORT" \
    critic_state_path:="$OUT/critic_state.json" summary_path:="$OUT/summary.json" seed:="$SEED" \
    store_dir:="$STORE" teach:=true teach_timeout:=120 \
    > "$OUT/kitting.log" 2>&1 || { tail -30 "$OUT/kitting.log"; exit 1; }
  if [ -f "$STORE/graph.json" ]; then
    python3 -m smach_recovery graph show --store "$STORE" --picture "$OUT/task_graph.png" | sed 's/^/[demo] /'
  fi
fi
[ -f "$OUT/summary.json" ] || { echo "[demo] the task wrote no summary; see $OUT/kitting.log" >&2; tail -40 "$OUT/kitting.log"; exit 1; }
python3 - "$OUT/summary.json" "$(( $(date +%s) - start ))" <<'PYEOF'
import json, sys
s = json.load(open(sys.argv[1]))
print(f"[demo] outcome: {s['outcome']} — packed {s['objects_packed']} of {s['objects_total']} objects "
      f"in {s['task_seconds']:.1f} s of task time ({sys.argv[2]} s wall incl. start-up)")
anomalies = s.get("anomalies") or []
if s.get("recovery", {}).get("enabled"):
    print(f"[demo] timeline ({len(anomalies)} anomalies induced, {len(s.get('flags') or [])} flags, "
          f"{len(s.get('recoveries') or [])} recovery rounds):")
    for a in anomalies:
        print(f"[demo]   t={a['stamp']:9.3f}  true anomaly {a['label']} during node {a['node_id']}")
    for e in s.get("recoveries") or []:
        f = e.get("flag") or {}
        conf = e.get("confidence")
        label = f"{e.get('label')} ({conf:.2f})" if conf is not None else "-"
        target = f" -> {e['target']}" if e.get("target") else ""
        print(f"[demo]   t={f.get('stamp', 0):9.3f}  node {e['node_id']} {e['node']:17s} true {e.get('true_label') or '-':4s}"
              f" flag {f.get('score', 0):8.1f} < {f.get('threshold', 0):7.1f}  label {label:13s}"
              f" {e.get('decision') or 'halt'}{target}  => {e.get('result') or 'unresolved'}")
for t in s.get("teachings") or []:
    req = t.get("request") or {}
    if t.get("node"):
        print(f"[demo] taught: a demonstration for ({req.get('node')}, {req.get('label')}) became adaptive node "
              f"{t.get('node_id')} '{t['node']}' (graph revision {t.get('revision')}; refused first: {len(t.get('refused') or [])})")
    else:
        print(f"[demo] teaching for {req.get('key')} did not succeed: {t.get('refused')}")
if s.get("graph_store"):
    print(f"[demo] learned graph: revision {s.get('graph_revision')}, adaptive nodes {s.get('adaptive_nodes') or 'none'}"
          f" ({s['graph_store']})")
if s.get("world"):
    print(f"[demo] ground truth: {len(s['world'].get('objects_in_box', []))} objects in the box")
for topic, r in sorted((s.get("topic_rates") or {}).items()):
    print(f"[demo]   {topic:45s} {r['hz']:8.1f} Hz  ({r['messages']} msgs)")
print(f"[demo] summary: {sys.argv[1]}")
sys.exit(0 if s["objects_packed"] == s["objects_total"] else 1)
PYEOF
