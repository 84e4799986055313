#!/usr/bin/env bash
# Run a command in the project's built environment: the venv, the ROS 2 prefix
# its wheels install, and the package built in .ws/install (messages,
# executables, ament index).
#
# usage: tools/env.sh COMMAND [ARGS...]
#   e.g. tools/env.sh python -m pytest tests/test_messages.py -q
#        tools/env.sh .ws/install/turbswim_ros/lib/turbswim_ros/flow_probe --help
set -eo pipefail
if [ "$#" -eq 0 ]; then
    echo "usage: tools/env.sh COMMAND [ARGS...]" >&2
    exit 2
fi
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$root/.venv
if [ ! -x "$venv/bin/python" ]; then
    echo "env.sh: $venv does not exist; run 'make setup' first" >&2
    exit 1
fi

export VIRTUAL_ENV=$venv
export PATH=$venv/bin:$PATH
export AMENT_PREFIX_PATH=$venv
export CMAKE_PREFIX_PATH=$venv
unset COLCON_PREFIX_PATH PYTHONHOME
# Do not start in the middle of a build of this checkout (tools/build.sh).
if [ -e "$root/.ws/.build.lock" ]; then
    exec 9<"$root/.ws/.build.lock"
    flock -s 9
    exec 9<&-
fi
if [ -f "$root/.ws/install/setup.bash" ]; then
    # colcon's scripts read unset variables; they are not written for `set -u`.
    # shellcheck disable=SC1091
    . "$root/.ws/install/setup.bash"
fi
exec "$@"
