"""An MCAP file opened for reading: magic, Header record, summary section, record parsing.

:class:`McapSource` memory-maps the file, checks the magic bytes and the Header
record (:class:`NotMcapError` / :class:`McapError` when there is nothing to
read) and reads the footer and summary section when they are present and their
CRC matches (``finished``). The helpers below parse the records it holds;
:mod:`.mcap_recovery` walks the data section with them, and :mod:`.mcap_read`
is the reader built on both.
"""

from __future__ import annotations

import mmap
import os
import struct
import zlib
from io import BytesIO
from typing import Any, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError as _LibraryMcapError
from mcap.opcode import Opcode
from mcap.records import Channel, Footer, Header, Schema, Statistics

MAGIC = b"\x89MCAP0\r\n"
FOOTER_RECORD = 1 + 8 + 8 + 8 + 4           # opcode, length, summary_start, summary_offset_start, crc
KNOWN_OPCODES = frozenset(int(op) for op in Opcode)
BULK_OPCODES = frozenset({int(Opcode.CHUNK), int(Opcode.MESSAGE_INDEX), int(Opcode.MESSAGE)})
"""Records whose body a pass that only wants metadata and attachments need not copy."""
U32 = struct.Struct("<I")
U64 = struct.Struct("<Q")
RECORD_HEAD = struct.Struct("<BQ")
MESSAGE_HEAD = struct.Struct("<HIQQ")      # channel id, sequence, log time, publish time
CHUNK_HEAD = struct.Struct("<QQQI")        # start, end, uncompressed size, uncompressed crc
RECORD_ERRORS = (ValueError, struct.error, UnicodeDecodeError, _LibraryMcapError)
"""What parsing a damaged record raises."""


class McapError(_LibraryMcapError):
    """A file that cannot be read as a turbswim_ros MCAP log (the message says why)."""


class NotMcapError(McapError):
    """The file is not an MCAP file at all (wrong magic bytes, empty, too short)."""


def seconds(ns: int) -> str:
    """A time in ns as a short text in seconds, for reports."""
    return f"{ns / 1e9:.6g} s"


def record_string(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    """A ``uint32``-prefixed string of a record at ``pos``, and the position after it."""
    (n,) = U32.unpack_from(buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise ValueError("string runs past the end of its record")
    return bytes(buf[pos + 4:end]).decode("utf-8"), end


def parse_record(cls: Any, body: bytes | memoryview, length: int | None = None) -> Any:
    """One record of the ``mcap`` library's type ``cls`` parsed from its body."""
    stream = ReadDataStream(BytesIO(body))
    return cls.read(stream) if length is None else cls.read(stream, length)


def decompress(compression: str, data: bytes, size: int) -> bytes:
    """The records of a chunk from its (``zstd``, ``lz4`` or uncompressed) data."""
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    raise ValueError(f"unknown chunk compression {compression!r}")


class Chunk(NamedTuple):
    """A Chunk record: the log times it covers, its uncompressed size and CRC, its data."""

    start_ns: int
    end_ns: int
    size: int
    crc: int
    compression: str
    data: bytes


def chunk_header(body: bytes | memoryview) -> Chunk:
    """Parse a Chunk body, checking that its fields agree with the record length."""
    start, end, size, crc = CHUNK_HEAD.unpack_from(body, 0)
    compression, pos = record_string(body, CHUNK_HEAD.size)
    if compression not in ("", "zstd", "lz4"):
        raise ValueError(f"unknown chunk compression {compression!r}")
    (records_length,) = U64.unpack_from(body, pos)
    pos += 8
    if pos + records_length != len(body):
        raise ValueError("chunk data length disagrees with the record length")
    if compression == "" and records_length != size:
        raise ValueError("uncompressed chunk size disagrees with its data length")
    return Chunk(start, end, size, crc, compression, bytes(body[pos:]))


class McapSource:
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
        opcode, length = RECORD_HEAD.unpack_from(self.mm, len(MAGIC))
        start = len(MAGIC) + 9
        if opcode == Opcode.HEADER and start + length > self.size:
            self.close()
            raise McapError(f"{self.path}: an MCAP file cut short inside its Header record "
                            f"({self.size} bytes): nothing to recover")
        try:
            if opcode != Opcode.HEADER:
                raise ValueError(f"first record has opcode 0x{opcode:02x}, not a Header")
            self.header: Header = parse_record(Header, self.mm[start:start + length])
        except RECORD_ERRORS as exc:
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

    def __enter__(self) -> McapSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _read_summary(self) -> bool:
        """Read the footer and summary section if they are present and their CRC matches."""
        mm, size = self.mm, self.size
        footer_at = size - len(MAGIC) - FOOTER_RECORD
        if footer_at < self.data_start or mm[size - len(MAGIC):] != MAGIC:
            return False
        opcode, length = RECORD_HEAD.unpack_from(mm, footer_at)
        if opcode != Opcode.FOOTER or length != 20:
            return False
        footer: Footer = parse_record(Footer, mm[footer_at + 9:footer_at + 9 + 20])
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
                opcode, length = RECORD_HEAD.unpack_from(mm, pos)
                body = mm[pos + 9:pos + 9 + length]
                if opcode == Opcode.SCHEMA:
                    schema = parse_record(Schema, body)
                    self.summary_schemas[schema.id] = schema
                elif opcode == Opcode.CHANNEL:
                    channel = parse_record(Channel, body)
                    self.summary_channels[channel.id] = channel
                elif opcode == Opcode.STATISTICS:
                    self.statistics = parse_record(Statistics, body)
                pos += 9 + length
        except RECORD_ERRORS:
            self.summary_schemas.clear()
            self.summary_channels.clear()
            self.statistics = None
            return False
        return True


__all__ = [
    "BULK_OPCODES", "Chunk", "MAGIC", "McapError", "McapSource", "NotMcapError", "chunk_header",
    "decompress", "parse_record", "record_string", "seconds",
]
