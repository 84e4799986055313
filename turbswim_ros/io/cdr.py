"""CDR of ROS 2 messages in one place: encoding, decoding with numpy, and header peeks.

The layout is the one ROS 2 middlewares use on the wire: a 4-byte encapsulation
header (a big-endian ``uint16`` id, then two option bytes), then the fields in
order, each primitive aligned to its size counted from the end of that header
(XCDR1) or to at most 4 bytes (XCDR2), strings and sequences prefixed by a
``uint32`` length (strings count their terminating NUL), fixed arrays without
one, nested messages inline, and an empty message carrying the one ``uint8``
rosidl gives it. In XCDR2 a collection of non-primitive elements (strings,
messages) is also preceded by a ``uint32`` DHEADER, its size in bytes
(DDS-XTypes 1.3, 7.4.3.5).

Encapsulation ids (DDS-XTypes 1.3, 7.6.3.1.2), and what this module reads:

=======  ===============  =====================================================
id       name             here
=======  ===============  =====================================================
0x0000   CDR_BE           read and written (XCDR1, big-endian)
0x0001   CDR_LE           read and written (XCDR1, little-endian; what ROS 2 sends)
0x0002/3 PL_CDR_BE/LE     refused: parameter list (mutable types)
0x0006/7 CDR2_BE/LE       read and written (plain XCDR2, final types)
0x0008/9 D_CDR2_BE/LE     refused: delimited (appendable types)
0x000a/b PL_CDR2_BE/LE    refused: parameter list (mutable types)
=======  ===============  =====================================================

One table (:func:`layout`) turns the id into the ``struct`` byte-order
character and the largest alignment, and the encoder, the decoder and the
peeks all align with it.

* :class:`NumpyCdrEncoder` takes a primitive array's memory as it is and a
  scalar with one ``struct`` call, and joins the parts once (one copy of each
  array), where ``mcap-ros2-support``'s dynamic serializer converts and
  writes element by element: on an engine run of the
  quick sweep (2,000 + 2,000 swimmers, 128²) that serializer was the largest
  single cost of an iteration, larger than the DNS step. Its output is the same
  bytes (tested on every message type of the package). :class:`MessageEncoder`
  caches one per message type and pads to 4 bytes, as DDS sends a payload.
* :class:`NumpyCdrDecoder` reads the same layout back with each primitive array
  one zero-copy ``numpy.frombuffer`` view (~0.2 ms for a 256 x 256 ``float32[]``
  field, where ``mcap-ros2-support``'s reader, :func:`ros2_decoder`, takes ~40 ms).
* :func:`peek_stamp_ns` and :func:`peek_step` read the header stamp and the
  ``uint64 step`` after ``std_msgs/Header`` without decoding the message (the
  learner decimates and timestamps the per-step traffic with them).
"""

from __future__ import annotations

import struct
from enum import IntEnum
from types import SimpleNamespace
from typing import Any, Callable, Mapping, NamedTuple

import numpy as np

from .msg_schema import schema_text, split_schema_text, type_name_from_short, type_name_to_short

__all__ = [
    "CdrDecoderFactory", "CdrError", "ENCAPSULATION_LE", "Encapsulation", "Layout", "MessageEncoder",
    "NUMPY_CODES", "NumpyCdrDecoder", "NumpyCdrEncoder", "encapsulation", "layout", "message_specs",
    "peek_stamp_ns", "peek_step", "ros2_decoder",
]

#: numpy type codes of the ROS 2 primitive types (the byte order is added where used).
NUMPY_CODES = {"bool": "?", "byte": "u1", "char": "i1", "int8": "i1", "uint8": "u1",
               "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4", "int64": "i8",
               "uint64": "u8", "float32": "f4", "float64": "f8"}


class CdrError(ValueError):
    """CDR bytes that cannot be read: too short, an unsupported encapsulation, a field past the end."""


class Encapsulation(IntEnum):
    """Encapsulation ids of DDS-XTypes 1.3 (the first two bytes of a payload, big-endian)."""

    CDR_BE = 0x0000
    CDR_LE = 0x0001
    PL_CDR_BE = 0x0002
    PL_CDR_LE = 0x0003
    CDR2_BE = 0x0006
    CDR2_LE = 0x0007
    D_CDR2_BE = 0x0008
    D_CDR2_LE = 0x0009
    PL_CDR2_BE = 0x000A
    PL_CDR2_LE = 0x000B


class Layout(NamedTuple):
    """How the fields of a plain-CDR payload are laid out: byte order and largest alignment."""

    order: str          # struct / numpy byte-order character, "<" or ">"
    max_align: int      # 8 in XCDR1, 4 in XCDR2

    @property
    def xcdr2(self) -> bool:
        return self.max_align == 4


_LAYOUTS: dict[int, Layout] = {Encapsulation.CDR_BE: Layout(">", 8), Encapsulation.CDR_LE: Layout("<", 8),
            Encapsulation.CDR2_BE: Layout(">", 4), Encapsulation.CDR2_LE: Layout("<", 4)}
_REFUSED = {Encapsulation.PL_CDR_BE: "a parameter list (mutable type)",
            Encapsulation.PL_CDR_LE: "a parameter list (mutable type)",
            Encapsulation.D_CDR2_BE: "delimited CDR2 (appendable type)",
            Encapsulation.D_CDR2_LE: "delimited CDR2 (appendable type)",
            Encapsulation.PL_CDR2_BE: "a parameter list (mutable type)",
            Encapsulation.PL_CDR2_LE: "a parameter list (mutable type)"}

#: Encapsulation header of a little-endian plain-CDR (XCDR1) payload, what ROS 2 sends.
ENCAPSULATION_LE = b"\x00\x01\x00\x00"

CdrDecoderFactory = Callable[[str, str], Callable[[bytes], Any]]
"""``(schema_name, schema_text) -> decoder``, a decoder being ``(cdr_bytes) -> message``
(:class:`NumpyCdrDecoder` and :func:`ros2_decoder` are two)."""


# ---------------------------------------------------------------------------- encapsulation
def layout(data: bytes | memoryview) -> Layout:
    """The :class:`Layout` of a payload from its encapsulation id; :class:`CdrError` if not readable."""
    if len(data) < 4:
        raise CdrError(f"CDR data of {len(data)} bytes has no 4-byte encapsulation header")
    kind = data[0] << 8 | data[1]
    found = _LAYOUTS.get(kind)
    if found is not None:
        return found
    readable = "plain CDR (0x0000 CDR_BE, 0x0001 CDR_LE) and plain CDR2 (0x0006 CDR2_BE, 0x0007 CDR2_LE)"
    if kind in _REFUSED:
        raise CdrError(f"CDR encapsulation 0x{kind:04x} ({Encapsulation(kind).name}) is "
                       f"{_REFUSED[kind]}: not supported; readable: {readable}")
    raise CdrError(f"unknown CDR encapsulation id 0x{kind:04x}; readable: {readable}")


def encapsulation(data: bytes | memoryview) -> tuple[bool, bool]:
    """``(little_endian, xcdr2)`` of a payload; :class:`CdrError` if too short or not plain (X)CDR."""
    found = layout(data)
    return found.order == "<", found.xcdr2


def _aligned(pos: int, size: int, max_align: int) -> int:
    """``pos`` moved on to a multiple of ``min(size, max_align)`` counted from the header's end."""
    return pos + -(pos - 4) % min(size, max_align)


def peek_stamp_ns(data: bytes | memoryview) -> int | None:
    """The first ``builtin_interfaces/Time`` of a payload (its header stamp), in ns.

    Every message of the graph except ``std_msgs/String`` starts with one
    (``std_msgs/Header`` or ``rosgraph_msgs/Clock``): ``int32 sec`` then
    ``uint32 nanosec`` right after the encapsulation header. ``None`` when the
    bytes are too short, the stamp is negative or ``nanosec`` is not below 1e9;
    :class:`CdrError` for an encapsulation that is not plain (X)CDR.
    """
    if len(data) < 12:
        return None
    sec, nanosec = struct.unpack_from(layout(data).order + "iI", data, 4)
    if sec < 0 or nanosec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nanosec


def peek_step(data: bytes | memoryview) -> int | None:
    """The ``uint64 step`` that follows ``std_msgs/Header`` in a payload (``None`` if too short).

    Used to decimate the per-step traffic without decoding 100k-element arrays:
    after the encapsulation come ``stamp`` (8 bytes) and ``frame_id`` (``uint32``
    length + bytes), then ``step`` aligned to 8 (XCDR1) or 4 (XCDR2).
    :class:`CdrError` for an encapsulation that is not plain (X)CDR.
    """
    if len(data) < 16:
        return None
    order, max_align = layout(data)
    (length,) = struct.unpack_from(order + "I", data, 12)
    pos = _aligned(16 + length, 8, max_align)
    if pos + 8 > len(data):
        return None
    return struct.unpack_from(order + "Q", data, pos)[0]


# ---------------------------------------------------------------------------- schemas and plans
def message_specs(schema_name: str, schema_text: str) -> tuple[dict[str, Any], str]:
    """Parsed message specifications of a ``ros2msg`` schema, by short name, and the root's short name."""
    from mcap_ros2._vendor.rosidl_adapter.parser import parse_message_string

    specs: dict[str, Any] = {}
    for name, text in split_schema_text(schema_text).items():
        short = type_name_to_short(name or schema_name)
        package, type_name = short.split("/")
        specs[short] = parse_message_string(package, type_name, text)
    return specs, type_name_to_short(schema_name)


# Kinds of field in a plan.
_SCALAR, _ARRAY, _STRING, _STRINGS, _NESTED, _NESTED_ARRAY = range(6)
_DELIMITED = (_STRINGS, _NESTED_ARRAY)         # collections that XCDR2 prefixes with a DHEADER

Plan = list[tuple]     # [(name, kind, dtype or nested plan or None, fixed size or None, alignment)]


def _plans(specs: dict[str, Any], root: str, where: Layout) -> Plan:
    """The fields of message ``root`` compiled for ``where``: one tuple per field, nested plans inline.

    An entry is ``(name, kind, what, fixed, align)``: ``what`` the field's dtype
    (in ``where``'s byte order) or the nested message's plan, ``fixed`` the size
    of a fixed array (``None`` for scalars and sequences), ``align`` the
    primitive's alignment (0 for strings and messages).
    """
    plans: dict[str, Plan] = {}

    def plan(short: str) -> Plan:
        if short in plans:
            return plans[short]
        fields: Plan = []
        plans[short] = fields
        for fld in specs[short].fields:
            ftype = fld.type
            fixed = ftype.array_size if ftype.is_array and not ftype.is_upper_bound else None
            if not ftype.is_primitive_type():
                nested = plan(f"{ftype.pkg_name}/{ftype.type}")
                fields.append((fld.name, _NESTED_ARRAY if ftype.is_array else _NESTED, nested, fixed, 0))
            elif ftype.type == "wstring":
                raise CdrError(f"field {fld.name!r}: wstring is not supported")
            elif ftype.type == "string":
                fields.append((fld.name, _STRINGS if ftype.is_array else _STRING, None, fixed, 0))
            else:
                dtype = np.dtype(where.order + NUMPY_CODES[ftype.type])
                fields.append((fld.name, _ARRAY if ftype.is_array else _SCALAR, dtype, fixed,
                               min(dtype.itemsize, where.max_align)))
        return fields

    return plan(root)


# ---------------------------------------------------------------------------- encoding
def _field_value(value: Any, name: str) -> Any:
    if value is None:
        return None
    if isinstance(value, (dict, Mapping)):
        return value.get(name)
    return getattr(value, name, None)


_ZEROS = tuple(bytes(k) for k in range(8))


class _Payload:
    """A payload being written: its parts and its length so far, joined once at the end.

    A payload of large arrays grown in a ``bytearray`` and copied out to
    ``bytes`` cost ≈ 0.8 ms for a 0.5 MB FlowSamples (the growth and the
    copies of fresh memory), where one ``bytes.join`` over the parts, each
    array's memory taken as it is, costs ≈ 0.02 ms: the graph sends two such
    payloads per shard and iteration. Offsets (for alignment) count from the
    start of the payload, header included.
    """

    __slots__ = ("parts", "size")

    def __init__(self, header: bytes) -> None:
        self.parts: list[Any] = [header]
        self.size = len(header)

    def add(self, data: Any) -> None:
        """Append ``data`` (bytes, or a 1-D ``uint8`` array whose memory is copied at the join)."""
        self.parts.append(data)
        self.size += len(data)

    def align(self, size: int) -> None:
        """Zero padding to a multiple of ``size`` counted from the encapsulation header's end."""
        pad = -(self.size - 4) % size
        if pad:
            self.add(_ZEROS[pad])

    def reserve_u32(self) -> tuple[int, int]:
        """Room for a ``uint32`` written later (:meth:`patch`): (part index, offset)."""
        where = (len(self.parts), self.size)
        self.add(_ZEROS[4])
        return where

    def patch(self, where: tuple[int, int], data: bytes) -> None:
        """Write the reserved ``uint32`` at ``where`` (:meth:`reserve_u32`): ``data``, its 4 bytes."""
        self.parts[where[0]] = data

    def join(self, multiple: int = 1) -> bytes:
        """The payload as one ``bytes``, zero-padded to a multiple of ``multiple`` bytes."""
        pad = -self.size % multiple
        return b"".join(self.parts + [bytes(pad)] if pad else self.parts)


class NumpyCdrEncoder:
    """Encodes a record (dict or object with the message's fields) into a plain-CDR payload.

    Primitive fields take Python numbers or numpy scalars, primitive arrays any
    array-like (converted to the field's type; integer values outside the
    type's range are refused, not wrapped), strings ``str``, nested messages
    dicts or objects. A missing field (``None``) is written as its zero value
    (0, ``""``, empty sequence, nested zeros), as ``mcap-ros2-support`` does.
    No padding after the last field (a DDS writer pads to 4 bytes:
    :class:`MessageEncoder`). Each message type is compiled once into a plan of
    its fields. ``kind`` is the encapsulation: little-endian XCDR1 (what ROS 2
    sends) unless asked otherwise.
    """

    def __init__(self, schema_name: str, schema_text: str,
                 kind: Encapsulation = Encapsulation.CDR_LE) -> None:
        self._header = struct.pack(">HH", kind, 0)
        self._layout = layout(self._header)
        self._u32 = struct.Struct(self._layout.order + "I")
        specs, root = message_specs(schema_name, schema_text)
        self._root_plan = _plans(specs, root, self._layout)

    def __call__(self, record: Any) -> bytes:
        return self.encode(record)

    def encode(self, record: Any, multiple: int = 1) -> bytes:
        """The payload of ``record``, zero-padded to a multiple of ``multiple`` bytes."""
        out = _Payload(self._header)
        self._write(self._root_plan, record, out)
        return out.join(multiple)

    def _write(self, plan: Plan, value: Any, out: _Payload) -> None:
        if not plan:                               # rosidl's placeholder member of an empty message
            out.add(_ZEROS[1])
            return
        for name, kind, what, fixed, align in plan:
            item = _field_value(value, name)
            if kind == _ARRAY:
                array = _converted([] if item is None else item, what, name).ravel()
                if fixed is not None and array.size != fixed:
                    raise ValueError(f"field {name!r} is a fixed array of {fixed}, got {array.size} values")
                if fixed is None:
                    out.align(4)
                    out.add(self._u32.pack(array.size))
                if array.size:
                    out.align(align)
                    out.add(array.view(np.uint8))   # ravel(): contiguous, so a view of its bytes
            elif kind == _SCALAR:
                out.align(align)
                out.add(_converted(0 if item is None else item, what, name).tobytes())
            elif kind == _STRING:
                self._string(item, out)
            elif kind == _NESTED:
                self._write(what, item, out)
            else:
                self._collection(name, kind, what, fixed, item, out)

    def _collection(self, name: str, kind: int, what: Plan | None, fixed: int | None, item: Any,
                    out: _Payload) -> None:
        """An array of strings or messages: DHEADER (XCDR2), length (sequences), elements."""
        items = [item] if isinstance(item, str) else list(item or [])
        if fixed is not None and len(items) > fixed:
            raise ValueError(f"field {name!r} is a fixed array of {fixed}, got {len(items)} values")
        dheader = None
        if self._layout.xcdr2:
            out.align(4)
            dheader = out.reserve_u32()
        if fixed is None:
            out.align(4)
            out.add(self._u32.pack(len(items)))
        else:
            items += ["" if kind == _STRINGS else None] * (fixed - len(items))
        for element in items:
            if kind == _STRINGS:
                self._string(element, out)
            else:
                self._write(what, element, out)     # type: ignore[arg-type]
        if dheader is not None:
            out.patch(dheader, self._u32.pack(out.size - dheader[1] - 4))

    def _string(self, text: Any, out: _Payload) -> None:
        data = ("" if text is None else str(text)).encode("utf-8")
        out.align(4)
        out.add(self._u32.pack(len(data) + 1))
        out.add(data)
        out.add(_ZEROS[1])


_LIMITS = {np.dtype(order + code): np.iinfo(code)
           for code in ("i1", "u1", "i2", "u2", "i4", "u4", "i8", "u8") for order in "<>"}


def _converted(value: Any, dtype: np.dtype, name: str) -> np.ndarray:
    """``value`` as an array of ``dtype``; integers that the type cannot hold are refused."""
    given = np.asarray(value)
    if (given.dtype != dtype and dtype in _LIMITS and given.dtype.kind in "iuf" and given.size
            and not np.can_cast(given.dtype, dtype, "safe")):
        info = _LIMITS[dtype]
        low, high = given.min(), given.max()
        if given.dtype.kind == "f" and not np.array_equal(given, np.round(given)):
            raise ValueError(f"field {name!r} ({dtype.name}) got non-integer values")
        if low < info.min or high > info.max:
            raise ValueError(f"field {name!r} ({dtype.name}) got values in [{low}, {high}], "
                             f"outside [{info.min}, {info.max}]")
    return given.astype(dtype, copy=False)


class MessageEncoder:
    """CDR payloads of message types by name, as DDS sends them (encoders built once per type).

    The schema of each type comes from :func:`.msg_schema.schema_text`; the
    payload is padded with zeros to a multiple of 4 bytes, as DDS pads what it
    sends and the learner logs what it receives, so that the engine's logs are
    byte-identical to the graph's.
    """

    def __init__(self) -> None:
        self._encoders: dict[str, NumpyCdrEncoder] = {}

    def encode(self, type_name: str, record: Mapping[str, Any]) -> bytes:
        """The CDR bytes of ``record`` (a :mod:`.records` dict) as message type ``type_name``."""
        full = type_name_from_short(type_name)
        encoder = self._encoders.get(full)
        if encoder is None:
            encoder = NumpyCdrEncoder(full, schema_text(full))
            self._encoders[full] = encoder
        return encoder.encode(record, multiple=4)


# ---------------------------------------------------------------------------- decoding
class NumpyCdrDecoder:
    """Decodes CDR payloads into ``SimpleNamespace`` objects whose primitive arrays are numpy arrays.

    Same fields as ``mcap-ros2-support``'s decoder, but each primitive array is
    one ``numpy.frombuffer`` view on the message bytes: read-only, zero-copy,
    microseconds. Reads both byte orders and XCDR1 / plain XCDR2 (see the
    module docstring), each payload by its own encapsulation header. Built from
    the ``ros2msg`` schema text alone; usable as a :data:`CdrDecoderFactory`.
    """

    def __init__(self, schema_name: str, schema_text: str) -> None:
        self._specs, self._root = message_specs(schema_name, schema_text)
        self._plans: dict[Layout, Plan] = {}
        self._plan(_LAYOUTS[Encapsulation.CDR_LE])           # schema errors show at construction

    def _plan(self, where: Layout) -> Plan:
        plan = self._plans.get(where)
        if plan is None:
            plan = self._plans[where] = _plans(self._specs, self._root, where)
        return plan

    def __call__(self, data: bytes) -> Any:
        where = layout(data)
        value, _ = self._read(self._plan(where), data, 4, where)
        return value

    def _read(self, plan: Plan, data: bytes, pos: int, where: Layout) -> tuple[Any, int]:
        out = SimpleNamespace()
        if not plan:                              # rosidl adds one uint8 to empty messages
            return out, pos + 1
        for name, kind, what, fixed, align in plan:
            if kind in _DELIMITED and where.xcdr2:
                _, pos = _uint32(data, pos, where.order, name)     # the DHEADER: a byte count
            count = fixed
            if count is None and kind in (_ARRAY, _STRINGS, _NESTED_ARRAY):
                count, pos = _uint32(data, pos, where.order, name)
            if kind == _NESTED:
                value, pos = self._read(what, data, pos, where)
            elif kind == _NESTED_ARRAY:
                value = []
                for _ in range(count):
                    item, pos = self._read(what, data, pos, where)
                    value.append(item)
            elif kind == _STRING:
                value, pos = _string(data, pos, where.order, name)
            elif kind == _STRINGS:
                value = []
                for _ in range(count):
                    item, pos = _string(data, pos, where.order, name)
                    value.append(item)
            else:
                n = 1 if count is None else count
                if n:
                    pos += -(pos - 4) % align
                if pos + n * what.itemsize > len(data):
                    raise CdrError(f"field {name!r} runs past the end of the message")
                if count is None:
                    value = np.frombuffer(data, what, 1, pos)[0].item()
                else:
                    value = np.frombuffer(data, what, n, pos)
                pos += n * what.itemsize
            setattr(out, name, value)
        return out, pos


def _uint32(data: bytes, pos: int, order: str, name: str) -> tuple[int, int]:
    """A 4-aligned ``uint32`` (a length or a DHEADER) at ``pos``, and the position after it."""
    pos += -(pos - 4) % 4
    if pos + 4 > len(data):
        raise CdrError(f"field {name!r} runs past the end of the message")
    return struct.unpack_from(order + "I", data, pos)[0], pos + 4


def _string(data: bytes, pos: int, order: str, name: str) -> tuple[str, int]:
    length, pos = _uint32(data, pos, order, name)
    if pos + length > len(data):
        raise CdrError(f"string field {name!r} runs past the end of the message")
    return data[pos:pos + max(length - 1, 0)].decode("utf-8"), pos + length


def ros2_decoder(schema_name: str, schema_text: str) -> Callable[[bytes], Any]:
    """``mcap-ros2-support``'s decoder of a type (objects with attribute access, arrays as lists).

    The reference the numpy decoder is tested against; reads XCDR1 only.
    """
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    schema = Schema(id=0, name=schema_name, encoding="ros2msg", data=schema_text.encode("utf-8"))
    decoder = DecoderFactory().decoder_for("cdr", schema)
    if decoder is None:                          # only for another encoding, which this is not
        raise CdrError(f"mcap-ros2-support has no decoder for {schema_name!r}")
    return decoder
