#!/usr/bin/env bash
# Idempotent set-up on Debian 12: Debian's ROS 1 + packages, a venv for the few
# PyPI packages, and a catkin workspace built with catkin_make.
# Quick (seconds) when everything is already in place.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
PY=/usr/bin/python3            # Debian's interpreter (the one with rospy); never rely on PATH
VENV="$ROOT/.venv"
WS="$ROOT/.catkin_ws"

log() { printf '[setup] %s\n' "$*"; }

# 1. Debian packages
mapfile -t PKGS < <(grep -vE '^\s*(#|$)' tools/debian-packages.txt)
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  log "installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# 2. venv (system site packages: Debian's numpy, scipy, rospy, tf2, cv_bridge)
if [ ! -x "$VENV/bin/python" ]; then
  log "creating $VENV from $PY"
  "$PY" -m venv --system-site-packages "$VENV"
fi
REQ_HASH="$(sha256sum requirements.txt | cut -d' ' -f1)"
if [ "$(cat "$VENV/.requirements.sha256" 2>/dev/null)" != "$REQ_HASH" ]; then
  log "installing PyPI requirements into $VENV"
  "$VENV/bin/pip" install -q --disable-pip-version-check -r requirements.txt
  # guard: Debian's numpy must stay the one in use (rospy/tf2/cv_bridge are built against it)
  "$VENV/bin/python" - <<'PYEOF'
import numpy, sys
if not numpy.__file__.startswith("/usr/lib/python3/dist-packages"):
    sys.exit("pip pulled a second numpy into the venv: %s" % numpy.__file__)
PYEOF
  echo "$REQ_HASH" > "$VENV/.requirements.sha256"
fi

# 3. catkin workspace: .catkin_ws/src/smach_recovery -> repo root
# The package dir holds symlinks to the repo's package parts (not one link to the
# repo root, which would put .catkin_ws inside itself and loop rospack/rosrun).
PKG="$WS/src/smach_recovery"
[ -L "$PKG" ] && rm -f "$PKG"
mkdir -p "$PKG"
for item in package.xml CMakeLists.txt setup.py msg srv action scripts launch config src test; do
  [ -L "$PKG/$item" ] || ln -sfn "$ROOT/$item" "$PKG/$item"
done
SRC_HASH="$(cat package.xml CMakeLists.txt setup.py msg/* srv/* action/* 2>/dev/null | sha256sum | cut -d' ' -f1)$(ls scripts test/ros | sha256sum | cut -d' ' -f1)"
if [ ! -f "$WS/devel/setup.bash" ] || [ "$(cat "$WS/.build.sha256" 2>/dev/null)" != "$SRC_HASH" ]; then
  log "building the catkin workspace"
  (cd "$WS" && env PATH="/usr/bin:/bin:$PATH" catkin_make --force-cmake -DPYTHON_EXECUTABLE="$VENV/bin/python" \
       -DCATKIN_ENABLE_TESTING=ON -DCMAKE_BUILD_TYPE=Release > "$WS/build.log" 2>&1) \
    || { tail -40 "$WS/build.log"; echo "[setup] catkin_make failed, full log: $WS/build.log" >&2; exit 1; }
  echo "$SRC_HASH" > "$WS/.build.sha256"
fi
# 4. the physics' compiled step loop (src/smach_recovery/sim/mj_loop.py): built once into the
# user cache; without a compiler the simulator steps in Python (same numbers, slower)
log "$(PYTHONPATH="$ROOT/src" "$VENV/bin/python" -c 'from smach_recovery.sim import mj_loop; mj_loop.load(); print(mj_loop.status())' 2>&1 | tail -1)"
# and the HMM's forward-backward recursion (src/smach_recovery/hmm/cfb.py; numpy loop without it)
log "$(PYTHONPATH="$ROOT/src" "$VENV/bin/python" -c 'from smach_recovery.hmm import cfb; cfb.functions(); print(cfb.status())' 2>&1 | tail -1)"
log "ready (venv: $VENV, workspace: $WS)"
