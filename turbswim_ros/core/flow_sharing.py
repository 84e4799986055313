"""Several runs on one DNS: the points of a sweep that share their flow, stepped together.

The swimmers are passive tracers of the carrier flow (one-way coupling: eqs.
(3)–(4) read u and ω, nothing acts back on the flow), and a run's flow is a
function of its ``run`` and ``flow`` sections alone — the cached spun-up
state, the forcing stream of the run seed, the CFL time steps. Runs that
differ only in their swimmers, states or learning (the (Ṽ_s, B̃) grid of the
paper at one seed) therefore swim in the *same* flow, step for step: every
point of ``config/sweep_paper.yaml`` at one seed repeats the same 256² DNS.
:class:`SharedFlowEngines` steps that DNS once per iteration for all of them.

Per iteration ``n``: every run samples the fields at ``t_n``
(:meth:`~.engine.Engine.begin_iteration`); then the first run's flow side
advances the flow by ``dt_n`` (in a thread of its own if the first run's
``run.flow_thread`` says so, :mod:`.flow_thread`) while each run senses,
learns and integrates its swimmers
(:meth:`~.engine.Engine.finish_iteration`), and the others follow it
(:meth:`~.iteration.FlowSide.follow`). Each run is then bitwise the run it
would be alone: the same samples of the same fields, its own seeded swimmer
and arbitration streams (``tests/test_flow_sharing.py``). The cost of a run
falls from ``DNS + swimmers`` to ``DNS/K + swimmers`` for K runs.
"""

from __future__ import annotations

import json
from typing import Any, Callable, Mapping, Sequence

from .engine import Engine, StepRecord, run_iterations
from .params import ParameterError
from .run_file import resolve_sections

__all__ = ["FLOW_RUN_KEYS", "SharedFlowEngines", "flow_key"]


#: The ``run`` parameters that decide a run's flow and clock (the others name files or set log intervals).
FLOW_RUN_KEYS = ("seed", "duration", "flow_state", "spinup_time", "spinup_average", "cache_dir")


def flow_key(config: Mapping[str, Any]) -> str:
    """What decides a run's flow, as text: its resolved ``flow`` section and :data:`FLOW_RUN_KEYS`.

    Two runs with the same key have the same flow, step for step, and end
    together (the module docstring says why); runs are grouped on one DNS by
    this key. Where their logs go and how often they log may differ.
    """
    sections = resolve_sections(config)
    run = {key: sections["run"][key] for key in FLOW_RUN_KEYS}
    return json.dumps({"run": run, "flow": sections["flow"]}, sort_keys=True, default=str)


class SharedFlowEngines:
    """The :class:`~.engine.Engine` of each run file in ``configs``, all on the first one's flow.

    Every run file must have the same :func:`flow_key`: a difference there
    would make the runs' flows differ, and is refused (naming the runs).
    ``progress`` and ``messages`` go to every engine (``progress`` gets the
    run's index first). Runs with an in-process external controller are not
    taken (give them their own engine).
    """

    def __init__(self, configs: Sequence[Mapping[str, Any]], *,
                 progress: Callable[[int, Any], None] | None = None,
                 messages: Callable[[str], None] | None = None) -> None:
        if not configs:
            raise ValueError("SharedFlowEngines needs at least one run file")
        keys = [flow_key(c) for c in configs]
        odd = [k for k, key in enumerate(keys) if key != keys[0]]
        if odd:
            raise ParameterError(f"runs {odd} do not share run 0's flow: their 'flow' sections or run."
                                 f"{{{', '.join(FLOW_RUN_KEYS)}}} differ (swimmers, states, learning and "
                                 "where and how often a run logs may differ on one DNS)")

        def reporter(index: int) -> Callable[[Any], None] | None:
            return None if progress is None else (lambda state: progress(index, state))

        leader = Engine(configs[0], progress=reporter(0), messages=messages)
        forcing = leader.flow.rng                 # the leader's stream, as far as building drew it
        self.engines = [leader] + [Engine(c, flow=leader.flow, progress=reporter(k), messages=messages)
                                   for k, c in enumerate(configs[1:], start=1)]
        leader.flow.rng = forcing                 # each follower set a fresh one of the same seed
        if any(e.end_time != leader.end_time for e in self.engines):
            raise ParameterError("runs on one flow must end at the same time (run.duration, τ_Ω)")

    @property
    def flow(self) -> Any:
        return self.engines[0].flow

    def step(self) -> list[StepRecord]:
        """One iteration of every run, one DNS step; the records in the runs' order."""
        leader = self.engines[0]
        begun = [engine.begin_iteration() for engine in self.engines]
        with leader.flow_stepper.advancing(leader.flow_side, leader.stopwatch):
            records = [engine.finish_iteration(b) for engine, b in zip(self.engines, begun)]
        for engine in self.engines[1:]:
            engine.flow_side.follow(leader.flow_side)
        if len({r.final for r in records}) != 1:
            raise RuntimeError(f"iteration {records[0].step}: the runs on one flow disagree on the last iteration")
        return records

    def run(self, *, steps: int | None = None, progress_every: int = 500,
            on_step: Callable[[list[StepRecord]], None] | None = None) -> None:
        """:meth:`.engine.Engine.run` for all runs: ``steps`` iterations or to their common end."""
        run_iterations(self.engines, self.step, lambda records: records[0].final, steps=steps,
                       progress_every=progress_every, on_step=on_step)
