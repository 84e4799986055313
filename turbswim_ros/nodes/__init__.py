"""Thin rclpy nodes: messages <-> numpy arrays at the edge, nothing else.

Each node module defines one ``Node`` subclass and a module-level
``main(args=None)``; ``scripts/<name>`` makes it an executable that
``ros2 run turbswim_ros <name>`` finds. The physics and learning live in
:mod:`turbswim_ros.core`, which never imports rclpy.

This ``__init__`` holds the two conversions every node needs, written once so
that large per-shard arrays cross the message boundary without a Python loop
(measured in ``shared/notes/ros2-from-pypi.md``: assigning a 100k-element
ndarray element by element costs 5.5 ms, copying its bytes into an
``array.array`` 21 µs, and reading a received field with ``np.frombuffer``
0.4 µs). It imports neither rclpy nor the generated messages, so it stays
cheap to import and usable by tests that build messages directly.
"""

from __future__ import annotations

import array
from typing import Any

import numpy as np

__all__ = ["array_field", "ndarray_from_field", "TYPECODES"]

#: ``array.array`` typecode that rclpy uses for each numeric sequence type of a
#: ``.msg`` field, keyed by the numpy dtype that holds the same values.
TYPECODES: dict[np.dtype, str] = {
    np.dtype(np.float64): "d",
    np.dtype(np.float32): "f",
    np.dtype(np.int8): "b",
    np.dtype(np.uint8): "B",
    np.dtype(np.int16): "h",
    np.dtype(np.uint16): "H",
    np.dtype(np.int32): "i",
    np.dtype(np.uint32): "I",
    np.dtype(np.int64): "q",
    np.dtype(np.uint64): "Q",
}


def array_field(values: Any, dtype: Any) -> array.array:
    """Return ``values`` as the ``array.array`` an rclpy sequence field of ``dtype`` holds.

    ``values`` (any array-like, e.g. a ``(count, dim)`` position array) is cast
    to ``dtype`` and flattened in C (row-major) order, the layout every batched
    field of our messages uses; its bytes are copied once, without a Python
    loop. Assign the result to the field, e.g.
    ``msg.values = array_field(samples, np.float64)``.
    """
    dt = np.dtype(dtype)
    try:
        code = TYPECODES[dt]
    except KeyError:
        raise TypeError(f"no rclpy sequence type holds {dt}; use one of "
                        f"{', '.join(str(d) for d in TYPECODES)}") from None
    flat = np.ascontiguousarray(values, dtype=dt).reshape(-1)
    out = array.array(code)
    out.frombytes(memoryview(flat).cast("B"))
    return out


def ndarray_from_field(field: Any, dtype: Any, columns: int | None = None) -> np.ndarray:
    """View a received sequence field as a numpy array, without copying when possible.

    ``field`` is what rclpy delivers for a numeric sequence (an ``array.array``;
    a list or ndarray is accepted too). With ``columns`` the flat row-major
    field is reshaped to ``(count, columns)``; a length that is not a multiple
    of ``columns`` raises ``ValueError``. The returned array may share memory
    with the message: copy it before keeping it beyond the message's lifetime
    if the message is reused.
    """
    dt = np.dtype(dtype)
    if isinstance(field, array.array):
        if np.dtype(field.typecode) != dt:
            raise TypeError(f"a field of typecode {field.typecode!r} holds "
                            f"{np.dtype(field.typecode)}, not {dt}")
        flat = np.frombuffer(field, dtype=dt) if len(field) else np.empty(0, dtype=dt)
    else:
        flat = np.asarray(field, dtype=dt).reshape(-1)
    if columns is None:
        return flat
    if columns <= 0 or flat.size % columns:
        raise ValueError(f"a field of {flat.size} numbers is not a whole number of rows of {columns}")
    return flat.reshape(-1, columns)
