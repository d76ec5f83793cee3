#!/usr/bin/env bash
# Build an install space (`catkin_make install`, its own workspace .catkin_ws_install/)
# and check it stands on its own, in a clean environment (no repo src/ on PYTHONPATH,
# no devel space):
#   1. every module of every subpackage imports, from under the install prefix;
#   2. `roslaunch smach_recovery mock_baxter.launch` runs the installed node on a
#      private ROS master and /mock_baxter/world_summary + the endpoint_state topic come up.
# Usage: tools/check_install.sh            — exits non-zero with a message on any failure.
# Env:   SR_INSTALL_CHECK_PORT (default 11599), the private master's port.
# On a re-run with no package file changed the build is skipped (a second); the launch takes ~20 s.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
PY="$ROOT/.venv/bin/python"       # the project's interpreter (tools/setup.sh); never rely on PATH
IWS="$ROOT/.catkin_ws_install"
PREFIX="$IWS/install"
PORT="${SR_INSTALL_CHECK_PORT:-11599}"
# The installed nodes start with `#!/usr/bin/env python3` (catkin_install_python keeps `env`), so PATH
# picks their interpreter: the venv's first (it is /usr/bin/python3 + Debian's site packages + the
# PyPI smach and movement-primitives), then Debian's ROS tools; no pyenv, no repo src/, no devel space.
CLEAN_PATH="$ROOT/.venv/bin:/usr/bin:/bin"

log() { printf '[install] %s\n' "$*"; }
die() { printf '[install] FAILED: %s\n' "$*" >&2; exit 1; }

[ -x "$PY" ] || die "$PY missing: run tools/setup.sh first"
mkdir -p "$IWS"
exec 9>"$IWS/.lock"
flock -n 9 || die "another tools/check_install.sh is running on $IWS"

# 1. the workspace: .catkin_ws_install/src/smach_recovery holds symlinks to the package parts
#    (the same layout as tools/setup.sh's .catkin_ws), except package.xml: catkin installs it
#    with install(FILES), which would copy a symlink as a symlink into the repository.
PKG="$IWS/src/smach_recovery"
mkdir -p "$PKG"
for item in CMakeLists.txt setup.py msg srv action scripts launch config src test; do
  [ -L "$PKG/$item" ] || ln -sfn "$ROOT/$item" "$PKG/$item"
done
[ ! -L "$PKG/package.xml" ] || rm -f "$PKG/package.xml"
cmp -s package.xml "$PKG/package.xml" || cp package.xml "$PKG/package.xml"

# 2. build + install, skipped when nothing that is installed changed
SRC_HASH="$( { find package.xml CMakeLists.txt setup.py msg srv action scripts launch config src \
                 -type f ! -name '*.pyc' ! -path '*/__pycache__/*' -print0 | sort -z | xargs -0 sha256sum;
               echo "$PY"; } | sha256sum | cut -d' ' -f1)"
if [ ! -f "$PREFIX/setup.bash" ] || [ "$(cat "$IWS/.install.sha256" 2>/dev/null)" != "$SRC_HASH" ]; then
  log "building the install space in $PREFIX"
  rm -rf "$PREFIX" "$IWS/.install.sha256"   # the install space holds exactly what the tree installs now
  # a clean environment: no devel space on CMAKE_PREFIX_PATH, so install/setup.bash chains to nothing of ours
  if ! (cd "$IWS" && env -i HOME="$HOME" PATH="/usr/bin:/bin" LANG=C.UTF-8 \
          catkin_make install -DPYTHON_EXECUTABLE="$PY" -DCATKIN_ENABLE_TESTING=OFF \
          -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX="$PREFIX" > "$IWS/build.log" 2>&1); then
    tail -40 "$IWS/build.log" >&2
    die "catkin_make install failed, full log: $IWS/build.log"
  fi
  echo "$SRC_HASH" > "$IWS/.install.sha256"
else
  log "install space up to date ($PREFIX)"
fi

# 3. the checks, in a clean environment with only the install space sourced
LOGS="$(mktemp -d "${TMPDIR:-/tmp}/sr_install_check.XXXXXX")"
# roslaunch runs in its own process group ($LAUNCH_PID, set -m below; $! is the subshell running
# in_install, roslaunch its child): SIGINT to the group is roslaunch's Ctrl-C (a background job
# without job control would ignore SIGINT).  Last resort: SIGKILL to the group and to the processes
# roslaunch started (master, nodes: their own sessions; found by this run's unique log dir).
stop_launch() {
  kill -INT -- "-$LAUNCH_PID" 2>/dev/null || return 0
  for _ in $(seq 1 50); do kill -0 "$LAUNCH_PID" 2>/dev/null || return 0; sleep 0.5; done
  kill -KILL -- "-$LAUNCH_PID" 2>/dev/null || true
  for pid in $(ps -eo pid=,args= | awk -v d="__log:=$LOGS/" 'index($0, d) {print $1}'); do
    kill -KILL "$pid" 2>/dev/null || true
  done
  return 1
}
cleanup() {
  if [ -n "${LAUNCH_PID:-}" ]; then stop_launch || true; fi
  [ -n "${SR_INSTALL_CHECK_KEEP_LOGS:-}" ] && echo "[install] logs kept in $LOGS" || rm -rf "$LOGS"
}
trap cleanup EXIT

# run "$@" with only Debian's ROS, the venv's interpreter and the install space: env -i drops
# the caller's PYTHONPATH, devel space, ROS_* and PATH (pyenv)
in_install() {
  env -i HOME="$HOME" PATH="$CLEAN_PATH" LANG=C.UTF-8 ROS_PYTHON_VERSION=3 \
      ROS_MASTER_URI="http://localhost:$PORT" ROS_HOME="$LOGS" ROS_LOG_DIR="$LOGS/log" \
      SR_ROOT="$ROOT" SR_PREFIX="$PREFIX" SR_PY="$PY" \
      bash --noprofile --norc -c 'set +u; source "$SR_PREFIX/setup.bash"; set -u; exec "$@"' in_install "$@"
}

# nothing installed may point back into the source tree (a symlinked workspace installs symlinks as such)
links="$(find "$PREFIX" -type l -lname '/*' ! -lname "$PREFIX/*" -printf '%p -> %l\n')"
[ -z "$links" ] || die "the install space links out of $PREFIX:
$links"

log "importing every module from the install space"
in_install "$PY" - <<'PYEOF' || die "an import from the install space failed (see above)"
import importlib, os, pkgutil, sys

root, prefix = os.path.realpath(os.environ["SR_ROOT"]), os.path.realpath(os.environ["SR_PREFIX"])
venv = os.path.realpath(sys.prefix)       # the interpreter's own environment (.venv may live in the repo)
for entry in sys.path:
    real = os.path.realpath(entry) if entry else ""
    if (real.startswith(root + os.sep) and not real.startswith(prefix)
            and not (real == venv or real.startswith(venv + os.sep))):
        sys.exit(f"sys.path holds {entry}, inside the repository but not the install space")
# the subpackages the source tree has: each must be installed
src = os.path.join(root, "src")
expected = sorted(os.path.relpath(d, src).replace(os.sep, ".")
                  for d, _, files in os.walk(src) if "__init__.py" in files)
expected += ["smach_recovery.msg", "smach_recovery.srv"]   # generated by generate_messages()
bad = []
for name in expected:
    try:
        mod = importlib.import_module(name)
    except Exception as exc:   # report every failure, not only the first
        bad.append(f"{name}: {type(exc).__name__}: {exc}")
        continue
    if not os.path.realpath(mod.__file__).startswith(prefix + os.sep):
        bad.append(f"{name} imported from {mod.__file__}, not from under {prefix}")
    for info in pkgutil.iter_modules(mod.__path__, name + "."):
        if info.ispkg or info.name.endswith(".__main__"):   # packages: in `expected`; __main__ runs the CLI
            continue
        try:
            sub = importlib.import_module(info.name)
        except Exception as exc:
            bad.append(f"{info.name}: {type(exc).__name__}: {exc}")
            continue
        if not os.path.realpath(sub.__file__).startswith(prefix + os.sep):
            bad.append(f"{info.name} imported from {sub.__file__}, not from under {prefix}")
from smach_recovery.config import default_config_path
for cfg in ("mock_baxter.yaml", "task.yaml"):
    path = default_config_path(cfg)
    if not (os.path.isfile(path) and os.path.realpath(path).startswith(prefix + os.sep)):
        bad.append(f"default_config_path({cfg!r}) = {path}: not a file under {prefix}")
if bad:
    sys.exit("install space incomplete:\n  " + "\n  ".join(bad))
print(f"[install] {len(expected)} packages and their modules import from {prefix}")
PYEOF

log "roslaunch smach_recovery mock_baxter.launch on a private master (port $PORT)"
"$PY" -c "import socket,sys; s=socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1); s.bind(('127.0.0.1', $PORT))" \
  2>/dev/null || die "port $PORT is in use: set SR_INSTALL_CHECK_PORT to a free port"
# no master runs on $PORT (checked above), so roslaunch -p starts its own there; `exec` in
# in_install makes $! roslaunch itself
set -m
in_install roslaunch -p "$PORT" smach_recovery mock_baxter.launch > "$LOGS/roslaunch.out" 2>&1 &
LAUNCH_PID=$!
set +m
up=""
for _ in $(seq 1 120); do
  kill -0 "$LAUNCH_PID" 2>/dev/null || { cat "$LOGS/roslaunch.out" >&2; die "roslaunch exited early"; }
  if in_install timeout 10 rosservice call /mock_baxter/world_summary > "$LOGS/summary.out" 2>&1; then
    up=1; break
  fi
  sleep 0.5
done
[ -n "$up" ] || { cat "$LOGS/roslaunch.out" >&2; die "/mock_baxter/world_summary did not come up in 60 s"; }
in_install timeout 20 rostopic echo -n1 /robot/limb/right/endpoint_state > "$LOGS/endpoint.out" 2>&1 \
  || { cat "$LOGS/endpoint.out" >&2; die "no message on /robot/limb/right/endpoint_state in 20 s"; }
node_cmd="$(ps -eo args= | grep -F "$PREFIX/lib/smach_recovery/mock_baxter" | grep -v grep || true)"
[ -n "$node_cmd" ] || { ps -eo pid,args= | grep mock_baxter >&2; die "the mock_baxter process is not the installed $PREFIX/lib/smach_recovery/mock_baxter"; }
cfg="$(in_install rosparam get /mock_baxter/config)"
case "$cfg" in "$PREFIX"/share/smach_recovery/config/*) ;; *) die "/mock_baxter/config is $cfg, not under $PREFIX/share";; esac
log "mock_baxter from the install space is up (world_summary answered, endpoint_state published)"
t0=$SECONDS
stop_launch || { LAUNCH_PID=""; cat "$LOGS/roslaunch.out" >&2; die "roslaunch did not shut down within 25 s of SIGINT (killed)"; }
LAUNCH_PID=""
log "PASSED (roslaunch shut down in $(( SECONDS - t0 )) s)"
