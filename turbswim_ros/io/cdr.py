"""Plain CDR of ROS 2 messages, written and read with numpy arrays, from the ``ros2msg`` schema text.

The layout is the one ROS 2 middlewares use on the wire (XCDR1): a 4-byte
encapsulation header (``00 01 00 00``: CDR, little-endian), then the fields in
order, each primitive aligned to its size counted from the end of that header,
strings and sequences prefixed by a ``uint32`` length (strings count their
terminating NUL), fixed arrays without one, nested messages inline, and an
empty message carrying the one ``uint8`` rosidl gives it.

:class:`NumpyCdrEncoder` writes a primitive array as one ``ndarray.tobytes()``
and a scalar with one ``struct`` call, where ``mcap-ros2-support``'s dynamic
serializer converts and writes element by element: on an engine run of the
quick sweep (2,000 + 2,000 swimmers, 128²) that serializer was the largest
single cost of an iteration, larger than the DNS step. Its output is the same
bytes (tested on every message type of the package). The decoder of
:mod:`.mcap_read` (``NumpyCdrDecoder``) reads the same layout back as
zero-copy numpy views.
"""

from __future__ import annotations

import struct
from typing import Any, Mapping

import numpy as np

__all__ = ["ENCAPSULATION_LE", "NUMPY_CODES", "NumpyCdrEncoder", "message_specs"]

#: numpy type codes of the ROS 2 primitive types (little-endian is added where used).
NUMPY_CODES = {"bool": "?", "byte": "u1", "char": "i1", "int8": "i1", "uint8": "u1",
               "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4", "int64": "i8",
               "uint64": "u8", "float32": "f4", "float64": "f8"}

#: Encapsulation header of a little-endian plain-CDR payload.
ENCAPSULATION_LE = b"\x00\x01\x00\x00"

_UINT32 = struct.Struct("<I")


def message_specs(schema_name: str, schema_text: str) -> tuple[dict[str, Any], str]:
    """Parsed message specifications of a ``ros2msg`` schema, by short name, and the root's short name."""
    from mcap_ros2._vendor.rosidl_adapter.parser import parse_message_string

    from .msg_schema import split_schema_text, type_name_to_short

    specs: dict[str, Any] = {}
    for name, text in split_schema_text(schema_text).items():
        short = type_name_to_short(name or schema_name)
        package, type_name = short.split("/")
        specs[short] = parse_message_string(package, type_name, text)
    return specs, type_name_to_short(schema_name)


def _align(out: bytearray, size: int) -> None:
    pad = -(len(out) - 4) % size
    if pad:
        out += bytes(pad)


def _field_value(value: Any, name: str) -> Any:
    if value is None:
        return None
    if isinstance(value, dict):
        return value.get(name)
    if isinstance(value, Mapping):
        return value.get(name)
    return getattr(value, name, None)


# Kinds of field in a compiled plan.
_SCALAR, _ARRAY, _STRING, _STRINGS, _NESTED, _NESTED_ARRAY = range(6)


class NumpyCdrEncoder:
    """Encodes a record (dict or object with the message's fields) into a plain-CDR payload.

    Primitive fields take Python numbers or numpy scalars, primitive arrays any
    array-like (converted to the field's type; integer values outside the
    type's range are refused, not wrapped), strings ``str``, nested messages
    dicts or objects. A missing field (``None``) is written as its zero value
    (0, ``""``, empty sequence, nested zeros), as ``mcap-ros2-support`` does.
    No padding after the last field (a DDS writer pads to 4 bytes: the caller's
    business). Each message type is compiled once into a plan of its fields.
    """

    def __init__(self, schema_name: str, schema_text: str) -> None:
        self._specs, self._root = message_specs(schema_name, schema_text)
        self._plans: dict[str, list[tuple]] = {}
        self._root_plan = self._plan(self._root)

    def __call__(self, record: Any) -> bytes:
        out = bytearray(ENCAPSULATION_LE)
        self._write(self._root_plan, record, out)
        return bytes(out)

    def _plan(self, short: str) -> list[tuple]:
        """(name, kind, dtype or nested plan, fixed size) per field of message ``short``."""
        if short in self._plans:
            return self._plans[short]
        plan: list[tuple] = []
        self._plans[short] = plan
        for fld in self._specs[short].fields:
            ftype = fld.type
            fixed = ftype.array_size if ftype.is_array and not ftype.is_upper_bound else None
            if not ftype.is_primitive_type():
                nested = self._plan(f"{ftype.pkg_name}/{ftype.type}")
                plan.append((fld.name, _NESTED_ARRAY if ftype.is_array else _NESTED, nested, fixed))
            elif ftype.type == "wstring":
                raise ValueError(f"field {fld.name!r}: wstring is not supported")
            elif ftype.type == "string":
                plan.append((fld.name, _STRINGS if ftype.is_array else _STRING, None, fixed))
            else:
                dtype = np.dtype("<" + NUMPY_CODES[ftype.type])
                plan.append((fld.name, _ARRAY if ftype.is_array else _SCALAR, dtype, fixed))
        return plan

    def _write(self, plan: list[tuple], value: Any, out: bytearray) -> None:
        if not plan:                               # rosidl's placeholder member of an empty message
            out.append(0)
            return
        for name, kind, what, fixed in plan:
            item = _field_value(value, name)
            if kind == _ARRAY:
                array = _converted([] if item is None else item, what, name).ravel()
                if fixed is not None and array.size != fixed:
                    raise ValueError(f"field {name!r} is a fixed array of {fixed}, got {array.size} values")
                if fixed is None:
                    _align(out, 4)
                    out += _UINT32.pack(array.size)
                if array.size:
                    _align(out, what.itemsize)
                    out += array.tobytes()
            elif kind == _SCALAR:
                _align(out, what.itemsize)
                out += _converted(0 if item is None else item, what, name).tobytes()
            elif kind == _STRING:
                _string(item, out)
            elif kind == _NESTED:
                self._write(what, item, out)
            else:
                items = [item] if isinstance(item, str) else list(item or [])
                for element in _sized(items, fixed, name, out, "" if kind == _STRINGS else None):
                    if kind == _STRINGS:
                        _string(element, out)
                    else:
                        self._write(what, element, out)


def _sized(items: list, fixed: int | None, name: str, out: bytearray, default: Any) -> list:
    """The elements of an array field: the length prefix of a sequence, or padding to a fixed size."""
    if fixed is not None:
        if len(items) > fixed:
            raise ValueError(f"field {name!r} is a fixed array of {fixed}, got {len(items)} values")
        return items + [default] * (fixed - len(items))
    _align(out, 4)
    out += _UINT32.pack(len(items))
    return items


def _string(text: Any, out: bytearray) -> None:
    data = ("" if text is None else str(text)).encode("utf-8")
    _align(out, 4)
    out += _UINT32.pack(len(data) + 1)
    out += data
    out.append(0)


_LIMITS = {np.dtype("<" + code): np.iinfo(code) for code in ("i1", "u1", "i2", "u2", "i4", "u4", "i8", "u8")}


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
