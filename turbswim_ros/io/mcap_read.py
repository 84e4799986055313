"""Reading turbswim_ros MCAP logs back, without rclpy, including damaged files.

:class:`McapLog` (and the functions :func:`read_messages`, :func:`summary`,
:func:`recover`, :func:`read_parameters`) gives the messages in file order,
filtered by topic and log time, with their wire bytes and, when asked, decoded
from the schema text stored in the file alone (:mod:`.cdr`). The pass over the
records, robust to truncation and damaged chunks, is :mod:`.mcap_recovery`'s,
and what it lost is in a :class:`RecoveryReport`; the file, its header and
summary section are :mod:`.mcap_file`'s.

A file that is not MCAP (bad magic), or an MCAP that this package did not write
(profile not ``ros2``, or neither our library string nor any ``turbswim_ros/``
schema), raises :class:`McapError` saying so (see :func:`check_ros2_profile`).
"""

from __future__ import annotations

import contextlib

import os
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator, Mapping, NamedTuple, Union

import yaml
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Metadata, Schema

from .cdr import CdrDecoderFactory, NumpyCdrDecoder, ros2_decoder
from .mcap_file import BULK_OPCODES, MAGIC, McapError, McapSource, NotMcapError, parse_record
from .mcap_log import LIBRARY_PREFIX, MESSAGE_ENCODING, PROFILE, SCHEMA_ENCODING
from .mcap_recovery import DamagedRegion, RecordWalker, RecoveryReport
from .msg_schema import PACKAGE_NAME


class ForeignMcapError(McapError):
    """An MCAP file, but not in the ROS 2 profile or not written by turbswim_ros."""


class McapDecodeError(McapError):
    """A message's CDR bytes do not decode with the schema stored for its channel."""


Decode = Union[CdrDecoderFactory, bool, str, None]
"""How a reader decodes payloads: a :data:`~.cdr.CdrDecoderFactory`, ``None`` (bytes only),
or the older ``True`` / ``"numpy"`` / ``False`` (see :func:`decoder_factory`)."""


def decoder_factory(decode: Decode) -> CdrDecoderFactory | None:
    """The decoder factory that ``decode`` names (``None``: do not decode).

    ``True`` is :func:`~.cdr.ros2_decoder` and ``"numpy"`` :class:`NumpyCdrDecoder`,
    the spellings of the switch this parameter replaced; ``False`` is ``None``.
    """
    if decode is None or decode is False:
        return None
    if decode is True:
        return ros2_decoder
    if isinstance(decode, str):
        if decode == "numpy":
            return NumpyCdrDecoder
    elif callable(decode):
        return decode
    raise ValueError(f"decode must be a decoder factory (ros2_decoder, NumpyCdrDecoder) or None "
                     f"(or the older True, 'numpy', False), not {decode!r}")


class LoggedMessage(NamedTuple):
    """One message as logged: the wire bytes, and the decoded object when asked for."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    cdr_bytes: bytes
    decoded: Any


@dataclass
class TopicSummary:
    """One topic of a log (first/last log time only when the file was walked:
    ``summary(verify=True)`` or an unfinished file)."""

    topic: str
    type_name: str
    message_count: int
    offered_qos_profiles: str
    first_log_time_ns: int | None = None
    last_log_time_ns: int | None = None


@dataclass
class LogSummary:
    """What a log holds: topics, counts, schemas, time range, metadata, and its health."""

    path: str
    profile: str
    library: str
    topics: dict[str, TopicSummary]
    schemas: dict[str, str]                      # type name -> ros2msg schema text
    message_count: int
    start_ns: int | None
    end_ns: int | None
    metadata: dict[str, dict[str, str]]          # records of the same name are merged
    attachments: list[tuple[str, str, int]]      # (name, media type, size)
    recovery: RecoveryReport


# ---------------------------------------------------------------------------- checks
def read_header(path: str | os.PathLike[str]) -> tuple[str, str]:
    """``(profile, library)`` from the Header record; :class:`NotMcapError` if not MCAP."""
    with McapSource(path) as source:
        return source.header.profile, source.header.library


def check_ros2_profile(profile: str, library: str, schema_names: Iterable[str] | None = None,
                       *, path: str = "", require_package: bool = True) -> None:
    """Refuse a file not in the ROS 2 profile, or (``require_package``) not from turbswim_ros.

    A file is ours if its library string starts with ``turbswim_ros/`` (our
    logger) or one of its schemas is a ``turbswim_ros/`` type (e.g. a
    ``ros2 bag record`` of the graph's topics).
    """
    where = f"{path}: " if path else ""
    if profile != PROFILE:
        raise ForeignMcapError(
            f"{where}MCAP profile is {profile!r}, not {PROFILE!r}: not a ROS 2 log, "
            f"so not written by {PACKAGE_NAME} (library {library!r})")
    if not require_package or library.startswith(LIBRARY_PREFIX):
        return
    names = list(schema_names or ())
    if not any(name.startswith(PACKAGE_NAME + "/") for name in names):
        raise ForeignMcapError(
            f"{where}a ROS 2 MCAP file but not from {PACKAGE_NAME}: library {library!r} and no "
            f"{PACKAGE_NAME}/ schema among {sorted(names) or 'none'}")


class McapLog(contextlib.AbstractContextManager):
    """An open turbswim_ros MCAP log (a context manager); see the module docstring."""

    def __init__(self, path: str | os.PathLike[str], *, require_package: bool = True) -> None:
        self.path = str(path)
        self._source = McapSource(path)
        self.profile = self._source.header.profile
        self.library = self._source.header.library
        names = [s.name for s in self._source.summary_schemas.values()]
        if (require_package and self.profile == PROFILE and not self.library.startswith(LIBRARY_PREFIX)
                and not names):
            names = self._schema_names_by_scan()
        try:
            check_ros2_profile(self.profile, self.library, names, path=self.path,
                               require_package=require_package)
        except McapError:
            self.close()
            raise
        self.report = RecoveryReport(self.path, self._source.size, finished=self._source.finished)

    def close(self) -> None:
        self._source.close()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def finished(self) -> bool:
        """True when the writer finished the file (footer and summary present, CRC intact)."""
        return self._source.finished

    def _schema_names_by_scan(self) -> list[str]:
        walker = RecordWalker(self._source, RecoveryReport(self.path, self._source.size))
        names: list[str] = []
        for offset, opcode, body in walker.records():
            if opcode == Opcode.SCHEMA:
                names.append(parse_record(Schema, body).name)
            elif opcode == Opcode.CHUNK:
                for kind, record in walker.chunk_records(offset, body) or ():
                    if kind == Opcode.SCHEMA:
                        names.append(record.name)
            if any(n.startswith(PACKAGE_NAME + "/") for n in names):
                break
        return names

    def messages(self, topics: Iterable[str] | str | None = None, start_ns: int | None = None,
                 end_ns: int | None = None, decode: Decode = ros2_decoder,
                 report: RecoveryReport | None = None) -> Iterator[LoggedMessage]:
        """The logged messages in file order, filtered by topic and log time (both ends inclusive).

        ``decode`` is how ``decoded`` is made from the bytes and the channel's
        schema: :func:`~.cdr.ros2_decoder` (the default: ``mcap-ros2-support``'s
        objects, arrays as lists), :class:`NumpyCdrDecoder` (primitive arrays as
        numpy views, fast for fields and snapshots), any other
        :data:`~.cdr.CdrDecoderFactory`, or ``None`` (bytes only, ``decoded`` is
        ``None``); the older spellings ``True``, ``"numpy"`` and ``False`` mean
        the same three. The report (``report`` if given, else a new one, also
        kept as :attr:`report`) is filled in as the iteration goes and final once
        it ends.
        """
        factory = decoder_factory(decode)
        wanted = {topics} if isinstance(topics, str) else (set(topics) if topics is not None else None)
        decoders: dict[int, Callable[[bytes], Any]] = {}

        def on_message(channel: Channel, schema: Schema | None, record: tuple) -> LoggedMessage | None:
            _, _, log_time, publish_time, data = record
            if wanted is not None and channel.topic not in wanted:
                return None
            if not _time_ok(log_time, start_ns, end_ns):
                return None
            type_name = schema.name if schema is not None else ""
            decoded = None
            if factory is not None:
                if (schema is None or channel.message_encoding != MESSAGE_ENCODING
                        or schema.encoding != SCHEMA_ENCODING):
                    raise McapDecodeError(
                        f"{self.path}: channel {channel.topic!r} has no ros2msg schema "
                        f"(encoding {channel.message_encoding!r}); read with decode=None")
                try:
                    decoder = decoders.get(channel.id)
                    if decoder is None:
                        decoder = decoders[channel.id] = factory(schema.name, schema.data.decode("utf-8"))
                    decoded = decoder(data)
                except Exception as exc:          # noqa: BLE001 - the CDR reader raises many types
                    raise McapDecodeError(
                        f"{self.path}: message on {channel.topic!r} ({type_name}) logged at "
                        f"{log_time} ns does not decode with its schema: {exc}") from exc
            return LoggedMessage(channel.topic, type_name, log_time, publish_time, data, decoded)

        if report is None:
            report = RecoveryReport(self.path, self._source.size)
        else:
            report.__init__(self.path, self._source.size)      # reuse the caller's object
        self.report = report
        yield from RecordWalker(self._source, report).walk(on_message)

    def scan(self) -> RecoveryReport:
        """Walk the whole file without decoding; the report of what is readable."""
        report = RecoveryReport(self.path, self._source.size)
        for _ in RecordWalker(self._source, report).walk(lambda channel, schema, record: None):
            pass
        self.report = report
        return report

    def summary(self, verify: bool = False) -> LogSummary:
        """Topics, counts, schemas, time range, metadata and attachments.

        A finished file is summarised from its summary section and metadata
        records without decompressing chunks unless ``verify``; any other file
        is walked in full (and the counts are those of the readable part).
        """
        report = RecoveryReport(self.path, self._source.size)
        counts: dict[int, int] = {}
        first: dict[int, int] = {}
        last: dict[int, int] = {}

        def on_message(channel: Channel, schema: Schema | None, record: tuple) -> None:
            log_time = record[2]
            counts[channel.id] = counts.get(channel.id, 0) + 1
            first[channel.id] = min(first.get(channel.id, log_time), log_time)
            last[channel.id] = max(last.get(channel.id, log_time), log_time)

        source = self._source
        if source.finished and source.statistics is not None and not verify:
            walker = RecordWalker(source, report)
            for offset, opcode, body in walker.records(BULK_OPCODES):
                if opcode == Opcode.METADATA:
                    walker.metadata.append(parse_record(Metadata, body))
                elif opcode == Opcode.ATTACHMENT:
                    attachment = parse_record(Attachment, body)
                    walker.attachments.append((attachment.name, attachment.media_type,
                                               len(attachment.data), offset))
                elif opcode == Opcode.CHUNK:
                    report.chunks_read += 1
            stats = source.statistics
            counts = {cid: n for cid, n in stats.channel_message_counts.items()}
            report.messages_recovered = stats.message_count
            report.last_good_log_time_ns = stats.message_end_time if stats.message_count else None
            report.scanned = True
            start = stats.message_start_time if stats.message_count else None
            end = stats.message_end_time if stats.message_count else None
        else:
            walker = RecordWalker(source, report)
            for _ in walker.walk(on_message):
                pass
            start = min(first.values()) if first else None
            end = max(last.values()) if last else None
        topics: dict[str, TopicSummary] = {}
        schemas: dict[str, str] = {}
        for channel in walker.channels.values():
            schema = walker.schemas.get(channel.schema_id)
            type_name = schema.name if schema is not None else ""
            if schema is not None:
                schemas[schema.name] = schema.data.decode("utf-8", errors="replace")
            topics[channel.topic] = TopicSummary(
                channel.topic, type_name, counts.get(channel.id, 0),
                channel.metadata.get("offered_qos_profiles", ""),
                first.get(channel.id), last.get(channel.id))
        metadata: dict[str, dict[str, str]] = {}
        for record in walker.metadata:
            metadata.setdefault(record.name, {}).update(record.metadata)
        self.report = report
        return LogSummary(
            self.path, self.profile, self.library, topics, schemas,
            sum(t.message_count for t in topics.values()), start, end, metadata,
            [(name, media, size) for name, media, size, _ in walker.attachments], report)

    def attachment(self, name: str) -> bytes:
        """The data of the first attachment called ``name`` (``KeyError`` if none)."""
        walker = RecordWalker(self._source, RecoveryReport(self.path, self._source.size))
        for _, opcode, body in walker.records(BULK_OPCODES):
            if opcode == Opcode.ATTACHMENT:
                attachment = parse_record(Attachment, body)
                if attachment.name == name:
                    return attachment.data
        raise KeyError(f"{self.path}: no attachment named {name!r}")


# ---------------------------------------------------------------------------- functions
def read_messages(path: str | os.PathLike[str], topics: Iterable[str] | str | None = None,
                  start_ns: int | None = None, end_ns: int | None = None,
                  decode: Decode = ros2_decoder, *, report: RecoveryReport | None = None,
                  require_package: bool = True) -> Iterator[LoggedMessage]:
    """Yield ``(topic, type_name, log_time_ns, publish_time_ns, cdr_bytes, decoded)`` in file order.

    ``start_ns``/``end_ns`` bound the log time (inclusive); ``decode`` as in
    :meth:`McapLog.messages`. Damaged parts are
    skipped; pass a :class:`RecoveryReport` as ``report`` to get what was lost
    (it is filled in as the iteration goes, final when it ends; the generator's
    return value is the same report).
    """
    with McapLog(path, require_package=require_package) as log:
        yield from log.messages(topics, start_ns, end_ns, decode, report)
        return log.report


def summary(path: str | os.PathLike[str], *, verify: bool = False,
            require_package: bool = True) -> LogSummary:
    """:meth:`McapLog.summary` of the file at ``path``."""
    with McapLog(path, require_package=require_package) as log:
        return log.summary(verify=verify)


def recover(path: str | os.PathLike[str], *, require_package: bool = True) -> RecoveryReport:
    """Walk the whole file and report what is readable (see :class:`RecoveryReport`)."""
    with McapLog(path, require_package=require_package) as log:
        return log.scan()


def metadata_values(record: Mapping[str, str]) -> dict[str, Any]:
    """The values of a Metadata record written by the logger, parsed back from YAML."""
    out: dict[str, Any] = {}
    for key, text in record.items():
        try:
            out[key] = yaml.safe_load(text)
        except yaml.YAMLError:
            out[key] = text
    return out


def read_parameters(path: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """``{node name: {parameter: value}}`` from the ``parameters/<node>`` Metadata records."""
    meta = summary(path).metadata
    return {name.removeprefix("parameters/"): metadata_values(values)
            for name, values in meta.items() if name.startswith("parameters/")}



def _time_ok(log_time: int, start_ns: int | None, end_ns: int | None) -> bool:
    return (start_ns is None or log_time >= start_ns) and (end_ns is None or log_time <= end_ns)


__all__ = [
    "DamagedRegion", "Decode", "ForeignMcapError", "LogSummary", "LoggedMessage", "MAGIC", "McapDecodeError",
    "McapError", "McapLog", "NotMcapError", "NumpyCdrDecoder", "RecoveryReport", "TopicSummary",
    "check_ros2_profile", "decoder_factory", "metadata_values", "read_header", "read_messages", "read_parameters",
    "recover", "ros2_decoder", "summary",
]
