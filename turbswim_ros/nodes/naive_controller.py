"""naive_controller: an example external controller, ô = T̂ for every swimmer, over topics.

    ros2 run turbswim_ros naive_controller --ros-args --params-file config/graph2d.yaml -p num_shards:=2

Shards run with ``swimmers.controller: external`` publish a
``ControlObservation`` per iteration (positions, directions, the unit vector
T̂ toward the target and the distance to it, the local flow — u, ω and, when
sampled, ∂u_i/∂x_j —, the state, and the scales u_rms, ω_rms, τ_Ω, dt, V_s, B,
L) and wait for a ``ControlAction`` with the same ``(step, shard_id)``; after
``graph.control_max_timeouts`` unanswered steps in a row they give the
controller up (``graph.on_controller_loss``). This node answers every
observation with the target direction itself (``control_direction = T̂``,
``action = -1``), copying the observation's bytes, so a graph driven by it
moves its masters bitwise as ``controller: naive`` does: the template for a
user's own policy. It needs no physics and stops by itself once every shard
it served has left the graph (or on SIGINT/SIGTERM).
"""

from __future__ import annotations

import array
import sys
import time as wallclock
from typing import Any, Sequence

from std_msgs.msg import String

from .. import topics
from ..io.records import parameters_record
from .graph_io import fill, latched_qos, lockstep_qos, publish_when_matched
from .ros_params import NUM_SHARDS, declare_node_parameter, declare_sections
from .runner import GraphNode, StopFlag, node_main

NODE_NAME = "naive_controller"


class NaiveController(GraphNode):
    """Answers each shard's observation with ô = T̂."""

    def __init__(self, stop: StopFlag) -> None:
        super().__init__(NODE_NAME, stop)
        from turbswim_ros.msg import ControlAction, ControlObservation

        self._ControlAction = ControlAction
        sections, _ = declare_sections(self, ("graph",))
        self.timeout_s = sections["graph"]["timeout_s"]
        self.num_shards = declare_node_parameter(self, NUM_SHARDS)
        lockstep = lockstep_qos()
        self.action_publishers = [self.create_publisher(ControlAction, topics.control_action(k), lockstep)
                                  for k in range(self.num_shards)]
        self.observation_subscriptions = [
            self.subscribe(ControlObservation, topics.control_observation(k), self._answer(k), lockstep,
                           senders={topics.shard_node_name(k): k})
            for k in range(self.num_shards)]
        self.create_publisher(String, topics.PARAMETERS, latched_qos()).publish(fill(String(), parameters_record(
            self.get_name(), {**sections, "num_shards": self.num_shards})))
        self.answered = 0

    def _answer(self, shard: int):
        publisher = self.action_publishers[shard]

        def callback(msg: Any) -> None:
            if int(msg.shard_id) != shard or len(msg.target_direction) != len(msg.swimmer_id) * msg.dimension:
                self.drop(f"ControlObservation(step {msg.step}, shard {msg.shard_id})",
                          "wrong shard or array lengths", topics.control_observation(shard))
                return
            out = self._ControlAction(step=msg.step, shard_id=msg.shard_id)
            out.header = msg.header
            out.swimmer_id = msg.swimmer_id
            out.control_direction = msg.target_direction            # ô = T̂, the same bytes
            out.action = array.array("h", [-1]) * len(msg.swimmer_id)
            publish_when_matched(publisher, out)         # its first answer must not be lost
            self.answered += 1
        return callback

    def run(self) -> None:
        self.spin_until(lambda: all(s.get_publisher_count() for s in self.observation_subscriptions),
                        f"the {self.num_shards} shard(s) with controller external")
        self.get_logger().info(f"steering the masters of {self.num_shards} shard(s) with ô = T̂")
        last_seen = wallclock.monotonic()
        while True:
            self.spin_once()
            if any(s.get_publisher_count() for s in self.observation_subscriptions):
                last_seen = wallclock.monotonic()
            elif wallclock.monotonic() - last_seen > 1.0:
                break
        self.get_logger().info(f"every shard has left: {self.answered} observation(s) answered, "
                               f"{self.closing_counts()}")


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``naive_controller`` executable; returns the exit status (docs/protocol.md)."""
    return node_main(NODE_NAME, __doc__, NaiveController, args)


if __name__ == "__main__":
    sys.exit(main())
