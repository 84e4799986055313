"""External control, in process and over topics: what a controller sends is what is learnt and recorded.

* A controller answering one constant discrete action puts every recorded
  transition, every Bellman update and every Q change on that action.
* For continuous ô the transition records the nearest discrete action
  (largest ô·ô_a); a direction 10° off T̂ records T̂, 80° off records T̂⊥.
* ``controller: external`` in the engine without an in-process controller
  (or a controller with another ``swimmers.controller``) is refused by name.
* An in-process controller answering ô = T̂ reproduces the internal naive
  controller bitwise.
* Over topics, a controller node answering T̂⊥ (discrete, without
  directions) gives bitwise the engine's run with the same controller in
  process, and every logged Q update is on T̂⊥.
"""

from __future__ import annotations

import numpy as np
import pytest

from turbswim_ros.core.engine import Engine
from turbswim_ros.core.params import ParameterError

T, MINUS_T, T_PERP, MINUS_T_PERP = range(4)
STEPS = 250


def config(controller: str = "external") -> dict:
    return {"run": {"seed": 5, "duration": 1000.0}, "flow": {"dimension": 2, "n": 16},
            "swimmers": {"num_swimmers": 80, "controller": controller},
            "learning": {"update_rule": "all"}}


def constant_action(action: int):
    def controller(observation):
        return np.full(len(observation.swimmer_id), action), None
    return controller


def rotated_target(angle: float):
    """ô = T̂ turned by ``angle`` (counter-clockwise): a continuous answer."""
    c, s = np.cos(angle), np.sin(angle)

    def controller(observation):
        t = observation.target_direction
        directions = np.stack([c * t[:, 0] - s * t[:, 1], s * t[:, 0] + c * t[:, 1]], axis=1)
        return np.full(len(t), -1), directions
    return controller


def run(engine: Engine) -> list:
    return [engine.step() for _ in range(STEPS)]


def recorded_actions(records) -> np.ndarray:
    return np.concatenate([r.state_changes.action for r in records])


def test_a_constant_discrete_action_is_what_is_learnt_and_recorded():
    engine = Engine(config(), controller=constant_action(T_PERP))
    q0 = engine.learner.q.copy()
    records = run(engine)
    actions = recorded_actions(records)
    assert actions.size > 50, "the test needs state changes"
    assert (actions == T_PERP).all(), f"recorded actions must be the controller's: {np.unique(actions)}"
    updates = engine.learner.history.updates()
    assert updates["action"].size and (updates["action"] == T_PERP).all(), (
        "every Bellman update must be on the action the controller sent")
    changed = np.argwhere(engine.learner.q != q0)
    assert changed.size and (changed[:, 1] == T_PERP).all(), "Q may change only in the column of T̂⊥"


@pytest.mark.parametrize("degrees, nearest", [(10.0, T), (80.0, T_PERP), (-100.0, MINUS_T_PERP),
                                              (170.0, MINUS_T)])
def test_a_continuous_direction_records_the_nearest_discrete_action(degrees, nearest):
    engine = Engine(config(), controller=rotated_target(np.radians(degrees)))
    actions = recorded_actions(run(engine))
    assert actions.size > 20 and (actions == nearest).all(), (
        f"ô at {degrees}° from T̂ must record action {nearest}: {np.unique(actions, return_counts=True)}")


def test_a_continuous_direction_steers_the_swimmer():
    straight = Engine(config(), controller=rotated_target(0.0))
    turned = Engine(config(), controller=rotated_target(np.radians(80.0)))
    run(straight), run(turned)
    assert not np.array_equal(straight.shards[0].master.position, turned.shards[0].master.position), (
        "the direction the controller sends must change the masters' motion")


def test_external_needs_a_controller_and_a_controller_needs_external():
    with pytest.raises(ParameterError, match="swimmers.controller.*in-process controller"):
        Engine(config())
    with pytest.raises(ParameterError, match="swimmers.controller"):
        Engine(config("naive"), controller=constant_action(T))


def test_an_in_process_naive_controller_reproduces_the_internal_one_bitwise():
    internal = Engine(config("naive"))
    external = Engine(config(), controller=rotated_target(0.0))
    a, b = run(internal), run(external)
    for ra, rb in zip(a, b):
        assert np.array_equal(ra.arrivals.arrival_time, rb.arrivals.arrival_time)
        assert np.array_equal(ra.arrivals.swimmer_id, rb.arrivals.swimmer_id)
    assert np.array_equal(internal.shards[0].master.position, external.shards[0].master.position), (
        "ô = T̂ from an in-process controller must be bitwise the internal naive controller")


# ---------------------------------------------------------------------------- over topics
GRAPH_STEPS = 120


def test_a_ros_controller_sending_one_action_is_learnt_and_logged_as_the_engine_does(
        ros_built, rclpy_context, spawn_built, run_built, tmp_path):
    """A controller node answering T̂⊥ for all (empty control_direction: discrete answers need none)
    gives bitwise the learning and arrivals of the engine with the same in-process controller."""
    import array

    from rclpy.executors import SingleThreadedExecutor

    from test_graph import BASE, assert_same_learning, extract, launch_command, write_config
    from turbswim_ros import topics
    from turbswim_ros.msg import ControlAction, ControlObservation
    from turbswim_ros.nodes.graph_io import lockstep_qos

    config = write_config(tmp_path, sections={"swimmers": {"controller": "external"}},
                          graph={"max_steps": GRAPH_STEPS, "log_samples_interval": 0})
    import rclpy

    node = rclpy.create_node("constant_controller", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    publisher = node.create_publisher(ControlAction, topics.control_action(0), lockstep_qos())

    def answer(msg) -> None:
        reply = ControlAction(step=msg.step, shard_id=msg.shard_id, swimmer_id=msg.swimmer_id)
        reply.action = array.array("h", [T_PERP]) * len(msg.swimmer_id)
        publisher.publish(reply)

    node.create_subscription(ControlObservation, topics.control_observation(0), answer, lockstep_qos())
    process = spawn_built(launch_command(config, tmp_path / "runs", "constant", "--shards", "1"))
    try:
        while process.poll() is None:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
    out, err = process.communicate(timeout=30)
    assert process.returncode == 0, f"the graph with an external controller failed:\n{out[-5000:]}\n{err[-2000:]}"
    assert "0 control timeout(s)" in out, "every step must have been answered:\n" + out[-3000:]
    got, _ = extract(run_built, tmp_path, tmp_path / "runs" / "constant")
    assert got["q_action"].size and (got["q_action"] == T_PERP).all(), (
        f"the logged Q updates must be on the action the controller sent: {np.unique(got['q_action'])}")

    reference = {key: dict(value) for key, value in BASE.items()}
    reference["swimmers"]["controller"] = "external"
    engine = Engine(reference, controller=constant_action(T_PERP))
    for _ in range(GRAPH_STEPS):
        engine.step()
    assert_same_learning(got, {"history": engine.learner.history.updates(), "q": engine.learner.q,
                               "version": engine.learner.version, "arrivals": engine.arrivals.to_arrays()},
                         "graph with a ROS controller vs engine with the same in-process controller")
