#!/usr/bin/env bash
# Apply the fixes ROS 2 Kilted PyPI wheels need before CMake can use them
# (../shared/notes/ros2-from-pypi.md, quirk 3), inside the venv only.
#
# The exported CMake targets in <venv>/share/*/cmake/*.cmake name the wheel
# builder's include directories (/opt/python/cp311-cp311/...), which do not
# exist here, so CMake's generate step fails ("includes non-existent path").
# Rewrite them to this interpreter's include directory and numpy's.
# Idempotent: a second run finds nothing to rewrite.
#
# usage: tools/fix_venv.sh [VENV]   (default: .venv beside tools/)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=${1:-$root/.venv}
py=$venv/bin/python

py_include=$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
np_include=$("$py" -c 'import numpy; print(numpy.get_include())')
if [ ! -f "$py_include/Python.h" ]; then
    echo "fix_venv: $py_include/Python.h not found: this Python has no development headers," >&2
    echo "          which rosidl needs to compile the generated Python extension." >&2
    exit 1
fi

builder_py_include=/opt/python/cp311-cp311/include/python3.11
builder_np_include=/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include
mapfile -d '' files < <(grep -rlZ --include='*.cmake' -e "$builder_py_include" -e "$builder_np_include" "$venv/share" || true)
if [ "${#files[@]}" -gt 0 ]; then
    sed -i -e "s#$builder_np_include#$np_include#g" -e "s#$builder_py_include#$py_include#g" "${files[@]}"
fi
echo "fix_venv: rewrote builder include paths in ${#files[@]} CMake file(s) under $venv/share"
