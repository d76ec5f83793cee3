# Source this to get the project's environment: Debian's ROS, the venv first on
# PATH (so `python3` is the venv's interpreter, built on /usr/bin/python3), the
# catkin devel space, and src/ on PYTHONPATH.
_SR_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export PATH="$_SR_ROOT/.venv/bin:/usr/bin:/bin:$PATH"
case $- in *u*) _SR_NOUNSET=1; set +u ;; *) _SR_NOUNSET=0 ;; esac   # ROS's setup scripts need unset vars
# shellcheck disable=SC1091
source "$_SR_ROOT/.catkin_ws/devel/setup.bash"
[ "$_SR_NOUNSET" = 1 ] && set -u
unset _SR_NOUNSET
export PYTHONPATH="${PYTHONPATH:-}:$_SR_ROOT/src"  # after devel: its relay package holds the generated msgs
export ROS_PYTHON_VERSION=3
unset _SR_ROOT
