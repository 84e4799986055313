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

:func:`guard_exit` is for executables whose files are closed: the teardown of
rclpy and DDS runs in C++, where Python's signal handlers never run (an
orphaned swimmer once spun there for minutes with its SIGTERM ignored; DDS
participants are known to hang now and then in their destruction). Past
:data:`TEARDOWN_S` such a process ends with the status its work earned
(:func:`exit_after`: a libc timer thread, which needs neither the GIL nor the
main thread), not with a signal's.

An orphan's whole way out is bounded too (until its files are closed: then
:func:`guard_exit`'s clock takes over): from the notice (or from the moment
the parent watch sees the launcher gone, whichever is first: the watch arms it
itself, so a main thread stuck in a C call, where no Python handler ever runs,
cannot keep it alive) it has :data:`ORPHAN_EXIT_S` to end on its own (a node stops at its next safe point
and closes its files in well under a second); past that a watchdog thread of
the interpreter (``faulthandler``, which needs neither the main thread nor the
GIL) writes every thread's traceback to :func:`orphan_trace_path` and ends the
process with status 1. A CI run once left one node of a SIGKILLed graph alive
for over 40 s; wherever it hung, it can no longer linger, and the file says
where it was.
"""

from __future__ import annotations

import atexit
import ctypes
import faulthandler
import os
import signal
import sys
import threading
import time
from typing import Any, Callable

__all__ = ["EXIT_GUARD_S", "ORPHAN_EXIT_S", "PARENT_DEATH_SIGNAL", "PARENT_ENV", "WATCH_INTERVAL_S",
           "TEARDOWN_S", "die_with_parent", "exit_after", "guard_exit", "orphan_trace_path", "release_orphan_watchdog",
           "teardown_trace_path"]

#: Environment variable by which a launcher tells the processes it starts its process id.
PARENT_ENV = "TURBSWIM_PARENT_PID"
#: Seconds an executable may take to exit once its work is done (then SIGALRM ends it).
EXIT_GUARD_S = 30
#: Seconds rclpy's and DDS's teardown may take once the files are closed; then the process ends with
#: its own status (:func:`exit_after`), well before :data:`EXIT_GUARD_S`'s alarm.
TEARDOWN_S = 10.0
#: Seconds an orphan has, from its launcher's death, to end on its own (then a watchdog ends it, status 1).
ORPHAN_EXIT_S = 25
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
    expected = os.environ.pop(PARENT_ENV, "")
    if not expected.isdigit() or not sys.platform.startswith("linux"):
        return False
    noticed = threading.Event()

    def notice(signum: int, frame: Any) -> None:
        if not noticed.is_set():
            noticed.set()
            _arm_orphan_watchdog()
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
    no longer rests on the kernel alone. The watch also arms the orphan watchdog as soon as it
    sees the launcher gone: the notice's handler runs in the main thread only, between two
    bytecodes, and a main thread blocked in C (a DDS call, a wait that retries on EINTR) would
    never run it (a CI run left two nodes of a SIGKILLed graph alive past 40 s, no trace written).
    ``noticed``: the :class:`threading.Event` the handler sets.
    """

    def watch() -> None:
        while os.getppid() == expected and not noticed.is_set():
            time.sleep(interval)
        _arm_orphan_watchdog()
        if not noticed.wait(grace):
            os.kill(os.getpid(), PARENT_DEATH_SIGNAL)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def orphan_trace_path(pid: int | None = None) -> str:
    """Where an orphan that could not stop within :data:`ORPHAN_EXIT_S` leaves its threads' tracebacks:
    ``turbswim_orphan_<pid>.txt`` in the ROS log folder (``$ROS_LOG_DIR``, else ``$ROS_HOME/log``,
    else ``~/.ros/log``), the place a ROS user looks for what a node left behind."""
    folder = os.environ.get("ROS_LOG_DIR") or os.path.join(
        os.environ.get("ROS_HOME") or os.path.join(os.path.expanduser("~"), ".ros"), "log")
    return os.path.join(folder, f"turbswim_orphan_{os.getpid() if pid is None else pid}.txt")


def teardown_trace_path(pid: int | None = None) -> str:
    """Where a process whose teardown outlasts most of :data:`TEARDOWN_S` leaves its threads' tracebacks
    (:func:`guard_exit`): ``turbswim_teardown_<pid>.txt`` beside :func:`orphan_trace_path`'s file."""
    return os.path.join(os.path.dirname(orphan_trace_path(pid)),
                        f"turbswim_teardown_{os.getpid() if pid is None else pid}.txt")


_orphan_trace: Any = None        # the open trace file while the orphan watchdog is armed
_teardown_trace: Any = None      # the open trace file while guard_exit's teardown watch is armed
# The notice's handler (main thread) and the parent watch both arm it; reentrant, because the
# handler may run in the main thread while that thread is inside release_orphan_watchdog().
_orphan_lock = threading.RLock()
_orphan_released = False         # the process is ending on its own: never arm again


def _arm_orphan_watchdog(seconds: float | None = None) -> None:
    """From the parent-death notice or the parent watch, whichever comes first (once): dump every
    thread's traceback and ``_exit(1)`` after ``seconds`` (default :data:`ORPHAN_EXIT_S`)."""
    with _orphan_lock:
        _arm_orphan_watchdog_once(ORPHAN_EXIT_S if seconds is None else seconds)


def _arm_orphan_watchdog_once(seconds: float) -> None:
    global _orphan_trace
    if _orphan_trace is not None or _orphan_released:
        return
    _orphan_trace = _open_trace(orphan_trace_path(), f"its launcher died at {time.strftime('%Y-%m-%d %H:%M:%S')}; "
                                f"tracebacks below (if any) say where it was when its watchdog ended it, "
                                f"{seconds:g} s later")
    if _orphan_trace is None:
        _orphan_trace = sys.__stderr__          # no log folder: the tracebacks go to stderr (maybe lost)
    faulthandler.dump_traceback_later(seconds, exit=True, file=_orphan_trace)
    atexit.register(release_orphan_watchdog)    # an interpreter that ends on its own leaves no file


def release_orphan_watchdog() -> None:
    """The process ends now on its own: cancel the orphan watchdog and the teardown watch
    (:func:`guard_exit`) and remove their unused trace files (called at the interpreter's exit;
    call it before an ``os._exit``)."""
    global _orphan_released
    with _orphan_lock:
        _orphan_released = True
        _release_orphan_watchdog()


def _release_orphan_watchdog() -> None:
    global _orphan_trace
    _release_teardown_trace()
    _orphan_trace = _discard_trace(_orphan_trace)


def _release_teardown_trace() -> None:
    """The teardown ended (or the orphan watchdog takes over): cancel its watch, remove its unused file."""
    global _teardown_trace
    _teardown_trace = _discard_trace(_teardown_trace)


def _open_trace(path: str, what: str) -> Any:
    """A trace file for ``faulthandler`` at ``path``, headed by this process and ``what`` happened;
    ``None`` where it cannot be written."""
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        trace = open(path, "w", encoding="utf-8")
        trace.write(f"pid {os.getpid()} ({' '.join(sys.argv)[:500]}): {what}\n")
        trace.flush()
    except OSError:
        return None
    return trace


def _discard_trace(trace: Any) -> None:
    """Cancel faulthandler's timer that writes to ``trace`` (if any) and remove the unused file; ``None``."""
    if trace is None:
        return None
    faulthandler.cancel_dump_traceback_later()
    if trace is not sys.__stderr__:
        trace.close()
        try:
            os.unlink(trace.name)
        except OSError:
            pass
    return None


def _watch_teardown(seconds: float, status: int, end_s: float) -> None:
    """Have ``faulthandler`` write every thread's traceback to :func:`teardown_trace_path` if the
    teardown still runs after ``seconds`` (it needs no GIL): a hung teardown ends with its status
    (:func:`exit_after`), and this file is what says it happened and where; removed when the
    process ends on its own. The teardown's clock replaces the orphan watchdog (faulthandler has
    one timer): an orphan whose files are closed ends by it as well, with no orphan trace left
    behind, and the watchdog is never armed again."""
    global _teardown_trace, _orphan_released
    with _orphan_lock:
        _orphan_released = True
        _release_orphan_watchdog()              # the orphan's trace and an earlier teardown's
        _teardown_trace = _open_trace(teardown_trace_path(), (
            f"its work ended with status {status} at {time.strftime('%Y-%m-%d %H:%M:%S')}; its teardown "
            f"(rclpy, DDS) still ran {seconds:g} s later, where the tracebacks below say; it was ended with "
            f"status {status} at {end_s:g} s"))
        if _teardown_trace is None:
            return
        faulthandler.dump_traceback_later(seconds, exit=False, file=_teardown_trace)
        atexit.register(release_orphan_watchdog)   # an interpreter that ends on its own leaves no file


def guard_exit(status: int | None = None, seconds: int | None = None, teardown_s: float | None = None) -> None:
    """From now on SIGINT/SIGTERM end the process at once; with ``status``, the process ends with
    it after ``teardown_s`` (default :data:`TEARDOWN_S`, :func:`exit_after`); SIGALRM ends it
    after ``seconds`` (default :data:`EXIT_GUARD_S`) in any case.

    For executables only, once their files are closed: what remains (rclpy's and
    DDS's teardown) may hang in C++, where no Python handler runs. The parent-death
    notice is ignored from now on (its repeats, one per launcher thread, would
    otherwise end an orphan that is already on its way out). Without ``status`` an
    orphan's watchdog (armed at its notice, :data:`ORPHAN_EXIT_S`) keeps running beside
    the alarm; with it the teardown's clock replaces the watchdog. Calling it again
    re-arms the clocks.

    A node whose work is done and whose files are closed must not fail because its
    teardown hung: a CI run had a swimmer end by the alarm (status -14) after it had
    said "done", its main thread in rclpy's ``destroy_node`` (which holds the GIL while
    Fast DDS deletes the node), and an orphan of another graph ended by its watchdog
    there. :func:`exit_after` ends such a process with its own status instead, and its
    threads' tracebacks at 80 % of ``teardown_s`` go to :func:`teardown_trace_path` (removed
    if the process ends before); the alarm stays as the last resort where no libc timer can
    be armed.
    """
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGALRM):
        signal.signal(signum, signal.SIG_DFL)
    signal.signal(PARENT_DEATH_SIGNAL, signal.SIG_IGN)
    if status is not None:
        teardown_s = TEARDOWN_S if teardown_s is None else teardown_s
        if exit_after(teardown_s, status):
            _watch_teardown(0.8 * teardown_s, status, teardown_s)
    signal.alarm(int(EXIT_GUARD_S if seconds is None else seconds))


class _Sigevent(ctypes.Structure):
    """``struct sigevent`` of glibc on 64-bit Linux (64 bytes), with ``SIGEV_THREAD``'s two fields."""
    _fields_ = [("sigev_value", ctypes.c_void_p), ("sigev_signo", ctypes.c_int), ("sigev_notify", ctypes.c_int),
                ("sigev_notify_function", ctypes.c_void_p), ("sigev_notify_attributes", ctypes.c_void_p),
                ("_pad", ctypes.c_int * 8)]


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


_SIGEV_THREAD = 2
_CLOCK_MONOTONIC = 1
_exit_timer: Any = None          # the timer_t of exit_after, once created (re-armed, never a second one)


def exit_after(seconds: float, status: int) -> bool:
    """End the process with ``status`` (``_exit``) after ``seconds``, whatever its threads are doing.

    The clock is a POSIX timer whose expiry runs libc's ``_exit(status)`` in a thread of
    libc's own (``timer_create`` with ``SIGEV_THREAD``, the status passed as the timer's
    ``sigval``): no Python code runs, so neither the GIL nor the main thread is needed. A
    main thread stuck in a C call that holds the GIL (rclpy's node destruction in Fast DDS)
    defeats Python's signal handlers, threads and ``faulthandler`` alike (the last can only
    ``_exit(1)``); this keeps the status the node earned. Streams are flushed first (``_exit``
    flushes nothing). Linux/glibc on a 64-bit machine only; returns whether the timer is armed.
    Calling it again re-arms the one timer with the new time and status.
    """
    global _exit_timer
    if not sys.platform.startswith("linux") or ctypes.sizeof(ctypes.c_void_p) != 8:
        return False
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:
            pass
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if _exit_timer is not None:
            libc.timer_delete(_exit_timer)
            _exit_timer = None
        event = _Sigevent(sigev_value=int(status) & 0xFF, sigev_notify=_SIGEV_THREAD,
                          sigev_notify_function=ctypes.cast(libc._exit, ctypes.c_void_p).value)
        timer = ctypes.c_void_p()
        if libc.timer_create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
            return False
        whole = int(seconds)
        when = _Itimerspec(it_value=_Timespec(whole, max(int((seconds - whole) * 1e9), 0 if whole else 1)))
        if libc.timer_settime(timer, 0, ctypes.byref(when), None) != 0:
            libc.timer_delete(timer)
            return False
    except (OSError, AttributeError):
        return False
    _exit_timer = timer
    return True
