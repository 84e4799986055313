"""Everything but the nodes runs without ROS 2.

docs/architecture.md: only ``turbswim_ros/nodes`` talks to ROS; every other
module of the package (``core``, ``io``, ``report``, ``sweep``, ``cli``, the
top-level modules, and any package added later, e.g. ``envs``) is plain
numpy/scipy (and mcap), usable without rclpy. The modules are found by walking
the source tree, so a new package is covered without editing this file. Two
checks per module: its source names no rclpy import (also not inside a
function), and importing it in a fresh interpreter does not load rclpy
transitively.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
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


IMPORT_CHECK = ("import importlib, json, sys; importlib.import_module(sys.argv[1]); "
                "print(json.dumps(sorted(m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.'))))")


def import_in_fresh_interpreter(name: str) -> subprocess.CompletedProcess:
    """Import ``name`` from the source tree (cwd first on sys.path) in a new interpreter."""
    return subprocess.run([sys.executable, "-c", IMPORT_CHECK, name], cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=180, stdin=subprocess.DEVNULL)


@pytest.fixture(scope="module")
def import_results() -> dict[str, subprocess.CompletedProcess]:
    """All the imports at once, a few interpreters in parallel (each takes 1-2 s, mostly start-up)."""
    with ThreadPoolExecutor(max_workers=4) as pool:
        return dict(zip(IDS, pool.map(import_in_fresh_interpreter, IDS)))


@pytest.mark.parametrize("name,path", MODULES, ids=IDS)
def test_import_does_not_load_rclpy(name, path, import_results):
    result = import_results[name]
    assert result.returncode == 0, f"{name} does not import on its own:\n{result.stderr[-3000:]}"
    loaded = json.loads(result.stdout.strip().splitlines()[-1])
    assert not loaded, f"importing {name} loads {loaded}: the core must run without ROS 2"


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
