"""The shared Q matrix at any recorded simulation time of a run's MCAP log (no rclpy).

Both logs of this package hold the learner's ``QMatrix`` messages on
``/turbswim/q_matrix``, stamped (and logged, ``log_time``) at the simulation
time ``t_n`` of the iteration ``n`` whose update they carry:

* the node graph's ``graph.mcap`` (the learner's own messages): the initial Q
  (version ``v_0``) at ``t_0``, every version with an applied update, every
  ``graph.log_q_interval``-th and the last;
* the in-process engine's ``run.mcap`` (:mod:`turbswim_ros.io.engine_log`):
  the initial Q, then every version with an applied update.

Between two logged versions Q did not change (an iteration without an applied
update changes only the version count), so the Q that held at time ``t`` is
the **last QMatrix message at or before** ``t``: the one with the largest
``(log_time, version)`` among those logged at ``log_time <= t``. At ``t_0``
both the initial Q and iteration 0's update are stamped ``t_0``; the later
version wins, as it does in the run (iteration 1's swimmers act on it).

The log is read with :func:`turbswim_ros.io.mcap_read.read_messages`, so a
damaged file (a run killed mid-write) gives the Q of its readable part, with
:attr:`RecordedQ.recovery` saying what was lost.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from .. import topics
from .mcap_read import RecoveryReport, read_messages
from .records import nanoseconds_from_time

_NS = 1_000_000_000


@dataclass(frozen=True)
class RecordedQ:
    """One logged Q matrix: values, the learner's version and iteration, when, and how the log read."""

    q: np.ndarray                    # (num_states, num_actions) float64, a private copy
    version: int                     # iterations processed when it was published
    step: int                        # iteration n of the last update applied
    log_time_ns: int                 # simulation time t_n in integer ns (= header stamp)
    state_labels: tuple[str, ...]
    action_labels: tuple[str, ...]
    recovery: str = ""               # RecoveryReport.message() of the read ("" when not finished yet)
    complete: bool = True            # the whole log was readable

    @property
    def time(self) -> float:
        """Simulation time of the message [s]."""
        return self.log_time_ns / _NS


def _recorded(decoded: object, log_time_ns: int) -> RecordedQ:
    num_states, num_actions = int(decoded.num_states), int(decoded.num_actions)
    values = np.asarray(decoded.values, dtype=np.float64)
    if values.size != num_states * num_actions:
        raise ValueError(f"a QMatrix message at {log_time_ns} ns holds {values.size} values for "
                         f"{num_states}×{num_actions}")
    return RecordedQ(values.reshape(num_states, num_actions).copy(), int(decoded.version),
                     int(decoded.step), int(log_time_ns), tuple(decoded.state_labels),
                     tuple(decoded.action_labels))


def q_messages(path: str | os.PathLike[str], end_ns: int | None = None,
               report: RecoveryReport | None = None) -> Iterator[RecordedQ]:
    """Every readable QMatrix message of the log (file order), optionally only those logged ``<= end_ns``."""
    for message in read_messages(path, topics.Q_MATRIX, end_ns=end_ns, decode="numpy", report=report):
        yield _recorded(message.decoded, message.log_time_ns)


def time_ns_from_seconds(time: float) -> int:
    """Integer ns of a simulation time on the log's time axis: exactly the header stamp of a
    message stamped ``time`` (:func:`turbswim_ros.io.records.nanoseconds_from_time`)."""
    if not (math.isfinite(time) and time >= 0.0):
        raise ValueError(f"a recorded simulation time must be finite and >= 0, got {time!r}")
    return nanoseconds_from_time(time)


def q_at_time(path: str | os.PathLike[str], time: float | None = None) -> RecordedQ:
    """The Q matrix, version and step in force at simulation time ``time`` [s] of a recorded run.

    ``time`` ``None`` (or ``inf``): the end of the log, i.e. the last Q the
    learner published there. ``ValueError`` if the log holds no QMatrix
    message at or before ``time``; :class:`~turbswim_ros.io.mcap_read.McapError`
    if the file is not one of this package's MCAP logs.
    """
    end_ns = None if time is None or math.isinf(time) else time_ns_from_seconds(time)
    report = RecoveryReport(str(path), 0)
    best: RecordedQ | None = None
    first_ns: int | None = None
    for recorded in q_messages(path, report=report):
        first_ns = recorded.log_time_ns if first_ns is None else min(first_ns, recorded.log_time_ns)
        if end_ns is not None and recorded.log_time_ns > end_ns:
            continue
        if best is None or (recorded.log_time_ns, recorded.version) > (best.log_time_ns, best.version):
            best = recorded
    if best is None:
        where = f"at or before t = {time:g} s" if end_ns is not None else "at all"
        first = f" (the first is at t = {first_ns / _NS:g} s)" if first_ns is not None else ""
        raise ValueError(f"{os.fspath(path)}: no {topics.Q_MATRIX} message recorded {where}{first}; "
                         + report.message())
    return RecordedQ(best.q, best.version, best.step, best.log_time_ns, best.state_labels,
                     best.action_labels, recovery=report.message(), complete=report.ok)


__all__ = ["RecordedQ", "q_at_time", "q_messages", "time_ns_from_seconds"]
