"""Only the graph's own publishers count: a message of exactly the expected step from anyone else is refused.

Found (docs/protocol.md, threat model): a process on the same domain could send
a well-formed ``StateChanges`` of exactly the step the learner waits for,
before the real one; the fake held, the real one was refused as a duplicate,
and the result changed (an empty report with ``final = True`` ended the run).
Law: each node accepts a topic's messages only from the publishers of the
graph's nodes (``flow_solver``, ``learner``, ``swimmer_<k>``), one publisher
per name, pinned by GID at its first message (``turbswim_ros/nodes/senders.py``);
a message's ``shard_id`` must be its sender's. The ROS-free rules first, then a
graph run under an impostor that answers every step, under a foreign name and
under the name of a shard.
"""

from __future__ import annotations

import re
import time
from types import SimpleNamespace

import pytest

from turbswim_ros import topics
from turbswim_ros.nodes.senders import PinConflict, SenderPin, gid_of
from test_graph import assert_same_learning, engine_reference, extract, launch_command, write_config
from test_graph_fuzz import closing_counts


def endpoint(name: str, gid: bytes, namespace: str = "/"):
    return SimpleNamespace(node_name=name, node_namespace=namespace, endpoint_gid=list(gid))


def test_a_pin_takes_one_publisher_per_graph_name_and_refuses_the_others():
    graph = [endpoint("swimmer_0", b"A" * 16), endpoint("swimmer_1", b"B" * 16)]
    pin = SenderPin("/t", {"swimmer_0": 0, "swimmer_1": 1}, lambda topic: graph)
    assert pin.offer(b"A" * 16, "a1") == [("a1", 0, None)]
    assert pin.offer(b"B" * 16, "b1") == [("b1", 1, None)]
    graph.append(endpoint("intruder", b"C" * 16))
    graph.append(endpoint("swimmer_0", b"D" * 16))          # an impostor started after the real node
    (_, role, reason), = pin.offer(b"C" * 16, "c1")
    assert role is None and "not a node of this graph" in reason and "/intruder" in reason
    (_, role, reason), = pin.offer(b"D" * 16, "d1")
    assert role is None and "second publisher named /swimmer_0" in reason
    assert pin.offer(b"A" * 16, "a2") == [("a2", 0, None)], "the pinned publisher keeps its place"
    (_, _, reason), = pin.offer(b"", "x")
    assert "no publisher GID" in reason

    # two publishers of one graph name before either is pinned: another graph, or an impostor first
    pin = SenderPin("/t", {"swimmer_0": 0}, lambda topic: [endpoint("swimmer_0", b"A" * 16),
                                                           endpoint("swimmer_0", b"B" * 16)])
    with pytest.raises(PinConflict, match="2 publishers named /swimmer_0 on /t: another graph"):
        pin.offer(b"B" * 16, "b1")


def test_a_pin_holds_messages_of_a_publisher_not_yet_named_in_order():
    now = [0.0]
    graph = [endpoint("_NODE_NAME_UNKNOWN_", b"A" * 16, "_NODE_NAMESPACE_UNKNOWN_")]
    pin = SenderPin("/t", {"flow_solver": "flow"}, lambda topic: graph, patience_s=5.0, clock=lambda: now[0])
    assert pin.offer(b"A" * 16, 1) == [] and pin.offer(b"A" * 16, 2) == [] and pin.waiting == 2
    assert pin.offer(b"Z" * 16, 9) == [], "a publisher not discovered at all waits too"
    graph[0] = endpoint("flow_solver", b"A" * 16)           # discovery caught up
    assert pin.release() == [(1, "flow", None), (2, "flow", None)], "held messages keep their order"
    now[0] = 6.0
    (item, role, reason), = pin.release()
    assert item == 9 and role is None and "not identified" in reason and pin.waiting == 0
    assert pin.offer(b"Y" * 16, 10) == []
    (_, _, reason), = pin.expire()
    assert "before the node finished" in reason


def test_the_gid_of_a_message_info():
    assert gid_of({"publisher_gid": {"implementation_identifier": "rmw_fastrtps_cpp", "data": b"\x01" * 16}}) \
        == b"\x01" * 16
    assert gid_of(None) == b"" and gid_of({"publisher_gid": None}) == b""


STEPS = 600
LATE = 3        # fakes of the last steps may reach the learner after it closed


def test_an_impostor_answering_every_step_changes_nothing(ros_built, rclpy_context, spawn_built, run_built,
                                                          tmp_path):
    """Fake StateChanges of exactly the step and time the learner waits for, sent as soon as the step
    starts (before the shards can answer), from a node of another name (there from the start) and
    from a second node named swimmer_0 (started once the graph runs): every one refused as foreign,
    the result the engine's, bitwise."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    import turbswim_ros.msg as msgs
    from turbswim_ros.nodes.graph_io import lockstep_qos

    config = write_config(tmp_path, graph={"max_steps": STEPS, "log_samples_interval": 0,
                                           "clock_observers": 1, "progress_interval": 50})
    executor = SingleThreadedExecutor(context=rclpy_context)
    impostors = [rclpy.create_node("intruder", context=rclpy_context)]
    executor.add_node(impostors[0])
    clocks: list = []
    publishers = [impostors[0].create_publisher(msgs.StateChanges, topics.STATE_CHANGES, lockstep_qos())]
    process = spawn_built(launch_command(config, tmp_path / "runs", "impostor", "--shards", "2"))
    sent = [0, 0]                                # fakes per impostor
    try:
        deadline = time.monotonic() + 240
        # The intruder observes /clock (the flow solver waits for it: graph.clock_observers) only once
        # the learner has matched its publisher, so that it answers every step from step 0 on.
        while not publishers[0].get_subscription_count() and process.poll() is None:
            assert time.monotonic() < deadline, "the learner never matched the intruder's publisher"
            executor.spin_once(timeout_sec=0.02)
        impostors[0].create_subscription(Clock, topics.CLOCK, clocks.append, lockstep_qos())
        answered = 0
        while process.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
            if len(impostors) == 1 and len(clocks) >= 10:   # the graph runs (pinned): a second "swimmer_0"
                impostors.append(rclpy.create_node("swimmer_0", context=rclpy_context))
                executor.add_node(impostors[1])
                publishers.append(impostors[1].create_publisher(msgs.StateChanges, topics.STATE_CHANGES,
                                                                lockstep_qos()))
            while answered < len(clocks) and answered < STEPS:
                stamp = clocks[answered].clock
                fake = msgs.StateChanges(step=answered, time=stamp.sec + stamp.nanosec * 1e-9, shard_id=0,
                                         num_arrivals=0, final=answered % 2 == 1)
                for k, publisher in enumerate(publishers):
                    if publisher.get_subscription_count():   # sent before the learner matched: lost
                        publisher.publish(fake)
                        sent[k] += 1
                answered += 1
    finally:
        executor.shutdown()
        for node in impostors:
            node.destroy_node()
    out, _ = process.communicate(timeout=60)
    assert process.returncode == 0, f"the graph must finish under an impostor:\n{out[-6000:]}"
    assert sent[0] == STEPS and sent[1] > 0, (
        f"fakes sent: intruder {sent[0]} (expected every one of the {STEPS} steps), second swimmer_0 "
        f"{sent[1]}")
    sent = sum(sent)
    refused = closing_counts(out)["learner"].get(topics.STATE_CHANGES, 0)
    reasons = re.search(rf"{re.escape(topics.STATE_CHANGES)}: ([^|;)]*)", out.split("[learner]")[-1])
    assert sent - 2 * LATE <= refused <= sent and reasons and reasons.group(1) == f"foreign {refused}", (
        f"the learner must refuse the {sent} fakes as foreign (all but those of the last {LATE} steps), "
        f"it refused {refused}:\n" + "\n".join(line for line in out.splitlines() if "done:" in line))
    got, _ = extract(run_built, tmp_path, tmp_path / "runs" / "impostor")
    assert_same_learning(got, engine_reference(steps=STEPS), "graph under an impostor vs engine")


def test_a_swimmer_must_carry_its_shards_name(ros_built, run_built, tmp_path):
    """The graph accepts shard k's messages from a node named swimmer_k only: another name is a
    start-up error naming the remap, not a run whose reports are all refused."""
    config = write_config(tmp_path)
    result = run_built([str(ros_built / "lib" / "turbswim_ros" / "swimmer"), "--ros-args", "--params-file",
                        str(config), "-p", "num_shards:=2", "-p", "shard_id:=1", "-r", "__node:=swimmer_0"],
                       timeout=60)
    assert result.returncode == 2, result.stderr
    assert "must be named 'swimmer_1'" in result.stderr and "__node:=swimmer_1" in result.stderr, result.stderr


def test_nodes_started_by_hand_wait_while_the_flow_solver_spins_up(ros_built, spawn_built, tmp_path):
    """Found: `ros2 launch` in a fresh folder failed, the swimmers' wait (graph.timeout_s) expiring while
    the flow solver still spun up its flow. Law: while a node named flow_solver is up, the swimmers and
    the learner wait for the run's first messages (a progress line every graph.timeout_s) up to
    graph.startup_timeout_s. Here the spin-up takes several timeouts."""
    import yaml

    config = write_config(tmp_path, sections={"run": {"flow_state": "auto", "spinup_time": 150.0,
                                                      "spinup_average": 5.0, "cache_dir": str(tmp_path / "cache")},
                                              "flow": {"n": 64}},
                          graph={"max_steps": 20, "timeout_s": 2.5, "swimmer_states_interval": 0})
    document = yaml.safe_load(config.read_text())
    document["/**"]["ros__parameters"]["num_shards"] = 1
    config.write_text(yaml.safe_dump(document))
    lib = ros_built / "lib" / "turbswim_ros"
    ros = ["--ros-args", "--params-file", str(config)]
    processes = {"flow_solver": spawn_built([str(lib / "flow_solver"), *ros]),
                 "swimmer_0": spawn_built([str(lib / "swimmer"), *ros, "-r", "__node:=swimmer_0",
                                           "-p", "shard_id:=0"]),
                 "learner": spawn_built([str(lib / "learner"), *ros, "-p", f"output_dir:={tmp_path / 'run'}"])}
    outputs = {}
    for name, process in processes.items():
        out, err = process.communicate(timeout=300)
        outputs[name] = out + err
    failed = [name for name, process in processes.items() if process.returncode != 0]
    assert not failed, "\n".join(f"{name} exited {processes[name].returncode}:\n{outputs[name][-2500:]}"
                                  for name in processes)
    for name in ("swimmer_0", "learner"):
        assert "still waiting for" in outputs[name] and "the flow solver is up" in outputs[name], (
            f"{name} must say why it waits past graph.timeout_s:\n{outputs[name][-2000:]}")
    assert (tmp_path / "run" / "graph.mcap").is_file()
