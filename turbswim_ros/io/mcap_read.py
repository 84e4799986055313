"""Reading turbswim_ros MCAP logs back, without rclpy, including damaged files.

Messages are read in file order (the order the logger stored them, which is the
order they were received) by one linear pass over the records, chunk by chunk:
each chunk is decompressed and its CRC checked before any of its messages is
yielded, so a message either comes back byte-identical or not at all. Payloads
are decoded, when asked, with ``mcap-ros2-support``'s decoder from the schema
text stored in the file alone.

Robustness (a run killed mid-write, a copied file cut short, a flipped bit):

* a file without footer or summary is read up to its last complete record;
* a chunk whose data fails to decompress or whose CRC does not match is skipped,
  and the message indexes that follow it tell how many messages it held;
* bytes that are not a valid record (broken framing) are skipped up to the next
  chunk that validates;
* everything lost, and why, goes into a :class:`RecoveryReport` whose
  :meth:`RecoveryReport.message` is one line for logs and reports.

A file that is not MCAP (bad magic), or an MCAP that this package did not write
(profile not ``ros2``, or neither our library string nor any ``turbswim_ros/``
schema), raises :class:`McapError` saying so (see :func:`check_ros2_profile`).
"""

from __future__ import annotations

import mmap
import os
import struct
import zlib
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable, Iterable, Iterator, Mapping, NamedTuple

import numpy as np
import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError as _LibraryMcapError
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Footer, Header, Metadata, Schema, Statistics

from .cdr import NUMPY_CODES, message_specs
from .mcap_log import LIBRARY_PREFIX, MESSAGE_ENCODING, PROFILE, SCHEMA_ENCODING
from .msg_schema import PACKAGE_NAME

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_RECORD = 1 + 8 + 8 + 8 + 4          # opcode, length, summary_start, summary_offset_start, crc
_KNOWN_OPCODES = frozenset(int(op) for op in Opcode)
_BULK = frozenset({int(Opcode.CHUNK), int(Opcode.MESSAGE_INDEX), int(Opcode.MESSAGE)})
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<HIQQ")     # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<QQQI")       # start, end, uncompressed size, uncompressed crc


class McapError(_LibraryMcapError):
    """A file that cannot be read as a turbswim_ros MCAP log (the message says why)."""


class NotMcapError(McapError):
    """The file is not an MCAP file at all (wrong magic bytes, empty, too short)."""


class ForeignMcapError(McapError):
    """An MCAP file, but not in the ROS 2 profile or not written by turbswim_ros."""


class McapDecodeError(McapError):
    """A message's CDR bytes do not decode with the schema stored for its channel."""


class LoggedMessage(NamedTuple):
    """One message as logged: the wire bytes, and the decoded object when asked for."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    cdr_bytes: bytes
    decoded: Any


@dataclass
class DamagedRegion:
    """A part of the file that could not be read."""

    offset: int
    length: int
    reason: str
    message_start_ns: int | None = None
    message_end_ns: int | None = None
    messages_lost: int | None = None        # from the message indexes after a damaged chunk

    def describe(self) -> str:
        when = ""
        if self.message_start_ns is not None and self.message_end_ns is not None:
            when = f", log time {_seconds(self.message_start_ns)}-{_seconds(self.message_end_ns)}"
        lost = f", {self.messages_lost} messages" if self.messages_lost is not None else ""
        return f"bytes {self.offset}-{self.offset + self.length}{when}{lost}: {self.reason}"


@dataclass
class RecoveryReport:
    """What a read got from a file, what it lost and why."""

    path: str
    file_size: int
    finished: bool = False          # footer, summary and closing magic present and consistent
    data_complete: bool = False     # the DataEnd record was reached: no message is missing at the end
    scanned: bool = False           # the whole file has been walked (numbers below are final)
    messages_recovered: int = 0
    chunks_read: int = 0
    damaged: list[DamagedRegion] = field(default_factory=list)
    truncated_at: int | None = None            # offset where readable data ends, if cut short
    truncated_reason: str = ""
    truncated_start_ns: int | None = None      # log times of an incomplete last chunk, if known
    truncated_end_ns: int | None = None
    last_good_log_time_ns: int | None = None
    messages_expected: int | None = None       # from the Statistics record, when present
    messages_without_channel: int = 0          # their Channel record was in a lost part

    @property
    def ok(self) -> bool:
        """True when the whole data section was read and nothing was lost."""
        return (self.data_complete and not self.damaged and self.truncated_at is None
                and self.messages_without_channel == 0)

    @property
    def messages_lost(self) -> int | None:
        """Messages known to be lost (``None`` when that cannot be counted)."""
        if self.messages_expected is not None and self.scanned:
            return max(self.messages_expected - self.messages_recovered, 0)
        counts = [d.messages_lost for d in self.damaged]
        if not self.data_complete or any(c is None for c in counts):
            return None
        return sum(c for c in counts if c is not None) + self.messages_without_channel

    def message(self) -> str:
        """One line saying what was recovered and what was lost, and why."""
        name = Path(self.path).name
        if self.ok:
            tail = "" if self.finished else " (summary section missing or cut: rebuilt by scanning)"
            return (f"{name}: complete, {self.messages_recovered} messages in "
                    f"{self.chunks_read} chunks, nothing lost{tail}")
        parts = [f"{name}: recovered {self.messages_recovered} messages from "
                 f"{self.chunks_read} intact chunks"]
        if self.last_good_log_time_ns is not None:
            parts[0] += f" (last log time {_seconds(self.last_good_log_time_ns)})"
        lost = self.messages_lost
        if lost is not None:
            parts.append(f"{lost} messages lost")
        if self.damaged:
            parts.append(f"{len(self.damaged)} damaged region(s) skipped: "
                         + "; ".join(d.describe() for d in self.damaged))
        if self.messages_without_channel:
            parts.append(f"{self.messages_without_channel} messages dropped because their "
                         "channel definition was in a damaged chunk")
        if self.truncated_at is not None:
            tail = (f"file cut at byte {self.file_size}, inside {self.truncated_reason} "
                    f"starting at byte {self.truncated_at}")
            if self.truncated_start_ns is not None and self.truncated_end_ns is not None:
                tail += (f"; the incomplete chunk held messages logged "
                         f"{_seconds(self.truncated_start_ns)}-{_seconds(self.truncated_end_ns)}")
            parts.append(tail)
        if not self.data_complete:
            parts.append("no end of data/summary: the writer did not finish (killed, or the "
                         "copy is partial); messages it still held in memory are lost")
        elif not self.finished:
            parts.append("the data section is complete but the summary section is missing or cut")
        return "; ".join(parts)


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
    with _Source(path) as source:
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


# ---------------------------------------------------------------------------- low level
def _seconds(ns: int) -> str:
    return f"{ns / 1e9:.6g} s"


def _string(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise ValueError("string runs past the end of its record")
    return bytes(buf[pos + 4:end]).decode("utf-8"), end


def _parse(cls: Any, body: bytes, length: int | None = None) -> Any:
    stream = ReadDataStream(BytesIO(body))
    return cls.read(stream) if length is None else cls.read(stream, length)


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    raise ValueError(f"unknown chunk compression {compression!r}")


class _Chunk(NamedTuple):
    start_ns: int
    end_ns: int
    size: int
    crc: int
    compression: str
    data: bytes


def _chunk_header(body: bytes | memoryview) -> _Chunk:
    """Parse a Chunk body, checking that its fields agree with the record length."""
    start, end, size, crc = _CHUNK_HEAD.unpack_from(body, 0)
    compression, pos = _string(body, _CHUNK_HEAD.size)
    if compression not in ("", "zstd", "lz4"):
        raise ValueError(f"unknown chunk compression {compression!r}")
    (records_length,) = _U64.unpack_from(body, pos)
    pos += 8
    if pos + records_length != len(body):
        raise ValueError("chunk data length disagrees with the record length")
    if compression == "" and records_length != size:
        raise ValueError("uncompressed chunk size disagrees with its data length")
    return _Chunk(start, end, size, crc, compression, bytes(body[pos:]))


class _Source:
    """A memory-mapped MCAP file with its header and, when intact, its summary section."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = str(path)
        self._file = open(path, "rb")
        self.size = os.fstat(self._file.fileno()).st_size
        if self.size < len(MAGIC) + 9:
            self._file.close()
            raise NotMcapError(f"{self.path}: not an MCAP file ({self.size} bytes, too short "
                               "for the magic bytes and a header)")
        self.mm = mmap.mmap(self._file.fileno(), 0, access=mmap.ACCESS_READ)
        if self.mm[:len(MAGIC)] != MAGIC:
            got = bytes(self.mm[:len(MAGIC)])
            self.close()
            raise NotMcapError(f"{self.path}: not an MCAP file (magic bytes {got!r}, "
                               f"expected {MAGIC!r})")
        opcode, length = _RECORD_HEAD.unpack_from(self.mm, len(MAGIC))
        start = len(MAGIC) + 9
        if opcode == Opcode.HEADER and start + length > self.size:
            self.close()
            raise McapError(f"{self.path}: an MCAP file cut short inside its Header record "
                            f"({self.size} bytes): nothing to recover")
        try:
            if opcode != Opcode.HEADER:
                raise ValueError(f"first record has opcode 0x{opcode:02x}, not a Header")
            self.header: Header = _parse(Header, self.mm[start:start + length])
        except (ValueError, struct.error, UnicodeDecodeError, _LibraryMcapError) as exc:
            self.close()
            raise NotMcapError(f"{self.path}: MCAP magic but no readable Header record ({exc})") from exc
        self.data_start = start + length
        self.summary_schemas: dict[int, Schema] = {}
        self.summary_channels: dict[int, Channel] = {}
        self.statistics: Statistics | None = None
        self.footer_offset: int | None = None
        self.summary_start: int | None = None
        self.finished = self._read_summary()

    def close(self) -> None:
        if getattr(self, "mm", None) is not None:
            self.mm.close()
            self.mm = None
        self._file.close()

    def __enter__(self) -> _Source:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _read_summary(self) -> bool:
        """Read the footer and summary section if they are present and their CRC matches."""
        mm, size = self.mm, self.size
        footer_at = size - len(MAGIC) - _FOOTER_RECORD
        if footer_at < self.data_start or mm[size - len(MAGIC):] != MAGIC:
            return False
        opcode, length = _RECORD_HEAD.unpack_from(mm, footer_at)
        if opcode != Opcode.FOOTER or length != 20:
            return False
        footer: Footer = _parse(Footer, mm[footer_at + 9:footer_at + 9 + 20])
        self.footer_offset = footer_at
        if footer.summary_start == 0:
            return True
        if not self.data_start <= footer.summary_start <= footer_at:
            return False
        if footer.summary_crc != 0:
            crc = zlib.crc32(mm[footer.summary_start:footer_at + 1 + 8 + 8 + 8])
            if crc != footer.summary_crc:
                return False
        self.summary_start = footer.summary_start
        pos = footer.summary_start
        try:
            while pos < footer_at:
                opcode, length = _RECORD_HEAD.unpack_from(mm, pos)
                body = mm[pos + 9:pos + 9 + length]
                if opcode == Opcode.SCHEMA:
                    schema = _parse(Schema, body)
                    self.summary_schemas[schema.id] = schema
                elif opcode == Opcode.CHANNEL:
                    channel = _parse(Channel, body)
                    self.summary_channels[channel.id] = channel
                elif opcode == Opcode.STATISTICS:
                    self.statistics = _parse(Statistics, body)
                pos += 9 + length
        except (ValueError, struct.error, UnicodeDecodeError, _LibraryMcapError):
            self.summary_schemas.clear()
            self.summary_channels.clear()
            self.statistics = None
            return False
        return True


class _Walker:
    """One linear pass over the data section, robust to truncation and damaged chunks."""

    def __init__(self, source: _Source, report: RecoveryReport) -> None:
        self.source = source
        self.report = report
        self.schemas: dict[int, Schema] = dict(source.summary_schemas)
        self.channels: dict[int, Channel] = dict(source.summary_channels)
        self.metadata: list[Metadata] = []
        self.attachments: list[tuple[str, str, int, int]] = []    # name, media, size, offset
        self._last_damaged: DamagedRegion | None = None
        report.finished = source.finished
        if source.statistics is not None:
            report.messages_expected = source.statistics.message_count

    # -- records ------------------------------------------------------------
    def records(self, skip: frozenset[int] = frozenset()) -> Iterator[tuple[int, int, bytes]]:
        """``(offset, opcode, body)`` of every readable record of the data section.

        The body of records whose opcode is in ``skip`` is not copied (``b""``).
        """
        mm, size = self.source.mm, self.source.size
        end_of_data = self.source.summary_start or self.source.footer_offset or size
        pos = self.source.data_start
        while pos < end_of_data:
            if end_of_data - pos < 9:
                self._truncated(pos, "a partial record header")
                return
            opcode, length = _RECORD_HEAD.unpack_from(mm, pos)
            end = pos + 9 + length
            if opcode not in _KNOWN_OPCODES or opcode == Opcode.HEADER or end > end_of_data:
                resumed = self._resync(pos + 1, end_of_data)
                if resumed is None and self.source.finished:
                    self._damage(DamagedRegion(pos, end_of_data - pos, "corrupted record framing "
                                               f"(opcode 0x{opcode:02x}, length {length}) with no "
                                               "valid chunk after it"))
                    return
                if resumed is None:
                    if opcode in _KNOWN_OPCODES and end > end_of_data:
                        reason = f"a {Opcode(opcode).name} record of {9 + length} bytes"
                        if opcode == Opcode.CHUNK and end_of_data - pos >= 9 + 16:
                            self.report.truncated_start_ns, self.report.truncated_end_ns = \
                                struct.unpack_from("<QQ", mm, pos + 9)
                    else:
                        reason = (f"unreadable bytes (opcode 0x{opcode:02x}, length {length}) with "
                                  "no valid chunk after them")
                    self._truncated(pos, reason)
                    return
                self._damage(DamagedRegion(pos, resumed - pos, "corrupted record framing "
                                           f"(opcode 0x{opcode:02x}, length {length}) skipped"))
                pos = resumed
                continue
            if opcode == Opcode.DATA_END:
                self.report.data_complete = True
                return
            if opcode == Opcode.FOOTER:
                return
            yield pos, opcode, (b"" if opcode in skip else mm[pos + 9:end])
            pos = end

    def _truncated(self, pos: int, reason: str) -> None:
        self.report.truncated_at = pos
        self.report.truncated_reason = reason

    def _damage(self, region: DamagedRegion) -> None:
        self.report.damaged.append(region)
        self._last_damaged = region

    def _resync(self, pos: int, end_of_data: int) -> int | None:
        """Offset of the next Chunk record that validates after ``pos``, or ``None``."""
        mm = self.source.mm
        marker = bytes([Opcode.CHUNK])
        while True:
            pos = mm.find(marker, pos, end_of_data)
            if pos < 0 or end_of_data - pos < 9 + _CHUNK_HEAD.size + 4 + 8:
                return None
            opcode, length = _RECORD_HEAD.unpack_from(mm, pos)
            if pos + 9 + length <= end_of_data:
                try:
                    chunk = _chunk_header(mm[pos + 9:pos + 9 + length])
                    data = _decompress(chunk.compression, chunk.data, chunk.size)
                    if len(data) == chunk.size and (chunk.crc == 0 or zlib.crc32(data) == chunk.crc):
                        return pos
                except Exception:                 # noqa: BLE001 - any failure: not a chunk here
                    pass
            pos += 1

    # -- chunks ---------------------------------------------------------------
    def chunk_records(self, offset: int, body: bytes | memoryview) -> list[tuple[int, Any]] | None:
        """The Schema/Channel/Message records of one chunk, or ``None`` if it is damaged."""
        try:
            chunk = _chunk_header(body)
        except (ValueError, struct.error, UnicodeDecodeError) as exc:
            self._damage(DamagedRegion(offset, 9 + len(body), f"unreadable chunk header ({exc})"))
            return None
        region = DamagedRegion(offset, 9 + len(body), "", chunk.start_ns, chunk.end_ns)
        try:
            data = _decompress(chunk.compression, chunk.data, chunk.size)
        except Exception as exc:                  # noqa: BLE001 - codec errors have many types
            region.reason = f"{chunk.compression} data does not decompress ({type(exc).__name__}: {exc})"
            self._damage(region)
            return None
        if len(data) != chunk.size:
            region.reason = f"decompressed to {len(data)} bytes, header says {chunk.size}"
            self._damage(region)
            return None
        if chunk.crc != 0 and zlib.crc32(data) != chunk.crc:
            region.reason = "CRC of the decompressed data does not match"
            self._damage(region)
            return None
        out: list[tuple[int, Any]] = []
        pos = 0
        try:
            while pos < len(data):
                opcode, length = _RECORD_HEAD.unpack_from(data, pos)
                start, end = pos + 9, pos + 9 + length
                if end > len(data):
                    raise ValueError("record runs past the end of the chunk")
                if opcode == Opcode.MESSAGE:
                    channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(data, start)
                    out.append((opcode, (channel_id, sequence, log_time, publish_time,
                                         data[start + _MESSAGE_HEAD.size:end])))
                elif opcode == Opcode.SCHEMA:
                    out.append((opcode, _parse(Schema, data[start:end])))
                elif opcode == Opcode.CHANNEL:
                    out.append((opcode, _parse(Channel, data[start:end])))
                pos = end
        except (ValueError, struct.error, UnicodeDecodeError, _LibraryMcapError) as exc:
            region.reason = f"records inside the chunk are unreadable ({exc})"
            self._damage(region)
            return None
        self._last_damaged = None
        self.report.chunks_read += 1
        return out

    def note_message_index(self, body: bytes | memoryview) -> None:
        """Count the entries of a MessageIndex that follows a damaged chunk."""
        if self._last_damaged is None:
            return
        try:
            (nbytes,) = _U32.unpack_from(body, 2)
        except struct.error:
            return
        region = self._last_damaged
        region.messages_lost = (region.messages_lost or 0) + nbytes // 16


def _outside_chunk(walker: _Walker, offset: int, opcode: int,
                   body: bytes | memoryview) -> list[tuple[int, Any]]:
    """A record of the data section outside any chunk, in the form of :meth:`_Walker.chunk_records`."""
    if opcode == Opcode.SCHEMA:
        return [(opcode, _parse(Schema, body))]
    if opcode == Opcode.CHANNEL:
        return [(opcode, _parse(Channel, body))]
    if opcode == Opcode.MESSAGE:
        channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(body, 0)
        return [(opcode, (channel_id, sequence, log_time, publish_time,
                          bytes(body[_MESSAGE_HEAD.size:])))]
    if opcode == Opcode.METADATA:
        walker.metadata.append(_parse(Metadata, body))
    elif opcode == Opcode.ATTACHMENT:
        attachment: Attachment = _parse(Attachment, body)
        walker.attachments.append((attachment.name, attachment.media_type,
                                   len(attachment.data), offset))
    return []


def _time_ok(log_time: int, start_ns: int | None, end_ns: int | None) -> bool:
    return (start_ns is None or log_time >= start_ns) and (end_ns is None or log_time <= end_ns)


# ---------------------------------------------------------------------------- numpy CDR decoding
class NumpyCdrDecoder:
    """Decodes CDR payloads into ``SimpleNamespace`` objects whose primitive arrays are numpy arrays.

    Same fields as ``mcap-ros2-support``'s decoder (whose element-by-element
    reader takes ~40 ms for a 256 x 256 ``float32[]`` field), but each primitive
    array is one ``numpy.frombuffer`` view on the message bytes: read-only,
    zero-copy, microseconds. The layout is plain CDR as ROS 2 middlewares write
    it (XCDR1): a 4-byte encapsulation header; each primitive aligned to its
    size counted from the end of that header; strings and sequences prefixed by
    a ``uint32`` length; fixed arrays without one; nested messages inline.
    Built from the ``ros2msg`` schema text alone.
    """

    def __init__(self, schema_name: str, schema_text: str) -> None:
        self._specs, self._root = message_specs(schema_name, schema_text)

    def __call__(self, data: bytes) -> Any:
        if len(data) < 4:
            raise ValueError(f"CDR data of {len(data)} bytes has no encapsulation header")
        order = "<" if data[1] & 1 else ">"
        value, _ = self._read(self._specs[self._root], data, 4, order)
        return value

    def _read(self, spec: Any, data: bytes, pos: int, order: str) -> tuple[Any, int]:
        out = SimpleNamespace()
        if not spec.fields:                       # rosidl adds one uint8 to empty messages
            return out, pos + 1
        for fld in spec.fields:
            ftype = fld.type
            count = None
            if ftype.is_array:
                if ftype.array_size and not ftype.is_upper_bound:
                    count = ftype.array_size
                else:
                    pos += -(pos - 4) % 4
                    (count,) = struct.unpack_from(order + "I", data, pos)
                    pos += 4
            if not ftype.is_primitive_type():
                spec_of = self._specs[f"{ftype.pkg_name}/{ftype.type}"]
                if count is None:
                    value, pos = self._read(spec_of, data, pos, order)
                else:
                    value = []
                    for _ in range(count):
                        item, pos = self._read(spec_of, data, pos, order)
                        value.append(item)
            elif ftype.type in ("string", "wstring"):
                if ftype.type == "wstring":
                    raise ValueError("wstring fields are not supported by the numpy decoder")
                if count is None:
                    value, pos = _cdr_string(data, pos, order)
                else:
                    value = []
                    for _ in range(count):
                        item, pos = _cdr_string(data, pos, order)
                        value.append(item)
            else:
                dtype = np.dtype(order + NUMPY_CODES[ftype.type])
                size = dtype.itemsize
                n = 1 if count is None else count
                if n:
                    pos += -(pos - 4) % size
                if pos + n * size > len(data):
                    raise ValueError(f"field {fld.name!r} runs past the end of the message")
                if count is None:
                    value = np.frombuffer(data, dtype, 1, pos)[0].item()
                else:
                    value = np.frombuffer(data, dtype, n, pos)
                pos += n * size
            setattr(out, fld.name, value)
        return out, pos


def _cdr_string(data: bytes, pos: int, order: str) -> tuple[str, int]:
    pos += -(pos - 4) % 4
    (length,) = struct.unpack_from(order + "I", data, pos)
    pos += 4
    if pos + length > len(data):
        raise ValueError("string runs past the end of the message")
    text = data[pos:pos + max(length - 1, 0)].decode("utf-8")
    return text, pos + length


class McapLog:
    """An open turbswim_ros MCAP log (a context manager); see the module docstring."""

    def __init__(self, path: str | os.PathLike[str], *, require_package: bool = True) -> None:
        self.path = str(path)
        self._source = _Source(path)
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

    def __enter__(self) -> McapLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def finished(self) -> bool:
        """True when the writer finished the file (footer and summary present, CRC intact)."""
        return self._source.finished

    def _schema_names_by_scan(self) -> list[str]:
        walker = _Walker(self._source, RecoveryReport(self.path, self._source.size))
        names: list[str] = []
        for offset, opcode, body in walker.records():
            if opcode == Opcode.SCHEMA:
                names.append(_parse(Schema, body).name)
            elif opcode == Opcode.CHUNK:
                for kind, record in walker.chunk_records(offset, body) or ():
                    if kind == Opcode.SCHEMA:
                        names.append(record.name)
            if any(n.startswith(PACKAGE_NAME + "/") for n in names):
                break
        return names

    def _walk(self, on_message: Callable[[Channel, Schema | None, tuple], Any],
              walker: _Walker) -> Iterator[Any]:
        """Walk the whole file, yielding the ``on_message(...)`` results that are not ``None``."""
        report = walker.report
        for offset, opcode, body in walker.records():
            if opcode == Opcode.CHUNK:
                items = walker.chunk_records(offset, body) or ()
            elif opcode == Opcode.MESSAGE_INDEX:
                walker.note_message_index(body)
                continue
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.METADATA,
                            Opcode.ATTACHMENT):
                try:
                    items = _outside_chunk(walker, offset, opcode, body)
                except (ValueError, struct.error, UnicodeDecodeError, _LibraryMcapError) as exc:
                    walker._damage(DamagedRegion(offset, 9 + len(body),
                                                 f"unreadable {Opcode(opcode).name} record ({exc})"))
                    continue
            else:
                continue
            for kind, record in items:
                if kind == Opcode.SCHEMA:
                    walker.schemas[record.id] = record
                elif kind == Opcode.CHANNEL:
                    walker.channels[record.id] = record
                else:
                    channel = walker.channels.get(record[0])
                    if channel is None:
                        report.messages_without_channel += 1
                        continue
                    report.messages_recovered += 1
                    log_time = record[2]
                    if report.last_good_log_time_ns is None or log_time > report.last_good_log_time_ns:
                        report.last_good_log_time_ns = log_time
                    result = on_message(channel, walker.schemas.get(channel.schema_id), record)
                    if result is not None:
                        yield result
        report.scanned = True

    def messages(self, topics: Iterable[str] | str | None = None, start_ns: int | None = None,
                 end_ns: int | None = None, decode: bool | str = True,
                 report: RecoveryReport | None = None) -> Iterator[LoggedMessage]:
        """The logged messages in file order, filtered by topic and log time (both ends inclusive).

        ``decode``: ``True`` decodes with ``mcap-ros2-support``; ``"numpy"`` with
        :class:`NumpyCdrDecoder` (primitive arrays as numpy views, fast for
        fields and snapshots); ``False`` leaves ``decoded`` as ``None``.
        The report (``report`` if given, else a new one, also kept as
        :attr:`report`) is filled in as the iteration goes and final once it ends.
        """
        if decode not in (True, False, "numpy"):
            raise ValueError(f"decode must be True, False or 'numpy', not {decode!r}")
        wanted = {topics} if isinstance(topics, str) else (set(topics) if topics is not None else None)
        decoders: dict[int, Callable[[bytes], Any]] = {}
        from mcap_ros2.decoder import DecoderFactory
        factory = DecoderFactory()

        def on_message(channel: Channel, schema: Schema | None, record: tuple) -> LoggedMessage | None:
            _, _, log_time, publish_time, data = record
            if wanted is not None and channel.topic not in wanted:
                return None
            if not _time_ok(log_time, start_ns, end_ns):
                return None
            type_name = schema.name if schema is not None else ""
            decoded = None
            if decode:
                decoder = decoders.get(channel.id)
                if decoder is None:
                    if (schema is None or channel.message_encoding != MESSAGE_ENCODING
                            or schema.encoding != SCHEMA_ENCODING):
                        raise McapDecodeError(
                            f"{self.path}: channel {channel.topic!r} has no ros2msg schema "
                            f"(encoding {channel.message_encoding!r}); read with decode=False")
                    if decode == "numpy":
                        decoder = NumpyCdrDecoder(schema.name, schema.data.decode("utf-8"))
                    else:
                        decoder = factory.decoder_for(channel.message_encoding, schema)
                    decoders[channel.id] = decoder
                try:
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
        yield from self._walk(on_message, _Walker(self._source, report))

    def scan(self) -> RecoveryReport:
        """Walk the whole file without decoding; the report of what is readable."""
        report = RecoveryReport(self.path, self._source.size)
        for _ in self._walk(lambda channel, schema, record: None, _Walker(self._source, report)):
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
            walker = _Walker(source, report)
            for offset, opcode, body in walker.records(_BULK):
                if opcode == Opcode.METADATA:
                    walker.metadata.append(_parse(Metadata, body))
                elif opcode == Opcode.ATTACHMENT:
                    attachment = _parse(Attachment, body)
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
            walker = _Walker(source, report)
            for _ in self._walk(on_message, walker):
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
        walker = _Walker(self._source, RecoveryReport(self.path, self._source.size))
        for _, opcode, body in walker.records(_BULK):
            if opcode == Opcode.ATTACHMENT:
                attachment = _parse(Attachment, body)
                if attachment.name == name:
                    return attachment.data
        raise KeyError(f"{self.path}: no attachment named {name!r}")


# ---------------------------------------------------------------------------- functions
def read_messages(path: str | os.PathLike[str], topics: Iterable[str] | str | None = None,
                  start_ns: int | None = None, end_ns: int | None = None, decode: bool | str = True,
                  *, report: RecoveryReport | None = None,
                  require_package: bool = True) -> Iterator[LoggedMessage]:
    """Yield ``(topic, type_name, log_time_ns, publish_time_ns, cdr_bytes, decoded)`` in file order.

    ``start_ns``/``end_ns`` bound the log time (inclusive). Damaged parts are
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


__all__ = [
    "DamagedRegion", "ForeignMcapError", "LogSummary", "LoggedMessage", "McapDecodeError",
    "McapError", "McapLog", "NotMcapError", "NumpyCdrDecoder", "RecoveryReport", "TopicSummary",
    "check_ros2_profile", "metadata_values", "read_header", "read_messages", "read_parameters",
    "recover", "summary",
]
