"""MCAP logs in the ROS 2 profile: schemas as rosbag2 writes them, round trips, damaged files.

This module never imports rclpy: CDR bytes come from ``mcap-ros2-support``'s
encoder, and the writer processes that use rclpy's own ``serialize_message``
(real wire bytes) run as subprocesses.
"""

from __future__ import annotations

import ast
import os
import signal
import struct
import subprocess
import sys
import textwrap
import zlib
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import breakup_chunk
from mcap.data_stream import ReadDataStream
from mcap.records import Message
from mcap.writer import Writer
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
from mcap_ros2._vendor.rosidl_adapter.parser import parse_message_string
from mcap_ros2.decoder import DecoderFactory

from turbswim_ros.core.params import ParameterError
from turbswim_ros.io import (
    ForeignMcapError,
    McapError,
    McapLogger,
    NotMcapError,
    RecoveryReport,
    check_ros2_profile,
    install_finish_on_signals,
    read_messages,
    read_parameters,
    recover,
    schema_text,
    summary,
)
from turbswim_ros.io.cdr import NumpyCdrDecoder
from turbswim_ros.io.mcap_read import McapLog
from turbswim_ros.io.msg_schema import (
    DELIMITER,
    MessageDefinitionError,
    find_definition_file,
    split_schema_text,
    type_name_from_short,
    type_name_to_short,
)

REPO = Path(__file__).resolve().parents[1]
STRING, POINT, HEADER = "std_msgs/msg/String", "geometry_msgs/msg/Point", "std_msgs/msg/Header"
_ENCODERS: dict[str, object] = {}


def cdr(type_name: str, value: dict) -> bytes:
    """CDR bytes of ``value`` encoded from the schema text alone (no rclpy)."""
    if type_name not in _ENCODERS:
        _ENCODERS[type_name] = serialize_dynamic(type_name, schema_text(type_name))[type_name]
    return bytes(_ENCODERS[type_name](value))


def sample(i: int) -> tuple[str, str, dict]:
    """The i-th message of the test stream: topics interleaved, fields a function of i."""
    kind = i % 3
    if kind == 0:
        return "/chatter", STRING, {"data": f"message {i} " + "x" * (i % 17)}
    if kind == 1:
        return "/point", POINT, {"x": float(i), "y": -0.5 * i, "z": 1.0 / (i + 1)}
    return "/stamp", HEADER, {"stamp": {"sec": i, "nanosec": 1000 * i}, "frame_id": f"f{i}"}


def write_log(path: Path, n: int, *, chunk_size: int = 2048, compression: str = "zstd",
              flush_interval: float = 0.0) -> list[tuple[str, str, int, int, bytes, dict]]:
    """Write ``n`` sample messages; returns what was written, in order."""
    written = []
    with McapLogger(path, chunk_size=chunk_size, compression=compression,
                    flush_interval=flush_interval, finish_at_exit=False) as log:
        log.register_topic("/chatter", STRING, {"reliability": "reliable", "durability": "transient_local",
                                                "history": "keep_last", "depth": 7})
        log.write_parameters("learner", {"swim_speed": 0.5, "label": "0.5", "n": 64,
                                         "epsilon": [0.0, 0.1], "adversarial": True})
        log.write_attachment("run.yaml", b"seed: 3\n", "application/yaml", log_time_ns=5)
        for i in range(n):
            topic, type_name, value = sample(i)
            data = cdr(type_name, value)
            log_time, publish_time = 1_000_000 + 1000 * i, 999_000 + 1000 * i
            log.write(topic, type_name, data, log_time, publish_time)
            written.append((topic, type_name, log_time, publish_time, data, value))
    return written


def assert_decoded_equals(decoded, value: dict, what: str) -> None:
    for key, expected in value.items():
        got = getattr(decoded, key)
        if isinstance(expected, dict):
            assert_decoded_equals(got, expected, f"{what}.{key}")
        else:
            assert got == expected, f"decoding CDR with the stored schema changed {what}.{key}: {got!r} != {expected!r}"


def chunk_layout(path: Path) -> list[tuple[int, int, int]]:
    """(start, end, message count) of each chunk, read with the mcap library's own index."""
    out = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for index in reader.get_summary().chunk_indexes:
            f.seek(index.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            count = sum(isinstance(r, Message) for r in breakup_chunk(chunk, validate_crc=True))
            out.append((index.chunk_start_offset, index.chunk_start_offset + index.chunk_length, count))
    return out


# ---------------------------------------------------------------------------- schemas
def test_schema_text_of_posestamped_has_each_dependency_once_in_rosbag2_format():
    text = schema_text("geometry_msgs/msg/PoseStamped")
    parts = split_schema_text(text)
    assert parts[""] == find_definition_file("geometry_msgs/msg/PoseStamped").read_text(), \
        "the schema must start with the type's own .msg text, unchanged"
    # rosbag2 visits dependencies sorted, depth first: Pose -> Point, Quaternion; Header -> Time
    assert list(parts)[1:] == ["geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
                               "std_msgs/Header", "builtin_interfaces/Time"], \
        "complete message definition: every transitive dependency once, in rosbag2's order"
    assert text.count("\n" + "=" * 80 + "\nMSG: ") == 5 and len(DELIMITER) == 80, \
        "each dependency is preceded by a line of exactly 80 '=' and a 'MSG: pkg/Type' line"
    for name, body in list(parts.items())[1:]:
        assert body == find_definition_file(name).read_text(), f"{name} text must be stored unchanged"
    decoders = generate_dynamic("geometry_msgs/msg/PoseStamped", text)
    assert "geometry_msgs/msg/PoseStamped" in decoders, "mcap-ros2-support must parse the schema text"


def test_schema_dependencies_from_arrays_bounds_and_short_names(tmp_path):
    msg = tmp_path / "share" / "demo_msgs" / "msg"
    msg.mkdir(parents=True)
    (msg / "Outer.msg").write_text(
        "# comment lines name no Types\nInner[] many\nInner[<=3] bounded\nInner[2] fixed\n"
        "std_msgs/Header header\nstring<=5 name\nint32 LIMIT=3\nfloat64[] values\nInner single\n")
    (msg / "Inner.msg").write_text("float64 v\nbuiltin_interfaces/Time t\n")
    text = schema_text("demo_msgs/Outer", [tmp_path])
    assert list(split_schema_text(text))[1:] == [
        "demo_msgs/Inner", "builtin_interfaces/Time", "std_msgs/Header"], \
        "array, bounded and fixed fields and same-package short names are dependencies, each once"
    header_text = schema_text("std_msgs/msg/Header")
    assert list(split_schema_text(header_text))[1:] == ["builtin_interfaces/Time"], \
        "Header's own dependency resolves across packages"
    with pytest.raises(MessageDefinitionError, match="demo_msgs/msg/Missing"):
        schema_text("demo_msgs/msg/Missing", [tmp_path])
    assert type_name_from_short("std_msgs/Header") == "std_msgs/msg/Header"
    assert type_name_to_short("std_msgs/msg/Header") == "std_msgs/Header"
    with pytest.raises(MessageDefinitionError, match="not of the form"):
        type_name_from_short("Header")


@pytest.mark.parametrize("msg_file", sorted((REPO / "msg").glob("*.msg")), ids=lambda p: p.stem)
def test_every_turbswim_message_has_a_schema_the_ros2_decoder_parses(msg_file):
    name = f"turbswim_ros/msg/{msg_file.stem}"
    text = schema_text(name)
    source = find_definition_file(name)      # the installed copy when built, else msg/ itself
    assert source.name == msg_file.name and text.startswith(source.read_text()), \
        f"the .msg text of {name} ({source}) heads its schema"
    assert name in generate_dynamic(name, text), f"mcap-ros2-support cannot parse the schema of {name}"


def random_value(type_name: str, rng: np.random.Generator, specs: dict | None = None) -> dict:
    """A random message of ``type_name`` as a dict, from its schema text (arrays of 0-6 items)."""
    if specs is None:
        specs = {}
        for name, text in split_schema_text(schema_text(type_name)).items():
            short = type_name_to_short(name or type_name)
            specs[short] = parse_message_string(*short.split("/"), text)
    spec = specs[type_name_to_short(type_name)]

    def scalar(kind: str):
        if kind == "string":
            return "".join(rng.choice(list("abcxyz _0"), size=int(rng.integers(0, 9))))
        if kind == "bool":
            return bool(rng.integers(0, 2))
        if kind.startswith("float"):
            return float(np.float32(rng.normal())) if kind == "float32" else float(rng.normal())
        bits = int(kind.lstrip("uint") or 8) if kind not in ("byte", "char") else 8
        lo, hi = (0, 2 ** bits - 1) if kind.startswith("u") or kind == "byte" else (-2 ** (bits - 1), 2 ** (bits - 1) - 1)
        return int(rng.integers(lo, hi, endpoint=True, dtype=np.int64 if hi < 2 ** 63 else np.uint64))

    out = {}
    for fld in spec.fields:
        ftype = fld.type
        one = (lambda: scalar(ftype.type)) if ftype.is_primitive_type() else \
            (lambda: random_value(f"{ftype.pkg_name}/{ftype.type}", rng, specs))
        if not ftype.is_array:
            out[fld.name] = one()
        else:
            n = ftype.array_size if ftype.array_size and not ftype.is_upper_bound else int(rng.integers(0, 7))
            out[fld.name] = [one() for _ in range(n)]
    return out


def assert_same_fields(fast, slow, what: str) -> None:
    """A numpy-decoded message equals the mcap-ros2-support-decoded one, field by field."""
    for name, expected in vars(slow).items():
        got = getattr(fast, name)
        if isinstance(expected, (list, bytes)) and (not expected or not hasattr(expected[0] if isinstance(expected, list) else 0, "__dict__")):
            assert np.array_equal(np.asarray(got), np.frombuffer(expected, np.uint8) if isinstance(expected, bytes) else np.asarray(expected)), \
                f"{what}.{name}: numpy CDR decoding differs from mcap-ros2-support"
        elif isinstance(expected, list):
            assert len(got) == len(expected), f"{what}.{name}: array length differs"
            for k, (g, e) in enumerate(zip(got, expected)):
                assert_same_fields(g, e, f"{what}.{name}[{k}]")
        elif hasattr(expected, "__dict__"):
            assert_same_fields(got, expected, f"{what}.{name}")
        else:
            assert got == expected, f"{what}.{name}: numpy CDR decoding gives {got!r}, not {expected!r}"


@pytest.mark.parametrize("type_name", [STRING, POINT, HEADER, "geometry_msgs/msg/PoseStamped"]
                         + [f"turbswim_ros/msg/{p.stem}" for p in sorted((REPO / "msg").glob("*.msg"))])
def test_numpy_decoder_agrees_with_mcap_ros2_decoder(type_name):
    rng = np.random.default_rng(zlib.crc32(type_name.encode()))
    text = schema_text(type_name)
    slow = generate_dynamic(type_name, text)[type_name]
    fast = NumpyCdrDecoder(type_name, text)
    for trial in range(8):
        data = cdr(type_name, random_value(type_name, rng))
        assert_same_fields(fast(data), slow(data), f"{type_name} (trial {trial})")


# ---------------------------------------------------------------------------- round trip
@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_round_trip_keeps_topics_counts_order_bytes_and_fields(tmp_path, compression):
    path = tmp_path / "run.mcap"
    written = write_log(path, 300, compression=compression)
    report = RecoveryReport(str(path), 0)
    got = list(read_messages(path, report=report))
    assert [m[:5] for m in got] == [w[:5] for w in written], \
        "messages must come back in write order with topic, type, times and wire bytes identical"
    for message, (*_, value) in zip(got, written):
        assert_decoded_equals(message.decoded, value, message.topic)
    assert report.ok and report.finished and report.messages_lost == 0, report.message()
    assert len(chunk_layout(path)) > 3, "small chunk_size must split the log into several chunks"

    info = summary(path)
    assert info.profile == "ros2" and info.library.startswith("turbswim_ros/")
    assert {t: (s.type_name, s.message_count) for t, s in info.topics.items()} == {
        "/chatter": (STRING, 100), "/point": (POINT, 100), "/stamp": (HEADER, 100)}, \
        "summary counts per topic must equal the messages written"
    assert (info.start_ns, info.end_ns) == (written[0][2], written[-1][2])
    assert info.schemas[POINT] == schema_text(POINT), "one ros2msg schema per type, as built"
    qos = yaml.safe_load(info.topics["/chatter"].offered_qos_profiles)
    assert qos[0]["durability"] == "transient_local" and qos[0]["depth"] == 7 \
        and list(qos[0]) == ["history", "depth", "reliability", "durability", "deadline", "lifespan",
                             "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"], \
        "offered_qos_profiles must be a YAML list of profiles with rosbag2's keys"
    bag = yaml.safe_load(info.metadata["rosbag2"]["serialized_metadata"])["rosbag2_bagfile_information"]
    assert bag["message_count"] == 300 and bag["storage_identifier"] == "mcap"
    assert read_parameters(path) == {"learner": {"swim_speed": 0.5, "label": "0.5", "n": 64,
                                                 "epsilon": [0.0, 0.1], "adversarial": True}}, \
        "node parameters must round-trip with their types"
    assert info.attachments == [("run.yaml", "application/yaml", 8)]
    with McapLog(path) as log:
        assert log.attachment("run.yaml") == b"seed: 3\n"
    assert summary(path, verify=True).topics["/stamp"].message_count == 100


def test_stock_mcap_reader_with_ros2_decoder_reads_the_log(tmp_path):
    path = tmp_path / "run.mcap"
    written = write_log(path, 90)
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        got = [(c.topic, s.name, s.encoding, c.message_encoding, m.data, d)
               for s, c, m, d in reader.iter_decoded_messages(log_time_order=False)]
        channel = next(c for c in reader.get_summary().channels.values() if c.topic == "/stamp")
    assert header.profile == "ros2"
    assert [(g[0], g[1], g[4]) for g in got] == [(w[0], w[1], w[4]) for w in written]
    assert {(g[2], g[3]) for g in got} == {("ros2msg", "cdr")}, "schema ros2msg, messages cdr"
    assert channel.metadata["topic_type_hash"].startswith("RIHS01_"), \
        "rosbag2 stores the type description hash of installed types"
    for g, w in zip(got, written):
        assert_decoded_equals(g[5], w[5], g[0])


def test_topic_and_time_filters(tmp_path):
    path = tmp_path / "run.mcap"
    written = write_log(path, 120)
    lo, hi = written[30][2], written[60][2]
    got = list(read_messages(path, topics=["/point"], start_ns=lo, end_ns=hi, decode=False))
    expected = [w[:5] for w in written if w[0] == "/point" and lo <= w[2] <= hi]
    assert [g[:5] for g in got] == expected and all(g.decoded is None for g in got), \
        "filters keep exactly the chosen topics within [start, end] log time"


def test_logger_rejects_bad_use(tmp_path):
    with pytest.raises(ParameterError, match="mcap_chunk_size"):
        McapLogger(tmp_path / "a.mcap", chunk_size=10)
    with pytest.raises(ParameterError, match="mcap_compression"):
        McapLogger(tmp_path / "b.mcap", compression="gzip")
    path = tmp_path / "c.mcap"
    with McapLogger(path, finish_at_exit=False) as log:
        log.write("/t", STRING, cdr(STRING, {"data": "a"}), 10)
        with pytest.raises(ValueError, match="has one type"):
            log.write("/t", POINT, cdr(POINT, {"x": 1.0, "y": 0.0, "z": 0.0}), 11)
        with pytest.raises(ValueError, match="outside"):
            log.write("/t", STRING, cdr(STRING, {"data": "b"}), -1)
    log.finish()                                              # idempotent
    log.write("/t", STRING, cdr(STRING, {"data": "late"}), 12)
    assert log.dropped_after_finish == 1, "writes after finish are counted, not stored"
    assert [m.decoded.data for m in read_messages(path)] == ["a"]
    with pytest.raises(FileExistsError):
        McapLogger(path)


# ---------------------------------------------------------------------------- damaged files
def test_truncated_file_yields_the_messages_of_complete_chunks(tmp_path):
    path = tmp_path / "run.mcap"
    written = write_log(path, 600, chunk_size=1500)
    data = path.read_bytes()
    layout = chunk_layout(path)
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)   # from the Footer
    data_end = layout[-1][1]
    cuts = [layout[0][0] + 5, (layout[2][0] + layout[2][1]) // 2, layout[4][0],
            (layout[-2][0] + layout[-2][1]) // 2, summary_start + 20, len(data) - 1]
    for cut in cuts:
        cut_path = tmp_path / f"cut_{cut}.mcap"
        cut_path.write_bytes(data[:cut])
        report = RecoveryReport(str(cut_path), 0)
        got = list(read_messages(cut_path, report=report))
        complete = sum(count for start, end, count in layout if end <= cut)
        assert len(got) >= complete, f"cut at {cut}: every complete chunk must be recovered"
        assert [g[:5] for g in got] == [w[:5] for w in written[:len(got)]], \
            f"cut at {cut}: recovered messages must be the written ones, in order, bytes identical"
        if cut < data_end:
            at_boundary = cut == layout[4][0]          # between records, as a SIGKILL leaves it
            assert len(got) == complete and not report.ok and not report.data_complete, report.message()
            assert (report.truncated_at is None) == at_boundary \
                and ("cut at byte" in report.message()) != at_boundary \
                and "did not finish" in report.message(), f"cut at {cut}: {report.message()}"
            assert report.last_good_log_time_ns == (got[-1].log_time_ns if got else None)
        else:
            assert len(got) == len(written) and report.ok and not report.finished, \
                f"a cut inside the summary loses no message: {report.message()}"
        assert "\n" not in report.message(), "the recovery message is one line"


def test_flipped_byte_in_a_chunk_skips_that_chunk_only(tmp_path):
    path = tmp_path / "run.mcap"
    written = write_log(path, 400, chunk_size=1500)
    layout = chunk_layout(path)
    start, end, lost = layout[3]
    for where, name in [((start + end) // 2, "data"), (start + 8, "length")]:
        damaged = bytearray(path.read_bytes())
        damaged[where] ^= 0x40
        bad = tmp_path / f"flip_{name}.mcap"
        bad.write_bytes(bytes(damaged))
        report = RecoveryReport(str(bad), 0)
        got = list(read_messages(bad, report=report))
        before = sum(c for _, _, c in layout[:3])
        expected = written[:before] + written[before + lost:]
        assert [g[:5] for g in got] == [w[:5] for w in expected], \
            f"flipped {name} byte: all other chunks must read back unchanged"
        assert len(report.damaged) == 1 and report.messages_lost == lost, report.message()
        assert report.damaged[0].offset == start, "the report must locate the damaged chunk"


def test_random_bytes_and_empty_files_are_not_mcap(tmp_path):
    noise = tmp_path / "noise.mcap"
    noise.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(NotMcapError, match="not an MCAP file"):
        list(read_messages(noise))
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(McapError, match="not an MCAP file"):
        summary(empty)


def _foreign_file(path: Path, profile: str, library: str, schema_name: str) -> None:
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile=profile, library=library)
        schema = writer.register_schema(schema_name, "ros2msg", schema_text(STRING).encode())
        channel = writer.register_channel("/x", "cdr", schema)
        writer.add_message(channel, 1, cdr(STRING, {"data": "x"}), 1)
        writer.finish()


def test_files_not_from_this_package_are_refused(tmp_path):
    empty_profile = tmp_path / "plain.mcap"
    _foreign_file(empty_profile, "", "some-tool", STRING)
    with pytest.raises(ForeignMcapError, match="profile is '', not 'ros2'"):
        list(read_messages(empty_profile))
    other = tmp_path / "other.mcap"
    _foreign_file(other, "ros2", "rosbag2", STRING)
    with pytest.raises(ForeignMcapError, match="not from turbswim_ros"):
        summary(other)
    assert [m.decoded.data for m in read_messages(other, require_package=False)] == ["x"]
    ours = tmp_path / "recorded.mcap"
    _foreign_file(ours, "ros2", "rosbag2", "turbswim_ros/msg/Probe")
    assert summary(ours, verify=True).message_count == 1, \
        "a ROS 2 bag of turbswim_ros topics is accepted by its schemas"
    with pytest.raises(ForeignMcapError):
        check_ros2_profile("ros1", "turbswim_ros/0.1.0")


def test_signal_during_a_write_finishes_the_file_after_that_write(tmp_path):
    path = tmp_path / "run.mcap"
    log = McapLogger(path, finish_at_exit=False)
    # Ctrl-C's default action, even when the test runner was started with SIGINT ignored (nohup, &)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    restore = install_finish_on_signals(log, [signal.SIGINT])
    try:
        log.write("/t", STRING, cdr(STRING, {"data": "first"}), 1)
        original = log._writer.add_message

        def add_message_interrupted(*args, **kwargs):
            signal.raise_signal(signal.SIGINT)        # the handler runs in here, mid-write
            assert not log.finished, "the handler must not finish the file inside a write"
            return original(*args, **kwargs)

        log._writer.add_message = add_message_interrupted
        with pytest.raises(KeyboardInterrupt):
            log.write("/t", STRING, cdr(STRING, {"data": "second"}), 2)
    finally:
        restore()
        signal.signal(signal.SIGINT, previous)
    assert log.finished
    assert [m.decoded.data for m in read_messages(path)] == ["first", "second"]
    assert recover(path).ok


def test_an_ignored_signal_stays_ignored_and_the_log_open(tmp_path):
    """Under nohup or in a background job SIGINT is ignored: it must neither stop the program nor
    close its log (messages written afterwards would be dropped)."""
    log = McapLogger(tmp_path / "run.mcap", finish_at_exit=False)
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        restore = install_finish_on_signals(log, [signal.SIGINT])
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
        signal.raise_signal(signal.SIGINT)
        log.write("/t", STRING, cdr(STRING, {"data": "after"}), 1)
        assert not log.finished, "an ignored SIGINT must not finish the log"
        restore()
    finally:
        signal.signal(signal.SIGINT, previous)
    log.finish()
    assert [m.decoded.data for m in read_messages(tmp_path / "run.mcap")] == ["after"]


# ---------------------------------------------------------------------------- killed writers
WRITER = textwrap.dedent("""
    import signal, sys, time
    signal.signal(signal.SIGINT, signal.default_int_handler)   # as in a terminal, even if started ignoring it
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String, Header
    from geometry_msgs.msg import Point
    from turbswim_ros.io import McapLogger, install_finish_on_signals

    log = McapLogger(sys.argv[1], chunk_size=4096, flush_interval=0.05)
    install_finish_on_signals(log)
    i = 0
    try:
        while True:
            for _ in range(30):
                kind = i % 3
                if kind == 0:
                    msg, topic, name = String(data=f"message {i}"), "/chatter", "std_msgs/msg/String"
                elif kind == 1:
                    msg, topic, name = Point(x=float(i), y=-0.5 * i, z=2.0), "/point", "geometry_msgs/msg/Point"
                else:
                    msg, topic, name = Header(frame_id=f"f{i}"), "/stamp", "std_msgs/msg/Header"
                    msg.stamp.sec, msg.stamp.nanosec = i, 1000 * i
                log.write(topic, name, serialize_message(msg), 1000 * i + 1)
                i += 1
            log.flush()
            print("flushed", i, flush=True)
            time.sleep(0.005)
    except KeyboardInterrupt:
        print("finished", log.message_count, flush=True)
        raise
""")


def _expected_field(i: int, decoded) -> bool:
    kind = i % 3
    if kind == 0:
        return decoded.data == f"message {i}"
    if kind == 1:
        return (decoded.x, decoded.y, decoded.z) == (float(i), -0.5 * i, 2.0)
    return (decoded.stamp.sec, decoded.stamp.nanosec, decoded.frame_id) == (i, 1000 * i, f"f{i}")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL],
                         ids=["SIGINT", "SIGTERM", "SIGKILL"])
def test_killed_writer_leaves_a_file_whose_complete_chunks_decode(tmp_path, signum):
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    path = tmp_path / "run.mcap"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, str(script), str(path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    flushed = 0
    deadline = time.monotonic() + 30
    try:
        while flushed < 300 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            flushed = int(line.split()[1])
        assert flushed >= 300, f"writer did not start: {proc.stderr.read()}"
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signum, f"the writer must die of its signal: {proc.returncode} {err}"
    report = RecoveryReport(str(path), 0)
    got = list(read_messages(path, report=report))
    assert len(got) >= flushed, "every chunk flushed before the signal must be recovered"
    fast = list(read_messages(path, decode="numpy"))
    for i, (message, quick) in enumerate(zip(got, fast, strict=True)):
        assert message.log_time_ns == 1000 * i + 1 and _expected_field(i, message.decoded), \
            f"message {i}: rclpy's wire bytes must decode from the stored schema alone"
        assert _expected_field(i, quick.decoded), f"message {i}: numpy decoding of rclpy's bytes"
    if signum == signal.SIGKILL:
        assert not report.finished and report.truncated_at is None, \
            f"a SIGKILL leaves whole chunks but no summary: {report.message()}"
    else:
        assert report.ok and report.finished and len(got) == report.messages_expected, \
            f"the signal handler must finish the file with every message: {report.message()}"
        if signum == signal.SIGINT:        # KeyboardInterrupt reached the writer's own code
            assert f"finished {len(got)}" in out, "SIGINT must raise KeyboardInterrupt after finishing"


def test_io_package_never_imports_rclpy():
    for source in (REPO / "turbswim_ros" / "io").glob("*.py"):
        tree = ast.parse(source.read_text())
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n == "rclpy" or n.startswith("rclpy.") for n in names), \
                f"{source.name} imports rclpy: the io layer must stay ROS-free"
    probe = subprocess.run(
        [sys.executable, "-c", "import sys, turbswim_ros.io, turbswim_ros.io.mcap_read; "
         "print('rclpy' in sys.modules)"], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert probe.stdout.strip() == "False", f"importing turbswim_ros.io loaded rclpy: {probe.stderr}"


def test_offered_qos_from_an_rclpy_like_profile_uses_rosbag2_spelling():
    from enum import Enum
    from types import SimpleNamespace

    from turbswim_ros.io import offered_qos_profiles_yaml

    Policy = Enum("Policy", "KEEP_ALL BEST_EFFORT TRANSIENT_LOCAL MANUAL_BY_TOPIC")
    profile = SimpleNamespace(history=Policy.KEEP_ALL, depth=0, reliability=Policy.BEST_EFFORT,
                              durability=Policy.TRANSIENT_LOCAL, liveliness=Policy.MANUAL_BY_TOPIC,
                              deadline=SimpleNamespace(nanoseconds=1_500_000_000),
                              lifespan=SimpleNamespace(nanoseconds=0))
    endpoint = SimpleNamespace(qos_profile=profile)        # as get_publishers_info_by_topic gives
    (parsed,) = yaml.safe_load(offered_qos_profiles_yaml([endpoint]))
    assert (parsed["history"], parsed["reliability"], parsed["durability"], parsed["liveliness"]) == \
        ("keep_all", "best_effort", "transient_local", "manual_by_topic"), "policies as rmw strings"
    assert parsed["deadline"] == {"sec": 1, "nsec": 500_000_000}
    assert parsed["lifespan"] == {"sec": 9223372036, "nsec": 854775807}, \
        "an unspecified duration is recorded as rmw's infinite, as rosbag2 shows it"
