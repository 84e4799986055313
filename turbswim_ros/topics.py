"""Topic names and message types of the node graph, in one place (no rclpy).

The nodes publish and subscribe on these names, the learner logs them to
MCAP, the replay node republishes them, and the report reads them back, so
none of those can drift apart. Per-shard topics take the shard id.
"""

from __future__ import annotations

PACKAGE = "turbswim_ros"

CLOCK = "/clock"
PARAMETERS = "/turbswim/parameters"
FLOW_DIAGNOSTICS = "/turbswim/flow/diagnostics"
#: The flow's reference statistics (u_rms, ω_rms that set V_s, B, ω₀ and τ_Ω), published
#: once by the flow solver at start-up, transient_local (late joiners get it).
FLOW_REFERENCE = "/turbswim/flow/reference"
VORTICITY_SNAPSHOT = "/turbswim/flow/vorticity"
SAMPLE_REQUESTS = "/turbswim/sample_requests"
STATE_CHANGES = "/turbswim/state_changes"
ARRIVALS = "/turbswim/arrivals"
Q_MATRIX = "/turbswim/q_matrix"
SWIMMER_STATES = "/turbswim/swimmer_states"
SHARD_STATUS = "/turbswim/shard_status"


def flow_samples(shard_id: int) -> str:
    """Local flow samples for one shard (flow_solver → swimmer)."""
    return f"/turbswim/shard_{int(shard_id)}/flow_samples"


def control_observation(shard_id: int) -> str:
    """What an external controller of one shard observes (swimmer → controller)."""
    return f"/turbswim/shard_{int(shard_id)}/control_observation"


def control_action(shard_id: int) -> str:
    """Control directions from an external controller (controller → swimmer)."""
    return f"/turbswim/shard_{int(shard_id)}/control_action"


#: The graph's node names; a node accepts the graph's messages only from publishers of these nodes
#: (:mod:`turbswim_ros.nodes.senders`), so they are fixed (a namespace of one's own is free).
FLOW_SOLVER_NODE = "flow_solver"
LEARNER_NODE = "learner"


def shard_node_name(shard_id: int) -> str:
    """The swimmer node of one shard (``-r __node:=swimmer_<k>``)."""
    return f"swimmer_{int(shard_id)}"


def shard_senders(num_shards: int) -> dict[str, int]:
    """``{node name: shard id}`` of every swimmer node: the accepted senders of the shards' topics."""
    return {shard_node_name(k): k for k in range(num_shards)}


#: Message type of each fixed topic, as ``pkg/msg/Type``.
TYPES = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    PARAMETERS: "std_msgs/msg/String",
    FLOW_DIAGNOSTICS: f"{PACKAGE}/msg/FlowDiagnostics",
    FLOW_REFERENCE: f"{PACKAGE}/msg/FlowDiagnostics",
    VORTICITY_SNAPSHOT: f"{PACKAGE}/msg/VorticitySnapshot",
    SAMPLE_REQUESTS: f"{PACKAGE}/msg/SampleRequest",
    STATE_CHANGES: f"{PACKAGE}/msg/StateChanges",
    ARRIVALS: f"{PACKAGE}/msg/Arrivals",
    Q_MATRIX: f"{PACKAGE}/msg/QMatrix",
    SWIMMER_STATES: f"{PACKAGE}/msg/SwimmerStates",
    SHARD_STATUS: f"{PACKAGE}/msg/ShardStatus",
}

#: Message type of the per-shard topics, by the function that names them.
SHARD_TYPES = {
    "flow_samples": f"{PACKAGE}/msg/FlowSamples",
    "control_observation": f"{PACKAGE}/msg/ControlObservation",
    "control_action": f"{PACKAGE}/msg/ControlAction",
}


def type_of(topic: str) -> str:
    """The message type of any topic of the graph."""
    if topic in TYPES:
        return TYPES[topic]
    for suffix, type_name in SHARD_TYPES.items():
        if topic.startswith("/turbswim/shard_") and topic.endswith("/" + suffix):
            return type_name
    raise KeyError(f"not a topic of the turbswim graph: {topic}")
