"""The DNS step in a thread of its own (core/flow_thread.py): waited for before anything propagates."""

from __future__ import annotations

import time

import pytest

from turbswim_ros.core.flow_thread import FlowStepper
from turbswim_ros.core.stopwatch import Stopwatch


class SlowFlowSide:
    """A flow side whose step takes ``seconds`` (or raises ``error``)."""

    def __init__(self, seconds: float, error: Exception | None = None) -> None:
        self.seconds, self.error, self.steps = seconds, error, 0

    def advance(self) -> None:
        time.sleep(self.seconds)
        if self.error is not None:
            raise self.error
        self.steps += 1


@pytest.mark.parametrize("threaded", [True, False])
def test_a_ctrl_c_in_the_swimmers_work_propagates_only_after_the_dns_step(threaded):
    """Law: whoever handles the interrupt (finishing the log, a checkpoint) never sees a flow
    mid-step: threaded, the step ends first; serial, it never starts."""
    side, watch = SlowFlowSide(0.3), Stopwatch()
    with pytest.raises(KeyboardInterrupt):
        with FlowStepper(threaded).advancing(side, watch):
            raise KeyboardInterrupt
    assert side.steps == (1 if threaded else 0)


def test_an_error_of_the_dns_step_is_raised_in_the_caller_and_times_are_charged():
    with pytest.raises(FloatingPointError, match="blow-up"):
        with FlowStepper(True).advancing(SlowFlowSide(0.0, FloatingPointError("blow-up")), Stopwatch()):
            pass
    side, watch = SlowFlowSide(0.05), Stopwatch()
    with FlowStepper(True).advancing(side, watch):
        pass
    assert side.steps == 1 and watch.seconds["flow step"] >= 0.04 and watch.seconds["flow wait"] >= 0.02


def test_a_ctrl_c_while_waiting_for_the_dns_step_is_raised_once_the_step_has_ended():
    import os
    import signal
    import threading

    side = SlowFlowSide(0.5)
    timer = threading.Timer(0.1, lambda: os.kill(os.getpid(), signal.SIGINT))
    with pytest.raises(KeyboardInterrupt):
        with FlowStepper(True).advancing(side, Stopwatch()):
            timer.start()                      # the block ends at once: the SIGINT comes during the wait
    assert side.steps == 1, "the interrupt must not cut the wait for the DNS step short"
