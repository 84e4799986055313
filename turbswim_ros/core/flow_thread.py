"""The DNS step of iteration n in a thread of its own, beside the swimmers' work of iteration n.

Within an iteration the flow and the swimmers depend on each other only
through the samples: once the swimmers have sampled u, ω (and ∂u_i/∂x_j) at
X_n from the fields at t_n, the DNS step t_n → t_n + dt_n needs nothing of
theirs, and sensing, the learner's update and the swimmers' advance need
nothing of the flow's. :class:`FlowStepper` therefore starts the DNS step as
soon as the samples are taken and waits for it at the end of the iteration.
The two threads touch disjoint arrays and run the same operations in the same
order as one after the other, so a run is bitwise the same either way
(``tests/test_engine.py``); FFTW and the numba kernels (``nogil``) release the
GIL, so on a machine with a free core the iteration costs about the longer of
the two instead of their sum (``bench/paper_point.py``, docs/performance.md).
``run.flow_thread: false`` steps the flow after the swimmers in the caller's
thread (a machine whose cores are all busy gains nothing from the thread).
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor, wait
from contextlib import contextmanager
from typing import Any, Iterator

from .stopwatch import Stopwatch

__all__ = ["FlowStepper"]


class FlowStepper:
    """Advances a :class:`~.iteration.FlowSide` by its DNS step around a block of the caller's work.

    ``threaded``: the step runs in a worker thread while the block runs (its wall time is charged
    to the stopwatch's ``flow step``, the block's wait for it to ``flow wait``); else after the
    block, in the caller's thread (``flow step``).
    """

    def __init__(self, threaded: bool) -> None:
        self.threaded = bool(threaded)
        self._worker: ThreadPoolExecutor | None = None

    @contextmanager
    def advancing(self, flow_side: Any, stopwatch: Stopwatch) -> Iterator[None]:
        """Advance ``flow_side`` while (threaded) or after the ``with`` block runs.

        Threaded, the step is always waited for before the block's exception (if any)
        propagates, so no DNS step is still running when the caller handles it; an
        exception of the step itself is raised here.
        """
        if not self.threaded:
            yield
            stopwatch.start()
            flow_side.advance()
            stopwatch.lap("flow step")
            return
        if self._worker is None:
            self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="dns-step")
        pending = self._worker.submit(_timed_advance, flow_side)
        try:
            yield
        finally:
            stopwatch.start()
            seconds = _result(pending)
            stopwatch.lap("flow wait")
            stopwatch.add("flow step", seconds)

    def close(self) -> None:
        """Stop the worker thread (a later :meth:`advancing` starts a new one)."""
        if self._worker is not None:
            self._worker.shutdown(wait=True)
            self._worker = None


def _result(pending: Future) -> float:
    """The step's result; a Ctrl-C during the wait is raised only once the step has ended (a few
    ms), so that whoever handles it (finishing a log, saving a checkpoint) never sees a flow in the
    middle of its step."""
    try:
        return pending.result()
    except KeyboardInterrupt:
        while not pending.done():
            try:
                wait([pending])
            except KeyboardInterrupt:
                pass
        raise


def _timed_advance(flow_side: Any) -> float:
    start = time.perf_counter()
    flow_side.advance()
    return time.perf_counter() - start
