"""Everything but the nodes runs without ROS 2.

docs/architecture.md: only ``turbswim_ros/nodes`` talks to ROS; every other
module of the package (``core``, ``io``, ``report``, ``sweep``, ``cli``, the
top-level modules, and any package added later, e.g. ``envs``) is plain
numpy/scipy (and mcap), usable without rclpy. The modules are found by walking
the source tree, so a new package is covered without editing this file. Two
checks per module: its source names no rclpy import (also not inside a
function), and importing it in a fresh interpreter (a fork of one that has
imported only numpy, numba, yaml and mcap) does not load rclpy
transitively.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
PACKAGE_DIR = REPO_ROOT / "turbswim_ros"
ROS_PACKAGES = ("nodes",)
"""The only sub-packages that may import rclpy."""


def ros_free_modules() -> list[tuple[str, Path]]:
    """(dotted module name, file) of every module of the package outside :data:`ROS_PACKAGES`."""
    modules = []
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        inside = path.relative_to(PACKAGE_DIR).parts
        if "__pycache__" in path.parts or (len(inside) > 1 and inside[0] in ROS_PACKAGES):
            continue
        parts = path.relative_to(REPO_ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        modules.append((name, path))
    return modules


MODULES = ros_free_modules()
IDS = [name for name, _ in MODULES]


def rclpy_imports(source: str) -> list[str]:
    """The import statements (and ``importlib``/``__import__`` calls with a literal) naming rclpy."""
    found = []
    for node in ast.walk(ast.parse(source)):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str) \
                and getattr(node.func, "id", getattr(node.func, "attr", "")) in ("__import__", "import_module"):
            names = [node.args[0].value]
        found += [f"line {node.lineno}: {n}" for n in names if n == "rclpy" or n.startswith("rclpy.")]
    return found


def test_the_walk_covers_every_package_but_the_nodes():
    packages = {name.split(".")[1] for name in IDS if name.count(".") >= 1}
    for package in ("core", "io", "report", "sweep", "cli", "topics"):
        assert package in packages, f"turbswim_ros.{package} is missing from the ROS-free modules"
    assert "turbswim_ros" in IDS, "the package's own __init__ must be ROS-free too"
    assert not any(name.startswith("turbswim_ros.nodes") for name in IDS), "nodes/ may use rclpy"


@pytest.mark.parametrize("name,path", MODULES, ids=IDS)
def test_source_has_no_rclpy_import(name, path):
    found = rclpy_imports(path.read_text())
    assert not found, f"{name} imports rclpy ({'; '.join(found)}): the core must run without ROS 2"


PRELOADED = ("numpy", "numba", "yaml", "mcap")
"""Imported once by the checker before it forks (third-party, none of them loads rclpy: checked)."""

RESULT = "@@import-check "
FORK_CHECKER = r"""
import importlib, json, os, sys
for name in sys.argv[1:]:
    importlib.import_module(name)
ros = lambda: sorted(m for m in sys.modules if m == "rclpy" or m.startswith("rclpy."))
print("@@import-check " + json.dumps({"name": "", "ok": not ros(), "rclpy": ros(), "error": ""}), flush=True)
for line in sys.stdin:
    name = line.strip()
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read)
        try:
            importlib.import_module(name)
            out = {"ok": True, "rclpy": ros(), "error": ""}
        except BaseException:
            import traceback
            out = {"ok": False, "rclpy": ros(), "error": traceback.format_exc()[-3000:]}
        os.write(write, json.dumps(out).encode())
        os._exit(0)
    os.close(write)
    data = b""
    while chunk := os.read(read, 65536):
        data += chunk
    os.close(read)
    _, status = os.waitpid(pid, 0)
    out = json.loads(data) if data else {"ok": False, "rclpy": [], "error": f"the import died (status {status})"}
    print("@@import-check " + json.dumps({"name": name, **out}), flush=True)
"""


@pytest.fixture(scope="module")
def import_results() -> dict[str, dict]:
    """Each module imported in a fresh fork of one interpreter that has imported only :data:`PRELOADED`.

    A fork per module gives each import the state of a fresh interpreter without paying the
    interpreter's and numpy/numba's start-up (≈ 1 s) 80 times over; the preloaded libraries are
    checked to leave rclpy out (the first result line, name "").
    """
    result = subprocess.run([sys.executable, "-c", FORK_CHECKER, *PRELOADED], cwd=REPO_ROOT, input="\n".join(IDS),
                            capture_output=True, text=True, timeout=600)
    lines = [json.loads(line[len(RESULT):]) for line in result.stdout.splitlines() if line.startswith(RESULT)]
    assert result.returncode == 0 and lines, f"the import checker failed:\n{result.stderr[-3000:]}"
    assert lines[0]["name"] == "" and lines[0]["ok"], f"the preloaded {PRELOADED} load {lines[0]['rclpy']}"
    return {line["name"]: line for line in lines[1:]}


@pytest.mark.parametrize("name,path", MODULES, ids=IDS)
def test_import_does_not_load_rclpy(name, path, import_results):
    result = import_results[name]
    assert result["ok"], f"{name} does not import on its own:\n{result['error']}"
    assert not result["rclpy"], f"importing {name} loads {result['rclpy']}: the core must run without ROS 2"


HEAVY_AT_FIRST_USE = ("pyfftw", "dask", "scipy.stats")
"""Imported where first used, not at start-up: pyFFTW (whose package import loads ``dask.array`` and
``scipy.fftpack``) and ``scipy.stats`` cost ≈ 2.5 s of every process start on this machine."""

START_UP_CHECK = ("import json, sys; import turbswim_ros.core.engine, turbswim_ros.core.shard, "
                  "turbswim_ros.core.statistics, turbswim_ros.core.survival; "
                  "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in ('pyfftw', 'dask') "
                  "or m == 'scipy.stats' or m.startswith('scipy.stats.'))))")


def test_the_engines_import_leaves_the_heavy_libraries_to_their_first_use():
    result = subprocess.run([sys.executable, "-c", START_UP_CHECK], cwd=REPO_ROOT, capture_output=True,
                            text=True, timeout=180, stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stderr[-3000:]
    loaded = json.loads(result.stdout.strip().splitlines()[-1])
    assert not loaded, f"importing the engine loads {loaded[:8]}: {HEAVY_AT_FIRST_USE} belong to their first use"
