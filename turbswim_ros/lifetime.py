"""A child process's lifetime tied to the process that started it (no ROS import).

``launch_graph`` starts the graph's nodes and ``sweep run`` its point workers
as processes of their own sessions (so a terminal's Ctrl-C reaches them once,
through the launcher). If the launcher is killed without forwarding anything
(``kill -9``, the OOM killer, a CI job cancelled), its children would run on
as orphans: a node waiting for peers that will never come, a point computing
a result no one collects. The launcher names itself in ``TURBSWIM_PARENT_PID``
(:data:`PARENT_ENV`); the child calls :func:`die_with_parent` at start and
gets a signal of its choice when the launcher dies (Linux
``PR_SET_PDEATHSIG``), which it handles like a Ctrl-C: it stops at its next
safe point and leaves readable files.

:func:`guard_exit` is for executables whose work is done: the teardown of
rclpy and DDS runs in C++, where Python's signal handlers never run (an
orphaned swimmer once spun there for minutes with its SIGTERM ignored).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

__all__ = ["EXIT_GUARD_S", "PARENT_ENV", "die_with_parent", "guard_exit"]

#: Environment variable by which a launcher tells the processes it starts its process id.
PARENT_ENV = "TURBSWIM_PARENT_PID"
#: Seconds an executable may take to exit once its work is done (then SIGALRM ends it).
EXIT_GUARD_S = 30
_PR_SET_PDEATHSIG = 1


def die_with_parent(signum: int = signal.SIGTERM) -> bool:
    """Ask for ``signum`` when the launcher named by ``TURBSWIM_PARENT_PID`` dies (Linux only).

    The variable is consumed (removed from this process's environment), so
    processes this one starts do not inherit a launcher that is not theirs.
    Returns whether the request was made. If the launcher is already gone
    (this process was re-parented before asking), the signal is sent at once.
    """
    expected = os.environ.pop(PARENT_ENV, "")
    if not expected.isdigit() or not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    if os.getppid() != int(expected):
        os.kill(os.getpid(), signum)
    return True


def guard_exit(seconds: int = EXIT_GUARD_S) -> None:
    """From now on SIGINT/SIGTERM end the process at once, and SIGALRM ends it after ``seconds``.

    For executables only, after their work is done and their files are closed.
    """
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGALRM):
        signal.signal(signum, signal.SIG_DFL)
    signal.alarm(int(seconds))
