"""``ros2 param set`` on a running graph: a live parameter is applied, any other is refused with a reason.

Found: a set was silently accepted and ignored (no parameter callback), so a
user who lowered ``learning.epsilon`` mid-run believed the run had changed.
Law: every node refuses a change of a parameter that shapes the run (the log
records the values it started with) and says how to change it; the learner
applies ``graph.progress_interval`` (display only) after checking it against
its declaration, and the flow solver ``graph.paused`` (the lockstep holds: no
/clock while it is true, the run goes on when it is false). The requests here
are what ``ros2 param set`` sends: a ``rcl_interfaces/srv/SetParameters`` call
to ``/<node>/set_parameters``.
"""

from __future__ import annotations

import signal
import time

import pytest

from test_graph import launch_command, write_config
from test_graph import wait_for_lockstep


def set_parameter(node, executor, target: str, name: str, value):
    """One SetParameters call, as ``ros2 param set /target name value`` makes it; the result."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = node.create_client(SetParameters, f"/{target}/set_parameters")
    deadline = time.monotonic() + 60
    while not client.service_is_ready():
        assert time.monotonic() < deadline, f"/{target}/set_parameters never appeared"
        executor.spin_once(timeout_sec=0.1)
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
    deadline = time.monotonic() + 30
    while not future.done():
        assert time.monotonic() < deadline, f"no answer from /{target}/set_parameters"
        executor.spin_once(timeout_sec=0.1)
    node.destroy_client(client)
    return future.result().results[0]


def _read_until(process, text: str, deadline: float) -> list[str]:
    """The launcher's lines up to the first that holds ``text`` (fails at ``deadline``)."""
    lines = []
    while not lines or text not in lines[-1]:
        assert time.monotonic() < deadline and process.poll() is None, (
            f"no line with {text!r}:\n" + "".join(lines[-30:]))
        lines.append(process.stdout.readline())
    return lines


def executor_spin(executor, seconds: float) -> None:
    """Run ``executor``'s callbacks for ``seconds``."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)


def drain(executor, received: list, quiet: float = 0.5, timeout: float = 30.0) -> int:
    """Spin until nothing has arrived in ``received`` for ``quiet`` s; its length then."""
    seen, quiet_until, deadline = len(received), time.monotonic() + quiet, time.monotonic() + timeout
    while time.monotonic() < quiet_until:
        assert time.monotonic() < deadline, f"messages kept coming for {timeout:g} s"
        executor.spin_once(timeout_sec=0.05)
        if len(received) != seen:
            seen, quiet_until = len(received), time.monotonic() + quiet
    return seen


def test_ros2_param_set_applies_a_live_parameter_and_refuses_the_others(ros_built, rclpy_context, spawn_built,
                                                                        tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    from turbswim_ros import topics
    from turbswim_ros.nodes.graph_io import lockstep_qos

    config = write_config(tmp_path, graph={"max_steps": 0, "progress_interval": 20})
    process = spawn_built(launch_command(config, tmp_path / "runs", "params", "--shards", "1"))
    node = rclpy.create_node("param_setter", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    clocks = []
    node.create_subscription(Clock, topics.CLOCK, clocks.append, lockstep_qos())
    try:
        wait_for_lockstep(process)
        refused = set_parameter(node, executor, "learner", "learning.epsilon", 0.5)
        assert not refused.successful and "fixed for the run" in refused.reason \
            and "-p learning.epsilon:=" in refused.reason and "graph.progress_interval" in refused.reason, \
            refused.reason
        refused = set_parameter(node, executor, "flow_solver", "flow.nu", 0.01)
        assert not refused.successful and "fixed for the run" in refused.reason, refused.reason
        refused = set_parameter(node, executor, "learner", "graph.progress_interval", -3)
        assert not refused.successful and "graph.progress_interval" in refused.reason \
            and "allowed" in refused.reason, refused.reason
        applied = set_parameter(node, executor, "learner", "graph.progress_interval", 7)
        assert applied.successful, applied.reason
        deadline = time.monotonic() + 60
        lines = _read_until(process, "(live)", deadline)
        assert any("parameter graph.progress_interval set to 7 (live)" in line for line in lines), "".join(lines)
        steps = []
        while time.monotonic() < deadline and len(steps) < 3:
            line = process.stdout.readline()
            if "[learner] t =" in line:
                steps.append(int(line.split("step")[1].split()[0]))
        assert len(steps) == 3 and all(step % 7 == 0 for step in steps), (
            f"progress lines after the live change at steps {steps}: every 7 expected")

        # graph.paused on the flow solver holds the lockstep (no /clock while it holds) and false
        # lets it go on; on any other node it is fixed, as the rest.
        refused = set_parameter(node, executor, "learner", "graph.paused", True)
        assert not refused.successful and "fixed for the run" in refused.reason, refused.reason
        deadline = time.monotonic() + 60
        paused = set_parameter(node, executor, "flow_solver", "graph.paused", True)
        assert paused.successful, paused.reason
        held = _read_until(process, "paused before iteration", deadline)
        held_at = int(held[-1].split("iteration")[1].split()[0])
        served = drain(executor, clocks)              # /clock of the iterations served before the hold
        executor_spin(executor, 1.5)
        assert len(clocks) == served, (f"{len(clocks) - served} /clock message(s) while paused before "
                                       f"iteration {held_at}: the lockstep did not hold")
        resumed = set_parameter(node, executor, "flow_solver", "graph.paused", False)
        assert resumed.successful, resumed.reason
        _read_until(process, f"resumed at iteration {held_at}", deadline)
        executor_spin(executor, 1.0)
        assert len(clocks) > served, f"no /clock message after graph.paused false at iteration {held_at}"
    finally:
        executor.shutdown()
        node.destroy_node()
    process.send_signal(signal.SIGINT)
    try:
        process.communicate(timeout=60)
    except Exception:
        process.kill()
        pytest.fail("launch_graph did not stop after SIGINT", pytrace=False)
    assert process.returncode == 130
