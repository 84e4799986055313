"""Process-table helpers for the tests that kill a launcher and check that no child outlives it."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path


def children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (from /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def alive(pid: int) -> bool:
    """Running (not gone, not a zombie nobody reaped)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def command_line(pid: int) -> str:
    """The command line of ``pid`` ('' once it is gone)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def node_pid(launcher: subprocess.Popen, name: str) -> int:
    """The process id of graph node ``name`` (``swimmer_0``, ``flow_solver``) under the launcher."""
    pids = children(launcher.pid)                       # tools/env.sh execs: the launcher itself
    for pid in pids:
        line = command_line(pid)
        if (f"__node:={name}" in line if name.startswith("swimmer_") else name in line):
            return pid
    raise AssertionError(f"no process of node {name} among {[(p, command_line(p)) for p in pids]}")


def threads_state(pid: int) -> str:
    """Each thread of ``pid`` as ``name state wait-channel`` and the main thread's system call
    (from /proc): where a process that should have ended is, without attaching to it."""
    lines = []
    for task in sorted(Path(f"/proc/{pid}/task").glob("[0-9]*"), key=lambda p: int(p.name)):
        try:
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
            name = (task / "comm").read_text().strip()
            wchan = (task / "wchan").read_text().strip() or "-"
        except OSError:
            continue
        lines.append(f"  thread {task.name} {name!r} {fields[0]} {wchan}")
    try:
        lines.append(f"  main thread's syscall: {Path(f'/proc/{pid}/syscall').read_text().split()[0]}")
    except (OSError, IndexError):
        pass
    return "\n".join(lines)


def kill_and_list_survivors(launcher: subprocess.Popen, pids: list[int], grace: float = 40.0) -> list[str]:
    """SIGKILL ``launcher``, wait up to ``grace`` s for ``pids`` to end; SIGKILL those left and
    return them as ``pid (command line)`` followed by their threads' states (:func:`threads_state`)."""
    names = {pid: command_line(pid)[:300] for pid in pids}
    launcher.kill()
    launcher.wait()
    deadline = time.monotonic() + grace
    while time.monotonic() < deadline and any(alive(pid) for pid in pids):
        time.sleep(0.2)
    left = [pid for pid in pids if alive(pid)]
    states = {pid: threads_state(pid) for pid in left}
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    return [f"{pid} ({names[pid]})\n{states[pid]}" for pid in left]


def orphan_traces(folder: Path) -> str:
    """The tracebacks orphans' watchdogs left in the ROS log ``folder`` (``turbswim_ros.lifetime``): ''
    if none (a file without one is an orphan killed by someone else before its watchdog acted)."""
    texts = (path.read_text(errors="replace") for path in sorted(folder.glob("turbswim_orphan_*.txt")))
    return "".join(text for text in texts if "Timeout (" in text)
