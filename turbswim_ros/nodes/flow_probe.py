"""flow_probe: print a one-line summary of every FlowSamples message on a topic.

A debugging tool for the node graph: it shows whether the flow solver's
samples reach a swimmer shard, at which step and simulation time, for how
many swimmers, and whether the sampled velocities are plausible (the mean
speed ⟨|u|⟩ over the shard's swimmers, beside the flow's own u_rms and
ω_rms). Optionally it keeps each message's arrays as ``.npz`` files, to be
inspected with numpy.

    ros2 run turbswim_ros flow_probe                      # topic 'flow_samples'
    ros2 run turbswim_ros flow_probe --count 5 --save /tmp/samples
    ros2 run turbswim_ros flow_probe --ros-args -r flow_samples:=/shard0/flow_samples

One output line per message, e.g.::

    step=120 time=0.060000 shard=0 count=30000 fields=u_x,u_y,omega_z mean|u|=0.83121 u_rms=0.58802 omega_rms=4.1130
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from turbswim_ros.nodes import ndarray_from_field

DEFAULT_TOPIC = "flow_samples"


def velocity_columns(field_names: Sequence[str], dimension: int) -> list[int]:
    """Columns of a FlowSamples ``values`` row that hold velocity components.

    Columns named ``u_*`` when the message names its fields; otherwise the
    first ``dimension`` columns (the layout ``[u_x, u_y(, u_z), ω...]`` of
    ``Flow.sample``, docs/architecture.md).
    """
    named = [j for j, name in enumerate(field_names) if name.startswith("u_")]
    return named if named else list(range(dimension))


def sample_table(msg) -> np.ndarray:
    """The message's ``values`` as a ``(count, num_fields)`` float64 array (no copy)."""
    return ndarray_from_field(msg.values, np.float64, columns=max(int(msg.num_fields), 1))


def mean_speed(msg) -> float:
    """⟨|u|⟩: the mean over the message's swimmers of the sampled flow speed (nan if empty)."""
    table = sample_table(msg)
    if table.shape[0] == 0:
        return float("nan")
    u = table[:, velocity_columns(list(msg.field_names), int(msg.dimension))]
    return float(np.sqrt(np.einsum("ij,ij->i", u, u)).mean())


def summarize(msg) -> str:
    """One line describing a FlowSamples message: step, time, shard, count, ⟨|u|⟩, u_rms, ω_rms."""
    count = len(msg.values) // max(int(msg.num_fields), 1)
    fields = ",".join(msg.field_names) or f"{msg.num_fields} unnamed"
    return (f"step={msg.step} time={msg.time:.6f} shard={msg.shard_id} count={count} "
            f"fields={fields} mean|u|={mean_speed(msg):.5g} "
            f"u_rms={msg.u_rms:.5g} omega_rms={msg.omega_rms:.5g}")


def save_npz(msg, folder: Path) -> Path:
    """Write every field of ``msg`` to ``folder/flow_samples_<shard>_<step>.npz`` and return the path."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"flow_samples_{msg.shard_id}_{msg.step}.npz"
    np.savez(path,
             stamp_sec=np.int32(msg.header.stamp.sec),
             stamp_nanosec=np.uint32(msg.header.stamp.nanosec),
             frame_id=np.str_(msg.header.frame_id),
             step=np.uint64(msg.step), time=np.float64(msg.time), dt=np.float64(msg.dt),
             shard_id=np.uint32(msg.shard_id), dimension=np.uint32(msg.dimension),
             num_fields=np.uint32(msg.num_fields),
             field_names=np.array(list(msg.field_names), dtype=np.str_),
             values=np.array(sample_table(msg)),
             u_rms=np.float64(msg.u_rms), omega_rms=np.float64(msg.omega_rms))
    return path


def build_parser() -> argparse.ArgumentParser:
    """Command-line options (ROS arguments after ``--ros-args`` are passed to rclpy)."""
    parser = argparse.ArgumentParser(
        prog="flow_probe",
        description="Subscribe to a turbswim_ros/msg/FlowSamples topic and print one summary "
                    "line per message (step, time, shard, count, mean |u|, u_rms, omega_rms).",
        epilog="Remap the topic with --ros-args -r flow_samples:=/other/topic.")
    parser.add_argument("--topic", default=DEFAULT_TOPIC,
                        help="topic to subscribe to (default: %(default)s, relative to the node's namespace)")
    parser.add_argument("--count", type=int, default=0,
                        help="exit after this many messages (default 0: run until interrupted)")
    parser.add_argument("--timeout", type=float, default=0.0,
                        help="stop after this many seconds [s]; the exit status is 1 unless --count "
                             "messages (with --count 0: at least one) arrived (default 0: no limit)")
    parser.add_argument("--best-effort", action="store_true",
                        help="subscribe with best-effort reliability (default: reliable)")
    parser.add_argument("--depth", type=int, default=10, help="subscription queue depth (default: %(default)s)")
    parser.add_argument("--save", type=Path, default=None, metavar="DIR",
                        help="also write each message's fields to DIR/flow_samples_<shard>_<step>.npz")
    return parser


def _check(options: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    if options.count < 0:
        parser.error(f"--count must be >= 0, got {options.count}")
    if options.timeout < 0:
        parser.error(f"--timeout must be >= 0 [s], got {options.timeout}")
    if options.depth < 1:
        parser.error(f"--depth must be >= 1, got {options.depth}")


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``flow_probe`` executable; returns the exit status (1 on a --timeout)."""
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv if args is None else args)
    parser = build_parser()
    options = parser.parse_args(remove_ros_args(argv)[1:])
    _check(options, parser)

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from turbswim_ros.msg import FlowSamples

    class FlowProbe(Node):
        """Subscribes to FlowSamples and prints (and optionally saves) each message."""

        def __init__(self) -> None:
            super().__init__("flow_probe")
            qos = QoSProfile(depth=options.depth,
                             reliability=(ReliabilityPolicy.BEST_EFFORT if options.best_effort
                                          else ReliabilityPolicy.RELIABLE))
            self.received = 0
            self.subscription = self.create_subscription(FlowSamples, options.topic, self.on_samples, qos)

        def on_samples(self, msg: FlowSamples) -> None:
            self.received += 1
            print(summarize(msg), flush=True)
            if options.save is not None:
                save_npz(msg, options.save)

    rclpy.init(args=argv)
    status = 0
    node = FlowProbe()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print(f"flow_probe: listening on {node.subscription.topic_name}", flush=True)
    deadline = time.monotonic() + options.timeout if options.timeout > 0 else None
    try:
        while rclpy.ok() and not (options.count and node.received >= options.count):
            executor.spin_once(timeout_sec=0.1)
            if deadline is not None and time.monotonic() > deadline:
                if options.count or node.received == 0:
                    print(f"flow_probe: timeout: {node.received} of {options.count or 'at least 1'} "
                          f"message(s) after {options.timeout:g} s", file=sys.stderr, flush=True)
                    status = 1
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return status


if __name__ == "__main__":
    sys.exit(main())
