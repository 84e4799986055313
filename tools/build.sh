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

# Several people may build and test in one checkout at once: one build at a
# time (tools/env.sh also waits for a running build before it starts anything).
exec 9>"$ws/.build.lock"
if ! flock -n 9; then
    echo "build.sh: waiting for another build of this checkout to finish" >&2
    flock 9
fi

# The venv is the ROS underlay (quirk 2 of the notes); nothing else is mixed in.
export AMENT_PREFIX_PATH=$venv
export CMAKE_PREFIX_PATH=$venv
export PATH=$venv/bin:$PATH
unset COLCON_PREFIX_PATH PYTHONPATH

cd "$ws"
colcon build --symlink-install --base-paths src \
    --event-handlers console_cohesion- summary+ \
    --cmake-args -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF "$@"

# Executables and modules removed from the sources since the last build must
# not linger in the install (symlink installs never delete anything).
for exe in "$ws/install/turbswim_ros/lib/turbswim_ros"/*; do
    if [ -e "$exe" ] || [ -L "$exe" ]; then
        [ -e "$root/scripts/$(basename "$exe")" ] || rm -f "$exe"
    fi
done
find "$ws/install" -xtype l -delete
