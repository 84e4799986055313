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
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from . import shard as shard_module
from .flow import Flow
from .learner import PARAMETERS as LEARNING_PARAMETERS, Learner
from .params import Parameter, ParameterError, resolve
from .qlearning import StateChanges
from .run_file import ENGINE_SECTIONS, load_run_file
from .shard import Arrivals, SwimmerShard
from .states import state_space as make_state_space
from .statistics import ArrivalLog

RUN_PARAMETERS = (
    Parameter("seed", 1, "run seed: flow forcing, arbitration and swimmer streams derive from it",
              kind="int", low=0),
    Parameter("duration", 50.0, "length of the run in units of τ_Ω = 1/ω_rms", low=0.0, low_open=True),
    Parameter("flow_state", "", "saved statistically steady flow to start from (.npz); 'auto': spun "
              "up once from the flow section (spinup_time, then spinup_average) and cached in "
              "cache_dir; empty: start from the flow section's initial condition", kind="str"),
    Parameter("spinup_time", 40.0, "with flow_state 'auto': time to reach the statistically steady "
              "state before averaging", unit="time", low=0.0),
    Parameter("spinup_average", 20.0, "with flow_state 'auto': averaging window of the reference "
              "statistics (u_rms, ω_rms set V_s and B)", unit="time", low=0.0, low_open=True),
    Parameter("cache_dir", "cache", "folder of spun-up flows (flow_state 'auto')", kind="str"),
    Parameter("num_shards", 1, "number of swimmer shards run in-process (results do not depend on it)",
              kind="int", low=1),
    Parameter("diagnostics_interval", 200, "steps between recorded flow diagnostics", kind="int", low=1),
    Parameter("output", "runs", "folder under which the run folder is created", kind="str"),
    Parameter("name", "run", "name of the run folder", kind="str"),
)

SECTIONS = ENGINE_SECTIONS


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
            progress: Callable[[str], None] | None = None) -> Path:
    """Spin a flow up to its statistically steady state, measure its statistics, save it to ``path``.

    The forcing stream of a spin-up comes from the flow section's own ``seed``
    (not the run seed), so every run with these flow parameters shares it.
    The file is written under a temporary name and renamed, so concurrent
    runs never read a half-written flow.
    """
    flow = Flow(flow_section)
    say = progress or (lambda text: None)
    say(f"spinning up a {flow.dim}D flow of {flow.n}^{flow.dim} for t = {run['spinup_time']:g}, "
        f"then averaging over {run['spinup_average']:g} (cached in {path})")
    report_every = max(run["spinup_time"] + run["spinup_average"], 1e-9) / 10
    next_report = [flow.time + report_every]

    def report(f: Flow) -> None:
        if f.time >= next_report[0]:
            d = f.diagnostics()
            say(f"  spin-up t = {f.time:8.2f}: u_rms = {d['u_rms']:.4g}, ω_rms = {d['omega_rms']:.4g}, "
                f"R_λ = {d['reynolds_lambda']:.4g}")
            next_report[0] += report_every

    flow.run(run["spinup_time"], report)
    stats = flow.measure_reference_statistics(run["spinup_average"], callback=report)
    say(f"  reference statistics: u_rms = {stats['u_rms']:.4g}, ω_rms = {stats['omega_rms']:.4g}, "
        f"R_λ = {stats['reynolds_lambda']:.4g}")
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.stem}.{os.getpid()}.npz")
    flow.save(partial)
    os.replace(partial, path)
    return path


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


def validate_config(config: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Check a run file's sections; return them as plain dicts (defaults not yet filled)."""
    unknown = sorted(set(config) - set(SECTIONS))
    if unknown:
        raise ParameterError(f"unknown section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS)}")
    out = {name: dict(config.get(name) or {}) for name in SECTIONS}
    resolve(RUN_PARAMETERS, out["run"], section="run")
    resolve(shard_module.PARAMETERS, out["swimmers"], section="swimmers")
    resolve(LEARNING_PARAMETERS, out["learning"], section="learning")
    return out


@dataclass
class StepRecord:
    """What happened in one iteration."""

    step: int
    time: float
    dt: float
    state_changes: StateChanges
    arrivals: Arrivals
    applied: Any


@dataclass
class Engine:
    """Flow, shards and learner stepped together in one process."""

    config: Mapping[str, Any]
    flow: Flow | None = None
    progress: Callable[["Engine"], None] | None = None
    messages: Callable[[str], None] | None = None
    flow_diagnostics: list[dict[str, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        sections = validate_config(self.config)
        self.run_params = resolve(RUN_PARAMETERS, sections["run"], section="run")
        seeds = split_seeds(self.run_params.seed)
        if self.flow is None:
            self.flow = build_flow(sections["flow"], self.run_params.as_dict(), seeds["flow"],
                                   self.messages)
        self.flow.rng = seeds["flow"]
        stats = getattr(self.flow, "reference_statistics", None) or self.flow.diagnostics()
        self.u_rms, self.omega_rms = float(stats["u_rms"]), float(stats["omega_rms"])
        self.tau_omega = 1.0 / self.omega_rms
        self.state_space = make_state_space(self.flow.dim, **sections["states"])
        self.learner = Learner(self.state_space.num_states, self.state_space.num_actions,
                               sections["learning"], rng=seeds["arbitration"])
        learning = resolve(LEARNING_PARAMETERS, sections["learning"])
        self.shards = [
            SwimmerShard(sections["swimmers"], self.state_space, dim=self.flow.dim,
                         length=self.flow.length, seed=seeds["swimmers"], u_rms=self.u_rms,
                         omega_rms=self.omega_rms, epsilon=learning.epsilon,
                         tie_break=learning.tie_break, shard_id=k,
                         num_shards=self.run_params.num_shards, time=self.flow.time)
            for k in range(self.run_params.num_shards)]
        self.arrivals = ArrivalLog()
        self.start_time = self.flow.time
        self.step_index = 0

    @property
    def end_time(self) -> float:
        return self.start_time + self.run_params.duration * self.tau_omega

    def step(self) -> StepRecord:
        """One iteration of the protocol in the module docstring."""
        flow, step = self.flow, self.step_index
        dt = flow.cfl_dt()
        time = flow.time
        if step % self.run_params.diagnostics_interval == 0:
            self.flow_diagnostics.append({"step": step, **flow.diagnostics()})
        positions = np.concatenate([s.sample_positions() for s in self.shards])
        samples = flow.sample(positions)
        results, offset = [], 0
        q_before = self.learner.q.copy()
        for s in self.shards:
            rows = 3 * s.num_local
            results.append(s.sense(samples[offset:offset + rows], step, time, dt, q_before))
            offset += rows
        changes = StateChanges.concatenate([r.state_changes for r in results], step=step)
        arrivals = _concatenate_arrivals([r.arrivals for r in results])
        applied = self.learner.process(changes)
        if len(arrivals):
            self.arrivals.append(arrivals.swimmer_id, arrivals.population, arrivals.release_time,
                                 arrivals.arrival_time)
        for s in self.shards:
            s.advance(dt)
        flow.step(dt)
        self.step_index += 1
        return StepRecord(step, time, dt, changes, arrivals, applied)

    def run(self, *, steps: int | None = None, progress_every: int = 500) -> None:
        """Run ``steps`` iterations, or until ``duration`` τ_Ω have elapsed."""
        done = 0
        while (done < steps) if steps is not None else (self.flow.time < self.end_time):
            self.step()
            done += 1
            if self.progress is not None and done % progress_every == 0:
                self.progress(self)


def _concatenate_arrivals(batches: list[Arrivals]) -> Arrivals:
    """One iteration's arrivals of all shards, ordered by (population, swimmer id)."""
    merged = [np.concatenate([getattr(b, f) for b in batches])
              for f in ("swimmer_id", "population", "release_time", "arrival_time")]
    order = np.lexsort((merged[0], merged[1]))
    return Arrivals(*(a[order] for a in merged))


def load_config(path: str | Path) -> dict[str, Any]:
    """The engine's sections of a run file (bare or ROS-wrapped; the graph's own settings dropped)."""
    sections, _node_values = load_run_file(path)
    return {name: values for name, values in sections.items() if name in SECTIONS}
