"""One iteration of a run, written once: what the flow owner, the shards and the learner do, in order.

The in-process engine (:mod:`.engine`) and the three nodes of the ROS 2 graph
(``flow_solver``, ``swimmer``, ``learner``) call these objects; the nodes only
carry their inputs and outputs through topics. Iteration ``n``:

1. **flow side** (:class:`FlowSide`): :meth:`FlowSide.begin` announces
   ``(n, t_n, dt_n, final)``; ``dt_n`` is the CFL step of the flow at ``t_n``
   and ``final`` is :meth:`RunClock.is_final`; :meth:`FlowSide.sample` gives
   ``u`` and ``ω`` at the positions each shard asked for (``X_n``);
2. **shards** (:class:`~.shard.SwimmerShard`): ``sense(samples, n, t_n, dt_n, Q)``
   with the Q matrix of the iterations ``< n``; each shard's output becomes a
   :class:`ShardReport` (its state changes, how many arrivals it had, ``final``)
   and, where it had any, an :class:`~.shard.Arrivals` batch;
3. **learner side** (:class:`LearnerSide`): once every shard's report of
   iteration ``n`` is in, the state changes are joined sorted by swimmer id
   and :meth:`~.learner.Learner.process` arbitrates and applies the update
   (Q version ``v_0 + n + 1``); the arrivals of the iteration are merged in
   the order (population, swimmer id) once every announced batch is in
   (:class:`ArrivalJoiner`; in the graph they may come late or out of order);
4. **shards** ``advance(dt_n)``; **flow side** :meth:`FlowSide.advance` steps the
   DNS to ``t_{n+1}`` and computes ``dt_{n+1}``.

Steps 3 and 4 are independent (the shards need iteration ``n``'s Q only at
``n + 1``), which is what lets the graph overlap them. Nothing here imports
rclpy; ``docs/architecture.md`` points here as the one definition of the order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from .learner import Learner
from .qlearning import StateChanges
from .shard import Arrivals

__all__ = ["ArrivalJoiner", "FlowSide", "HeldFields", "IterationResult", "IterationStart", "LearnerSide",
           "ProtocolError", "RunClock", "ShardReport", "merge_arrivals", "reference_scales", "reward_bound"]


class ProtocolError(ValueError):
    """An input that breaks the order of an iteration (wrong step, a second report, a bad count)."""


def reference_scales(flow: Any) -> tuple[float, float, float]:
    """``(u_rms, ω_rms, τ_Ω = 1/ω_rms)`` that set V_s, B and ω₀: the flow's reference statistics
    (time averages of its spin-up, or its instantaneous values when none were measured)."""
    stats = flow.reference_statistics
    u_rms, omega_rms = float(stats["u_rms"]), float(stats["omega_rms"])
    return u_rms, omega_rms, 1.0 / omega_rms


@dataclass(frozen=True)
class RunClock:
    """When a run ends: the first iteration with ``t_n + dt_n >= end_time``, or the ``max_steps``-th."""

    end_time: float
    max_steps: int = 0

    def is_final(self, step: int, time: float, dt: float) -> bool:
        """Whether iteration ``step`` (from ``time`` over ``dt``) is the run's last."""
        return time + dt >= self.end_time or (self.max_steps > 0 and step + 1 == self.max_steps)

    def check_final(self, step: int, time: float, final: bool, dt_max: float) -> None:
        """:class:`ProtocolError` unless ``final`` can be :meth:`is_final` for some ``0 < dt <= dt_max``
        (the learner checks a shard's claim without knowing ``dt``)."""
        last_step = self.max_steps > 0 and step + 1 == self.max_steps
        if final and not (last_step or time + dt_max >= self.end_time):
            raise ProtocolError(f"final at step {step}, t = {time:.6g}, before the run's end "
                                f"(t_end = {self.end_time:.6g}, dt <= {dt_max:g})")
        if not final and (last_step or time >= self.end_time):
            raise ProtocolError(f"not final at step {step}, t = {time:.6g}, where the run ends "
                                f"(t_end = {self.end_time:.6g}, max_steps = {self.max_steps})")


def reward_bound(dim: int, length: float) -> float:
    """The largest |R^AD| = | |X^Sl − X^T| − |X − X^T| | of one state change: both distances are
    minimum-image distances in a periodic box, at most ``(L/2)·√dim``."""
    return 0.5 * length * math.sqrt(dim)


@dataclass(frozen=True)
class IterationStart:
    """What the flow side announces at the start of iteration ``step``."""

    step: int
    time: float
    dt: float
    final: bool


class FlowSide:
    """The flow owner's part of an iteration: announce ``(t_n, dt_n, final)``, sample, advance."""

    def __init__(self, flow: Any, clock: RunClock, step: int = 0, *, gradient: bool = False,
                 threads: int = 1) -> None:
        """``gradient``: samples also carry ∂u_i/∂x_j (for controllers that need it, e.g. surfing);
        ``threads``: numba threads of the sampling (``run.swimmer_threads``, the same samples)."""
        self.flow, self.clock, self.step, self.gradient = flow, clock, step, gradient
        self.threads = threads
        self.dt = flow.cfl_dt()
        self.current: IterationStart | None = None

    def begin(self) -> IterationStart:
        """Iteration ``step`` at the flow's current time (``dt`` = its CFL step there)."""
        time = self.flow.time
        self.current = IterationStart(self.step, time, self.dt, self.clock.is_final(self.step, time, self.dt))
        return self.current

    def sample(self, positions: np.ndarray) -> np.ndarray:
        """``u`` and ``ω`` at ``positions`` (columns of :meth:`~.flow.Flow.sample`) at ``t_n``, then
        ``∂u_i/∂x_j`` (row-major, dim² columns) when asked (:func:`~.shard.sample_width`)."""
        return self._fields(copy=False).sample(positions)

    def hold(self) -> "HeldFields":
        """The fields the samples of the current iteration come from, copied (:class:`HeldFields`):
        the DNS may then step on to ``t_{n+1}`` before the positions of ``X_n`` arrive."""
        return self._fields(copy=True)

    def _fields(self, copy: bool) -> "HeldFields":
        """The flow's sampling fields at its current time (and its velocity gradient when the
        samples carry it): views of its buffers, valid until its next step, or copies."""
        take = np.array if copy else np.asarray
        fields = take(self.flow.sampling_fields())
        gradient = take(self.flow.velocity_gradient_fields()) if self.gradient else None
        return HeldFields(fields, gradient, float(self.flow.length), self.threads)

    def advance(self) -> None:
        """Step the DNS by ``dt_n``; unless that was the last iteration, compute ``dt_{n+1}``."""
        if self.current is None or self.current.step != self.step:
            raise ProtocolError(f"advance before begin of iteration {self.step}")
        self.flow.step(self.current.dt)
        self.step += 1
        if not self.current.final:
            self.dt = self.flow.cfl_dt()

    def follow(self, leader: "FlowSide") -> None:
        """End iteration ``step`` on a flow that ``leader`` (same flow, same iteration) has just advanced.

        What :meth:`advance` does, without stepping the DNS again: the flow is shared
        (:class:`.flow_sharing.SharedFlowEngines`), so ``dt_{n+1}`` is the leader's.
        """
        if self.current is None or self.current.step != self.step:
            raise ProtocolError(f"advance before begin of iteration {self.step}")
        if leader.flow is not self.flow or leader.step != self.step + 1 or leader.current != self.current:
            raise ProtocolError(f"iteration {self.step}: the leader is not the same flow one iteration on")
        self.step += 1
        self.dt = leader.dt


@dataclass(frozen=True)
class HeldFields:
    """The physical fields a flow's samples at ``t_n`` come from: ``u`` and ``ω``
    (:meth:`~.flow.Flow.sampling_fields`) and, when the samples carry it, ``∂u_i/∂x_j``
    (:meth:`~.flow.Flow.velocity_gradient_fields`); views of the flow's buffers
    (:meth:`FlowSide.sample`) or a copy (:meth:`FlowSide.hold`).

    Both sample through this class, so the samples of a held copy are bitwise the
    same whether the DNS has meanwhile stepped on or not: the graph's flow solver
    steps the DNS of iteration ``n`` while it waits for the shards' positions
    (``nodes/flow_solver.py``, ``run.flow_thread``).
    """

    fields: np.ndarray
    gradient: np.ndarray | None
    length: float
    threads: int = 1              # numba threads of the sampling (the same samples for any number)

    def sample(self, positions: np.ndarray) -> np.ndarray:
        """The fields at ``positions`` (``(count, dim)``): bi/trilinear (:func:`.sampling.interpolate`),
        the gradient's dim² columns (row-major ``∂u_i/∂x_j``) after u and ω."""
        from .sampling import interpolate

        samples = interpolate(self.fields, positions, self.length, threads=self.threads)
        if self.gradient is None:
            return samples
        gradient = interpolate(self.gradient, positions, self.length, threads=self.threads)
        return np.concatenate([samples, gradient.reshape(len(samples), -1)], axis=1)


@dataclass(frozen=True)
class ShardReport:
    """What one shard tells the learner about iteration ``step``: the state changes of its masters
    (empty ones too: a report also says the shard has finished the step), how many arrivals it had
    (their batch travels separately), and whether the iteration was the last."""

    shard_id: int
    step: int
    time: float
    changes: StateChanges
    num_arrivals: int
    final: bool

    @classmethod
    def of(cls, shard_id: int, start: IterationStart, sensed: Any) -> "ShardReport":
        """The report of a shard's :class:`~.shard.SenseResult` for the iteration ``start``."""
        return cls(shard_id, start.step, start.time, sensed.state_changes, len(sensed.arrivals),
                   start.final)


def merge_arrivals(batches: Iterable[Arrivals]) -> Arrivals:
    """One iteration's arrivals of all shards in the engine's order: (population, swimmer id)."""
    batches = list(batches)
    if not batches:
        return Arrivals(np.zeros(0, np.uint64), np.zeros(0, np.uint8), np.zeros(0), np.zeros(0))
    merged = [np.concatenate([getattr(b, f) for b in batches])
              for f in ("swimmer_id", "population", "release_time", "arrival_time")]
    order = np.lexsort((merged[0], merged[1]))
    return Arrivals(*(a[order] for a in merged))


class ArrivalJoiner:
    """Joins arrival batches that may come before or after their iteration's reports, in any order.

    :meth:`expect` records how many arrivals each shard announced for a step
    (from its :class:`ShardReport`); :meth:`add` takes a batch. A step is
    complete when every announced batch is in; :meth:`completed` yields the
    complete steps in step order, each merged by :func:`merge_arrivals`, and
    never a step before an earlier incomplete one.
    """

    def __init__(self, first_step: int = 0) -> None:
        self.next_step = first_step                       # the first step not yet emitted
        self.expected: dict[int, dict[int, int]] = {}     # step -> shard -> announced count
        self.pending: dict[int, dict[int, Arrivals]] = {}  # step -> shard -> batch
        self.rejected: list[tuple[int, int, str]] = []      # (step, shard, reason) found on completion

    def expect(self, step: int, counts: dict[int, int]) -> None:
        """Step ``step`` has been reported by every shard, with these arrival counts."""
        if step < self.next_step or step in self.expected:
            raise ProtocolError(f"arrival counts of step {step} given twice")
        self.expected[step] = dict(counts)

    def check(self, step: int, shard_id: int, batch: Arrivals, latest_step: int) -> None:
        """Raise :class:`ProtocolError` unless ``batch`` can belong to step ``step`` of ``shard_id``;
        ``latest_step`` is the newest step a shard may have reached."""
        if step < self.next_step or step > latest_step:
            when = "stale" if step < self.next_step else "future"
            raise ProtocolError(f"{when} step {step}; expecting steps {self.next_step} to {latest_step}")
        if not len(batch):
            raise ProtocolError("no arrivals (a shard sends Arrivals only when it has some)")
        if shard_id in self.pending.get(step, {}):
            raise ProtocolError("a second message of this shard for this step")
        announced = self.expected.get(step, {}).get(shard_id)
        if announced is not None and announced != len(batch):
            raise ProtocolError(f"{len(batch)} arrivals, the shard reported {announced}")

    def add(self, step: int, shard_id: int, batch: Arrivals) -> None:
        """Keep a batch (checked with :meth:`check` by the caller) until its step is complete."""
        self.pending.setdefault(step, {})[shard_id] = batch

    def completed(self) -> list[tuple[int, Arrivals, list[int]]]:
        """Every step now complete, in order: (step, its merged arrivals, the shards they came from)."""
        out = []
        while (step := self.next_step) in self.expected:
            expected, pending = self.expected[step], self.pending.get(step, {})
            if any(count and shard not in pending for shard, count in expected.items()):
                break
            shards = []
            for shard in sorted(pending):
                if expected.get(shard, 0) == len(pending[shard]):
                    shards.append(shard)
                else:                                   # came before its report, and disagrees with it
                    self.rejected.append((step, shard, f"{len(pending[shard])} arrivals, the shard "
                                          f"reported {expected.get(shard, 0)}"))
            out.append((step, merge_arrivals(pending[k] for k in shards), shards))
            self.pending.pop(step, None)
            del self.expected[step]
            self.next_step = step + 1
        return out

    @property
    def waiting(self) -> bool:
        """Whether announced arrivals are still missing."""
        return bool(self.expected)


@dataclass(frozen=True)
class IterationResult:
    """What the learner side made of iteration ``step``."""

    step: int
    time: float
    final: bool
    changes: StateChanges
    applied: Any
    reports: tuple[ShardReport, ...]


class LearnerSide:
    """The learner's part of an iteration: collect every shard's report, join, update Q."""

    def __init__(self, learner: Learner, num_shards: int, step: int = 0, *,
                 close_on_final: bool = True, reward_limit: float = math.inf) -> None:
        """``close_on_final``: refuse every report after a final iteration (the graph, where a
        report after the end is an error); the engine passes False, since its caller may step on.
        ``reward_limit``: the largest |reward| a report may carry (:func:`reward_bound`).
        :attr:`clock` (with :attr:`dt_max`), once set, checks each report's ``final``."""
        self.learner, self.num_shards, self.step = learner, num_shards, step
        self.close_on_final = close_on_final
        self.reward_limit = reward_limit
        self.clock: RunClock | None = None
        self.dt_max = math.inf
        self.last_time = -math.inf                # t of the last iteration processed
        self.reports: dict[int, ShardReport] = {}
        self.finished = False
        self.arrivals = ArrivalJoiner(step)

    def check(self, report: ShardReport) -> None:
        """Raise :class:`ProtocolError` unless ``report`` is the next one expected of its shard."""
        if self.finished:
            raise ProtocolError("the run is over")
        if not 0 <= report.shard_id < self.num_shards:
            raise ProtocolError(f"shard_id {report.shard_id} outside [0, {self.num_shards - 1}]")
        if report.step != self.step:
            when = "stale" if report.step < self.step else "future"
            raise ProtocolError(f"{when} step {report.step}; the learner is at step {self.step}")
        if report.shard_id in self.reports:
            raise ProtocolError("a second message of this shard for this step")
        first = next(iter(self.reports.values()), None)
        if first is not None and (report.time != first.time or report.final != first.final):
            raise ProtocolError(f"t = {report.time!r}, final = {report.final} disagree with shard "
                                f"{first.shard_id}'s report of this step (t = {first.time!r}, final = {first.final})")
        if not report.time > self.last_time:
            raise ProtocolError(f"t = {report.time!r} not after the last iteration's t = {self.last_time!r}")
        if self.clock is not None:
            self.clock.check_final(report.step, report.time, report.final, self.dt_max)
        reward = report.changes.reward
        if len(reward) and not (np.abs(reward) <= self.reward_limit).all():
            worst = float(reward[np.argmax(np.where(np.isfinite(reward), np.abs(reward), np.inf))])
            raise ProtocolError(f"reward {worst!r} beyond the physical bound ±{self.reward_limit:.6g} "
                                "(|R^AD| <= L√d/2 for minimum-image distances)")

    def add(self, report: ShardReport) -> None:
        """Take one shard's report of the current iteration (checked with :meth:`check`)."""
        self.check(report)
        self.reports[report.shard_id] = report

    @property
    def ready(self) -> bool:
        """Whether every shard has reported the current iteration."""
        return len(self.reports) == self.num_shards

    def missing(self) -> list[int]:
        """Shards whose report of the current iteration is not in."""
        return sorted(set(range(self.num_shards)) - set(self.reports))

    def process(self) -> IterationResult:
        """Join the reports (sorted by swimmer id), arbitrate and apply the update; next iteration."""
        if not self.ready:
            raise ProtocolError(f"iteration {self.step}: no report from shard(s) {self.missing()}")
        reports = tuple(self.reports[k] for k in range(self.num_shards))
        n = self.step
        changes = StateChanges.concatenate([r.changes for r in reports], step=n)
        applied = self.learner.process(changes)
        final = any(r.final for r in reports)
        self.arrivals.expect(n, {r.shard_id: r.num_arrivals for r in reports})
        self.reports = {}
        self.last_time = reports[0].time
        self.step = n + 1
        self.finished = final and self.close_on_final
        return IterationResult(n, reports[0].time, final, changes, applied, reports)
