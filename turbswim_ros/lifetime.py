"""A child process's lifetime tied to the process that started it (no ROS import).

``launch_graph`` starts the graph's nodes and ``sweep run`` its point workers
as processes of their own sessions (so a terminal's Ctrl-C reaches them once,
through the launcher). If the launcher is killed without forwarding anything
(``kill -9``, the OOM killer, a CI job cancelled), its children would run on
as orphans: a node waiting for peers that will never come, a point computing
a result no one collects. The launcher names itself in ``TURBSWIM_PARENT_PID``
(:data:`PARENT_ENV`); the child calls :func:`die_with_parent` at start and
gets :data:`PARENT_DEATH_SIGNAL` when the launcher dies (Linux
``PR_SET_PDEATHSIG``), which it handles like a Ctrl-C: it stops at its next
safe point and leaves readable files.

The notice can come more than once. When a multi-threaded launcher dies, the
kernel reparents its children to another live thread of the dying process
first, and sends the parent-death signal again at each thread's exit (in our
trace: SIGTERM twice, 2–6 ms apart, to every node of a SIGKILLed
``launch_graph``). Taken as a user's second Ctrl-C, the repeat interrupted
the learner while it finished its MCAP file, and the log lost its footer
(1 run in 8 under load). The notice therefore has a signal of its own
(SIGHUP: "the process I answer to hung up"), whose handler calls the
child's action once and ignores the repeats; SIGINT and SIGTERM keep their
meaning (a second one from a person escalates).

:func:`guard_exit` is for executables whose work is done: the teardown of
rclpy and DDS runs in C++, where Python's signal handlers never run (an
orphaned swimmer once spun there for minutes with its SIGTERM ignored).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time
from typing import Any, Callable

__all__ = ["EXIT_GUARD_S", "PARENT_DEATH_SIGNAL", "PARENT_ENV", "WATCH_INTERVAL_S", "die_with_parent",
           "guard_exit"]

#: Environment variable by which a launcher tells the processes it starts its process id.
PARENT_ENV = "TURBSWIM_PARENT_PID"
#: Seconds an executable may take to exit once its work is done (then SIGALRM ends it).
EXIT_GUARD_S = 30
#: Seconds between two looks of the parent watch (:func:`die_with_parent`'s second way to the notice).
WATCH_INTERVAL_S = 0.5
#: Seconds the watch leaves the kernel's own notice to arrive before it sends one.
WATCH_GRACE_S = 1.0
#: The signal by which the kernel tells a child that its launcher died (one notice per launcher thread).
PARENT_DEATH_SIGNAL = signal.SIGHUP
_PR_SET_PDEATHSIG = 1


def die_with_parent(on_death: Callable[[], None]) -> bool:
    """Call ``on_death()`` (once) when the launcher named by ``TURBSWIM_PARENT_PID`` dies (Linux only).

    ``on_death`` runs in the main thread's handler of :data:`PARENT_DEATH_SIGNAL`
    at the first notice (it may raise, e.g. ``KeyboardInterrupt``); later
    notices of the same death are ignored. Must be called from the main thread.
    The variable is consumed (removed from this process's environment), so
    processes this one starts do not inherit a launcher that is not theirs.
    Returns whether the request was made. If the launcher is already gone
    (this process was re-parented before asking), the notice comes at once. The
    signal is unblocked here, and a watch thread sends the notice itself should the
    kernel's not come within :data:`WATCH_GRACE_S` of the re-parenting.
    """
    import threading

    expected = os.environ.pop(PARENT_ENV, "")
    if not expected.isdigit() or not sys.platform.startswith("linux"):
        return False
    noticed = threading.Event()

    def notice(signum: int, frame: Any) -> None:
        if not noticed.is_set():
            noticed.set()
            on_death()

    previous = signal.signal(PARENT_DEATH_SIGNAL, notice)
    # A mask inherited from the launcher's thread (signals blocked there survive exec) would hold
    # the notice pending forever.
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {PARENT_DEATH_SIGNAL})
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(PARENT_DEATH_SIGNAL), 0, 0, 0) != 0:
            signal.signal(PARENT_DEATH_SIGNAL, previous)
            return False
    except (OSError, AttributeError):
        signal.signal(PARENT_DEATH_SIGNAL, previous)
        return False
    if os.getppid() != int(expected):
        os.kill(os.getpid(), PARENT_DEATH_SIGNAL)
    _watch_parent(int(expected), noticed)
    return True


def _watch_parent(expected: int, noticed: Any, interval: float = WATCH_INTERVAL_S,
                  grace: float = WATCH_GRACE_S) -> None:
    """A second way to the notice: a daemon thread that, once this process has been re-parented
    away from ``expected`` (the launcher is gone) and no notice was taken within ``grace`` s,
    sends :data:`PARENT_DEATH_SIGNAL` itself. The kernel's notice should come first; a sweep
    point once ran on for 40 s after its worker had died, its notice never seen, so the notice
    no longer rests on the kernel alone. ``noticed``: the :class:`threading.Event` the handler sets.
    """
    import threading

    def watch() -> None:
        while os.getppid() == expected and not noticed.is_set():
            time.sleep(interval)
        if not noticed.wait(grace):
            os.kill(os.getpid(), PARENT_DEATH_SIGNAL)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def guard_exit(seconds: int = EXIT_GUARD_S) -> None:
    """From now on SIGINT/SIGTERM/SIGHUP end the process at once, and SIGALRM ends it after ``seconds``.

    For executables only, after their work is done and their files are closed.
    """
    for signum in (signal.SIGINT, signal.SIGTERM, PARENT_DEATH_SIGNAL, signal.SIGALRM):
        signal.signal(signum, signal.SIG_DFL)
    signal.alarm(int(seconds))
