"""flow_solver: the node that owns the DNS and serves each shard the flow at its swimmers.

    ros2 run turbswim_ros flow_solver --ros-args --params-file config/graph2d.yaml -p num_shards:=2
    tools/env.sh .ws/install/turbswim_ros/lib/turbswim_ros/flow_solver --ros-args --params-file ...

Start-up: builds the :class:`~turbswim_ros.core.flow.Flow` (or loads
``run.flow_state``) with the flow generator of
:func:`turbswim_ros.core.engine.split_seeds`, exactly as the in-process engine
does, and publishes once, transient_local, the reference statistics (u_rms,
ω_rms: they set V_s, B, ω₀ and τ_Ω) on :data:`topics.FLOW_REFERENCE`.

Iteration ``n`` (``docs/protocol.md``): when every shard's
``SampleRequest(n)`` is in, ``dt_n = flow.cfl_dt()``; one ``FlowSamples(n)``
per shard (``Flow.sample`` at its positions, ``final`` set on the last
iteration), ``/clock = t_n``, diagnostics with E(k) every
``run.diagnostics_interval`` and vorticity snapshots every
``graph.snapshot_interval``; *then* the DNS advances by ``dt_n`` and computes
``dt_{n+1}``, while the shards integrate their swimmers (the flow never
depends on them). The last iteration is the one with ``t_n + dt_n >= t_0 +
run.duration·τ_Ω`` (the engine's rule) or ``n + 1 == graph.max_steps``.

Pause: ``ros2 param set /flow_solver graph.paused true`` holds iteration ``n``
once its requests are in (every node waits, spinning, for at most
``graph.timeout_s``); ``false`` lets it go on. Nothing of the run changes.

With ``run.flow_thread: true`` the DNS of iteration ``n`` does not wait for the
shards: the fields at ``t_n`` (and what iteration ``n`` publishes of them:
diagnostics, snapshot) are copied (:meth:`~turbswim_ros.core.iteration.FlowSide.hold`)
and the step to ``t_{n+1}`` runs in a thread of its own
(:class:`~turbswim_ros.core.flow_thread.FlowStepper`) while this node waits for
the requests of iteration ``n`` and serves them from the copy: the same
messages, bitwise, in the same order. It pays where the node has a core of its
own; on two cores shared with a learner and a shard it does not (docs/performance.md).
"""

from __future__ import annotations

import sys
from typing import Any, Callable, Sequence

import numpy as np
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from .. import topics
from ..core.engine import build_flow, split_seeds
from ..core.flow import Flow
from ..core.flow_thread import FlowStepper
from ..core.iteration import FlowSide, HeldFields, RunClock, reference_scales
from ..core.params import ParameterError
from ..core.row_threads import check_threads
from ..core.shard import needs_velocity_gradient, shard_bounds
from ..core.stopwatch import Stopwatch
from ..io.log_policy import LoggingPolicy
from ..io.records import (clock_record, flow_diagnostics_record, parameters_record, reference_record,
                          vorticity_snapshot_record)
from .graph_io import (Rejected, check_step, fill, flow_samples_record, latched_qos, lockstep_qos,
                       positions_from_request)
from .ros_params import NUM_SHARDS, declare_node_parameter, declare_sections, qualified
from .runner import GraphNode, StopFlag, node_main

NODE_NAME = "flow_solver"
SECTIONS = ("run", "flow", "swimmers", "graph")


class FlowSolver(GraphNode):
    """The DNS behind the swimmers, stepped in lockstep with the shards' sample requests."""

    def __init__(self, stop: StopFlag) -> None:
        super().__init__(NODE_NAME, stop)
        from turbswim_ros.msg import FlowDiagnostics, FlowSamples, SampleRequest, VorticitySnapshot

        self._msg = {"samples": FlowSamples, "diagnostics": FlowDiagnostics,
                     "snapshot": VorticitySnapshot}
        self.sections, given = declare_sections(self, SECTIONS)
        self.require_name(topics.FLOW_SOLVER_NODE)
        self.num_shards = declare_node_parameter(self, NUM_SHARDS)
        run, graph = self.sections["run"], self.sections["graph"]
        self.timeout_s, self.startup_timeout_s = graph["timeout_s"], graph["startup_timeout_s"]
        self.max_steps = graph["max_steps"]
        self.paused = bool(graph["paused"])
        self.policy = LoggingPolicy.from_sections(run, graph)
        self.dns_ahead = bool(run["flow_thread"])      # the DNS steps while the shards' requests come
        self.sampling_threads = check_threads(run["swimmer_threads"])   # numba's, for the sampling

        self.flow = self._build_flow(run, given["flow"])
        if self.sampling_threads > 1:   # compile the threaded sampling now, not within the lockstep
            HeldFields(self.flow.sampling_fields(), None, self.flow.length, self.sampling_threads).sample(
                np.zeros((1, self.flow.dim)))
        self.u_rms, self.omega_rms, self.tau_omega = reference_scales(self.flow)
        self.start_time = self.flow.time
        self.end_time = self.start_time + run["duration"] * self.tau_omega
        self.decimation = self.policy.decimation(self.flow.n)
        self.dim = self.flow.dim
        bounds = shard_bounds(self.sections["swimmers"]["num_swimmers"], self.num_shards)
        self.counts = np.diff(bounds)

        lockstep = lockstep_qos()
        self.sample_publishers = [self.create_publisher(FlowSamples, topics.flow_samples(k), lockstep)
                                  for k in range(self.num_shards)]
        self.clock_publisher = self.create_publisher(Clock, topics.CLOCK, lockstep)
        self.diagnostics_publisher = self.create_publisher(FlowDiagnostics, topics.FLOW_DIAGNOSTICS,
                                                           lockstep)
        self.snapshot_publisher = self.create_publisher(VorticitySnapshot, topics.VORTICITY_SNAPSHOT,
                                                        lockstep)
        self.reference_publisher = self.create_publisher(FlowDiagnostics, topics.FLOW_REFERENCE,
                                                         latched_qos())
        self.parameters_publisher = self.create_publisher(String, topics.PARAMETERS, latched_qos())
        self.subscribe(SampleRequest, topics.SAMPLE_REQUESTS, self.on_request, lockstep,
                       senders=topics.shard_senders(self.num_shards))

        self.step = 0
        self.requests: dict[int, np.ndarray] = {}
        self._publish_parameters()
        self._publish_reference()

    # -- start-up ----------------------------------------------------------
    def _build_flow(self, run: dict[str, Any], given_flow: dict[str, Any]) -> Flow:
        """The engine's construction (:func:`~turbswim_ros.core.engine.build_flow`), flow RNG included."""
        try:
            flow = build_flow(given_flow, run, split_seeds(run["seed"])["flow"],
                              lambda text: self.get_logger().info(text))
        except ParameterError as exc:       # the grid's own checks (e.g. forcing below n/3)
            raise ParameterError(qualified(exc, "flow")) from None
        declared = self.sections["flow"]
        if (flow.dim, flow.n) != (declared["dimension"], declared["n"]):
            raise ParameterError(
                f"parameter 'flow.dimension' = {declared['dimension']} / 'flow.n' = {declared['n']} "
                f"is invalid: run.flow_state holds a {flow.dim}D flow of n = {flow.n}; set both in "
                "the flow section (the shards read them)")
        return flow

    def _publish_parameters(self) -> None:
        values = {**self.sections, "num_shards": self.num_shards}
        self.parameters_publisher.publish(fill(String(), parameters_record(self.get_name(), values)))

    def _publish_reference(self) -> None:
        record = reference_record(self.flow, self.flow.reference_statistics, self.tau_omega)
        self.send(self.reference_publisher, record)
        self.get_logger().info(
            f"flow {self.dim}D n={self.flow.n}: u_rms={self.u_rms:.6g} omega_rms={self.omega_rms:.6g} "
            f"tau_omega={self.tau_omega:.6g}; run to t={self.end_time:.6g}"
            + (f" or {self.max_steps} steps" if self.max_steps else ""))

    # -- input -------------------------------------------------------------
    def on_request(self, msg: Any) -> None:
        """Keep a shard's positions for the current step; drop anything else (counted, logged)."""
        what = f"SampleRequest(step {msg.step}, shard {msg.shard_id})"
        try:
            positions = positions_from_request(msg, num_shards=self.num_shards, dim=self.dim,
                                               counts=self.counts, length=self.flow.length)
            self.check_sender(int(msg.shard_id))
            check_step(int(msg.step), self.step)
            if int(msg.shard_id) in self.requests:
                raise Rejected("a second request of this shard for this step")
        except Rejected as exc:
            self.drop(what, str(exc), topics.SAMPLE_REQUESTS)
            return
        self.requests[int(msg.shard_id)] = positions.copy()

    def _wait_observers(self, observers: int) -> None:
        """Wait for ``graph.clock_observers`` /clock subscribers beside the learner (bounded)."""
        if observers:
            count = self.clock_publisher.get_subscription_count
            self.spin_until(lambda: count() >= 1 + observers,
                            lambda: f"{observers} observer(s) of {topics.CLOCK} besides the learner "
                                    f"(graph.clock_observers; {count() - 1} matched)")

    # -- pause (ros2 param set) ----------------------------------------------
    def live_parameters(self) -> dict[str, Callable[[Any], None]]:
        """``graph.paused``: holds the lockstep, changes nothing of the run (its log, its numbers)."""
        return {"graph.paused": lambda value: setattr(self, "paused", bool(value))}

    def _hold(self, n: int) -> None:
        """While ``graph.paused``: spin (callbacks, acknowledgements and live parameters go on)
        before iteration ``n`` is served, bounded by ``graph.timeout_s`` as the others' waits are."""
        if self.paused:
            self.get_logger().info(f"paused before iteration {n} (graph.paused)")
            self.spin_until(lambda: not self.paused,
                            f"graph.paused false to serve iteration {n} (paused longer than the peers wait)")
            self.get_logger().info(f"resumed at iteration {n}")

    # -- the lockstep --------------------------------------------------------
    def _missing_shards(self) -> list[int]:
        """The shards whose SampleRequest of the current step has not come yet."""
        return sorted(set(range(self.num_shards)) - set(self.requests))

    def _serve(self, n: int, start: Any, held: Any, diagnostics: Any, snapshot: Any) -> None:
        """Iteration ``n`` once every shard has asked: each shard's FlowSamples (from ``held``, the
        flow's fields at ``t_n``), ``/clock = t_n``, the diagnostics and snapshot of ``t_n`` if due."""
        self.spin_until(lambda: len(self.requests) == self.num_shards, lambda: (
            f"SampleRequest(step {n}) from every shard (missing {self._missing_shards()})"))
        self._hold(n)
        for shard in range(self.num_shards):
            with self.timed("sample"):
                samples = held.sample(self.requests[shard])
            with self.timed("publish"):
                record = flow_samples_record(n, start.time, start.dt, shard, samples, self.u_rms,
                                             self.omega_rms, start.final, self.dim)
                self.send(self.sample_publishers[shard], record)
        with self.timed("diagnostics"):
            self.send(self.clock_publisher, clock_record(start.time))
            if diagnostics is not None:
                self.send(self.diagnostics_publisher, diagnostics)
            if snapshot is not None:
                self.send(self.snapshot_publisher, snapshot)
        self.requests.clear()
        self.step = n + 1

    def run(self) -> None:
        flow, policy = self.flow, self.policy
        missing = self._missing_shards
        # The shards ask only once they have built their swimmers and met the learner: wait while
        # the missing ones are up (a shard started late, a slow start), not past one that is absent.
        self.wait_for_start(lambda: len(self.requests) == self.num_shards,
                            lambda: f"SampleRequest(step 0) from every shard (missing {missing()})",
                            lambda: [topics.shard_node_name(k) for k in missing()])
        # Everything published from now on is volatile: be sure it has readers.
        self.wait_matched([(p, f"swimmer shard {k}") for k, p in enumerate(self.sample_publishers)]
                          + [(self.clock_publisher, "the learner"),
                             (self.diagnostics_publisher, "the learner"),
                             (self.snapshot_publisher, "the learner")])
        self._wait_observers(self.sections["graph"]["clock_observers"])
        gradient = needs_velocity_gradient(self.sections["swimmers"])   # surfing, or observed
        side = FlowSide(flow, RunClock(self.end_time, self.max_steps), gradient=gradient,
                        threads=self.sampling_threads)
        # The DNS step of iteration n: in a thread while the requests are served (dns_ahead), else
        # after them, while the shards integrate; the last one always after them.
        steppers, watch = {True: FlowStepper(threaded=True), False: FlowStepper(threaded=False)}, Stopwatch()
        try:
            while True:
                n = side.step
                if n == 1:
                    self.reset_timings()             # the closing line covers iterations 1 ... end
                    watch.reset()
                start = side.begin()
                ahead = self.dns_ahead and not start.final
                with self.timed("prepare"):
                    # What iteration n publishes of the flow at t_n, taken before the DNS moves on.
                    held = side.hold() if ahead else side
                    diagnostics = snapshot = None
                    if policy.diagnostics(n):
                        k, E = flow.spectrum()
                        diag = {**flow.diagnostics(), "time": start.time, "dt": start.dt}
                        diagnostics = flow_diagnostics_record(diag, k, E, n)
                    if policy.snapshot(n):
                        snapshot = vorticity_snapshot_record(flow, n, self.decimation)
                with steppers[ahead].advancing(side, watch):
                    self._serve(n, start, held, diagnostics, snapshot)
                if start.final:
                    break
        finally:
            steppers[True].close()
        for part, seconds in watch.seconds.items():    # the DNS steps, and the waits for the thread's
            self.seconds[{"flow step": "dns", "flow wait": "dns_wait"}[part]] = seconds
        self.send(self.clock_publisher, clock_record(flow.time))     # the end, t_N
        self.spin_for(0.3)           # take (and count) what still waits in the readers: no shard asks now
        self.get_logger().info(f"done: {self.step} steps, t = {flow.time:.6g}; "
                               f"{self.closing_counts()}; {self.timings()}")
        self.wait_all_acked(self.sample_publishers + [self.clock_publisher, self.diagnostics_publisher,
                                                      self.snapshot_publisher])


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``flow_solver`` executable; returns the exit status (docs/protocol.md)."""
    return node_main(NODE_NAME, __doc__, FlowSolver, args)


if __name__ == "__main__":
    sys.exit(main())
