"""What a node accepts from outside: rejection counts, and the learner's checks on logged topics.

No rclpy here (a node passes decoded messages in), so the rules are testable
without ROS.

* :class:`Rejections` counts every message a node refuses, per topic and per
  reason (:func:`reason_of` turns a refusal's text into one of a few fixed
  reasons: ``unreadable``, ``stale``, ``future``, ``duplicate``, ...). The
  counts go into the node's closing line, ``ShardStatus`` and, through the
  learner's log, ``summary.json``.
* :class:`LoggedTopicChecks`: the periodic records that the learner only logs
  (``SwimmerStates``, ``ShardStatus``, ``VorticitySnapshot``,
  ``FlowDiagnostics``) are accepted only at a step the logging policy logs,
  near the learner's own step, once per (shard, step), with the run's
  dimension, shard layout and finite values.
* :class:`ClockMatcher`: a ``/clock`` is logged only when its time is the
  ``t_n`` of the iteration the learner expects next (known from the shards'
  ``StateChanges``), or, after the final iteration, the end time ``t_N``
  within a few steps' worth of time; anything else is refused.

What these checks cannot refuse (docs/protocol.md, threat model): a
well-formed message of the right step sent before the real one.
"""

from __future__ import annotations

import math
import re
from typing import Any, Iterator

import numpy as np

from .graph_io import Rejected

REASONS = ("foreign", "unreadable", "stale", "future", "duplicate", "unexpected", "wrong shard", "wrong size",
           "non-finite", "out of range", "invalid")
"""The reasons a rejection is counted under (the last one catches everything else)."""

_PATTERNS = (
    ("foreign", re.compile(r"foreign publisher", re.I)),
    ("unreadable", re.compile(r"unreadable|deserializ", re.I)),
    ("stale", re.compile(r"\bstale\b", re.I)),
    ("future", re.compile(r"\bfuture\b", re.I)),
    ("duplicate", re.compile(r"second|twice|more than one|already|duplicate", re.I)),
    ("unexpected", re.compile(r"not started|no observation|not logged|\bover\b|unmatched", re.I)),
    ("wrong shard", re.compile(r"shard_id|this shard is|not owned|outside shard|wrong shard", re.I)),
    ("wrong size", re.compile(r"entries, expected|Q is \d|dimension|num_fields|num_swimmers|num_shards"
                              r"|shape", re.I)),
    ("non-finite", re.compile(r"non-finite|not finite|nan|inf", re.I)),
    ("out of range", re.compile(r"outside|not positive|precedes|not unit|population|far outside|beyond"
                                r"|before the run's end|where the run ends|not after", re.I)),
)


def reason_of(text: str) -> str:
    """The counted reason (one of :data:`REASONS`) of a refusal's text."""
    for reason, pattern in _PATTERNS:
        if pattern.search(text):
            return reason
    return "invalid"


class Rejections:
    """Messages a node refused, counted per topic and reason."""

    def __init__(self) -> None:
        self.counts: dict[str, dict[str, int]] = {}
        self.total = 0

    def count(self, topic: str, text: str) -> str:
        """Count one refusal on ``topic`` (its reason from ``text``); return the reason."""
        reason = reason_of(text)
        by_reason = self.counts.setdefault(topic, {})
        by_reason[reason] = by_reason.get(reason, 0) + 1
        self.total += 1
        return reason

    def rows(self) -> Iterator[tuple[str, str, int]]:
        """``(topic, reason, count)`` sorted by topic and reason."""
        for topic in sorted(self.counts):
            for reason in sorted(self.counts[topic]):
                yield topic, reason, self.counts[topic][reason]

    def as_dict(self) -> dict[str, dict[str, int]]:
        return {topic: dict(sorted(reasons.items())) for topic, reasons in sorted(self.counts.items())}

    def text(self) -> str:
        """``topic: reason n, ... | topic: ...`` for a closing line ('none' when nothing was refused)."""
        if not self.total:
            return "none"
        return " | ".join(f"{topic}: " + ", ".join(f"{reason} {n}" for reason, n in sorted(reasons.items()))
                         for topic, reasons in sorted(self.counts.items()))


def rejections_from_status(msg: Any) -> dict[str, dict[str, int]]:
    """``{topic: {reason: n}}`` of a ``ShardStatus`` message (its parallel ``rejected_*`` arrays)."""
    out: dict[str, dict[str, int]] = {}
    for topic, reason, count in zip(msg.rejected_topic, msg.rejected_reason, msg.rejected_count):
        out.setdefault(str(topic), {})[str(reason)] = int(count)
    return out


def rejected_record(parts: dict[str, dict[str, dict[str, int]]]) -> dict[str, int]:
    """Flat ``{"total": n, "<node> <topic> <reason>": n}``: the log's Metadata record
    ``parameters/rejected_messages`` (:data:`turbswim_ros.io.graph_log.REJECTED_RECORD`)."""
    out = {"total": 0}
    for node in sorted(parts):
        for topic in sorted(parts[node]):
            for reason, count in sorted(parts[node][topic].items()):
                out[f"{node} {topic} {reason}"] = int(count)
                out["total"] += int(count)
    return out


# ---------------------------------------------------------------------------- logged topics
BEHIND = 10
"""How many steps behind the learner a periodic record may arrive (the flow is at most two ahead)."""
AHEAD = 3


def _window(step: int, current: int) -> None:
    if step < current - BEHIND:
        raise Rejected(f"stale step {step}; the learner is at step {current}")
    if step > current + AHEAD:
        raise Rejected(f"future step {step}; the learner is at step {current}")


def _length(name: str, values: Any, expected: int) -> None:
    if len(values) != expected:
        raise Rejected(f"{name} has {len(values)} entries, expected {expected}")


def _finite(name: str, values: Any) -> None:
    array = np.asarray(values, dtype=np.float64)
    if array.size and not np.isfinite(array).all():
        raise Rejected(f"{name} holds non-finite values")


class LoggedTopicChecks:
    """Checks on the periodic records the learner logs without using them (module docstring)."""

    def __init__(self, policy: Any, counts: np.ndarray, dim: int) -> None:
        self.policy, self.counts, self.dim = policy, np.asarray(counts), int(dim)
        self.num_shards = len(self.counts)
        self._seen: set[tuple[str, int, int]] = set()

    def _shard(self, msg: Any) -> int:
        shard = int(msg.shard_id)
        if not 0 <= shard < self.num_shards:
            raise Rejected(f"shard_id {shard} outside [0, {self.num_shards - 1}]")
        return shard

    def _once(self, kind: str, step: int, shard: int = 0) -> None:
        key = (kind, step, shard)
        if key in self._seen:
            raise Rejected(f"a second {kind} for step {step}")
        self._seen.add(key)

    def swimmer_states(self, msg: Any, current: int) -> None:
        step, shard = int(msg.step), self._shard(msg)
        if not self.policy.swimmer_states(step):
            raise Rejected(f"step {step} is not logged (graph.swimmer_states_interval)")
        _window(step, current)
        if int(msg.dimension) != self.dim:
            raise Rejected(f"dimension {msg.dimension}, the run has {self.dim}")
        count = 3 * int(self.counts[shard])
        for name in ("swimmer_id", "population", "state", "action"):
            _length(name, getattr(msg, name), count)
        for name in ("position", "direction", "target"):
            _length(name, getattr(msg, name), count * self.dim)
            _finite(name, getattr(msg, name))
        self._once("SwimmerStates", step, shard)

    def shard_status(self, msg: Any, current: int) -> None:
        step, shard = int(msg.step), self._shard(msg)
        _window(step, current)
        if int(msg.num_shards) != self.num_shards or int(msg.num_swimmers) != 3 * int(self.counts[shard]):
            raise Rejected(f"num_shards {msg.num_shards} / num_swimmers {msg.num_swimmers} are not "
                           f"this run's ({self.num_shards} / {3 * int(self.counts[shard])})")
        self._once("ShardStatus", step, shard)

    def snapshot(self, msg: Any, current: int) -> None:
        step = int(msg.step)
        if not self.policy.snapshot(step):
            raise Rejected(f"step {step} is not logged (graph.snapshot_interval)")
        _window(step, current)
        if int(msg.dimension) != self.dim or len(msg.shape) != 2:
            raise Rejected(f"dimension {msg.dimension} / shape {list(msg.shape)} are not a {self.dim}D "
                           "snapshot's")
        _length("data", msg.data, int(np.prod(np.asarray(msg.shape, dtype=np.int64))))
        _finite("data", msg.data)
        self._once("VorticitySnapshot", step)

    def sample_traffic(self, topic: str, msg: Any, current: int) -> None:
        """A logged message of the flow–shard traffic (SampleRequest, FlowSamples, control)."""
        step, shard = int(msg.step), self._shard(msg)
        _window(step, current)
        self._once(topic, step, shard)

    def diagnostics(self, step: int, current: int) -> None:
        if not self.policy.diagnostics(step):
            raise Rejected(f"step {step} is not logged (run.diagnostics_interval)")
        _window(step, current)
        self._once("FlowDiagnostics", step)


class ClockMatcher:
    """Which ``/clock`` messages are the flow solver's: ``t_n`` of the next expected iteration."""

    MAX_PENDING = 1000

    def __init__(self) -> None:
        self.next = 0                              # index of the next /clock to log
        self.times: dict[int, int] = {}            # iteration -> t_n (ns), from StateChanges
        self.pending: dict[int, bytes] = {}        # stamp (ns) -> bytes, not yet matched
        self.final: int | None = None              # the last iteration, once known
        self.max_dt_ns = 0
        self.discarded = 0                         # pending stamps passed over by a match (refused)

    def know(self, step: int, time_ns: int, final: bool) -> None:
        """Iteration ``step`` starts at ``time_ns`` (its StateChanges); ``final`` if it is the last."""
        if step - 1 in self.times:
            self.max_dt_ns = max(self.max_dt_ns, time_ns - self.times[step - 1])
        self.times[step] = time_ns
        if final:
            self.final = step

    def offer(self, stamp_ns: int | None, data: bytes) -> None:
        """A received ``/clock``; kept until it matches (or refused at once)."""
        if stamp_ns is None:
            raise Rejected("unreadable /clock stamp")
        if self.next and self.next - 1 in self.times and stamp_ns <= self.times[self.next - 1]:
            raise Rejected(f"stale /clock at {stamp_ns} ns")
        if stamp_ns in self.pending:
            raise Rejected(f"a second /clock at {stamp_ns} ns")
        self.pending[stamp_ns] = data
        if len(self.pending) > self.MAX_PENDING:          # the real next clock is the smallest stamp
            del self.pending[max(self.pending)]
            raise Rejected("unmatched /clock (too many pending)")

    def leftover(self) -> int:
        """At the end of the run: how many offered clocks never matched (refused); forgets them."""
        count = len(self.pending) + self.discarded
        self.pending.clear()
        self.discarded = 0
        return count

    def matched(self) -> Iterator[tuple[int, bytes]]:
        """``(n, bytes)`` of the clocks now matched, in order; unmatched earlier stamps are discarded."""
        while True:
            if self.next in self.times:
                wanted = self.times[self.next]
                data = self.pending.pop(wanted, None)
                if data is None:
                    return
            elif self.final is not None and self.next == self.final + 1:
                last = self.times[self.final]
                bound = last + 4 * self.max_dt_ns if self.max_dt_ns else math.inf
                later = [s for s in self.pending if last < s <= bound]
                if not later:
                    return
                wanted = min(later)
                data = self.pending.pop(wanted)
            else:
                return
            for stamp in [s for s in self.pending if s < wanted]:
                del self.pending[stamp]
                self.discarded += 1
            yield self.next, data
            self.next += 1


__all__ = ["AHEAD", "BEHIND", "REASONS", "ClockMatcher", "LoggedTopicChecks",
           "Rejections", "reason_of", "rejected_record", "rejections_from_status"]
