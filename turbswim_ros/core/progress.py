"""Progress lines of a run while it trains: simulated time, arrivals, recent ⟨T⟩ of both populations.

The in-process engine and the graph's learner node print the same line from a
:class:`RunProgress` snapshot of what they know (no engine needed: the learner
knows only the reference statistics, the iteration and the arrivals it logged).
"""

from __future__ import annotations

import sys
import time as wallclock
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from .statistics import MASTER, NAIVE, ArrivalLog

__all__ = ["ProgressPrinter", "RunProgress", "recent_mean"]


@dataclass(frozen=True)
class RunProgress:
    """Where a run stands: iteration, simulated time since its start, τ_Ω, arrivals so far."""

    step: int
    time: float
    start_time: float
    tau_omega: float
    duration: float          # of the whole run, in τ_Ω
    arrivals: ArrivalLog


def recent_mean(arrivals: ArrivalLog, population: int, now: float, window: float) -> tuple[float, int]:
    """Mean travel time of ``population``'s arrivals in ``[now − window, now]``, and their number."""
    if not len(arrivals):
        return float("nan"), 0
    mask = (arrivals.population == population) & (arrivals.arrival_time >= now - window)
    return (float(arrivals.travel_time[mask].mean()) if mask.any() else float("nan")), int(mask.sum())


class ProgressPrinter:
    """One line per call: t/τ_Ω of the total, iteration rate, arrivals, ⟨T⟩ of the last 10 τ_Ω."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.started = wallclock.perf_counter()

    def __call__(self, progress: RunProgress) -> None:
        tau = progress.tau_omega
        if not np.isfinite(tau):
            return
        elapsed = (progress.time - progress.start_time) / tau
        smart, n_smart = recent_mean(progress.arrivals, MASTER, progress.time, 10 * tau)
        naive, n_naive = recent_mean(progress.arrivals, NAIVE, progress.time, 10 * tau)
        rate = progress.step / max(wallclock.perf_counter() - self.started, 1e-9)
        print(f"t = {elapsed:7.1f}/{progress.duration:g} τ_Ω  step {progress.step:7d} ({rate:5.0f}/s)  "
              f"arrivals {len(progress.arrivals):6d}  ⟨T⟩/τ_Ω last 10 τ_Ω: smart {smart / tau:6.2f} "
              f"({n_smart}), naive {naive / tau:6.2f} ({n_naive})", file=self.stream, flush=True)
