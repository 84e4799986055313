#!/usr/bin/env bash
# Create the project's virtual environment and install the pinned packages.
#
# usage: tools/make_venv.sh [VENV]   (default: .venv beside tools/)
# The ROS 2 Kilted wheels are built for CPython 3.11: PYTHON (default: the
# first of python3.11, python3 on PATH) must be a 3.11 interpreter.
# Nothing is installed outside VENV; nothing needs root.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=${1:-$root/.venv}

if [ ! -x "$venv/bin/python" ]; then
    python=${PYTHON:-}
    if [ -z "$python" ]; then
        for candidate in python3.11 python3; do
            if command -v "$candidate" >/dev/null 2>&1; then python=$candidate; break; fi
        done
    fi
    version=$("$python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
    if [ "$version" != "3.11" ]; then
        echo "make_venv: $python is Python $version; the ROS 2 Kilted wheels need CPython 3.11 (set PYTHON=...)" >&2
        exit 1
    fi
    echo "make_venv: creating $venv with $python ($version)"
    "$python" -m venv "$venv"
fi
# (The filter drops pip's notes about this machine's local indexes lacking a package.)
"$venv/bin/python" -m pip install --quiet \
    -r "$root/requirements/ros2-kilted.txt" -c "$root/requirements/constraints.txt" 2>&1 \
    | { grep -v "^WARNING: Location 'file://.*' is ignored: it is neither a file nor a directory.$" || true; }
echo "make_venv: $venv has the packages of requirements/ros2-kilted.txt"
