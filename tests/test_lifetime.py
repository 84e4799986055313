"""A child's lifetime tied to its launcher: the parent-death notice is taken once, never as a second Ctrl-C.

Law (``turbswim_ros.lifetime``): the kernel sends the parent-death signal at
the exit of the launcher thread that started the child, and again at the exit
of each thread the child is then reparented to. A SIGKILLed ``launch_graph``
sent every node SIGTERM twice; taken as a person's second Ctrl-C it cut the
learner's log short. Here the repeat is made deterministic: the child is
started from a thread that exits first, then the launcher exits.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from turbswim_ros.nodes.runner import StopFlag

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux only")

CHILD = textwrap.dedent("""
    import signal, sys, time
    from turbswim_ros.lifetime import PARENT_DEATH_SIGNAL, die_with_parent

    calls, notices = [], []
    def on_death():
        calls.append(time.monotonic())
    assert die_with_parent(on_death)
    inner = signal.getsignal(PARENT_DEATH_SIGNAL)
    def counting(signum, frame):                 # every notice the kernel sends, before the dedup
        notices.append(signum)
        inner(signum, frame)
    signal.signal(PARENT_DEATH_SIGNAL, counting)
    print("ready", flush=True)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and len(notices) < 2:
        time.sleep(0.01)
    time.sleep(0.2)
    with open(sys.argv[1], "w") as out:
        out.write(f"{len(notices)} {len(calls)}")
""")

LAUNCHER = textwrap.dedent("""
    import os, subprocess, sys, threading, time
    from turbswim_ros.lifetime import PARENT_ENV

    env = dict(os.environ, **{PARENT_ENV: str(os.getpid())})
    def start():                                 # this thread is the child's "parent thread"
        child = subprocess.Popen([sys.executable, "-c", sys.argv[1], sys.argv[2]], env=env,
                                 stdout=subprocess.PIPE, text=True)
        assert child.stdout.readline().strip() == "ready"   # its notice is armed
    worker = threading.Thread(target=start)
    worker.start()
    worker.join()                                # notice 1: the starting thread has exited
    time.sleep(1.0)
    os._exit(0)                                  # notice 2: the launcher itself exits
""")


def orphan_report(launcher: str, child: str, tmp_path) -> str:
    """Run ``launcher`` (which starts ``child`` and exits); the orphaned child's report (bounded)."""
    report = tmp_path / "report.txt"
    done = subprocess.run([sys.executable, "-c", launcher, child, str(report)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not report.exists():
        time.sleep(0.05)
    assert report.exists(), "the orphaned child never reported (it did not notice its launcher's death)"
    time.sleep(0.1)
    return report.read_text()


def test_the_parent_death_notice_repeats_and_is_taken_once(tmp_path):
    notices, calls = map(int, orphan_report(LAUNCHER, CHILD, tmp_path).split())
    assert notices == 2, f"the kernel sent {notices} parent-death notices, expected 2 (thread, then process)"
    assert calls == 1, f"on_death ran {calls} times for one launcher's death"


def test_a_stop_flag_takes_the_launchers_death_once_and_a_persons_second_signal_as_urgent():
    stop = StopFlag()
    stop.parent_died()
    stop.parent_died()                           # repeated notices never raise
    assert stop and stop.signal == signal.SIGHUP
    with pytest.raises(KeyboardInterrupt):        # a person's Ctrl-C on top of the notice: urgent
        stop.handler(signal.SIGINT, None)

    stop = StopFlag()
    stop.handler(signal.SIGINT, None)
    assert stop.signal == signal.SIGINT
    finished = []
    with pytest.raises(KeyboardInterrupt):
        with stop.shielded():                    # the learner finishing its log
            stop.handler(signal.SIGINT, None)    # second Ctrl-C: deferred, not raised here
            finished.append(True)
    assert finished == [True], "a shielded block must run to its end before the second signal acts"


LOST_NOTICE_CHILD = textwrap.dedent("""
    import ctypes, signal, sys, time
    from turbswim_ros.lifetime import PARENT_DEATH_SIGNAL, die_with_parent

    calls = []
    signal.pthread_sigmask(signal.SIG_BLOCK, {PARENT_DEATH_SIGNAL})   # a mask inherited from a launcher
    assert die_with_parent(lambda: calls.append(time.monotonic()))
    ctypes.CDLL(None).prctl(1, 0, 0, 0, 0)        # the kernel's notice lost: PR_SET_PDEATHSIG off
    print("ready", flush=True)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not calls:
        time.sleep(0.01)
    with open(sys.argv[1], "w") as out:
        out.write(f"{len(calls)} {signal.pthread_sigmask(signal.SIG_BLOCK, set()) & {PARENT_DEATH_SIGNAL}}")
""")

PLAIN_LAUNCHER = textwrap.dedent("""
    import os, subprocess, sys
    from turbswim_ros.lifetime import PARENT_ENV

    child = subprocess.Popen([sys.executable, "-c", sys.argv[1], sys.argv[2]],
                             env=dict(os.environ, **{PARENT_ENV: str(os.getpid())}),
                             stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "ready"
    os._exit(0)
""")


def test_the_launchers_death_is_noticed_without_the_kernels_notice_and_through_a_blocked_mask(tmp_path):
    """A sweep point once ran on 40 s after its worker died: the notice no longer rests on the kernel."""
    started = time.monotonic()
    calls, blocked = orphan_report(PLAIN_LAUNCHER, LOST_NOTICE_CHILD, tmp_path).split(maxsplit=1)
    assert calls == "1" and blocked == "set()", (calls, blocked)
    assert time.monotonic() - started < 20


STUCK_CHILD = textwrap.dedent("""
    import sys, threading
    from turbswim_ros import lifetime

    lifetime.ORPHAN_EXIT_S = float(sys.argv[2])
    assert lifetime.die_with_parent(lambda: None)     # the notice is taken, the process never stops
    print("ready", flush=True)
    def stuck_in_teardown():
        lock = threading.Lock()
        lock.acquire()
        lock.acquire()                                # waits forever (as a DDS destructor once did)
    stuck_in_teardown()
""")

ENDING_CHILD = textwrap.dedent("""
    import sys, time
    from turbswim_ros import lifetime

    lifetime.ORPHAN_EXIT_S = float(sys.argv[2])
    stopped = []
    assert lifetime.die_with_parent(lambda: stopped.append(True))
    print("ready", flush=True)
    while not stopped:
        time.sleep(0.01)
    time.sleep(0.2)                                   # closes its files, then ends on its own
""")

WAITING_LAUNCHER = textwrap.dedent("""
    import os, subprocess, sys
    from turbswim_ros.lifetime import PARENT_ENV

    child = subprocess.Popen([sys.executable, "-c", sys.argv[1], "-", sys.argv[2]],
                             env=dict(os.environ, **{PARENT_ENV: str(os.getpid())}),
                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert child.stdout.readline().strip() == "ready"    # (its stderr off ours: run() returns now)
    print(child.pid, flush=True)
    os._exit(0)
""")


def orphan_end(child: str, tmp_path, grace_s: float, monkeypatch) -> tuple[int, float, list]:
    """Orphan ``child`` (its launcher exits once it is ready); its pid, seconds until it was gone
    (inf if not within ``grace_s + 15``) and the trace files left in the ROS log folder."""
    from processes import alive

    logs = tmp_path / "ros_log"
    monkeypatch.setenv("ROS_LOG_DIR", str(logs))
    done = subprocess.run([sys.executable, "-c", WAITING_LAUNCHER, child, str(grace_s)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    pid, started = int(done.stdout.split()[0]), time.monotonic()
    while alive(pid) and time.monotonic() - started < grace_s + 15:
        time.sleep(0.05)
    gone = time.monotonic() - started if not alive(pid) else float("inf")
    if gone == float("inf"):
        os.kill(pid, signal.SIGKILL)
    return pid, gone, sorted(logs.glob("turbswim_orphan_*.txt")) if logs.is_dir() else []


def test_an_orphan_stuck_after_its_notice_is_ended_and_says_where_it_was(tmp_path, monkeypatch):
    """Law: an orphan never lingers past ORPHAN_EXIT_S, wherever it hangs (a CI run once left one
    node of a SIGKILLed graph alive for 40 s); the watchdog's file names the stuck frame."""
    pid, gone, traces = orphan_end(STUCK_CHILD, tmp_path, 2.0, monkeypatch)
    assert gone < 2.0 + 10, "the stuck orphan was not ended by its watchdog"
    assert gone >= 2.0 - 0.5, f"the watchdog ended the orphan after {gone:.1f} s, before its 2 s"
    assert [t.name for t in traces] == [f"turbswim_orphan_{pid}.txt"], traces
    text = traces[0].read_text()
    assert "its launcher died" in text and "Timeout (" in text and "stuck_in_teardown" in text, text


def test_an_orphan_that_ends_on_its_own_leaves_no_trace(tmp_path, monkeypatch):
    pid, gone, traces = orphan_end(ENDING_CHILD, tmp_path, 20.0, monkeypatch)
    assert gone < 10, f"the orphan took {gone:.1f} s to end after its notice"
    assert traces == [], f"an orphan that ended on its own left {[t.read_text() for t in traces]}"


STUCK_IN_C_CHILD = textwrap.dedent("""
    import signal, sys, threading
    from turbswim_ros import lifetime

    lifetime.ORPHAN_EXIT_S = float(sys.argv[2])
    assert lifetime.die_with_parent(lambda: None)
    # The main thread blocks in C with the notice masked there: the signal reaches another
    # thread, whose C handler only flags it; the Python handler (main thread only) never runs,
    # as in a main thread stuck in a DDS call or a wait that retries on EINTR.
    signal.pthread_sigmask(signal.SIG_BLOCK, {lifetime.PARENT_DEATH_SIGNAL})
    print("ready", flush=True)
    def stuck_in_c():
        lock = threading.Lock()
        lock.acquire()
        lock.acquire()
    stuck_in_c()
""")


def test_an_orphan_whose_main_thread_never_takes_the_notice_is_ended_by_its_watchdog(tmp_path, monkeypatch):
    """Law: the way out of an orphan does not rest on its main thread (which alone runs Python's
    signal handlers): the parent watch arms the watchdog itself once the launcher is gone."""
    pid, gone, traces = orphan_end(STUCK_IN_C_CHILD, tmp_path, 2.0, monkeypatch)
    assert gone < 2.0 + 10, "an orphan whose main thread is stuck in C was never ended"
    assert [t.name for t in traces] == [f"turbswim_orphan_{pid}.txt"], traces
    text = traces[0].read_text()
    assert "Timeout (" in text and "stuck_in_c" in text, text


HOLDS_THE_GIL = textwrap.dedent("""
    import ctypes, sys
    from turbswim_ros import lifetime

    assert lifetime.exit_after(60.0, 9)            # re-armed below: one timer, the later time and status
    assert lifetime.exit_after(float(sys.argv[1]), int(sys.argv[2]))
    ctypes.PyDLL(None).sleep(120)                  # a C call that keeps the GIL: no Python runs again
""")


@pytest.mark.parametrize("status", [0, 2])
def test_exit_after_ends_a_process_whose_main_thread_holds_the_gil_with_the_given_status(status):
    """Law: ``exit_after`` needs neither the GIL nor the main thread (rclpy's node destruction can hang
    in Fast DDS holding both); re-arming keeps one timer, with the new time and status."""
    started = time.monotonic()
    done = subprocess.run([sys.executable, "-c", HOLDS_THE_GIL, "0.5", str(status)],
                          capture_output=True, text=True, timeout=60)
    took = time.monotonic() - started
    assert done.returncode == status, (done.returncode, done.stderr)
    assert 0.5 <= took < 20, f"ended after {took:.1f} s, armed for 0.5 s"


ORPHAN_IN_TEARDOWN_CHILD = textwrap.dedent("""
    import ctypes, sys, time
    from turbswim_ros import lifetime

    lifetime.ORPHAN_EXIT_S = 20.0                  # the watchdog alone would end it after 20 s, status 1
    stopped = []
    assert lifetime.die_with_parent(lambda: stopped.append(True))
    print("ready", flush=True)
    while not stopped:
        time.sleep(0.01)
    lifetime.guard_exit(0, teardown_s=float(sys.argv[2]))   # its files are closed: the teardown's clock
    ctypes.PyDLL(None).sleep(120)                  # the teardown hangs in C, the GIL held
""")


def test_an_orphan_whose_teardown_hangs_ends_by_the_teardown_clock_and_leaves_only_its_trace(tmp_path, monkeypatch):
    """Law: once an orphan's files are closed, the teardown's clock replaces the orphan watchdog: it ends
    after ``teardown_s`` (not ORPHAN_EXIT_S) and leaves the teardown trace, no half-written orphan trace."""
    pid, gone, traces = orphan_end(ORPHAN_IN_TEARDOWN_CHILD, tmp_path, 1.0, monkeypatch)
    assert gone < 1.0 + 10, f"the orphan hung in its teardown was ended after {gone:.1f} s (its watchdog's 20 s?)"
    assert traces == [], f"an orphan that ended by its teardown clock left {[t.read_text() for t in traces]}"
    teardown = sorted((tmp_path / "ros_log").glob("turbswim_teardown_*.txt"))
    assert [t.name for t in teardown] == [f"turbswim_teardown_{pid}.txt"], teardown
    assert "ended with status 0" in teardown[0].read_text()
