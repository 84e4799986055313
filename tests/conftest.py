"""Shared test set-up: DDS isolation and processes started in the built environment.

DDS isolation. Every test session gets its own ``ROS_DOMAIN_ID`` (reserved
with a lock file, so concurrent sessions on this machine never share one) and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, set in ``os.environ`` before any
test imports rclpy; subprocesses inherit both. Parallel runs thus never hear
each other's nodes.

Built environment. ROS tests need the package built by ``make setup``
(``.ws/install``: the generated ``turbswim_ros.msg``, the executables, the
ament index). ``make test`` runs pytest inside ``tools/env.sh``; a test that
needs it in-process uses the ``ros_built`` fixture, which fails with a clear
message when the session was started without it. Subprocess helpers
(``run_built``, ``spawn_built``) always start their command through
``tools/env.sh``, so they work either way.
"""

from __future__ import annotations

import fcntl
import os
import pkgutil
import signal
import subprocess
import tempfile
from pathlib import Path
from typing import Callable, Sequence

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
ENV_SCRIPT = REPO_ROOT / "tools" / "env.sh"
INSTALL_PREFIX = REPO_ROOT / ".ws" / "install" / "turbswim_ros"

# Domain ids 1..101: 0 is everyone's default; above 101 the RTPS port
# mapping collides with Linux's ephemeral ports.
_DOMAIN_IDS = range(1, 102)
_domain_lock = None  # kept open for the whole session: the reservation lasts while it is


def _reserve_domain_id() -> int:
    """Pick a ROS_DOMAIN_ID no other live test session on this machine holds.

    A lock file per id under the temp dir is locked with ``flock``; the kernel
    drops the lock when this process exits, so crashed sessions leave nothing
    stale behind. Ids are tried starting from one derived from the pid.
    """
    global _domain_lock
    folder = Path(tempfile.gettempdir()) / "turbswim_ros-domain-ids"
    folder.mkdir(exist_ok=True)
    start = os.getpid() % len(_DOMAIN_IDS)
    for k in range(len(_DOMAIN_IDS)):
        domain_id = _DOMAIN_IDS[(start + k) % len(_DOMAIN_IDS)]
        handle = open(folder / f"{domain_id}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _domain_lock = handle
        return domain_id
    raise RuntimeError("all ROS domain ids 1..101 are held by other test sessions")


if "TURBSWIM_TEST_DOMAIN_ID" not in os.environ:
    os.environ["TURBSWIM_TEST_DOMAIN_ID"] = str(_reserve_domain_id())
os.environ["ROS_DOMAIN_ID"] = os.environ["TURBSWIM_TEST_DOMAIN_ID"]
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; conflicts with the discovery range
# The nodes' ROS log files (and orphans' watchdog traces, turbswim_ros.lifetime) stay out of ~/.ros.
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="turbswim-test-ros-log-"))

# `python -m pytest` puts the working directory first on sys.path, so the source
# tree's `turbswim_ros` (without the generated `msg` module) shadows the built
# one. Join the two into one package, as pkgutil namespaces do, so
# `turbswim_ros.msg` resolves from the build in that case too.
import turbswim_ros  # noqa: E402

turbswim_ros.__path__ = pkgutil.extend_path(turbswim_ros.__path__, "turbswim_ros")


def pytest_report_header(config: pytest.Config) -> list[str]:
    return [f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}"]


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    """Name every node whose teardown (rclpy, DDS) hung in this session: each was ended with the status
    of its work (``turbswim_ros.lifetime.guard_exit``), so no test failed; its trace says where it hung."""
    folder = Path(os.environ["ROS_LOG_DIR"])
    traces = sorted(folder.glob("turbswim_teardown_*.txt")) if folder.is_dir() else []
    if traces:
        terminalreporter.section(f"{len(traces)} node teardown(s) hung, each ended with its work's status")
        for path in traces:
            lines = path.read_text(errors="replace").splitlines()
            terminalreporter.write_line(f"{path}:")
            for line in lines[:24]:
                terminalreporter.write_line(f"  {line}")


def built_environment_present() -> bool:
    """True when this process runs inside the built environment (``tools/env.sh``)."""
    prefixes = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
    return str(INSTALL_PREFIX) in prefixes


@pytest.fixture(scope="session")
def ros_built() -> Path:
    """The install prefix of the built package; fails unless the session runs in the built environment."""
    if not (INSTALL_PREFIX / "share" / "turbswim_ros" / "package.xml").is_file():
        pytest.fail(f"{INSTALL_PREFIX} is missing: run 'make setup' (or 'make test') first", pytrace=False)
    if not built_environment_present():
        pytest.fail("this test needs the built environment: run it as "
                    "'tools/env.sh pytest ...' or through 'make test'", pytrace=False)
    return INSTALL_PREFIX


def _in_env(command: Sequence[str]) -> list[str]:
    return [str(ENV_SCRIPT), *map(str, command)]


@pytest.fixture
def run_built(tmp_path: Path) -> Callable[..., subprocess.CompletedProcess]:
    """``run_built(command, timeout=...)``: run a command in the built environment, output captured.

    The working directory defaults to ``tmp_path``, so that a ``python -c`` or
    ``python -m`` there imports the built ``turbswim_ros``, not the source tree.
    """
    def run(command: Sequence[str], *, timeout: float = 60.0, cwd: Path | None = None,
            env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
        return subprocess.run(_in_env(command), cwd=cwd or tmp_path, env=env or os.environ.copy(),
                              stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=timeout)
    return run


@pytest.fixture
def spawn_built(tmp_path: Path):
    """``spawn_built(command)``: start a command in the built environment; stopped at teardown.

    Returns a ``subprocess.Popen`` with text stdout/stderr pipes. At teardown
    every process still running gets SIGINT (what Ctrl-C sends a ROS node),
    then SIGKILL after 5 s.
    """
    started: list[subprocess.Popen] = []

    def spawn(command: Sequence[str], *, cwd: Path | None = None) -> subprocess.Popen:
        process = subprocess.Popen(_in_env(command), cwd=cwd or tmp_path, env=os.environ.copy(),
                                   stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True)
        started.append(process)
        return process

    yield spawn
    for process in started:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        for stream in (process.stdout, process.stderr):
            if stream is not None:
                stream.close()


@pytest.fixture
def rclpy_context(ros_built: Path):
    """A private, initialised rclpy ``Context`` (shut down at teardown), as ros2cli's tests use."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)

