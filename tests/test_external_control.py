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
* The observation is complete: with ``observe_velocity_gradient`` it holds
  ∂u_i/∂x_j equal to ``Flow.sample_velocity_gradient`` at the masters, the
  minimum-image target distance (X + |X − X_T| T̂ ≡ X_T on the torus) and the
  scales (u_rms, ω_rms, τ_Ω, dt, V_s, B, L); in process and over the topic,
  the same numbers.
* Liveness: after ``graph.control_max_timeouts`` unanswered steps in a row
  the controller is lost; a killed controller stops the run (exit 1) with an
  error naming it, long before the run's end; with ``on_controller_loss:
  naive`` the run completes naive without waiting again, a warning naming the
  controller once, and the naive fallbacks counted in ShardStatus and
  summary.json.
"""

from __future__ import annotations

import array
import json
import re
import time

import numpy as np
import pytest

from turbswim_ros.core.engine import Engine
from turbswim_ros.core.geometry import wrap
from turbswim_ros.core.params import ParameterError
from turbswim_ros.core.run_file import resolve_sections
from turbswim_ros.core.shard import needs_velocity_gradient, sample_width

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
    from turbswim_ros.nodes.graph_io import lockstep_qos, publish_when_matched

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
        publish_when_matched(publisher, reply)        # a first answer sent before the match is lost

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


# ---------------------------------------------------------------------------- the observation
OBSERVED_STEP = 3


def observing(engine_box: list, seen: dict, step: int = OBSERVED_STEP):
    """ô = T̂, and at ``step`` the observation with the flow's own gradient at the masters beside it."""
    def controller(observation):
        if observation.step == step:
            flow = engine_box[0].flow
            seen["observation"] = observation
            seen["flow_gradient"] = flow.sample_velocity_gradient(observation.position)
            seen["target"] = engine_box[0].shards[0].master.target.copy()
        return np.full(len(observation.swimmer_id), -1), observation.target_direction
    return controller


def observed_engine(base: dict, steps: int = OBSERVED_STEP + 1) -> tuple[Engine, dict]:
    box, seen = [], {}
    engine = Engine(base, controller=observing(box, seen))
    box.append(engine)
    records = [engine.step() for _ in range(steps)]
    seen["dt"] = records[OBSERVED_STEP].dt
    return engine, seen


def assert_scales(scales, engine: Engine, dt: float) -> None:
    swimmers = engine.sections["swimmers"]
    want = {"u_rms": engine.u_rms, "omega_rms": engine.omega_rms, "tau_omega": engine.tau_omega, "dt": dt,
            "swim_speed": swimmers["swim_speed_ratio"] * engine.u_rms,
            "reorientation_time": swimmers["reorientation_ratio"] / engine.omega_rms,
            "box_length": engine.flow.length}
    for name, value in want.items():
        assert getattr(scales, name) == pytest.approx(value, rel=1e-12), f"scale {name}"


def test_which_controllers_sample_the_velocity_gradient():
    table = [({"controller": "surfing"}, True), ({"controller": "external"}, False),
             ({"controller": "external", "observe_velocity_gradient": True}, True),
             ({"controller": "naive", "observe_velocity_gradient": True}, False),
             ({"controller": "adversarial_q"}, False)]
    for section, needed in table:
        assert needs_velocity_gradient(section) is needed, section
        assert sample_width(3, section) == 6 + (9 if needed else 0), section


def test_the_observation_holds_the_gradient_the_target_distance_and_the_scales():
    base = config()
    base["swimmers"]["observe_velocity_gradient"] = True
    engine, seen = observed_engine(base)
    obs = seen["observation"]
    count = len(obs.swimmer_id)
    assert obs.velocity_gradient.shape == (count, 2, 2)
    np.testing.assert_allclose(obs.velocity_gradient, seen["flow_gradient"], rtol=0, atol=1e-12,
                               err_msg="the observed ∂u_i/∂x_j must be the flow's at the masters")
    assert np.abs(obs.velocity_gradient).max() > 0
    # Minimum image: X + d T̂ is the target on the torus, and d <= L √dim / 2.
    length = engine.flow.length
    travelling = obs.target_distance > engine.shards[0].target_radius    # arrived ones got new targets
    assert travelling.sum() > count // 2
    reached = wrap(obs.position + obs.target_distance[:, None] * obs.target_direction, length)[travelling]
    gap = np.abs(reached - seen["target"][travelling])
    gap = np.minimum(gap, length - gap)
    assert gap.max() < 1e-9, "X + |X − X_T| T̂ must reach the target X_T (minimum image)"
    assert (obs.target_distance >= 0).all() and obs.target_distance.max() <= length * np.sqrt(2) / 2
    assert_scales(obs.scales, engine, seen["dt"])
    plain, plain_seen = observed_engine(config())
    assert plain_seen["observation"].velocity_gradient is None, "no gradient unless it is asked for"


def test_an_invalid_controller_loss_policy_is_refused_by_name():
    with pytest.raises(ParameterError, match="graph.on_controller_loss.*'stop', 'naive'"):
        resolve_sections({"graph": {"on_controller_loss": "retry"}})
    with pytest.raises(ParameterError, match=r"graph.control_max_timeouts.*\[1, "):
        resolve_sections({"graph": {"control_max_timeouts": 0}})


# ---------------------------------------------------------------------------- over topics: liveness
LIVE_SWIMMERS = 40
ANSWERED = 10
MAX_TIMEOUTS = 3
LIVE_TIMEOUT_S = 2.0        # an answered step never times out, even on a loaded machine


def live_sections(**swimmers) -> dict:
    return {"swimmers": {"controller": "external", "num_swimmers": LIVE_SWIMMERS, **swimmers}}


def spin_graph(executor, process, limit_s: float = 240.0) -> tuple[str, str]:
    deadline = time.monotonic() + limit_s
    while process.poll() is None:
        assert time.monotonic() < deadline, f"the graph did not end within {limit_s:g} s"
        executor.spin_once(timeout_sec=0.05)
    return process.communicate(timeout=30)


def last_shard_status(path):
    from turbswim_ros import topics
    from turbswim_ros.io.mcap_read import McapLog

    with McapLog(str(path)) as log:
        return [m.decoded for m in log.messages(topics.SHARD_STATUS)][-1]


def test_a_controller_that_falls_silent_is_given_up_for_naive_and_observed_completely(
        ros_built, rclpy_context, spawn_built, run_built, tmp_path):
    """A controller node records one observation (the engine's, gradient and scales included),
    answers ô = T̂ for ANSWERED steps, then falls silent: MAX_TIMEOUTS timeouts, one warning naming
    it, the rest of the run naive without waiting; fallbacks in ShardStatus and summary.json."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from test_graph import BASE, launch_command, write_config
    from turbswim_ros import topics
    from turbswim_ros.msg import ControlAction, ControlObservation
    from turbswim_ros.nodes.graph_io import lockstep_qos, publish_when_matched

    steps = ANSWERED + MAX_TIMEOUTS + 12
    config_file = write_config(tmp_path, sections=live_sections(observe_velocity_gradient=True),
                               graph={"max_steps": steps, "control_timeout_s": LIVE_TIMEOUT_S,
                                      "control_max_timeouts": MAX_TIMEOUTS, "on_controller_loss": "naive",
                                      "log_samples_interval": 0})
    node = rclpy.create_node("fickle_controller", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    publisher = node.create_publisher(ControlAction, topics.control_action(0), lockstep_qos())
    received: dict[int, ControlObservation] = {}

    def answer(msg) -> None:
        received[int(msg.step)] = msg
        if msg.step < ANSWERED:
            publish_when_matched(publisher, ControlAction(
                step=msg.step, shard_id=0, swimmer_id=msg.swimmer_id, control_direction=msg.target_direction,
                action=array.array("h", [-1]) * len(msg.swimmer_id)))

    node.create_subscription(ControlObservation, topics.control_observation(0), answer, lockstep_qos())
    process = spawn_built(launch_command(config_file, tmp_path / "runs", "fickle", "--shards", "1"))
    try:
        out, err = spin_graph(executor, process)
    finally:
        executor.shutdown()
        node.destroy_node()
    assert process.returncode == 0, f"on_controller_loss naive must complete the run:\n{out[-5000:]}\n{err[-2000:]}"
    fallbacks = steps - ANSWERED
    assert out.count("switching to the naive controller") == 1 and "/fickle_controller" in out, (
        "the loss must be announced once, naming the controller:\n" + out[-4000:])
    assert f"{MAX_TIMEOUTS} control timeout(s), {fallbacks} naive fallback(s)" in out, (
        "after the loss the shard must not wait again:\n" + out[-3000:])
    assert sorted(received) == list(range(ANSWERED + MAX_TIMEOUTS)), "no observation after the loss"
    folder = tmp_path / "runs" / "fickle"
    status = last_shard_status(folder / "graph.mcap")
    assert status.control_fallbacks == fallbacks and list(status.controller_nodes) == ["/fickle_controller"]
    summary = json.loads((folder / "summary.json").read_text())["controller"]
    assert summary == {"name": "external", "nodes": ["/fickle_controller"], "naive_fallbacks": fallbacks,
                       "shards_reporting": 1}, summary

    # The observation over the topic is the engine's (in process, same controller).
    reference = {key: dict(value) for key, value in BASE.items()}
    reference["swimmers"].update(live_sections(observe_velocity_gradient=True)["swimmers"])
    engine, seen = observed_engine(reference)
    want, got = seen["observation"], received[OBSERVED_STEP]
    count, dim = len(want.swimmer_id), engine.flow.dim
    gradient = np.asarray(got.velocity_gradient).reshape(count, dim, dim)
    assert np.array_equal(gradient, want.velocity_gradient), "the topic's gradient must be the engine's"
    np.testing.assert_allclose(gradient, seen["flow_gradient"], rtol=0, atol=1e-12)
    assert np.array_equal(np.asarray(got.target_distance), want.target_distance)
    assert np.array_equal(np.asarray(got.position).reshape(count, dim), want.position)
    assert_scales(got, engine, seen["dt"])


def test_a_killed_controller_stops_the_run_naming_it(ros_built, rclpy_context, spawn_built, tmp_path):
    """The example controller runs as its own process and is killed mid-run: after MAX_TIMEOUTS
    timeouts the shard exits 1 naming /naive_controller, far before the end of the run."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from test_graph import launch_command, write_config
    from turbswim_ros import topics
    from turbswim_ros.msg import ControlObservation
    from turbswim_ros.nodes.graph_io import lockstep_qos

    steps = 400
    config_file = write_config(tmp_path, sections=live_sections(),
                               graph={"max_steps": steps, "control_timeout_s": LIVE_TIMEOUT_S,
                                      "control_max_timeouts": MAX_TIMEOUTS, "log_samples_interval": 0})
    node = rclpy.create_node("watcher", context=rclpy_context)       # only listens
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    last = [-1]
    node.create_subscription(ControlObservation, topics.control_observation(0),
                             lambda msg: last.__setitem__(0, int(msg.step)), lockstep_qos())
    controller = spawn_built(["python", "-P", "-m", "turbswim_ros.nodes.naive_controller", "--ros-args",
                              "--params-file", str(config_file), "-p", "num_shards:=1"])
    process = spawn_built(launch_command(config_file, tmp_path / "runs", "killed", "--shards", "1"))
    try:
        while last[0] < ANSWERED and process.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        controller.kill()
        killed_at, killed_step = time.monotonic(), last[0]
        out, err = spin_graph(executor, process)
        elapsed = time.monotonic() - killed_at
    finally:
        executor.shutdown()
        node.destroy_node()
    text = out + err
    assert process.returncode == 1, f"a lost controller must stop the run (exit 1):\n{text[-5000:]}"
    match = re.search(r"external controller lost: (\S+) sent no ControlAction .* for (\d+) consecutive "
                      r"step\(s\) \((\d+)\.\.(\d+);", text)
    assert match, "the shard's error must name the lost controller:\n" + text[-5000:]
    assert match.group(1) == "/naive_controller" and int(match.group(2)) == MAX_TIMEOUTS, match.group(0)
    first, end = int(match.group(3)), int(match.group(4))
    assert end - first + 1 == MAX_TIMEOUTS and killed_step <= first and end < killed_step + 10 < steps, (
        f"the run must stop {MAX_TIMEOUTS} steps after the kill (step {killed_step}), not wait every "
        f"remaining step: {match.group(0)} ({elapsed:.1f} s after the kill)")
