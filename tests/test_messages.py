"""The project's ROS 2 interfaces: generated, documented, fillable from numpy, lossless on the wire.

Every ``msg/*.msg`` file must be generated into ``turbswim_ros.msg`` by the
build, carry ``std_msgs/Header`` first, document each field, hold the fields
the node graph relies on, accept numpy arrays through the fast
``array.array`` path of :mod:`turbswim_ros.nodes`, and survive
``rclpy.serialization`` bit for bit: every field of the deserialized message
has the same bytes as the original's. (The CDR bytes themselves are not
compared: their alignment padding is not initialised by the serializer, so
serialising one message twice can give different padding bytes.)
"""

from __future__ import annotations

import array
import importlib
import math
import re
from pathlib import Path

import numpy as np
import pytest

from turbswim_ros.nodes import array_field, ndarray_from_field

MSG_DIR = Path(__file__).resolve().parent.parent / "msg"
MSG_NAMES = sorted(p.stem for p in MSG_DIR.glob("*.msg"))

# The fields later nodes rely on (rosidl type names); a message may have more.
REQUIRED_FIELDS: dict[str, dict[str, str]] = {
    "FlowSamples": dict(step="uint64", time="double", dt="double", shard_id="uint32", dimension="uint32",
                        num_fields="uint32", field_names="sequence<string>", values="sequence<double>",
                        u_rms="double", omega_rms="double"),
    "SampleRequest": dict(step="uint64", shard_id="uint32", dimension="uint32", positions="sequence<double>"),
    "StateChanges": dict(step="uint64", time="double", shard_id="uint32", swimmer_id="sequence<uint64>",
                         previous_state="sequence<uint16>", action="sequence<uint16>",
                         next_state="sequence<uint16>", reward="sequence<double>", terminal="sequence<boolean>"),
    "Arrivals": dict(step="uint64", time="double", shard_id="uint32", swimmer_id="sequence<uint64>",
                     population="sequence<uint8>", release_time="sequence<double>",
                     arrival_time="sequence<double>"),
    "QMatrix": dict(version="uint64", step="uint64", num_states="uint32", num_actions="uint32",
                    values="sequence<double>", state_labels="sequence<string>", action_labels="sequence<string>",
                    updated_swimmer="sequence<uint64>", updated_state="sequence<uint16>",
                    updated_action="sequence<uint16>", updated_reward="sequence<double>"),
    "FlowDiagnostics": dict(step="uint64", time="double", dt="double", energy="double", enstrophy="double",
                            u_rms="double", omega_rms="double", tau_omega="double", taylor_microscale="double",
                            reynolds_lambda="double", kmax_eta="double", injection_rate="double",
                            wavenumber="sequence<double>", energy_spectrum="sequence<double>"),
    "VorticitySnapshot": dict(step="uint64", time="double", dimension="uint32", shape="sequence<uint32>",
                              box_size="geometry_msgs/Vector3", decimation="uint32", slice="string",
                              data="sequence<float>"),
    "SwimmerStates": dict(step="uint64", time="double", shard_id="uint32", dimension="uint32",
                          swimmer_id="sequence<uint64>", population="sequence<uint8>",
                          position="sequence<double>", direction="sequence<double>", target="sequence<double>",
                          state="sequence<uint16>", action="sequence<uint16>"),
    "ControlObservation": dict(step="uint64", time="double", shard_id="uint32", dimension="uint32",
                               swimmer_id="sequence<uint64>", position="sequence<double>",
                               direction="sequence<double>", target_direction="sequence<double>",
                               velocity="sequence<double>", vorticity="sequence<double>",
                               state="sequence<uint16>"),
    "ControlAction": dict(step="uint64", shard_id="uint32", swimmer_id="sequence<uint64>",
                          control_direction="sequence<double>", action="sequence<int16>"),
    "ShardStatus": dict(step="uint64", shard_id="uint32", num_shards="uint32", num_swimmers="uint32",
                        state_changes="uint64", arrivals="uint64", dropped_messages="uint64"),
}

NUMERIC = {"double": np.float64, "float": np.float32, "int8": np.int8, "uint8": np.uint8,
           "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
           "int64": np.int64, "uint64": np.uint64}


@pytest.fixture(scope="module")
def msg_module(ros_built):
    return importlib.import_module("turbswim_ros.msg")


def message_class(msg_module, name: str):
    cls = getattr(msg_module, name, None)
    assert cls is not None, f"msg/{name}.msg was not generated into turbswim_ros.msg (rosidl build incomplete)"
    return cls


def extreme_values(dtype: np.dtype, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` values of ``dtype`` that include its edge cases (extremes, -0.0, inf, subnormals)."""
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        info = np.finfo(dtype)
        special = np.array([0.0, -0.0, np.inf, -np.inf, info.max, info.min, info.tiny,
                            info.smallest_subnormal, 1 / 3], dtype=dtype)
        values = rng.standard_normal(count).astype(dtype)
    else:
        info = np.iinfo(dtype)
        special = np.array([info.min, info.max, 0, 1], dtype=dtype)
        values = rng.integers(info.min, info.max, size=count, endpoint=True, dtype=dtype)
    values[: min(count, special.size)] = special[: min(count, special.size)]
    return values


def fill(msg, rng: np.random.Generator, count: int = 257):
    """Set every field of ``msg`` (recursively) to non-default values; sequences from numpy arrays."""
    for name, kind in msg.get_fields_and_field_types().items():
        if kind.startswith("sequence<") and kind[9:-1] in NUMERIC:
            setattr(msg, name, array_field(extreme_values(NUMERIC[kind[9:-1]], count, rng), NUMERIC[kind[9:-1]]))
        elif kind in NUMERIC:
            value = extreme_values(NUMERIC[kind], 5, rng)[int(rng.integers(5))]
            setattr(msg, name, float(value) if NUMERIC[kind] in (np.float64, np.float32) else int(value))
        elif kind == "sequence<boolean>":
            setattr(msg, name, [bool(b) for b in rng.integers(0, 2, size=count)])
        elif kind == "boolean":
            setattr(msg, name, True)
        elif kind == "sequence<string>":
            setattr(msg, name, [f"{name}_{i}_ω" for i in range(5)])
        elif kind == "string":
            setattr(msg, name, f"{name}: z=0 ω")
        else:  # a nested message (std_msgs/Header, geometry_msgs/Vector3, builtin_interfaces/Time...)
            fill(getattr(msg, name), rng, count)
            if kind == "builtin_interfaces/Time":
                getattr(msg, name).nanosec = int(rng.integers(0, 10**9))
    return msg


def assert_same_fields(a, b, path: str) -> None:
    """Field by field, bitwise (NaN-safe: compares the bytes) equality of two messages."""
    for name, kind in a.get_fields_and_field_types().items():
        x, y = getattr(a, name), getattr(b, name)
        where = f"{path}.{name}"
        if hasattr(x, "get_fields_and_field_types"):
            assert_same_fields(x, y, where)
        elif isinstance(x, array.array):
            assert isinstance(y, array.array) and x.typecode == y.typecode, \
                f"{where}: a numeric sequence must come back as array.array('{x.typecode}'), got {type(y)}"
            assert x.tobytes() == y.tobytes(), f"{where}: numbers changed on the round trip (not bitwise lossless)"
        elif isinstance(x, float):
            assert np.float64(x).tobytes() == np.float64(y).tobytes(), f"{where}: {x!r} came back as {y!r}"
        else:
            assert x == y, f"{where}: {x!r} came back as {y!r}"


def test_every_message_file_is_a_known_interface():
    assert sorted(REQUIRED_FIELDS) == MSG_NAMES, \
        "msg/ and the interface table of this test disagree: each message needs its required-field spec"


@pytest.mark.parametrize("name", MSG_NAMES)
def test_message_has_header_first_and_required_fields(msg_module, name):
    fields = message_class(msg_module, name).get_fields_and_field_types()
    first = next(iter(fields.items()))
    assert first == ("header", "std_msgs/Header"), \
        f"{name}: batched messages start with std_msgs/Header header (stamp = simulation time), got {first}"
    for field, kind in REQUIRED_FIELDS[name].items():
        assert fields.get(field) == kind, \
            f"{name}.{field} must be {kind} for the node graph, got {fields.get(field, 'no such field')}"


@pytest.mark.parametrize("name", MSG_NAMES)
def test_every_field_is_documented(name):
    lines = (MSG_DIR / f"{name}.msg").read_text().splitlines()
    field_re = re.compile(r"^\s*([A-Za-z][\w/]*(?:\[\d*\])?)\s+([a-z]\w*)\b")
    undocumented = []
    for i, line in enumerate(lines):
        match = field_re.match(line)
        if match and not line.lstrip().startswith("#"):
            documented = "#" in line or (i > 0 and lines[i - 1].lstrip().startswith("#"))
            if not documented:
                undocumented.append(match.group(2))
    assert not undocumented, f"{name}: fields without a comment giving meaning and unit: {undocumented}"


@pytest.mark.parametrize("name", MSG_NAMES)
def test_round_trip_through_rclpy_serialization_is_bitwise(msg_module, name):
    from rclpy.serialization import deserialize_message, serialize_message

    cls = message_class(msg_module, name)
    original = fill(cls(), np.random.default_rng(sum(map(ord, name))))
    wire = serialize_message(original)
    back = deserialize_message(wire, cls)
    assert_same_fields(original, back, name)
    assert back == original, f"{name}: the generated __eq__ sees a difference after the round trip"


def test_flow_samples_fill_from_numpy_and_read_back_without_copy(msg_module):
    """Row-major (count, num_fields) samples go in as one byte copy and come out as a zero-copy view."""
    from rclpy.serialization import deserialize_message, serialize_message

    rng = np.random.default_rng(7)
    samples = rng.standard_normal((30_000, 3))
    msg = msg_module.FlowSamples(step=12, time=0.006, dt=5e-4, shard_id=1, dimension=2, num_fields=3,
                                 field_names=["u_x", "u_y", "omega_z"], u_rms=1.0, omega_rms=2.0)
    msg.values = array_field(samples, np.float64)
    assert isinstance(msg.values, array.array) and msg.values.typecode == "d", \
        "a float64[] field must hold array.array('d') (the fast path), not a list"
    back = deserialize_message(serialize_message(msg), msg_module.FlowSamples)
    table = ndarray_from_field(back.values, np.float64, columns=back.num_fields)
    assert np.shares_memory(table, np.frombuffer(back.values, dtype=np.float64)), \
        "reading a received field must not copy it"
    assert table.shape == (30_000, 3) and np.array_equal(table, samples), \
        "row i of FlowSamples.values must be swimmer i's (u_x, u_y, omega_z), row-major"


def test_array_field_casts_and_rejects_unrepresentable_types():
    positions = np.arange(12, dtype=np.int64).reshape(4, 3).T  # non-contiguous on purpose
    field = array_field(positions, np.float64)
    assert field.tolist() == positions.astype(np.float64).ravel(order="C").tolist(), \
        "array_field must flatten in C (row-major) order whatever the input's memory layout"
    assert array_field(np.array([0.5, 2.0]), np.float32).tolist() == [0.5, 2.0], \
        "array_field casts to the field's type"
    with pytest.raises(TypeError):
        array_field([1.0], np.complex128)
    with pytest.raises(ValueError):
        ndarray_from_field(array.array("d", [1.0] * 7), np.float64, columns=3)
    with pytest.raises(TypeError):
        ndarray_from_field(array.array("H", [1, 2]), np.float64)
    assert math.isnan(ndarray_from_field(array.array("d", [math.nan]), np.float64)[0])
