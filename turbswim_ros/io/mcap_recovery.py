"""One robust pass over the data section of an MCAP file, and the report of what it lost.

Messages are read in file order (the order the logger stored them, which is the
order they were received) by one linear pass over the records, chunk by chunk:
each chunk is decompressed and its CRC checked before any of its messages is
given out, so a message either comes back byte-identical or not at all.

Robustness (a run killed mid-write, a copied file cut short, a flipped bit):

* a file without footer or summary is read up to its last complete record;
* a chunk whose data fails to decompress or whose CRC does not match is skipped,
  and the message indexes that follow it tell how many messages it held;
* bytes that are not a valid record (broken framing) are skipped up to the next
  chunk that validates;
* everything lost, and why, goes into a :class:`RecoveryReport` whose
  :meth:`RecoveryReport.message` is one line for logs and reports.
"""

from __future__ import annotations

import struct
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Metadata, Schema

from .mcap_file import (CHUNK_HEAD, KNOWN_OPCODES, MESSAGE_HEAD, RECORD_ERRORS, RECORD_HEAD, U32,
                        McapError, McapSource, chunk_header, decompress, parse_record, seconds)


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
            when = f", log time {seconds(self.message_start_ns)}-{seconds(self.message_end_ns)}"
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
            parts[0] += f" (last log time {seconds(self.last_good_log_time_ns)})"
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
                         f"{seconds(self.truncated_start_ns)}-{seconds(self.truncated_end_ns)}")
            parts.append(tail)
        if not self.data_complete:
            parts.append("no end of data/summary: the writer did not finish (killed, or the "
                         "copy is partial); messages it still held in memory are lost")
        elif not self.finished:
            parts.append("the data section is complete but the summary section is missing or cut")
        return "; ".join(parts)


class RecordWalker:
    """One linear pass over the data section, robust to truncation and damaged chunks."""

    def __init__(self, source: McapSource, report: RecoveryReport) -> None:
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
            opcode, length = RECORD_HEAD.unpack_from(mm, pos)
            end = pos + 9 + length
            if opcode not in KNOWN_OPCODES or opcode == Opcode.HEADER or end > end_of_data:
                resumed = self._resync(pos + 1, end_of_data)
                if resumed is None and self.source.finished:
                    self.damage(DamagedRegion(pos, end_of_data - pos, "corrupted record framing "
                                               f"(opcode 0x{opcode:02x}, length {length}) with no "
                                               "valid chunk after it"))
                    return
                if resumed is None:
                    if opcode in KNOWN_OPCODES and end > end_of_data:
                        reason = f"a {Opcode(opcode).name} record of {9 + length} bytes"
                        if opcode == Opcode.CHUNK and end_of_data - pos >= 9 + 16:
                            self.report.truncated_start_ns, self.report.truncated_end_ns = \
                                struct.unpack_from("<QQ", mm, pos + 9)
                    else:
                        reason = (f"unreadable bytes (opcode 0x{opcode:02x}, length {length}) with "
                                  "no valid chunk after them")
                    self._truncated(pos, reason)
                    return
                self.damage(DamagedRegion(pos, resumed - pos, "corrupted record framing "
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

    def damage(self, region: DamagedRegion) -> None:
        self.report.damaged.append(region)
        self._last_damaged = region

    def _resync(self, pos: int, end_of_data: int) -> int | None:
        """Offset of the next Chunk record that validates after ``pos``, or ``None``."""
        mm = self.source.mm
        marker = bytes([Opcode.CHUNK])
        while True:
            pos = mm.find(marker, pos, end_of_data)
            if pos < 0 or end_of_data - pos < 9 + CHUNK_HEAD.size + 4 + 8:
                return None
            opcode, length = RECORD_HEAD.unpack_from(mm, pos)
            if pos + 9 + length <= end_of_data:
                try:
                    chunk = chunk_header(mm[pos + 9:pos + 9 + length])
                    data = decompress(chunk.compression, chunk.data, chunk.size)
                    if len(data) == chunk.size and (chunk.crc == 0 or zlib.crc32(data) == chunk.crc):
                        return pos
                except Exception:                 # noqa: BLE001 - any failure: not a chunk here
                    pass
            pos += 1

    # -- chunks ---------------------------------------------------------------
    def chunk_records(self, offset: int, body: bytes | memoryview) -> list[tuple[int, Any]] | None:
        """The Schema/Channel/Message records of one chunk, or ``None`` if it is damaged."""
        try:
            chunk = chunk_header(body)
        except (ValueError, struct.error, UnicodeDecodeError) as exc:
            self.damage(DamagedRegion(offset, 9 + len(body), f"unreadable chunk header ({exc})"))
            return None
        region = DamagedRegion(offset, 9 + len(body), "", chunk.start_ns, chunk.end_ns)
        try:
            data = decompress(chunk.compression, chunk.data, chunk.size)
        except Exception as exc:                  # noqa: BLE001 - codec errors have many types
            region.reason = f"{chunk.compression} data does not decompress ({type(exc).__name__}: {exc})"
            self.damage(region)
            return None
        if len(data) != chunk.size:
            region.reason = f"decompressed to {len(data)} bytes, header says {chunk.size}"
            self.damage(region)
            return None
        if chunk.crc != 0 and zlib.crc32(data) != chunk.crc:
            region.reason = "CRC of the decompressed data does not match"
            self.damage(region)
            return None
        out: list[tuple[int, Any]] = []
        pos = 0
        try:
            while pos < len(data):
                opcode, length = RECORD_HEAD.unpack_from(data, pos)
                start, end = pos + 9, pos + 9 + length
                if end > len(data):
                    raise ValueError("record runs past the end of the chunk")
                if opcode == Opcode.MESSAGE:
                    channel_id, sequence, log_time, publish_time = MESSAGE_HEAD.unpack_from(data, start)
                    out.append((opcode, (channel_id, sequence, log_time, publish_time,
                                         data[start + MESSAGE_HEAD.size:end])))
                elif opcode == Opcode.SCHEMA:
                    out.append((opcode, parse_record(Schema, data[start:end])))
                elif opcode == Opcode.CHANNEL:
                    out.append((opcode, parse_record(Channel, data[start:end])))
                pos = end
        except RECORD_ERRORS as exc:
            region.reason = f"records inside the chunk are unreadable ({exc})"
            self.damage(region)
            return None
        self._last_damaged = None
        self.report.chunks_read += 1
        return out

    def note_message_index(self, body: bytes | memoryview) -> None:
        """Count the entries of a MessageIndex that follows a damaged chunk."""
        if self._last_damaged is None:
            return
        try:
            (nbytes,) = U32.unpack_from(body, 2)
        except struct.error:
            return
        region = self._last_damaged
        region.messages_lost = (region.messages_lost or 0) + nbytes // 16

    def _outside_chunk(self, offset: int, opcode: int,
                       body: bytes | memoryview) -> list[tuple[int, Any]]:
        """A record of the data section outside any chunk, in the form of :meth:`chunk_records`."""
        if opcode == Opcode.SCHEMA:
            return [(opcode, parse_record(Schema, body))]
        if opcode == Opcode.CHANNEL:
            return [(opcode, parse_record(Channel, body))]
        if opcode == Opcode.MESSAGE:
            channel_id, sequence, log_time, publish_time = MESSAGE_HEAD.unpack_from(body, 0)
            return [(opcode, (channel_id, sequence, log_time, publish_time,
                              bytes(body[MESSAGE_HEAD.size:])))]
        if opcode == Opcode.METADATA:
            self.metadata.append(parse_record(Metadata, body))
        elif opcode == Opcode.ATTACHMENT:
            attachment: Attachment = parse_record(Attachment, body)
            self.attachments.append((attachment.name, attachment.media_type,
                                     len(attachment.data), offset))
        return []

    # -- messages -------------------------------------------------------------
    def walk(self, on_message: Callable[[Channel, Schema | None, tuple], Any]) -> Iterator[Any]:
        """Walk the whole file, yielding the ``on_message(channel, schema, record)`` results that
        are not ``None``; ``record`` is ``(channel_id, sequence, log_time, publish_time, data)``."""
        report = self.report
        for offset, opcode, body in self.records():
            if opcode == Opcode.CHUNK:
                items = self.chunk_records(offset, body) or ()
            elif opcode == Opcode.MESSAGE_INDEX:
                self.note_message_index(body)
                continue
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.METADATA,
                            Opcode.ATTACHMENT):
                try:
                    items = self._outside_chunk(offset, opcode, body)
                except RECORD_ERRORS as exc:
                    self.damage(DamagedRegion(offset, 9 + len(body),
                                              f"unreadable {Opcode(opcode).name} record ({exc})"))
                    continue
            else:
                continue
            for kind, record in items:
                if kind == Opcode.SCHEMA:
                    self.schemas[record.id] = record
                elif kind == Opcode.CHANNEL:
                    self.channels[record.id] = record
                else:
                    channel = self.channels.get(record[0])
                    if channel is None:
                        report.messages_without_channel += 1
                        continue
                    report.messages_recovered += 1
                    log_time = record[2]
                    if report.last_good_log_time_ns is None or log_time > report.last_good_log_time_ns:
                        report.last_good_log_time_ns = log_time
                    result = on_message(channel, self.schemas.get(channel.schema_id), record)
                    if result is not None:
                        yield result
        report.scanned = True


def repair(path: str | Path, out: str | Path) -> RecoveryReport:
    """Copy every message that :class:`RecordWalker` recovers from ``path`` into a new, finished
    MCAP file ``out`` (same header, schemas, channels, messages in file order, metadata), so that
    any reader (``mcap.reader.make_reader``, rosbags, ``ros2 bag``) opens it; return the report.

    For a log whose writer was killed (no summary, footer): ``python -m
    turbswim_ros.io.mcap_recovery graph.mcap repaired.mcap``. ``out`` must not exist.
    """
    from mcap.writer import CompressionType, Writer

    report = RecoveryReport(str(path), 0)
    with McapSource(path) as source, open(out, "xb") as handle:
        report.file_size = source.size
        walker = RecordWalker(source, report)
        writer = Writer(handle, compression=CompressionType.ZSTD)
        writer.start(profile=source.header.profile, library=source.header.library)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}

        def copy(channel: Channel, schema: Schema | None, record: tuple) -> None:
            if channel.id not in channel_ids:
                if schema is not None and schema.id not in schema_ids:
                    schema_ids[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
                channel_ids[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding,
                    schema_ids[schema.id] if schema is not None else 0, dict(channel.metadata))
            _, sequence, log_time, publish_time, data = record
            writer.add_message(channel_ids[channel.id], log_time, bytes(data), publish_time, sequence)

        for _ in walker.walk(copy):
            pass
        for metadata in walker.metadata:
            writer.add_metadata(metadata.name, dict(metadata.metadata))
        writer.finish()
    return report


def main(argv: list[str] | None = None) -> int:
    """``python -m turbswim_ros.io.mcap_recovery DAMAGED.mcap REPAIRED.mcap``: :func:`repair`, one line."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m turbswim_ros.io.mcap_recovery",
                                     description="Copy what is readable of an MCAP log (e.g. one whose "
                                                 "writer was killed) into a new, finished file.")
    parser.add_argument("damaged")
    parser.add_argument("repaired")
    args = parser.parse_args(argv)
    try:
        report = repair(args.damaged, args.repaired)
    except (OSError, ValueError, McapError) as exc:
        print(f"mcap_recovery: {exc}", file=sys.stderr)
        return 2
    print(f"{args.repaired}: {report.message()}")
    return 0


__all__ = ["DamagedRegion", "RecordWalker", "RecoveryReport", "main", "repair"]


if __name__ == "__main__":
    sys.exit(main())
