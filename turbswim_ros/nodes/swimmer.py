"""swimmer: one shard of swimmers (masters, their slaves, naive) as a node.

    ros2 run turbswim_ros swimmer --ros-args --params-file config/graph2d.yaml \\
        -r __node:=swimmer_0 -p shard_id:=0 -p num_shards:=2

The shard owns the swimmers of global ids ``[b_k, b_{k+1})`` of both
populations (:class:`~turbswim_ros.core.shard.SwimmerShard`, the code the
in-process engine runs) and knows only what is sampled at its swimmers: it
never sees the flow field. Its random streams are keyed by swimmer id, so the
results do not depend on the number of shards.

Iteration ``n`` (``docs/protocol.md``): ``SwimmerStates(n)`` every
``graph.swimmer_states_interval`` steps, ``SampleRequest(n)``; then with
``FlowSamples(n)`` and the ``QMatrix`` of version ``v_0 + n`` (the updates
of iterations ``< n``, the engine's semantics) it senses, publishes
``StateChanges(n)`` always (the step-complete signal; ``num_arrivals`` and
``final`` included) and ``Arrivals(n)`` when there are any; with
``controller: external`` it publishes ``ControlObservation(n)`` and waits up
to ``graph.control_timeout_s`` for ``ControlAction(n)`` (else a warning and
the naive ô = T̂ for every master, for that step; after
``graph.control_max_timeouts`` consecutive timeouts the controller is lost:
the shard stops with an error naming it, or with ``graph.on_controller_loss:
naive`` warns once and steers ô = T̂ for the rest of the run without waiting);
then it integrates its swimmers over ``dt_n``. Malformed input is counted,
logged and dropped; ``ShardStatus`` reports the counts, the naive fallbacks
and the controller's node names.
"""

from __future__ import annotations

import sys
import time as wallclock
from typing import Any, Sequence

import numpy as np
from std_msgs.msg import String

from .. import topics
from ..core.engine import split_seeds
from ..core.params import ParameterError
from ..core.shard import SenseResult, SwimmerShard, sample_width
from ..core.row_threads import check_threads
from ..core.states import state_space as make_state_space
from ..core.grid import BOX_LENGTH
from ..core.iteration import IterationStart, ShardReport
from ..io.log_policy import LoggingPolicy
from ..io.records import (arrivals_record, parameters_record, shard_status_record, state_changes_record,
                          swimmer_states_record)
from .graph_io import (Rejected, control_from_message, control_observation_record, fill, latched_qos,
                       lockstep_qos, q_from_message, q_qos, sample_request_record, samples_from_message)
from .ros_params import NUM_SHARDS, SHARD_ID, declare_node_parameter, declare_sections
from .runner import GraphError, GraphNode, StopFlag, node_main

NODE_NAME = "swimmer"
SECTIONS = ("run", "flow", "swimmers", "states", "learning", "graph")


class Swimmer(GraphNode):
    """A shard of swimmers driven by the flow solver's samples and the learner's Q matrix."""

    def __init__(self, stop: StopFlag) -> None:
        super().__init__(NODE_NAME, stop)
        from turbswim_ros.msg import (Arrivals, ControlAction, ControlObservation, FlowDiagnostics,
                                      FlowSamples, QMatrix, SampleRequest, ShardStatus, StateChanges,
                                      SwimmerStates)

        self._msg = {"request": SampleRequest, "changes": StateChanges, "arrivals": Arrivals,
                     "states": SwimmerStates, "status": ShardStatus, "observation": ControlObservation}
        self.sections, self.given = declare_sections(self, SECTIONS)
        self.threads = check_threads(self.sections["run"]["swimmer_threads"])   # numba's, for sense, advance
        self.num_shards = declare_node_parameter(self, NUM_SHARDS)
        self.shard_id = declare_node_parameter(self, SHARD_ID)
        if self.shard_id >= self.num_shards:
            raise ParameterError(f"parameter 'shard_id' = {self.shard_id} is invalid: allowed an integer "
                                 f"in [0, {self.num_shards - 1}] (num_shards = {self.num_shards})")
        self.require_name(topics.shard_node_name(self.shard_id), f" -p shard_id:={self.shard_id}")
        graph = self.sections["graph"]
        self.timeout_s, self.startup_timeout_s = graph["timeout_s"], graph["startup_timeout_s"]
        self.control_timeout_s = graph["control_timeout_s"]
        self.control_max_timeouts = graph["control_max_timeouts"]
        self.on_controller_loss = graph["on_controller_loss"]
        self.policy = LoggingPolicy.from_sections(self.sections["run"], graph)
        self.controller = self.sections["swimmers"]["controller"]
        flow = self.sections["flow"]
        self.dim, self.length = flow["dimension"], BOX_LENGTH
        self.num_fields = sample_width(self.dim, self.sections["swimmers"])   # u, ω (, ∇u if needed)
        self.state_space = make_state_space(self.dim, **self.sections["states"])
        self.seed = split_seeds(self.sections["run"]["seed"])["swimmers"]
        self.shard: SwimmerShard | None = None      # built when the reference statistics arrive

        k = self.shard_id
        lockstep = lockstep_qos()
        self.request_publisher = self.create_publisher(SampleRequest, topics.SAMPLE_REQUESTS, lockstep)
        self.changes_publisher = self.create_publisher(StateChanges, topics.STATE_CHANGES, lockstep)
        self.arrivals_publisher = self.create_publisher(Arrivals, topics.ARRIVALS, lockstep)
        self.states_publisher = self.create_publisher(SwimmerStates, topics.SWIMMER_STATES, lockstep)
        self.status_publisher = self.create_publisher(ShardStatus, topics.SHARD_STATUS, lockstep)
        self.parameters_publisher = self.create_publisher(String, topics.PARAMETERS, latched_qos())
        flow_solver, learner = {topics.FLOW_SOLVER_NODE: "flow"}, {topics.LEARNER_NODE: "learner"}
        self.samples_subscription = self.subscribe(FlowSamples, topics.flow_samples(k), self.on_samples,
                                                   lockstep, senders=flow_solver)
        self.q_subscription = self.subscribe(QMatrix, topics.Q_MATRIX, self.on_q, q_qos(), senders=learner)
        self.subscribe(FlowDiagnostics, topics.FLOW_REFERENCE, self.on_reference, latched_qos(),
                       senders=flow_solver)
        self.external = self.controller == "external"
        if self.external:
            self.observation_publisher = self.create_publisher(ControlObservation,
                                                               topics.control_observation(k), lockstep)
            self.action_subscription = self.subscribe(ControlAction, topics.control_action(k),
                                                      self.on_action, lockstep)

        self.step = 0
        self.reference: Any = None
        self.samples: Any = None                 # FlowSamples of the current step
        self.q_base: int | None = None           # version of the first Q received (0 for a fresh learner)
        self.q_versions: dict[int, np.ndarray] = {}
        self.action: Any = None                  # (rows, directions, actions) of the current step
        self.awaiting_action = False
        self.reported_changes = 0
        self.reported_arrivals = 0
        self.control_timeouts = 0                # steps without an answer in time (all)
        self.consecutive_timeouts = 0            # ... since the last answer
        self.control_fallbacks = 0               # steps steered ô = T̂ for want of an answer
        self.controller_nodes: list[str] = []    # last seen publishing ControlAction for this shard
        self.controller_lost = False             # on_controller_loss: naive has switched for good
        self.parameters_publisher.publish(fill(String(), parameters_record(
            self.get_name(), {**self.sections, "num_shards": self.num_shards, "shard_id": k})))

    # -- input ---------------------------------------------------------------
    def on_reference(self, msg: Any) -> None:
        if not (np.isfinite(msg.u_rms) and np.isfinite(msg.omega_rms) and msg.u_rms > 0 and msg.omega_rms > 0):
            self.drop("reference statistics", f"u_rms={msg.u_rms}, omega_rms={msg.omega_rms} not positive",
                      topics.FLOW_REFERENCE)
            return
        if self.reference is not None:
            self.drop("reference statistics", "a second reference (the first one holds)", topics.FLOW_REFERENCE)
            return
        self.reference = msg

    def on_samples(self, msg: Any) -> None:
        what = f"FlowSamples(step {msg.step}, shard {msg.shard_id})"
        try:
            if self.shard is None:
                raise Rejected("the shard is not started yet")
            if self.samples is not None and int(msg.step) == self.step:
                raise Rejected("a second FlowSamples for this step")
            samples_from_message(msg, shard_id=self.shard_id, step=self.step,
                                 count=self.shard.num_local, rows=self.shard.sample_rows,
                                 num_fields=self.num_fields, dim=self.dim)
        except Rejected as exc:
            self.drop(what, str(exc), topics.flow_samples(self.shard_id))
            return
        self.samples = msg

    def on_q(self, msg: Any) -> None:
        version = int(msg.version)
        what = f"QMatrix(version {version})"
        try:
            q = q_from_message(msg, num_states=self.state_space.num_states,
                               num_actions=self.state_space.num_actions)
            if self.q_base is not None and version < self.q_base + self.step:
                raise Rejected(f"stale version; this shard is at step {self.step}")
            if self.q_base is not None and version > self.q_base + self.step + 1:
                raise Rejected(f"future version; this shard is at step {self.step} (needs version "
                               f"{self.q_base + self.step}, the learner is at most one ahead)")
            if version in self.q_versions:
                raise Rejected("a second QMatrix of this version (the first one holds)")
        except Rejected as exc:
            self.drop(what, str(exc), topics.Q_MATRIX)
            return
        if self.q_base is None:
            self.q_base = version
        self.q_versions.setdefault(version, q)

    def on_action(self, msg: Any) -> None:
        what = f"ControlAction(step {msg.step}, shard {msg.shard_id})"
        try:
            if self.shard is None:
                raise Rejected("the shard is not started yet")
            action = control_from_message(msg, shard_id=self.shard_id, step=self.step,
                                          ids=self.shard.master.ids, dim=self.dim,
                                          num_actions=self.state_space.num_actions)
            if not self.awaiting_action or self.action is not None:
                raise Rejected(f"no observation awaits an answer (shard at step {self.step})")
            self.action = action
        except Rejected as exc:
            self.drop(what, str(exc), topics.control_action(self.shard_id))

    # -- start-up --------------------------------------------------------------
    def _start(self) -> None:
        self.wait_for_start(lambda: self.reference is not None,
                            f"the flow solver's reference statistics on {topics.FLOW_REFERENCE}")
        ref = self.reference
        self.shard = SwimmerShard(self.sections["swimmers"], self.state_space, dim=self.dim,
                                  length=self.length, seed=self.seed, u_rms=float(ref.u_rms),
                                  omega_rms=float(ref.omega_rms),
                                  epsilon=self.sections["learning"]["epsilon"],
                                  tie_break=self.sections["learning"]["tie_break"], shard_id=self.shard_id,
                                  num_shards=self.num_shards, time=float(ref.time),
                                  threads=self.threads)
        if self.threads > 1:            # compile the threaded kernels now, not within the lockstep
            self.shard.warm_up()
        self.time = float(ref.time)
        # The peers are up and started: while they stay in the ROS graph, a slow discovery is waited for.
        peers = lambda: [topics.FLOW_SOLVER_NODE, topics.LEARNER_NODE]  # noqa: E731
        self.wait_for_start(lambda: self.q_base is not None,
                            f"the learner's first Q matrix on {topics.Q_MATRIX}", lambda: [topics.LEARNER_NODE])
        endpoints = [(self.request_publisher, "the flow solver"), (self.changes_publisher, "the learner"),
                     (self.arrivals_publisher, "the learner"), (self.status_publisher, "the learner"),
                     (self.samples_subscription, "the flow solver")]
        if self.policy.swimmer_states_interval:
            endpoints.append((self.states_publisher, "the learner"))
        self.wait_matched(endpoints, peers)
        if self.external:
            self.get_logger().info(f"waiting for the external controller on "
                                   f"{topics.control_action(self.shard_id)} (graph.timeout_s)")
            self.wait_matched([(self.observation_publisher, "an external controller"),
                               (self.action_subscription, "an external controller")])
        if self.external:
            self.controller_nodes = self._controllers()
            self.get_logger().info(f"controller: {', '.join(self.controller_nodes)}")
        self.get_logger().info(
            f"shard {self.shard_id}/{self.num_shards}: {self.shard.num_local} smart + "
            f"{self.shard.num_local} naive swimmers (ids {self.shard.master.ids[:1].tolist()}..), "
            f"controller {self.controller}")

    # -- the lockstep ----------------------------------------------------------
    def run(self) -> None:
        self._start()
        shard = self.shard
        while True:
            n = self.step
            if n == 1:
                self.reset_timings()             # the closing line covers iterations 1 ... end
            with self.timed("publish"):
                if self.policy.swimmer_states(n):
                    self.send(self.states_publisher, swimmer_states_record(shard, n, self.time))
                self.send(self.request_publisher, sample_request_record(
                    n, self.time, self.shard_id, shard.sample_positions()))
            version = self.q_base + n
            self.spin_until(lambda: self.samples is not None and version in self.q_versions,
                            lambda: " and ".join(
                                ([] if self.samples is not None else [f"FlowSamples(step {n}) from the flow solver"])
                                + ([] if version in self.q_versions else
                                   [f"QMatrix(version {version}) from the learner"])))
            msg = self.samples
            start = IterationStart(n, float(msg.time), float(msg.dt), bool(msg.final))
            time, dt, final = start.time, start.dt, start.final
            samples = np.frombuffer(msg.values, dtype=np.float64).reshape(-1, self.num_fields)
            q = self.q_versions.pop(version) if self.controller == "adversarial_q" else None
            for old in [v for v in self.q_versions if v <= version]:
                del self.q_versions[old]
            with self.timed("sense"):
                result = shard.sense(samples, n, time, dt, q)
            arrivals, report = result.arrivals, ShardReport.of(self.shard_id, start, result)
            with self.timed("publish"):
                self.send(self.changes_publisher, state_changes_record(
                    report.changes, time, shard_id=self.shard_id, num_arrivals=report.num_arrivals,
                    final=final))
                if len(arrivals):
                    self.send(self.arrivals_publisher, arrivals_record(arrivals, n, time, self.shard_id))
            self.reported_changes += len(result.state_changes)
            self.reported_arrivals += len(arrivals)
            if self.external:
                with self.timed("control"):
                    self._external_control(result, n)
            with self.timed("advance"):
                shard.advance(dt)
            self.samples = None
            self.time = time + dt                      # t_{n+1}, as the flow computes it
            if self.policy.status(n, final):
                self._publish_status(n, time)
            if final:
                break
            self.step = n + 1
        self.get_logger().info(f"done: {self.step + 1} steps, {self.reported_arrivals} arrivals, "
                               f"{self.control_timeouts} control timeout(s), {self.control_fallbacks} "
                               f"naive fallback(s), {self.closing_counts()}; {self.timings()}")
        self.wait_all_acked([self.changes_publisher, self.arrivals_publisher, self.status_publisher,
                             self.states_publisher])


    def _controllers(self) -> list[str]:
        """The nodes publishing ControlAction for this shard; more than one is an error (they race)."""
        infos = self.get_publishers_info_by_topic(topics.control_action(self.shard_id))
        names = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
        if len(names) > 1:
            raise GraphError(f"{len(names)} controllers publish on {topics.control_action(self.shard_id)}: "
                             f"{', '.join(names)}; one controller per shard (their answers would race)")
        return names

    def _external_control(self, result: SenseResult, n: int) -> None:
        """Publish the observation, wait for the controller's answer (bounded), impose it; ô = T̂
        for every master when none comes, and for good once the controller is lost (naive)."""
        if self.controller_lost:
            self._naive_fallback(result)
            return
        self.controller_nodes = self._controllers() or self.controller_nodes
        shard = self.shard
        self.action, self.awaiting_action = None, True
        self.send(self.observation_publisher, control_observation_record(result.observation, self.shard_id))
        deadline = wallclock.monotonic() + self.control_timeout_s
        while self.action is None and wallclock.monotonic() < deadline:
            self.spin_once(min(0.05, max(deadline - wallclock.monotonic(), 0.0)))
        self.awaiting_action = False
        if self.action is None:
            self.control_timeouts += 1
            self.consecutive_timeouts += 1
            if self.control_timeouts <= 10 or self.control_timeouts % 100 == 0:
                self.get_logger().warning(
                    f"no ControlAction for step {n} within {self.control_timeout_s:g} s "
                    f"(graph.control_timeout_s): naive fallback ô = T̂ for all "
                    f"{shard.num_local} swimmers ({self.control_timeouts} timeout(s) so far)")
            self._naive_fallback(result)
            if self.consecutive_timeouts >= self.control_max_timeouts:
                self._controller_loss(n)
            return
        self.consecutive_timeouts = 0
        rows, directions, actions = self.action
        shard.apply_control(rows, actions, directions)      # ô = T̂ for swimmers the answer leaves out

    def _naive_fallback(self, result: SenseResult) -> None:
        """ô = T̂ for every master this step (recorded as the nearest action, T̂), as naive_controller."""
        target = result.observation.target_direction
        self.shard.apply_control(np.arange(len(target)), np.full(len(target), -1), target)
        self.control_fallbacks += 1

    def _controller_loss(self, n: int) -> None:
        """``graph.control_max_timeouts`` timeouts in a row: stop naming the controller, or go naive."""
        k = self.control_max_timeouts
        who = ", ".join(self.controller_nodes) or "no controller"
        text = (f"external controller lost: {who} sent no ControlAction on "
                f"{topics.control_action(self.shard_id)} for {k} consecutive step(s) ({n - k + 1}..{n}; "
                f"graph.control_max_timeouts = {k}, graph.control_timeout_s = {self.control_timeout_s:g})")
        if self.on_controller_loss == "stop":
            raise GraphError(f"{text}; stopping (graph.on_controller_loss: stop; 'naive' would go on "
                             "with ô = T̂)")
        self.get_logger().warning(f"{text}; switching to the naive controller ô = T̂ for the rest of the "
                                  "run, without waiting (graph.on_controller_loss: naive)")
        self.controller_lost = True

    def _publish_status(self, n: int, time: float) -> None:
        self.send(self.status_publisher, shard_status_record(
            n, time, self.shard_id, self.num_shards, 3 * self.shard.num_local, self.reported_changes,
            self.reported_arrivals, self.dropped, self.rejections.rows(), self.control_fallbacks,
            self.controller_nodes))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``swimmer`` executable; returns the exit status (docs/protocol.md)."""
    return node_main(NODE_NAME, __doc__, Swimmer, args)


if __name__ == "__main__":
    sys.exit(main())
