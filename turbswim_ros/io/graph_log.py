"""The node graph's MCAP log: the accepted messages, kept by the engine's logging policy.

:class:`GraphRecorder` is what the learner node writes through: it takes the
CDR bytes of each accepted message, re-encodes them with this package's CDR
encoder (the same values; the senders' serializer leaves alignment padding
uninitialised and may add trailing bytes, so a log written as received would
hold stray memory: ``tests/test_log_readers.py``), and keeps those that :class:`~.log_policy.LoggingPolicy` keeps in the engine's log
(:mod:`.engine_log`), so both logs of a run hold the same messages. The
publishers of periodic records (flow solver: diagnostics, snapshots; shards:
swimmer states, status) already send only what the policy logs; the recorder
decimates what is sent every iteration (``/clock``, the sample traffic) and
decides which Q versions to keep. At :meth:`GraphRecorder.close` it writes every
node's parameters (Metadata) and the per-section and reference-statistics
records the report reads, then finishes the file. No rclpy here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from .. import topics
from .cdr import MessageEncoder, NumpyCdrDecoder, NumpyCdrEncoder, peek_stamp_ns, peek_step
from .msg_schema import schema_text
from .engine_log import REFERENCE_NODE
from .log_policy import LoggingPolicy
from .mcap_log import McapLogger
from .records import parameters_record

__all__ = ["GraphRecorder", "MCAP_NAME", "REJECTED_RECORD"]

MCAP_NAME = "graph.mcap"
REJECTED_RECORD = "rejected_messages"
"""The ``parameters/`` Metadata record of the messages the graph refused (see :meth:`GraphRecorder.close`)."""


def _flatten(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


class GraphRecorder:
    """Writes the graph's log ``folder/graph.mcap`` (module docstring)."""

    def __init__(self, folder: Path, sections: Mapping[str, Mapping[str, Any]], policy: LoggingPolicy,
                 type_of: Any) -> None:
        graph = sections["graph"]
        self.path = Path(folder) / MCAP_NAME
        self.sections, self.policy, self.type_of = sections, policy, type_of
        self.logger = McapLogger(self.path, compression=graph["mcap_compression"],
                                 chunk_size=graph["mcap_chunk_size"],
                                 flush_interval=graph["mcap_flush_interval"])
        self.start_ns = 0
        self.clock_count = 0
        self._unlogged_clock: tuple[int, str, bytes] | None = None
        self.reference: dict[str, Any] | None = None
        self.node_parameters: dict[str, dict[str, Any]] = {}
        self._encoder = MessageEncoder()
        self._codecs: dict[str, tuple[NumpyCdrDecoder, NumpyCdrEncoder]] = {}

    @property
    def finished(self) -> bool:
        return self.logger.finished

    def register(self, topic: str, qos: Any = None) -> None:
        """Declare a topic (its schema from :mod:`turbswim_ros.topics`) before its first message."""
        self.logger.register_topic(topic, self.type_of(topic), qos)

    def write(self, topic: str, data: bytes, stamp_ns: int | None = None) -> None:
        """Log ``data`` at its header stamp (or ``stamp_ns``; the start time if it has none)."""
        if self.logger.finished:
            return
        stamp = peek_stamp_ns(data) if stamp_ns is None else stamp_ns
        full = self.type_of(topic)
        self.logger.write(topic, full, self._canonical(full, data), self.start_ns if stamp is None else stamp)

    def _canonical(self, full: str, data: bytes) -> bytes:
        """``data`` decoded and encoded again: the same message with its padding zeroed, no trailing bytes."""
        codec = self._codecs.get(full)
        if codec is None:
            text = schema_text(full)
            codec = self._codecs[full] = (NumpyCdrDecoder(full, text), NumpyCdrEncoder(full, text))
        decode, encode = codec
        return encode(decode(data))

    def clock(self, topic: str, data: bytes) -> None:
        """``/clock`` of iteration ``n`` (the ``n``-th received; in order, reliable) per the policy."""
        if self.policy.clock(self.clock_count):
            self.write(topic, data)
            self._unlogged_clock = None
        else:
            self._unlogged_clock = (self.clock_count, topic, data)
        self.clock_count += 1

    def end_clock(self, steps: int) -> None:
        """Log the end-of-run ``/clock`` (``t_N``, the ``steps``-th received) if the policy skipped it."""
        if self._unlogged_clock is not None and self._unlogged_clock[0] == steps:
            _, topic, data = self._unlogged_clock
            self.write(topic, data)
            self._unlogged_clock = None

    def sample_traffic(self, topic: str, data: bytes) -> None:
        """A per-step message of the flow–shard traffic, kept every ``log_samples_interval`` steps."""
        step = peek_step(data)
        if step is not None and self.policy.samples(step):
            self.write(topic, data)

    def q_matrix(self, topic: str, data: bytes, version: int, updates: int, final: bool,
                 stamp_ns: int) -> None:
        """A Q version the learner published, kept per the policy."""
        if self.policy.q(version, updates, final):
            self.write(topic, data, stamp_ns)

    def flush_if_due(self) -> None:
        """Hand the open chunk to the OS if ``graph.mcap_flush_interval`` has passed (a node timer
        calls this, so a stalled graph's last messages survive a SIGKILL too)."""
        if not self.logger.finished:
            self.logger.flush_if_due()

    def set_reference(self, values: Mapping[str, Any], start_ns: int) -> None:
        """The run's scales (:data:`REFERENCE_NODE` record) and start time, once known."""
        self.reference = dict(values)
        self.start_ns = start_ns

    def close(self, rejected: Mapping[str, int] | None = None) -> None:
        """Write the parameter records and finish the file (idempotent).

        ``rejected``: the messages the graph refused, flat ``{"total": n, "<node> <topic>
        <reason>": n}``, written (when the total is not 0, so that an undisturbed run logs what
        the engine logs) as the parameters record :data:`REJECTED_RECORD` on ``/turbswim/parameters``
        and as Metadata; ``summary.json`` copies it.
        """
        if self.logger.finished:
            return
        try:
            for node, values in sorted(self.node_parameters.items()):
                self.logger.write_parameters(node, _flatten(values))
            records = {}
            for section, values in self.sections.items():
                if section == "flow":        # the flow solver's view (run.flow_state resolved)
                    values = self.node_parameters.get("flow_solver", {}).get("flow", values)
                records[section] = values
            if self.reference is not None:
                records[REFERENCE_NODE] = self.reference
            if rejected and rejected.get("total"):
                records[REJECTED_RECORD] = dict(rejected)
            for node, values in records.items():
                self.logger.write_parameters(node, values)
                data = self._encoder.encode(self.type_of(topics.PARAMETERS), parameters_record(node, values))
                self.write(topics.PARAMETERS, data, self.start_ns)
        finally:
            self.logger.finish()
