"""Logging serialized ROS 2 messages to an MCAP file in the ROS 2 profile, without rclpy.

(Over 500 lines on purpose: the writer and its crash safety — chunk flushing,
signal-safe critical sections, finish on signals and at exit — are one
mechanism; split, each half would have to know the other's locking.)

The learner node receives every topic with raw subscriptions (``raw=True``): the
callbacks get the CDR bytes as they travelled on the wire, and
:meth:`McapLogger.write` stores them unchanged (no decode / re-encode), so a
replay publishes exactly the recorded bytes. The file follows what rosbag2's
MCAP storage plugin writes, so ROS 2 tools, Foxglove and ``mcap-ros2-support``
open it:

* Header profile ``ros2``; library ``turbswim_ros/<version> (mcap-python/<version>)``;
* one Schema per message type: name ``pkg/msg/Type``, encoding ``ros2msg``, data
  = the complete ``.msg`` definition (:func:`turbswim_ros.io.msg_schema.schema_text`);
* one Channel per topic: message encoding ``cdr``, metadata
  ``offered_qos_profiles`` (YAML list, rosbag2 metadata version 9 spelling) and
  ``topic_type_hash`` (``RIHS01_...`` when the generated ``.json`` is found);
* Messages with ``log_time`` = receive time and ``publish_time`` = send time, in
  integer nanoseconds (the graph runs on simulation time, ``/clock``);
* Metadata records: ``rosbag2`` (``ROS_DISTRO`` at start, ``serialized_metadata``
  at finish, as rosbag2 does), ``turbswim_ros`` (writer identity) and, through
  :meth:`McapLogger.write_parameters`, ``parameters/<node>`` per node.

Crash safety: messages are grouped in compressed chunks of bounded size
(``chunk_size`` bytes uncompressed) and a chunk is also closed when
``flush_interval`` seconds of wall time have passed since the last one, so a
killed writer loses at most one chunk. Every chunk goes to the operating system
in one ``write`` call on an unbuffered file as soon as it is complete (it
survives ``SIGKILL``; ``fsync`` happens at :meth:`McapLogger.finish`). The
summary section (indexes, statistics) is written only by
:meth:`McapLogger.finish`, which is idempotent and runs from ``close()``,
``__exit__``, ``atexit`` and, with :func:`install_finish_on_signals`, on
``SIGINT``/``SIGTERM``. A file left without it is still read, chunk by chunk, by
:mod:`turbswim_ros.io.mcap_read`.
"""

from __future__ import annotations

import atexit
import logging
import os
import signal
import threading
import time
from pathlib import Path
from types import FrameType
from typing import Any, Callable, Iterable, Mapping, Sequence

import yaml
from mcap import __version__ as _mcap_version
from mcap.writer import CompressionType, Writer

from .. import __version__ as _package_version
from ..core.params import resolve
from ..core.run_file import MCAP_LOGGER_PARAMETERS   # declared with the graph section
from .msg_schema import schema_text, type_hash, type_name_from_short

_log = logging.getLogger(__name__)

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
LIBRARY = f"turbswim_ros/{_package_version} (mcap-python/{_mcap_version})"
"""Header library string; :mod:`turbswim_ros.io.mcap_read` recognises files by its prefix."""
LIBRARY_PREFIX = "turbswim_ros/"
ROSBAG2_METADATA_VERSION = 9


_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}

# rmw's "infinite" duration as rosbag2 records it (RMW_DURATION_INFINITE).
_INFINITE = {"sec": 9223372036, "nsec": 854775807}


def _duration(value: Any) -> dict[str, int]:
    """A QoS duration as rosbag2 writes it; zero/unspecified and infinite map to rmw's infinite."""
    if isinstance(value, Mapping):
        return {"sec": int(value["sec"]), "nsec": int(value["nsec"])}
    nanoseconds = getattr(value, "nanoseconds", value)
    nanoseconds = 0 if nanoseconds is None else int(nanoseconds)
    if nanoseconds <= 0 or nanoseconds >= _INFINITE["sec"] * 10**9 + _INFINITE["nsec"]:
        return dict(_INFINITE)
    return {"sec": nanoseconds // 10**9, "nsec": nanoseconds % 10**9}


def _policy(value: Any) -> str:
    """A QoS policy as rosbag2 v9 spells it: rclpy enums (``KEEP_LAST``) -> ``keep_last``."""
    name = getattr(value, "name", value)
    return str(name).lower()


def qos_profile_dict(profile: Any = None) -> dict[str, Any]:
    """One offered QoS profile in rosbag2's YAML layout (keys in rosbag2's order).

    ``profile`` may be ``None`` (what rmw reports for a reliable, volatile
    publisher seen in the graph: history ``unknown``, depth 0), a mapping with
    some of the keys, or an rclpy ``QoSProfile`` (read by attribute, so rclpy is
    not imported here).
    """
    out: dict[str, Any] = {
        "history": "unknown", "depth": 0, "reliability": "reliable", "durability": "volatile",
        "deadline": dict(_INFINITE), "lifespan": dict(_INFINITE), "liveliness": "automatic",
        "liveliness_lease_duration": dict(_INFINITE), "avoid_ros_namespace_conventions": False,
    }
    if profile is None:
        return out
    get = (profile.get if isinstance(profile, Mapping)
           else lambda key, default=None: getattr(profile, key, default))
    for key in ("history", "reliability", "durability", "liveliness"):
        if get(key) is not None:
            out[key] = _policy(get(key))
    if get("depth") is not None:
        out["depth"] = int(get("depth"))
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        if get(key) is not None:
            out[key] = _duration(get(key))
    if get("avoid_ros_namespace_conventions") is not None:
        out["avoid_ros_namespace_conventions"] = bool(get("avoid_ros_namespace_conventions"))
    return out


def offered_qos_profiles_yaml(profiles: Any = None) -> str:
    """The channel metadata value ``offered_qos_profiles``: a YAML list of profiles.

    ``profiles``: one profile (see :func:`qos_profile_dict`), a sequence of them
    (one per publisher, as rclpy's ``get_publishers_info_by_topic`` gives), or an
    already serialized YAML string (kept as is).
    """
    if isinstance(profiles, str):
        return profiles
    if profiles is None or isinstance(profiles, Mapping) or not isinstance(profiles, Sequence):
        profiles = [profiles]
    items = [qos_profile_dict(getattr(p, "qos_profile", p)) for p in profiles]
    return yaml.safe_dump(items, sort_keys=False, default_flow_style=False)


def yaml_scalar(value: Any) -> str:
    """A value as one line of YAML (numpy scalars and arrays become plain numbers/lists)."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    elif isinstance(value, tuple):
        value = list(value)
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 30)
    return text.removesuffix("\n...\n").strip()


class _UnbufferedFile:
    """A write-only file without a user-space buffer, so each chunk reaches the OS at once.

    ``mcap.writer.Writer`` wraps a ``RawIOBase`` in a ``BufferedWriter``; this
    class is deliberately not one, and tracks the position itself for ``tell()``.
    """

    def __init__(self, path: Path, overwrite: bool) -> None:
        flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
        self._fd = os.open(path, flags, 0o644)
        self._position = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view.nbytes:
            written = os.write(self._fd, view)
            view = view[written:]
            self._position += written
        return len(data)

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        """Nothing is buffered here; kept because the mcap writer calls it."""

    def fsync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class McapLogger:
    """Writes serialized ROS 2 messages to one MCAP file (ROS 2 profile), crash-safe.

    Use as a context manager, or call :meth:`finish` (also :meth:`close`). Thread
    safe: one lock serialises writes; a signal handler that interrupts a write
    of the same thread defers its action to the end of that write
    (:meth:`run_when_safe`).
    """

    def __init__(self, path: str | os.PathLike[str], *, compression: str = "zstd",
                 chunk_size: int = 1 << 20, flush_interval: float = 2.0,
                 ros_distro: str | None = None, search_paths: Sequence[Path | str] | None = None,
                 overwrite: bool = False, finish_at_exit: bool = True,
                 custom_data: Mapping[str, Any] | None = None) -> None:
        options = resolve(MCAP_LOGGER_PARAMETERS, {
            "mcap_compression": compression, "mcap_chunk_size": chunk_size,
            "mcap_flush_interval": flush_interval})
        self.path = Path(path)
        self.compression = options.mcap_compression
        self.chunk_size = options.mcap_chunk_size
        self.flush_interval = options.mcap_flush_interval
        self.ros_distro = os.environ.get("ROS_DISTRO", "") if ros_distro is None else ros_distro
        self._search_paths = tuple(search_paths or ())
        self._custom_data = {str(k): yaml_scalar(v) for k, v in (custom_data or {}).items()}

        self._lock = threading.Lock()
        self._inside = threading.local()         # .active: this thread is in a critical section
        self._deferred: list[Callable[[], None]] = []
        self._finished = False
        self._dropped_after_finish = 0

        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}   # topic -> (channel id, type name)
        self._qos: dict[str, str] = {}
        self._type_hashes: dict[str, str] = {}
        self._sequence: dict[int, int] = {}
        self._counts: dict[str, int] = {}
        self._first_time: int | None = None
        self._last_time: int | None = None
        self.message_count = 0

        self._stream = _UnbufferedFile(self.path, overwrite)
        self._writer = Writer(self._stream, chunk_size=self.chunk_size,
                              compression=_COMPRESSION[self.compression], enable_crcs=True)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._last_flush = time.monotonic()
        self._writer.add_metadata("rosbag2", {"ROS_DISTRO": self.ros_distro})
        self._writer.add_metadata("turbswim_ros", {
            "library": LIBRARY, "created_unix_ns": str(time.time_ns()),
            "chunk_size": str(self.chunk_size), "compression": self.compression,
            "flush_interval_s": yaml_scalar(self.flush_interval)})
        self._atexit = finish_at_exit
        if finish_at_exit:
            atexit.register(self.finish)

    # ------------------------------------------------------------------ context
    def __enter__(self) -> McapLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.finish()

    @property
    def finished(self) -> bool:
        """True once the summary and footer are written (no more writes are stored)."""
        return self._finished

    @property
    def dropped_after_finish(self) -> int:
        """Messages offered after :meth:`finish` (e.g. during shutdown), not stored."""
        return self._dropped_after_finish

    @property
    def topics(self) -> dict[str, str]:
        """Registered topics and their types (``pkg/msg/Type``)."""
        return {topic: type_name for topic, (_, type_name) in self._channels.items()}

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        return dict(self._counts)

    # ------------------------------------------------------------------ critical sections
    def _enter(self) -> None:
        # Mark this thread as inside *before* taking the lock and clear it only after
        # releasing it: a signal handler running at any point in between defers.
        self._inside.active = True
        self._lock.acquire()

    def _exit(self) -> None:
        self._lock.release()
        self._inside.active = False
        while self._deferred:
            self._deferred.pop(0)()

    def run_when_safe(self, action: Callable[[], None]) -> None:
        """Run ``action`` now, or, if this thread is inside a write (a signal handler
        interrupted it), right after that write returns, so the file is never
        finished half-way through a record."""
        if getattr(self._inside, "active", False):
            self._deferred.append(action)
        else:
            action()

    # ------------------------------------------------------------------ registration
    def register_topic(self, topic: str, type_name: str, qos_profiles: Any = None) -> int:
        """Register a topic (one Channel) and, once per type, its Schema; returns the channel id.

        ``qos_profiles``: the publishers' offered QoS (see
        :func:`offered_qos_profiles_yaml`); stored as rosbag2 does so that a
        replay can offer the same. Registering a topic again with the same type is
        a no-op; with another type it is an error (one topic, one type in ROS 2).
        """
        full = type_name_from_short(type_name)
        self._enter()
        try:
            return self._register(topic, full, qos_profiles)
        finally:
            self._exit()

    def _register(self, topic: str, full: str, qos_profiles: Any) -> int:
        known = self._channels.get(topic)
        if known is not None:
            if known[1] != full:
                raise ValueError(f"topic {topic!r} is registered with type {known[1]!r}, "
                                 f"not {full!r}: a ROS 2 topic has one type")
            return known[0]
        if self._finished:
            raise RuntimeError(f"{self.path}: logger already finished; cannot register {topic!r}")
        if full not in self._schema_ids:
            text = schema_text(full, self._search_paths)
            self._schema_ids[full] = self._writer.register_schema(
                full, SCHEMA_ENCODING, text.encode("utf-8"))
            self._type_hashes[full] = type_hash(full, self._search_paths)
        qos = offered_qos_profiles_yaml(qos_profiles)
        channel_id = self._writer.register_channel(
            topic, MESSAGE_ENCODING, self._schema_ids[full],
            {"offered_qos_profiles": qos, "topic_type_hash": self._type_hashes[full]})
        self._channels[topic] = (channel_id, full)
        self._qos[topic] = qos
        self._counts[topic] = 0
        return channel_id

    # ------------------------------------------------------------------ data
    def write(self, topic: str, type_name: str, cdr_bytes: bytes | bytearray | memoryview,
              log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Store one serialized message (the CDR bytes exactly as received).

        ``log_time_ns``: when it was received; ``publish_time_ns``: when it was
        sent (defaults to the receive time, as rosbag2 does when the middleware
        gives none). Both are integer nanoseconds >= 0. The topic is registered on
        first use. After :meth:`finish` messages are counted and dropped.
        """
        log_time = _timestamp(log_time_ns, "log_time_ns")
        publish_time = log_time if publish_time_ns is None else _timestamp(
            publish_time_ns, "publish_time_ns")
        data = bytes(cdr_bytes)
        full = type_name_from_short(type_name)
        self._enter()
        try:
            if self._finished:
                self._dropped_after_finish += 1
                if self._dropped_after_finish == 1:
                    _log.warning("%s: message on %s after the log was finished: dropped",
                                 self.path, topic)
                return
            channel_id = self._register(topic, full, None)
            sequence = self._sequence.get(channel_id, 0) + 1
            self._sequence[channel_id] = sequence
            position = self._stream.tell()
            self._writer.add_message(channel_id, log_time, data, publish_time, sequence=sequence)
            self.message_count += 1
            self._counts[topic] += 1
            self._first_time = log_time if self._first_time is None else min(self._first_time, log_time)
            self._last_time = log_time if self._last_time is None else max(self._last_time, log_time)
            now = time.monotonic()
            if self._stream.tell() != position:          # the writer just closed a full chunk
                self._last_flush = now
            elif self.flush_interval > 0 and now - self._last_flush >= self.flush_interval:
                self._writer.flush()
                self._last_flush = now
        finally:
            self._exit()

    def flush(self) -> None:
        """Close the open chunk now and hand it to the OS (a node may call this from a timer)."""
        self._enter()
        try:
            if not self._finished:
                self._writer.flush()
                self._last_flush = time.monotonic()
        finally:
            self._exit()

    def flush_if_due(self) -> None:
        """:meth:`flush` if ``flush_interval`` has passed since the last chunk was written."""
        if self.flush_interval > 0 and time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def write_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """A Metadata record: string values are stored as they are, others as one line of YAML."""
        values = {str(k): v if isinstance(v, str) else yaml_scalar(v) for k, v in data.items()}
        self._enter()
        try:
            if self._finished:
                raise RuntimeError(f"{self.path}: logger already finished; metadata {name!r} not written")
            self._writer.add_metadata(name, values)
        finally:
            self._exit()

    def write_parameters(self, node_name: str, parameters: Mapping[str, Any]) -> None:
        """The resolved parameters of one node, as Metadata ``parameters/<node_name>``.

        Every value is stored as YAML (strings quoted when needed), so
        :func:`turbswim_ros.io.mcap_read.read_parameters` gives back the same
        types; the record reads as a table in Foxglove.
        """
        self.write_metadata(f"parameters/{node_name}",
                            {str(k): yaml_scalar(v) for k, v in parameters.items()})

    def write_attachment(self, name: str, data: bytes, media_type: str = "application/octet-stream",
                         log_time_ns: int | None = None, create_time_ns: int | None = None) -> None:
        """An Attachment record (e.g. a run's YAML file or a Q checkpoint)."""
        now = time.time_ns()
        log_time = now if log_time_ns is None else _timestamp(log_time_ns, "log_time_ns")
        create_time = log_time if create_time_ns is None else _timestamp(create_time_ns, "create_time_ns")
        self._enter()
        try:
            if self._finished:
                raise RuntimeError(f"{self.path}: logger already finished; attachment {name!r} not written")
            self._writer.add_attachment(create_time, log_time, name, media_type, bytes(data))
        finally:
            self._exit()

    # ------------------------------------------------------------------ finishing
    def _rosbag2_metadata(self) -> str:
        start = self._first_time or 0
        duration = (self._last_time - start) if self._last_time is not None else 0
        topics = [{
            "topic_metadata": {
                "name": topic, "type": type_name, "serialization_format": MESSAGE_ENCODING,
                "offered_qos_profiles": yaml.safe_load(self._qos[topic]) or [],
                "type_description_hash": self._type_hashes.get(type_name, ""),
            },
            "message_count": self._counts[topic],
        } for topic, (_, type_name) in self._channels.items()]
        info = {"rosbag2_bagfile_information": {
            "version": ROSBAG2_METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [{"path": self.path.name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration},
                       "message_count": self.message_count}],
            "custom_data": dict(self._custom_data),
            "ros_distro": self.ros_distro,
        }}
        return yaml.safe_dump(info, sort_keys=False, default_flow_style=False)

    def finish(self) -> None:
        """Write the last chunk, the rosbag2 record, the summary and the footer; close the file.

        Idempotent: a second call (atexit after ``__exit__``, a signal after
        ``close()``) does nothing.
        """
        self._enter()
        try:
            if self._finished:
                return
            self._finished = True
            try:
                self._writer.add_metadata("rosbag2", {
                    "ROS_DISTRO": self.ros_distro, "serialized_metadata": self._rosbag2_metadata()})
                self._writer.finish()
                self._stream.fsync()
            finally:
                self._stream.close()
                if self._atexit:
                    atexit.unregister(self.finish)
        finally:
            self._exit()

    close = finish


def _timestamp(value: int, name: str) -> int:
    """An MCAP timestamp: an integer number of nanoseconds in [0, 2**64)."""
    if isinstance(value, bool) or not isinstance(value, int):
        if hasattr(value, "__index__"):
            value = value.__index__()
        else:
            raise TypeError(f"{name} must be integer nanoseconds, not {type(value).__name__}")
    if not 0 <= value < 1 << 64:
        raise ValueError(f"{name} = {value} is outside [0, 2**64) nanoseconds")
    return value


def install_finish_on_signals(logger: McapLogger,
                              signals: Iterable[int] = (signal.SIGINT, signal.SIGTERM)
                              ) -> Callable[[], None]:
    """On each of ``signals``, finish ``logger`` and then do what the signal did before.

    The previous Python handler runs afterwards: for ``SIGINT`` by default that
    raises ``KeyboardInterrupt``; a signal the process ignores (``SIG_IGN``, as
    under ``nohup`` or in a background job) stays ignored; for a default (``SIG_DFL``) ``SIGTERM`` the
    default action is re-raised, so the process still dies of the signal and its
    exit status says so. A signal arriving in the middle of a write of the same
    thread is acted on when that write returns. Must be called from the main
    thread (Python's rule for signal handlers). Returns a function that restores
    the previous handlers.

    With rclpy, install it after ``rclpy.init()`` (which installs its own SIGINT
    handler at the C level) or call ``logger.finish()`` from the node's
    shutdown path; :meth:`McapLogger.finish` is idempotent either way.
    """
    previous: dict[int, Any] = {}

    def handler(signum: int, frame: FrameType | None) -> None:
        logger.run_when_safe(lambda: _finish_then_forward(signum, frame))

    def _finish_then_forward(signum: int, frame: FrameType | None) -> None:
        try:
            logger.finish()
        except Exception:                        # never let a logging failure mask the signal
            _log.exception("%s: finishing the MCAP log on signal %d failed", logger.path, signum)
        before = previous.get(signum, signal.SIG_DFL)
        if callable(before):
            before(signum, frame)
        else:                                    # SIG_DFL (or None: installed outside Python)
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)

    for signum in signals:
        previous[signum] = signal.getsignal(signum)
        if previous[signum] == signal.SIG_IGN:
            # the process was told to ignore it (nohup, a background job): finishing the log
            # on it would leave the program running with a closed log and drop what follows
            continue
        signal.signal(signum, handler)

    def restore() -> None:
        for signum, before in previous.items():
            signal.signal(signum, before if before is not None else signal.SIG_DFL)

    return restore


__all__ = [
    "LIBRARY", "LIBRARY_PREFIX", "MCAP_LOGGER_PARAMETERS", "MESSAGE_ENCODING", "PROFILE",
    "SCHEMA_ENCODING", "McapLogger", "install_finish_on_signals", "offered_qos_profiles_yaml",
    "qos_profile_dict", "yaml_scalar",
]
