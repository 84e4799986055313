#!/usr/bin/env bash
# Build this package with colcon in .ws/, a workspace whose src/ links to the
# repository, against the ROS 2 prefix that the venv's wheels install.
#
# --symlink-install: the installed Python files are links to the sources, so
# editing a module needs no rebuild (adding or removing a file, an executable or
# a message does; the Makefile notices that).
# usage: tools/build.sh [extra colcon build arguments]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$root/.venv
ws=$root/.ws

mkdir -p "$ws/src"
ln -sfn ../.. "$ws/src/turbswim_ros"

# The venv is the ROS underlay (quirk 2 of the notes); nothing else is mixed in.
export AMENT_PREFIX_PATH=$venv
export CMAKE_PREFIX_PATH=$venv
export PATH=$venv/bin:$PATH
unset COLCON_PREFIX_PATH PYTHONPATH

# Executables, messages or modules removed since the last build must not linger.
rm -rf "$ws/install/turbswim_ros/lib/turbswim_ros"
if [ -d "$ws/install" ]; then find "$ws/install" -xtype l -delete; fi

cd "$ws"
colcon build --symlink-install --base-paths src \
    --event-handlers console_cohesion- summary+ \
    --cmake-args -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF "$@"
