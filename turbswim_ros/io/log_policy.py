"""What a run's MCAP log holds and when: one policy for the engine's recorder and the node graph.

Both writers ask :class:`LoggingPolicy` the same questions about iteration
``n`` (the ``n``-th iteration a run executes, ``0 <= n < N``), so an engine log
and a graph log of the same run hold the same messages (``docs/mcap.md``):

=========================  ==========================================  ====================
topic                      logged for iteration ``n`` when             stamp
=========================  ==========================================  ====================
``/clock``                 ``n % graph.log_clock_interval == 0``;      ``t_n``
                           and once at the end (``t_N``)
flow diagnostics, E(k)     ``n % run.diagnostics_interval == 0``       ``t_n``
vorticity snapshot         ``n % graph.snapshot_interval == 0``        ``t_n``
swimmer states (per shard) ``n % graph.swimmer_states_interval == 0``  ``t_n``
state changes (per shard)  every iteration (the step-complete report)  ``t_n``
                           at level ``full``; never at ``study``
                           (the counts stay in the shard status)
arrivals (per shard)       every iteration in which the shard has any  ``t_n``
Q matrix                   version ``v`` after iteration ``n`` when    ``t_n``
                           it carries an applied update (level
                           ``full`` only), when ``n`` is
                           the last iteration, or when
                           ``v % graph.log_q_interval == 0``; and the
                           initial Q (version ``v_0``)
shard status (per shard)   ``(n + 1) % graph.status_interval == 0``    ``t_n``
                           and the last iteration
sample traffic (graph)     ``n % graph.log_samples_interval == 0``     ``t_n``
                           (0: never)
=========================  ==========================================  ====================

An interval of 0 (where allowed) switches a record off. Snapshots keep every
``decimation``-th grid point along each axis (``graph.snapshot_decimation``;
0: at most 128 points per side).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

__all__ = ["LoggingPolicy"]


def _every(n: int, interval: int) -> bool:
    return interval > 0 and n % interval == 0


@dataclass(frozen=True)
class LoggingPolicy:
    """Intervals (in iterations) of every periodic record of a run's log (module docstring).

    No defaults here: the defaults and ranges are the ``run`` and ``graph``
    declarations of :mod:`turbswim_ros.core.run_file`, read by :meth:`from_sections`.
    """

    diagnostics_interval: int
    clock_interval: int
    snapshot_interval: int
    swimmer_states_interval: int
    q_interval: int
    status_interval: int
    samples_interval: int
    snapshot_decimation: int
    level: str
    """``graph.log_level``: ``full`` or ``study`` (module docstring)."""

    @classmethod
    def from_sections(cls, run: Mapping[str, Any], graph: Mapping[str, Any]) -> "LoggingPolicy":
        """The policy of resolved ``run`` and ``graph`` sections."""
        return cls(diagnostics_interval=int(run["diagnostics_interval"]),
                   clock_interval=int(graph["log_clock_interval"]),
                   snapshot_interval=int(graph["snapshot_interval"]),
                   swimmer_states_interval=int(graph["swimmer_states_interval"]),
                   q_interval=int(graph["log_q_interval"]),
                   status_interval=int(graph["status_interval"]),
                   samples_interval=int(graph["log_samples_interval"]),
                   snapshot_decimation=int(graph["snapshot_decimation"]),
                   level=str(graph["log_level"]))

    @classmethod
    def for_engine(cls, engine: Any) -> "LoggingPolicy":
        """The policy of an :class:`~turbswim_ros.core.engine.Engine`'s resolved sections."""
        return cls.from_sections(engine.sections["run"], engine.sections["graph"])

    def clock(self, n: int) -> bool:
        return _every(n, self.clock_interval)

    def diagnostics(self, n: int) -> bool:
        return _every(n, self.diagnostics_interval)

    def snapshot(self, n: int) -> bool:
        return _every(n, self.snapshot_interval)

    def swimmer_states(self, n: int) -> bool:
        return _every(n, self.swimmer_states_interval)

    def samples(self, n: int) -> bool:
        return _every(n, self.samples_interval)

    def status(self, n: int, final: bool) -> bool:
        return final or _every(n + 1, self.status_interval)

    def q(self, version: int, updates: int, final: bool) -> bool:
        """Whether Q of ``version`` (after an iteration with ``updates`` applied updates) is logged."""
        return (updates > 0 and self.level == "full") or final or _every(version, self.q_interval)

    def state_changes(self) -> bool:
        """Whether the shards' StateChanges are logged (every iteration) at all."""
        return self.level == "full"

    def decimation(self, grid_points: int) -> int:
        """Grid points kept per snapshot axis: every ``decimation``-th."""
        return self.snapshot_decimation or max(1, grid_points // 128)
