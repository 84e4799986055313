"""Where an iteration's wall time goes: seconds per part, accumulated lap by lap (no ROS, no I/O).

:class:`~.engine.Engine` keeps one :class:`Stopwatch` and marks the end of
each part of :meth:`~.engine.Engine.step` (flow step, sampling, sense,
learner, advance, statistics, diagnostics); ``bench/paper_point.py`` reads
it to print the breakdown of the paper preset's iteration. A lap costs one
``perf_counter`` call (≈ 0.1 µs, against ≈ 10 ms per paper iteration), so it
is always on.
"""

from __future__ import annotations

import time

__all__ = ["Stopwatch"]


class Stopwatch:
    """Seconds per named part; :meth:`start` sets the mark, :meth:`lap` charges the time since to a part."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._mark = time.perf_counter()

    def start(self) -> None:
        """Set the mark (the start of an iteration)."""
        self._mark = time.perf_counter()

    def lap(self, part: str) -> None:
        """Charge the time since the mark to ``part``; the mark moves to now."""
        now = time.perf_counter()
        self.seconds[part] = self.seconds.get(part, 0.0) + now - self._mark
        self._mark = now

    def add(self, part: str, seconds: float) -> None:
        """Charge ``seconds`` measured elsewhere (another thread's work) to ``part``; the mark stays."""
        self.seconds[part] = self.seconds.get(part, 0.0) + seconds

    def reset(self) -> None:
        """Forget what was measured (e.g. after a warm-up)."""
        self.seconds = {}
        self.start()
