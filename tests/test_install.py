"""The built install is laid out the way ROS 2 tools look for a package.

``ros2 run turbswim_ros <exe>`` runs ``<prefix>/lib/turbswim_ros/<exe>`` where
``<prefix>`` is ``ament_index_python.get_package_prefix('turbswim_ros')``,
which finds the package through its ament index marker. Every file in
``scripts/`` must be installed there, be executable, and start up with
``--help`` printing a usage text and exiting 0. The ``slow`` test builds the
package afresh with ``colcon build`` (no symlinks) in a new workspace whose
``src/`` links to the repository.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = sorted(p for p in (REPO_ROOT / "scripts").iterdir() if p.is_file() and not p.name.startswith("."))
HELP_TIMEOUT_S = 30  # generous: flow_probe --help takes ~0.5 s, the cli tools a few seconds under load
SCRIPT_RE = re.compile(r"^from turbswim_ros\.(nodes|cli)\.(\w+) import main$", re.MULTILINE)


def test_package_prefix_is_found_through_the_ament_index(ros_built):
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    prefix = Path(get_package_prefix("turbswim_ros"))
    assert prefix.resolve() == ros_built.resolve(), \
        f"get_package_prefix('turbswim_ros') = {prefix}, not the build in {ros_built}"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "turbswim_ros").is_file(), \
        "the ament index marker share/ament_index/resource_index/packages/turbswim_ros is missing"
    assert (Path(get_package_share_directory("turbswim_ros")) / "package.xml").is_file(), \
        "package.xml must be installed in share/turbswim_ros"


def test_interfaces_are_registered_in_the_ament_index(ros_built):
    marker = ros_built / "share" / "ament_index" / "resource_index" / "rosidl_interfaces" / "turbswim_ros"
    assert marker.is_file(), "rosidl_interfaces index entry missing: tools cannot list our messages"
    listed = {Path(line).stem for line in marker.read_text().split() if line.endswith(".msg")}
    expected = {p.stem for p in (REPO_ROOT / "msg").glob("*.msg")}
    assert listed == expected, f"interfaces in the ament index {sorted(listed)} differ from msg/ {sorted(expected)}"


def test_installed_executables_are_exactly_the_scripts(ros_built):
    assert SCRIPTS, "scripts/ holds no executable"
    installed = sorted(p.name for p in (ros_built / "lib" / "turbswim_ros").iterdir())
    assert installed == [p.name for p in SCRIPTS], \
        f"lib/turbswim_ros/ holds {installed}, scripts/ holds {[p.name for p in SCRIPTS]}: rebuild with make setup"


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_script_names_its_module(script):
    match = SCRIPT_RE.search(script.read_text())
    assert match, f"scripts/{script.name} must be 'from turbswim_ros.(nodes|cli).<name> import main' + 'sys.exit(main())'"
    assert match.group(2) == script.name, \
        f"scripts/{script.name} starts turbswim_ros.{match.group(1)}.{match.group(2)}: executable and module names differ"
    assert re.search(r"^sys\.exit\(main\(\)\)$", script.read_text(), re.MULTILINE), \
        f"scripts/{script.name} must end with sys.exit(main()) so that main's exit status is the process's"
    module = REPO_ROOT / "turbswim_ros" / match.group(1) / f"{match.group(2)}.py"
    assert module.is_file(), f"scripts/{script.name} needs {module.relative_to(REPO_ROOT)}"


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_executable_is_installed_and_starts_with_help(ros_built, run_built, script):
    exe = ros_built / "lib" / "turbswim_ros" / script.name
    assert exe.is_file(), f"{script.name} is not installed where 'ros2 run turbswim_ros {script.name}' looks ({exe})"
    assert os.access(exe, os.X_OK), f"{exe} is not executable"
    try:
        result = run_built([exe, "--help"], timeout=HELP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"'{script.name} --help' did not exit within {HELP_TIMEOUT_S} s: it must print its "
                    "usage and exit before starting any node or computation", pytrace=False)
    assert result.returncode == 0, \
        f"'{script.name} --help' exited {result.returncode}:\n{result.stdout}\n{result.stderr}"
    assert re.search(r"^usage:", result.stdout, re.IGNORECASE | re.MULTILINE), \
        f"'{script.name} --help' printed no usage text:\n{result.stdout}"


@pytest.mark.slow
def test_colcon_build_in_a_fresh_workspace(tmp_path):
    """A plain (copying) colcon build from a workspace whose src/ links to the repository."""
    venv = REPO_ROOT / ".venv"
    if not (venv / "bin" / "colcon").is_file():
        pytest.fail("no .venv/bin/colcon: run 'make setup' first", pytrace=False)
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "turbswim_ros").symlink_to(REPO_ROOT, target_is_directory=True)
    # Nothing of the main build may leak in: its paths, and the wheels' bootstrap
    # guard (without it, Python re-executes itself with the venv's libraries).
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "COLCON_PREFIX_PATH", "LD_LIBRARY_PATH", "_ROS_WHEELS_BOOTSTRAP_COMPLETE")}
    env.update(AMENT_PREFIX_PATH=str(venv), CMAKE_PREFIX_PATH=str(venv), PATH=f"{venv}/bin:{env['PATH']}")
    build = subprocess.run([str(venv / "bin" / "colcon"), "build", "--base-paths", "src",
                            "--cmake-args", f"-DPython3_EXECUTABLE={venv}/bin/python", "-DBUILD_TESTING=OFF"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, f"colcon build failed:\n{build.stdout[-4000:]}\n{build.stderr[-4000:]}"
    prefix = tmp_path / "install" / "turbswim_ros"
    for script in SCRIPTS:
        exe = prefix / "lib" / "turbswim_ros" / script.name
        assert exe.is_file() and not exe.is_symlink() and os.access(exe, os.X_OK), \
            f"a copying build must install {script.name} as an executable file in lib/turbswim_ros"
    site = prefix / "lib" / "python3.11" / "site-packages" / "turbswim_ros"
    assert (site / "msg" / "__init__.py").is_file() and (site / "nodes" / "flow_probe.py").is_file(), \
        "the generated turbswim_ros.msg and our Python package must be installed side by side"
    check = subprocess.run(["bash", "-c", f". {tmp_path}/install/setup.bash && python -P -c "
                            "'import turbswim_ros.msg as m, ament_index_python as a; "
                            "print(a.get_package_prefix(\"turbswim_ros\"), m.FlowSamples.__name__)'"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert check.returncode == 0 and check.stdout.split() == [str(prefix), "FlowSamples"], \
        f"the fresh install does not import:\n{check.stdout}\n{check.stderr}"
    shutil.rmtree(tmp_path / "build", ignore_errors=True)
