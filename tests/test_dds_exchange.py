"""Two processes exchange a shard's flow samples over real Fast DDS, unchanged.

The test process publishes one FlowSamples message for 30,000 swimmers in 3D
(u_x, u_y, u_z, omega_x, omega_y, omega_z: 1.44 MB of float64) on a reliable
topic; a separate process, the installed ``flow_probe`` executable, receives
it, prints its summary line and saves its fields. Every field must arrive
with the same bytes, and the summary must report the shard's true mean speed.
DDS is isolated per test session by ``conftest.py`` (unique ROS_DOMAIN_ID,
localhost discovery).
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest

from turbswim_ros.nodes import array_field

COUNT = 30_000
FIELD_NAMES = ["u_x", "u_y", "u_z", "omega_x", "omega_y", "omega_z"]
DISCOVERY_TIMEOUT_S = 30.0
DELIVERY_TIMEOUT_S = 60.0


def probe_command(prefix: Path, *args: str) -> list[str]:
    return [str(prefix / "lib" / "turbswim_ros" / "flow_probe"), *args]


def wait_for(predicate, timeout: float, what: str, poll: float = 0.05) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout:g} s waiting for {what}", pytrace=False)
        time.sleep(poll)


def make_samples(msg_cls, rng: np.random.Generator):
    samples = rng.standard_normal((COUNT, len(FIELD_NAMES)))
    # Edge cases that must survive bit for bit: -0.0, the smallest normal and subnormal, inf, huge, tiny.
    samples[0] = [-0.0, np.finfo(np.float64).tiny, np.finfo(np.float64).smallest_subnormal, np.inf, 1e308, -1e-308]
    msg = msg_cls(step=4242, time=33.936, dt=8e-3, shard_id=3, dimension=3, num_fields=len(FIELD_NAMES),
                  field_names=FIELD_NAMES, u_rms=0.71, omega_rms=5.25)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 33, 936_000_000
    msg.values = array_field(samples, np.float64)
    return msg, samples


def test_flow_samples_of_30000_swimmers_cross_dds_unchanged(ros_built, rclpy_context, spawn_built, tmp_path):
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from turbswim_ros.msg import FlowSamples

    topic = "/turbswim_test/flow_samples"
    save_dir = tmp_path / "received"
    probe = spawn_built(probe_command(ros_built, "--topic", topic, "--count", "1",
                                      "--timeout", str(DELIVERY_TIMEOUT_S), "--save", str(save_dir)))

    node = rclpy.create_node("dds_exchange_publisher", context=rclpy_context)
    try:
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        publisher = node.create_publisher(FlowSamples, topic, qos)
        # Discovery: publish only once the probe's reliable reader is matched, so the
        # writer keeps the sample until that reader acknowledges it.
        wait_for(lambda: publisher.get_subscription_count() >= 1 or probe.poll() is not None,
                 DISCOVERY_TIMEOUT_S, "the flow_probe process's subscription to be discovered")
        assert probe.poll() is None, f"flow_probe exited before subscribing:\n{probe.stderr.read()}"
        msg, samples = make_samples(FlowSamples, np.random.default_rng(2024))
        publisher.publish(msg)
        try:
            out, err = probe.communicate(timeout=DELIVERY_TIMEOUT_S + 15)
        except Exception:
            probe.kill()
            out, err = probe.communicate()
            pytest.fail(f"flow_probe did not exit:\n{out}\n{err}", pytrace=False)
    finally:
        node.destroy_node()

    assert probe.returncode == 0, \
        f"the reliable 30,000-swimmer FlowSamples message was not delivered (flow_probe exit {probe.returncode}):\n{out}\n{err}"
    lines = [line for line in out.splitlines() if line.startswith("step=")]
    assert len(lines) == 1, f"flow_probe must print one summary line per message, got:\n{out}"
    summary = dict(item.split("=", 1) for item in lines[0].split())
    assert (summary["step"], summary["shard"], summary["count"]) == ("4242", "3", str(COUNT)), \
        f"summary names the wrong step/shard/count: {lines[0]}"
    assert summary["fields"] == ",".join(FIELD_NAMES), f"summary lists the wrong fields: {lines[0]}"
    mean_speed = np.linalg.norm(samples[:, :3], axis=1).mean()
    assert float(summary["mean|u|"]) == pytest.approx(mean_speed, rel=1e-4), \
        f"mean |u| must average |(u_x, u_y, u_z)| over the shard's swimmers ({mean_speed:.6g}): {lines[0]}"

    saved = np.load(save_dir / "flow_samples_3_4242.npz")
    values = saved["values"]
    assert values.shape == (COUNT, len(FIELD_NAMES)), f"received samples have shape {values.shape}"
    assert values.tobytes() == samples.tobytes(), \
        "the flow samples changed on their way through DDS (not bitwise identical)"
    received = {key: saved[key].item() for key in
                ("step", "time", "dt", "shard_id", "dimension", "num_fields", "u_rms", "omega_rms",
                 "stamp_sec", "stamp_nanosec")}
    assert received == dict(step=4242, time=33.936, dt=8e-3, shard_id=3, dimension=3, num_fields=6,
                            u_rms=0.71, omega_rms=5.25, stamp_sec=33, stamp_nanosec=936_000_000), \
        f"scalar fields changed through DDS: {received}"
    assert list(saved["field_names"]) == FIELD_NAMES, "field names changed through DDS"


def test_flow_probe_summary_reports_mean_speed(ros_built, rclpy_context, spawn_built):
    """⟨|u|⟩ printed by the probe is the mean over swimmers of the norm of the u_* columns (2D layout)."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from turbswim_ros.msg import FlowSamples

    topic = "/turbswim_test/flow_samples_2d"
    probe = spawn_built(probe_command(ros_built, "--topic", topic, "--count", "1",
                                      "--timeout", str(DELIVERY_TIMEOUT_S)))
    node = rclpy.create_node("mean_speed_publisher", context=rclpy_context)
    try:
        publisher = node.create_publisher(FlowSamples, topic,
                                          QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        wait_for(lambda: publisher.get_subscription_count() >= 1 or probe.poll() is not None,
                 DISCOVERY_TIMEOUT_S, "the flow_probe process's subscription to be discovered")
        # Four swimmers with speeds 5, 1, 0, 13 (3-4-5 and 5-12-13 triangles): mean 4.75.
        table = np.array([[3.0, 4.0, 9.0], [0.0, -1.0, 9.0], [0.0, 0.0, 9.0], [-5.0, 12.0, 9.0]])
        msg = FlowSamples(step=7, time=0.5, shard_id=0, dimension=2, num_fields=3,
                          field_names=["u_x", "u_y", "omega_z"], values=array_field(table, np.float64))
        publisher.publish(msg)
        out, err = probe.communicate(timeout=DELIVERY_TIMEOUT_S + 15)
    finally:
        node.destroy_node()
    assert probe.returncode == 0, f"flow_probe failed:\n{out}\n{err}"
    match = re.search(r"^step=7 time=0\.500000 shard=0 count=4 fields=u_x,u_y,omega_z mean\|u\|=(\S+)",
                      out, re.MULTILINE)
    assert match, f"flow_probe summary line not as documented:\n{out}"
    assert float(match.group(1)) == pytest.approx(4.75, rel=1e-4), \
        f"mean |u| must average the speed sqrt(u_x^2 + u_y^2) over swimmers, printed {match.group(1)}"


def test_flow_probe_times_out_with_status_1_when_nothing_arrives(ros_built, run_built):
    result = run_built(probe_command(ros_built, "--topic", "/turbswim_test/silence", "--count", "1",
                                     "--timeout", "1.5"), timeout=30)
    assert result.returncode == 1, \
        f"flow_probe must report a missing message with exit status 1, got {result.returncode}:\n{result.stderr}"
    assert "timeout" in result.stderr, f"flow_probe must say why it failed:\n{result.stderr}"
