"""CDR in one module (:mod:`turbswim_ros.io.cdr`): encapsulations, header peeks, encoder, decoder.

Payloads are built by hand here from the layout rules (DDS-XTypes 1.3: the
encapsulation ids of 7.6.3.1.2, the alignment and DHEADER rules of 7.4.3.5),
so the peeks and the decoder are checked against the standard and not against
our encoder; the encoder is checked against ``mcap-ros2-support``'s serializer
(XCDR1 little-endian, what ROS 2 sends) and round-tripped through the decoder in
the other three plain layouts. No rclpy here.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from mcap_ros2._dynamic import serialize_dynamic

from turbswim_ros.io.cdr import (NUMPY_CODES, CdrError, Encapsulation, MessageEncoder, NumpyCdrDecoder,
                                 NumpyCdrEncoder, encapsulation, message_specs, peek_stamp_ns, peek_step,
                                 ros2_decoder)
from turbswim_ros.io.msg_schema import DELIMITER, schema_text

REPO = Path(__file__).resolve().parents[1]
PLAIN = {  # name: (encapsulation header, struct byte order, XCDR2)
    "CDR_BE": (b"\x00\x00\x00\x00", ">", False),
    "CDR_LE": (b"\x00\x01\x00\x00", "<", False),
    "CDR2_BE": (b"\x00\x06\x00\x00", ">", True),
    "CDR2_LE": (b"\x00\x07\x00\x00", "<", True),
}
REFUSED = {0x0002: "PL_CDR_BE", 0x0003: "PL_CDR_LE", 0x0008: "D_CDR2_BE", 0x0009: "D_CDR2_LE",
           0x000A: "PL_CDR2_BE", 0x000B: "PL_CDR2_LE"}
STAMPED = "turbswim_test/msg/Stamped"
MIXED = "turbswim_test/msg/Mixed"


def with_dependencies(text: str, *dependencies: str) -> str:
    """A ``ros2msg`` schema: ``text``, then each dependency's own schema after a delimiter line."""
    for name in dependencies:
        package, _, type_name = name.split("/")
        text += f"\n{DELIMITER}\nMSG: {package}/{type_name}\n" + schema_text(name)
    return text


SCHEMAS = {
    STAMPED: with_dependencies("std_msgs/Header header\nuint64 step\n", "std_msgs/msg/Header"),
    MIXED: with_dependencies("std_msgs/Header header\nint8 small\nstring[] names\n"
                             "geometry_msgs/Point[] points\nfloat64[3] fixed\nstring[2] pair\n"
                             "geometry_msgs/Point[2] corners\nbool[] flags\n",
                             "std_msgs/msg/Header", "geometry_msgs/msg/Point"),
}
TYPES = sorted(f"turbswim_ros/msg/{p.stem}" for p in (REPO / "msg").glob("*.msg")) + [MIXED]


def schema_of(name: str) -> str:
    return SCHEMAS.get(name) or schema_text(name)


def stamped(layout: str, sec: int, nanosec: int, frame_id: bytes, step: int) -> bytes:
    """``std_msgs/Header`` then ``uint64 step``, by hand: the step is padded to 8 bytes (XCDR1)
    or 4 (XCDR2), counted from the end of the 4-byte encapsulation header."""
    head, order, xcdr2 = PLAIN[layout]
    body = struct.pack(order + "iII", sec, nanosec, len(frame_id) + 1) + frame_id + b"\0"
    body += bytes(-len(body) % (4 if xcdr2 else 8))
    return head + body + struct.pack(order + "Q", step)


# ---------------------------------------------------------------------------- encapsulation
@pytest.mark.parametrize("layout", PLAIN)
def test_encapsulation_gives_the_byte_order_and_the_xcdr_version(layout):
    head, order, xcdr2 = PLAIN[layout]
    assert encapsulation(head) == (order == "<", xcdr2), f"{layout}: id {head[:2].hex()}"
    assert encapsulation(memoryview(head + b"rest")) == (order == "<", xcdr2)


@pytest.mark.parametrize("kind", REFUSED)
def test_parameter_list_and_delimited_encapsulations_are_refused_by_name(kind):
    data = struct.pack(">HH", kind, 0) + bytes(28)
    for read in (encapsulation, peek_stamp_ns, peek_step, NumpyCdrDecoder(STAMPED, SCHEMAS[STAMPED])):
        with pytest.raises(CdrError, match=rf"0x{kind:04x} \({REFUSED[kind]}\).*not supported"):
            read(data)
    assert issubclass(CdrError, ValueError)


def test_unknown_ids_and_data_shorter_than_the_header_are_refused():
    for kind in (0x0004, 0x0100, 0x0101):      # XML; ids whose second byte alone looks like CDR
        with pytest.raises(CdrError, match=f"unknown CDR encapsulation id 0x{kind:04x}"):
            encapsulation(struct.pack(">HH", kind, 0))
    for short in (b"", b"\x00", b"\x00\x01\x00"):
        with pytest.raises(CdrError, match="no 4-byte encapsulation header"):
            encapsulation(short)


# ---------------------------------------------------------------------------- peeks
@pytest.mark.parametrize("layout", PLAIN)
def test_peeks_read_the_header_stamp_and_step_in_every_plain_layout(layout):
    for frame_id in (b"", b"a", b"abc", b"abcd", b"world_frame"):
        data = stamped(layout, 12, 345_678_901, frame_id, 2**40 + 7)
        for view in (data, memoryview(data), data + bytes(-len(data) % 4)):   # DDS pads to 4
            assert peek_stamp_ns(view) == 12_345_678_901, f"{layout} frame_id={frame_id!r}"
            assert peek_step(view) == 2**40 + 7, f"{layout} frame_id={frame_id!r}"


def test_the_step_is_aligned_to_8_in_xcdr1_and_to_4_in_xcdr2():
    # frame_id "abcd" ends 17 bytes after the header: the step starts at 24 (XCDR1) or 20 (XCDR2).
    assert len(stamped("CDR_LE", 1, 0, b"abcd", 5)) == 4 + 24 + 8
    assert len(stamped("CDR2_LE", 1, 0, b"abcd", 5)) == 4 + 20 + 8
    xcdr1 = stamped("CDR_LE", 1, 0, b"abcd", 5)
    as_xcdr2 = b"\x00\x07" + xcdr1[2:]
    assert peek_step(as_xcdr2) != 5, "XCDR2 must not pad the step to 8 bytes"


def test_xcdr2_little_endian_is_read_little_endian():
    """Id 0x0007 (CDR2_LE): the test ``data[1] == 1`` took it for big-endian."""
    data = stamped("CDR2_LE", 3, 5, b"map", 9)
    assert data[1] == 7 and peek_stamp_ns(data) == 3_000_000_005 and peek_step(data) == 9


@pytest.mark.parametrize("layout", PLAIN)
def test_truncated_payloads_peek_none(layout):
    data = stamped(layout, 2, 0, b"abcd", 4)
    for cut in range(len(data)):
        assert peek_step(data[:cut]) is None, f"{layout}: step of {cut} of {len(data)} bytes"
        assert (peek_stamp_ns(data[:cut]) is None) == (cut < 12), f"{layout}: stamp of {cut} bytes"


@pytest.mark.parametrize("layout", PLAIN)
def test_negative_stamps_and_invalid_nanoseconds_peek_none(layout):
    assert peek_stamp_ns(stamped(layout, -1, 0, b"", 0)) is None, "a negative stamp is no time"
    assert peek_stamp_ns(stamped(layout, 1, 1_000_000_000, b"", 0)) is None, "nanosec must be < 1e9"
    assert peek_stamp_ns(stamped(layout, 0, 999_999_999, b"", 0)) == 999_999_999


# ---------------------------------------------------------------------------- decoder
@pytest.mark.parametrize("layout", PLAIN)
def test_decoder_reads_the_hand_built_header_and_step(layout):
    decode = NumpyCdrDecoder(STAMPED, SCHEMAS[STAMPED])
    data = stamped(layout, 7, 11, b"abcd", 2**63 + 1)
    msg = decode(data)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id, msg.step) == \
        (7, 11, "abcd", 2**63 + 1), f"{layout}: the decoder must align like the peeks"
    with pytest.raises(CdrError, match="'step' runs past the end"):
        decode(data[:-1])


def test_xcdr2_puts_a_dheader_before_a_string_array():
    """DHEADER = the byte count of the collection after it: length, then each string (4-aligned)."""
    text = "string[] names\n"
    expected = (b"\x00\x07\x00\x00" + struct.pack("<II", 19, 2) + struct.pack("<I", 2) + b"a\0"
                + b"\0\0" + struct.pack("<I", 3) + b"bc\0")
    assert NumpyCdrEncoder("t/msg/Names", text, Encapsulation.CDR2_LE)({"names": ["a", "bc"]}) == expected
    assert NumpyCdrDecoder("t/msg/Names", text)(expected).names == ["a", "bc"]
    assert NumpyCdrEncoder("t/msg/Names", text)({"names": ["a", "bc"]}) == \
        b"\x00\x01\x00\x00" + expected[8:], "XCDR1 has no DHEADER"


# ---------------------------------------------------------------------------- encoder
def random_record(specs: dict, short: str, rng: np.random.Generator) -> dict:
    """Random values for every field of message ``short`` (sequences of 0 to 4 elements)."""
    out: dict = {}
    for fld in specs[short].fields:
        ftype = fld.type
        fixed = ftype.array_size if ftype.is_array and not ftype.is_upper_bound else None
        n = fixed if fixed is not None else int(rng.integers(0, 5))
        if not ftype.is_primitive_type():
            items = [random_record(specs, f"{ftype.pkg_name}/{ftype.type}", rng) for _ in range(n)]
            out[fld.name] = items if ftype.is_array else random_record(specs, f"{ftype.pkg_name}/{ftype.type}", rng)
        elif ftype.type == "string":
            words = ["".join(rng.choice(list("abcé_ "), int(rng.integers(0, 9)))) for _ in range(n)]
            out[fld.name] = words if ftype.is_array else "".join(words)
        else:
            dtype = np.dtype(NUMPY_CODES[ftype.type])
            if dtype.kind == "b":
                values = rng.integers(0, 2, n or 1).astype(bool)
            elif dtype.kind == "f":
                values = rng.standard_normal(n or 1).astype(dtype)
            else:
                info = np.iinfo(dtype)
                values = rng.integers(info.min, info.max, n or 1, dtype=dtype, endpoint=True)
            out[fld.name] = values[:n] if ftype.is_array else values[0].item()
    return out


def assert_fields(decoded, record, what: str) -> None:
    """A decoded message has the record's values, field by field."""
    for name, expected in record.items():
        got = getattr(decoded, name)
        if isinstance(expected, dict):
            assert_fields(got, expected, f"{what}.{name}")
        elif isinstance(expected, list) and expected and isinstance(expected[0], dict):
            assert len(got) == len(expected), f"{what}.{name}: length"
            for k, (g, e) in enumerate(zip(got, expected)):
                assert_fields(g, e, f"{what}.{name}[{k}]")
        elif isinstance(expected, np.ndarray):
            assert np.array_equal(np.asarray(got), expected), f"{what}.{name}: {got} != {expected}"
        else:
            assert list(got) == expected if isinstance(expected, list) else got == expected, \
                f"{what}.{name}: {got!r} != {expected!r}"


def records_of(name: str, trials: int = 6):
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    specs, root = message_specs(name, schema_of(name))
    return [random_record(specs, root, rng) for _ in range(trials)]


def for_mcap_ros2(value):
    """A record as ``mcap-ros2-support``'s serializer takes it (lists, bytes for uint8[])."""
    if isinstance(value, dict):
        return {key: for_mcap_ros2(item) for key, item in value.items()}
    if isinstance(value, list):
        return [for_mcap_ros2(item) for item in value]
    if isinstance(value, np.ndarray):
        return value.tobytes() if value.dtype == np.uint8 else value.tolist()
    return value


@pytest.mark.parametrize("name", TYPES)
def test_encoder_writes_the_bytes_of_mcap_ros2s_serializer(name):
    """Law: XCDR1 little-endian output is byte for byte the reference serializer's."""
    encode = NumpyCdrEncoder(name, schema_of(name))
    reference = serialize_dynamic(name, schema_of(name))[name]
    for k, record in enumerate(records_of(name)):
        assert encode(record) == reference(for_mcap_ros2(record)), f"{name} (trial {k})"


@pytest.mark.parametrize("layout", PLAIN)
@pytest.mark.parametrize("name", TYPES)
def test_encode_then_decode_gives_the_record_back_in_every_plain_layout(name, layout):
    text = schema_of(name)
    encode = NumpyCdrEncoder(name, text, Encapsulation[layout])
    decode = NumpyCdrDecoder(name, text)
    for k, record in enumerate(records_of(name)):
        data = encode(record)
        assert data[:4] == PLAIN[layout][0], f"{name}: encapsulation header of {layout}"
        assert_fields(decode(data), record, f"{name} {layout} (trial {k})")
        if layout == "CDR_BE":        # an independent reader of big-endian XCDR1
            assert_fields(ros2_decoder(name, text)(data), for_mcap_ros2(record), f"{name} BE (trial {k})")


def test_message_encoder_pads_each_payload_to_four_bytes_as_dds_sends_it():
    name = "turbswim_ros/msg/StateChanges"
    encoder = MessageEncoder()
    for record in records_of(name):
        plain = NumpyCdrEncoder(name, schema_text(name))(record)
        data = encoder.encode("turbswim_ros/StateChanges", record)
        assert len(data) % 4 == 0 and data == plain + bytes(-len(plain) % 4)


# ---------------------------------------------------------------------------- an engine log
def test_decoder_and_peeks_agree_on_every_message_of_an_engine_log(tmp_path):
    """Every stamped message of an engine run: the peeked stamp and step are the decoded ones."""
    from turbswim_ros.core.engine import Engine
    from turbswim_ros.io.engine_log import EngineRecorder
    from turbswim_ros.io.log_policy import LoggingPolicy
    from turbswim_ros.io.mcap_read import read_messages

    engine = Engine({"run": {"seed": 3}, "flow": {"dimension": 2, "n": 16},
                     "swimmers": {"num_swimmers": 20}, "learning": {"epsilon": 0.1}})
    path = tmp_path / "run.mcap"
    policy = LoggingPolicy(diagnostics_interval=2, clock_interval=1, snapshot_interval=3,
                           swimmer_states_interval=2, q_interval=1, status_interval=1,
                           samples_interval=0, snapshot_decimation=0, level="full")
    with EngineRecorder(path, engine, policy=policy) as recorder:
        for i in range(12):
            recorder.record(engine.step(), final=i == 11)
    stamps, steps = 0, set()
    for message in read_messages(path, decode=NumpyCdrDecoder):
        msg, data = message.decoded, message.cdr_bytes
        fields = list(vars(msg))
        if fields[0] in ("header", "clock"):
            stamp = msg.header.stamp if fields[0] == "header" else msg.clock
            assert peek_stamp_ns(data) == stamp.sec * 10**9 + stamp.nanosec, message.topic
            stamps += 1
        if fields[:2] == ["header", "step"]:
            assert peek_step(data) == msg.step, message.topic
            steps.add(message.topic)
    assert stamps >= 20 and len(steps) >= 4, f"too few messages checked: {stamps}, topics {steps}"


def test_the_readers_decode_argument_keeps_its_older_spellings():
    """``decode=True / "numpy" / False`` (the old switch) name the factories that replaced it."""
    from turbswim_ros.io.mcap_read import decoder_factory

    assert decoder_factory(True) is ros2_decoder and decoder_factory("numpy") is NumpyCdrDecoder
    assert decoder_factory(False) is None and decoder_factory(None) is None
    assert decoder_factory(NumpyCdrDecoder) is NumpyCdrDecoder
    for wrong in ("mcap", 1, 0.5):
        with pytest.raises(ValueError, match="decode must be a decoder factory"):
            decoder_factory(wrong)
