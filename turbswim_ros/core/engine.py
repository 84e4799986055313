"""The in-process reference engine: flow + smart and naive swimmers + learner.

:class:`Engine` runs, in one process and one after the other, what the ROS 2
node graph runs in separate processes: the DNS (:class:`~.flow.Flow`), one or
more :class:`~.shard.SwimmerShard` (the swimmers), and the
:class:`~.learner.Learner` (the shared Q matrix). It is the reference the graph
must equal bitwise for the same seed, so the two share every semantic choice:

- iteration ``n``: sample the flow at ``X_n`` → shards sense, report state
  changes and arrivals, act with the Q matrix of iterations ``< n`` → learner
  arbitrates and applies iteration ``n``'s update → shards advance by ``dt_n``
  → flow advances by ``dt_n``;
- separate seeded streams: flow forcing, learner arbitration, and the
  swimmers' counter-based streams, all derived from the run seed.

A run file (YAML) has the sections ``run``, ``flow``, ``swimmers``,
``states`` and ``learning``; each is validated against its declarations.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple

import numpy as np

from .flow import Flow
from .flow_thread import FlowStepper
from .iteration import FlowSide, IterationStart, LearnerSide, RunClock, ShardReport, reference_scales, reward_bound
from .learner import Learner
from .params import ParameterError, resolve
from .qlearning import StateChanges
from .run_file import RUN_PARAMETERS, node_parameters, resolve_sections, validate_config
from .shard import Arrivals, Observation, SwimmerShard, needs_velocity_gradient
from .row_threads import check_threads
from .states import state_space as make_state_space
from .statistics import ArrivalLog
from .stopwatch import Stopwatch
from .progress import RunProgress

#: An in-process external controller: the masters' :class:`~.shard.Observation` of one shard at one
#: iteration -> ``(actions, directions)``, one row per master: a discrete action of the state space,
#: or -1 where the row of ``directions`` ((count, dim) unit vectors, else None) is ô itself
#: (:meth:`~.shard.SwimmerShard.apply_control`); the same answer as a ControlAction message.
Controller = Callable[[Observation], "tuple[np.ndarray, np.ndarray | None]"]


def split_seeds(seed: int) -> dict[str, Any]:
    """Independent streams from one run seed: flow forcing, arbitration, swimmers."""
    flow_seq, arbitration_seq, swimmer_seq = np.random.SeedSequence(seed).spawn(3)
    return {
        "flow": np.random.Generator(np.random.PCG64(flow_seq)),
        "arbitration": np.random.Generator(np.random.PCG64(arbitration_seq)),
        "swimmers": int(swimmer_seq.generate_state(1, np.uint64)[0] >> np.uint64(1)),
    }


def cached_flow_path(flow_section: Mapping[str, Any], run: Mapping[str, Any]) -> Path:
    """Where the spun-up flow of these flow parameters and spin-up times is cached."""
    values = Flow.resolve_parameters(flow_section)
    key = json.dumps({"flow": values, "spinup_time": run["spinup_time"],
                      "spinup_average": run["spinup_average"]}, sort_keys=True)
    digest = hashlib.sha256(key.encode()).hexdigest()[:12]
    return Path(run["cache_dir"]) / f"flow{values['dimension']}d_n{values['n']}_{digest}.npz"


def spin_up(flow_section: Mapping[str, Any], run: Mapping[str, Any], path: Path,
            progress: Callable[[str], None] | None = None, *, start: Flow | None = None,
            report_every: float | None = None, every: int = 10) -> dict[str, float]:
    """Spin a flow up to its statistically steady state, measure its statistics, save it to ``path``.

    The forcing stream of a spin-up comes from the flow section's own ``seed``
    (not the run seed), so every run with these flow parameters shares it.
    ``start`` continues a flow already built (``spinup --resume``). Progress
    lines every ``report_every`` time units (default: ten over the spin-up).
    The file is written under a temporary name and renamed, so concurrent
    runs never read a half-written flow. Returns the reference statistics.
    """
    flow = Flow(flow_section) if start is None else start
    say = progress or (lambda text: None)
    total = run["spinup_time"] + run["spinup_average"]
    say(f"spinning up a {flow.dim}D flow of {flow.n}^{flow.dim} from t = {flow.time:g} for "
        f"{run['spinup_time']:g}, then averaging over {run['spinup_average']:g} (saved to {path})")
    interval = report_every if report_every else max(total, 1e-9) / 10
    next_report = [flow.time + interval]
    wall = time.perf_counter()

    def report(f: Flow) -> None:
        if f.time >= next_report[0]:
            d = f.diagnostics()
            say(f"  spin-up t = {f.time:8.2f}: u_rms = {d['u_rms']:.4g}, ω_rms = {d['omega_rms']:.4g}, "
                f"R_λ = {d['reynolds_lambda']:.4g}, k_max η = {d['kmax_eta']:.3g}, dt = {d['dt']:.3g} "
                f"({time.perf_counter() - wall:.0f} s)")
            next_report[0] += interval

    flow.run(run["spinup_time"], report)
    stats = flow.measure_reference_statistics(run["spinup_average"], every=every, callback=report)
    say(f"  reference statistics: u_rms = {stats['u_rms']:.4g}, ω_rms = {stats['omega_rms']:.4g}, "
        f"R_λ = {stats['reynolds_lambda']:.4g}")
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.stem}.{os.getpid()}.npz")
    try:
        flow.save(partial)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return stats


def build_flow(flow_section: Mapping[str, Any], run: Mapping[str, Any], rng: np.random.Generator,
               progress: Callable[[str], None] | None = None) -> Flow:
    """The run's flow, as both the engine and the flow_solver node build it.

    ``run.flow_state``: a saved flow (loaded, flow section as overrides),
    ``'auto'`` (spun up once and cached, see :func:`spin_up`), or empty (the
    flow section's initial condition). The forcing draws from ``rng`` from
    then on.
    """
    state = run["flow_state"]
    if state == "auto":
        path = cached_flow_path(flow_section, run)
        if not path.exists():
            spin_up(flow_section, run, path, progress)
        state = str(path)
    if state:
        if not Path(state).exists():
            raise ParameterError(f"parameter 'run.flow_state' = {state!r} is invalid: no such file "
                                 "(use 'auto' to spin one up)")
        flow = Flow.load(state, overrides=flow_section)
    else:
        flow = Flow(flow_section, rng=rng)
    flow.rng = rng
    return flow


class BegunIteration(NamedTuple):
    """What :meth:`Engine.begin_iteration` hands to :meth:`Engine.finish_iteration`."""

    start: IterationStart
    samples: np.ndarray


@dataclass
class StepRecord:
    """What happened in one iteration (:mod:`.iteration`)."""

    step: int
    time: float
    dt: float
    state_changes: StateChanges
    arrivals: Arrivals
    applied: Any
    final: bool = False
    reports: tuple[ShardReport, ...] = ()
    shard_arrivals: tuple[Arrivals, ...] = ()     # each shard's own batch (the log has one per shard)


@dataclass
class Engine:
    """Flow, shards and learner stepped together in one process: the parts of
    :mod:`.iteration` wired without DDS."""

    config: Mapping[str, Any]
    flow: Flow | None = None
    progress: Callable[[RunProgress], None] | None = None
    messages: Callable[[str], None] | None = None
    flow_diagnostics: list[dict[str, float]] = field(default_factory=list)
    #: ``swimmers.controller: external`` in process: observation -> (actions, directions), see
    #: :data:`Controller`; the graph takes the same answer over topics instead.
    controller: "Controller | None" = None

    def __post_init__(self) -> None:
        sections = validate_config(self.config)
        self.num_shards = node_parameters(self.config)["num_shards"]
        self.sections = resolve_sections(self.config)   # every section resolved (graph too: logging)
        self.run_params = resolve(RUN_PARAMETERS, sections["run"], section="run")
        check_threads(self.run_params.swimmer_threads)   # this process's bound, before any work
        seeds = split_seeds(self.run_params.seed)
        if self.flow is None:
            self.flow = build_flow(sections["flow"], self.run_params.as_dict(), seeds["flow"],
                                   self.messages)
        self.flow.rng = seeds["flow"]
        self.u_rms, self.omega_rms, self.tau_omega = reference_scales(self.flow)
        self.state_space = make_state_space(self.flow.dim, **sections["states"])
        external = self.sections["swimmers"]["controller"] == "external"
        if external != (self.controller is not None):
            raise ParameterError(
                "parameter 'swimmers.controller' = 'external' needs an in-process controller in the "
                "engine (Engine(config, controller=...), docs/controllers.md); the node graph takes one "
                "over topics" if external else
                f"an in-process controller is given but 'swimmers.controller' = "
                f"{self.sections['swimmers']['controller']!r}; set it to 'external'")
        self.learner = Learner(self.state_space.num_states, self.state_space.num_actions,
                               sections["learning"], rng=seeds["arbitration"])
        learning = self.learner.params
        self.shards = [
            SwimmerShard(self.sections["swimmers"], self.state_space, dim=self.flow.dim,
                         length=self.flow.length, seed=seeds["swimmers"], u_rms=self.u_rms,
                         omega_rms=self.omega_rms, epsilon=learning.epsilon,
                         tie_break=learning.tie_break, shard_id=k,
                         num_shards=self.num_shards, time=self.flow.time,
                         threads=self.run_params.swimmer_threads)
            for k in range(self.num_shards)]
        self.arrivals = ArrivalLog()
        self.start_time = self.flow.time
        self.flow_side = FlowSide(self.flow, RunClock(self.end_time),
                                  gradient=needs_velocity_gradient(self.sections["swimmers"]),
                                  threads=self.run_params.swimmer_threads)
        self.stopwatch = Stopwatch()              # seconds per part of step() (bench/paper_point.py)
        self.flow_stepper = FlowStepper(self.run_params.flow_thread)
        self.learner_side = LearnerSide(self.learner, len(self.shards), close_on_final=False,
                                        reward_limit=reward_bound(self.flow.dim, self.flow.length))

    @property
    def end_time(self) -> float:
        return self.start_time + self.run_params.duration * self.tau_omega

    @property
    def step_index(self) -> int:
        """The next iteration to run (iterations run so far)."""
        return self.flow_side.step

    @step_index.setter
    def step_index(self, value: int) -> None:
        self.flow_side.step = self.learner_side.step = int(value)
        self.learner_side.arrivals.next_step = int(value)

    def progress_state(self) -> RunProgress:
        """Where the run stands, for :class:`~turbswim_ros.report.progress.ProgressPrinter`."""
        return RunProgress(self.step_index, self.flow.time, self.start_time, self.tau_omega,
                           self.run_params.duration, self.arrivals)

    def step(self) -> StepRecord:
        """One iteration, in the order of :mod:`.iteration` (each part timed: :attr:`stopwatch`); with
        ``run.flow_thread`` the DNS step runs beside the swimmers' work of the iteration (:mod:`.flow_thread`)."""
        begun = self.begin_iteration()
        with self.flow_stepper.advancing(self.flow_side, self.stopwatch):
            return self.finish_iteration(begun)

    def begin_iteration(self) -> "BegunIteration":
        """The part of an iteration that needs the flow at ``t_n``: its start, diagnostics, the samples.

        Once it has returned, the DNS may step to ``t_n + dt_n`` while :meth:`finish_iteration`
        runs (:class:`.flow_sharing.SharedFlowEngines` steps one DNS for several runs that way).
        """
        watch = self.stopwatch
        watch.start()
        start = self.flow_side.begin()
        if start.step % self.run_params.diagnostics_interval == 0:
            self.flow_diagnostics.append({"step": start.step, **self.flow.diagnostics()})
            watch.lap("diagnostics")
        positions = [s.sample_positions() for s in self.shards]
        samples = self.flow_side.sample(positions[0] if len(positions) == 1 else np.concatenate(positions))
        watch.lap("sampling")
        return BegunIteration(start, samples)

    def finish_iteration(self, begun: "BegunIteration") -> StepRecord:
        """The rest of the iteration, which needs no flow: sense, learn, count arrivals, advance swimmers."""
        watch = self.stopwatch
        watch.start()
        start, samples = begun.start, begun.samples
        q_before = self.learner.q.copy()          # the Q of iterations < n
        offset, reports, batches, joiner = 0, [], [], self.learner_side.arrivals
        for k, s in enumerate(self.shards):
            rows = s.sample_rows                      # its block of the samples (core/twins.py)
            sensed = s.sense(samples[offset:offset + rows], start.step, start.time, start.dt, q_before)
            offset += rows
            watch.lap("sense")
            if self.controller is not None:
                actions, directions = self.controller(sensed.observation)
                s.apply_control(np.arange(s.num_local), actions, directions)
                watch.lap("controller")
            report = ShardReport.of(k, start, sensed)
            self.learner_side.add(report)
            reports.append(report)
            batches.append(sensed.arrivals)
            if len(sensed.arrivals):
                joiner.add(start.step, k, sensed.arrivals)
            watch.lap("learner")
        result = self.learner_side.process()
        watch.lap("learner")
        ((_, arrivals, _),) = joiner.completed()
        if len(arrivals):
            self.arrivals.append(arrivals.swimmer_id, arrivals.population, arrivals.release_time,
                                 arrivals.arrival_time)
        watch.lap("statistics")
        for s in self.shards:
            s.advance(start.dt)
        watch.lap("advance")
        return StepRecord(start.step, start.time, start.dt, result.changes, arrivals, result.applied,
                          result.final, tuple(reports), tuple(batches))

    def limit_steps(self, steps: int) -> None:
        """End the run after ``steps`` more iterations instead of at ``run.duration``."""
        self.flow_side.clock = RunClock(math.inf, max_steps=self.step_index + steps)

    def report_progress(self) -> None:
        """Tell :attr:`progress` (if any) where the run stands."""
        if self.progress is not None:
            self.progress(self.progress_state())

    def run(self, *, steps: int | None = None, progress_every: int = 500,
            on_step: Callable[[StepRecord], None] | None = None) -> None:
        """Run ``steps`` iterations, or until ``duration`` τ_Ω have elapsed (:class:`.iteration.RunClock`).

        ``on_step`` is called after each iteration (the recorder logs it there)."""
        run_iterations([self], self.step, lambda record: record.final, steps=steps,
                       progress_every=progress_every, on_step=on_step)


def run_iterations(engines: list[Engine], step: Callable[[], Any], is_final: Callable[[Any], bool], *,
                   steps: int | None, progress_every: int, on_step: Callable[[Any], None] | None) -> None:
    """The loop of :meth:`Engine.run` for ``engines`` stepped together by ``step`` (one engine, or the
    runs on one DNS of :class:`.flow_sharing.SharedFlowEngines`): ``steps`` iterations or to the end,
    ``on_step`` after each, every engine's progress every ``progress_every`` iterations and at the end."""
    if steps is not None:
        if steps < 1:
            return
        for engine in engines:
            engine.limit_steps(steps)
    done = 0
    while True:
        record = step()
        done += 1
        if on_step is not None:
            on_step(record)
        final = is_final(record)
        if done % progress_every == 0 or final:
            for engine in engines:
                engine.report_progress()
        if final:
            break

