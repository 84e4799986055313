"""Every reader decodes every message of every log, and no logged byte is left uninitialised.

Laws checked, on a graph log with every topic (2 shards, an external naive
controller, sample traffic, snapshots, swimmer states, diagnostics and
/clock all logged) and on an engine log of the same problem:

- ``rosbags`` (AnyReader, its types taken from the ``.msg`` definitions the
  log carries), ``mcap-ros2-support`` (``mcap_ros2.decoder``) and the
  project's reader (``turbswim_ros.io.mcap_read``) each decode every message,
  and each sees the count the log's summary announces;
- every logged payload is exactly what the project's CDR encoder writes for
  the decoded message, followed by at most 3 zero bytes: alignment padding is
  zero (no process memory leaks into shared files) and nothing trails the
  message (``rosbags`` refuses more than 3 trailing bytes).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from test_graph import GRAPH_TIMEOUT_S, launch_command, write_config

from turbswim_ros import topics

STEPS = 120
INTERVAL = 20


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    """A graph log with every topic and an engine log of the same problem."""
    import subprocess

    env_script = Path(__file__).resolve().parent.parent / "tools" / "env.sh"
    folder = tmp_path_factory.mktemp("logs")
    graph = {"max_steps": STEPS, "progress_interval": 60, "swimmer_states_interval": INTERVAL,
             "snapshot_interval": INTERVAL, "log_samples_interval": INTERVAL, "log_clock_interval": 1,
             "log_q_interval": INTERVAL, "status_interval": INTERVAL}
    config = write_config(folder, {"run": {"diagnostics_interval": INTERVAL}}, graph)
    command = launch_command(config, folder / "runs", "all", "--shards", "2", "--controller", "external",
                             "--external-controller", "naive_controller")
    result = subprocess.run([str(env_script), *command],
                            cwd=folder, capture_output=True, text=True, timeout=GRAPH_TIMEOUT_S)
    assert result.returncode == 0, f"the graph failed:\n{result.stdout[-4000:]}\n{result.stderr[-2000:]}"

    from test_graph import BASE

    from turbswim_ros.core.engine import Engine
    from turbswim_ros.io.engine_log import EngineRecorder

    engine_config = {key: dict(value) for key, value in BASE.items()}
    engine_config["run"]["diagnostics_interval"] = INTERVAL
    engine_config["graph"] = graph
    engine_log = folder / "engine.mcap"
    with EngineRecorder(engine_log, Engine(engine_config)) as recorder:
        recorder.run(steps=STEPS)
    return {"graph": folder / "runs" / "all" / "graph.mcap", "engine": engine_log}


def announced_counts(path: Path) -> dict[str, int]:
    """Messages per topic as the log's summary section announces them."""
    from mcap.reader import make_reader

    with open(path, "rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None and summary.statistics is not None, f"{path.name}: no summary section"
    channels = {cid: channel.topic for cid, channel in summary.channels.items()}
    return {channels[cid]: count for cid, count in summary.statistics.channel_message_counts.items()}


@pytest.mark.parametrize("which", ["graph", "engine"])
def test_the_logs_hold_every_topic(logs, which):
    counts = announced_counts(logs[which])
    wanted = {topics.STATE_CHANGES, topics.ARRIVALS, topics.Q_MATRIX, topics.PARAMETERS, topics.CLOCK,
              topics.FLOW_DIAGNOSTICS, topics.FLOW_REFERENCE, topics.VORTICITY_SNAPSHOT,
              topics.SWIMMER_STATES, topics.SHARD_STATUS}
    if which == "graph":
        wanted |= {topics.SAMPLE_REQUESTS, topics.flow_samples(0), topics.flow_samples(1),
                   topics.control_observation(0), topics.control_action(1)}
    missing = sorted(t for t in wanted if not counts.get(t))
    assert not missing, f"{which} log: topics without messages {missing} (the test must cover every type)"


@pytest.mark.parametrize("which", ["graph", "engine"])
def test_rosbags_decodes_every_message(logs, which):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    counts: dict[str, int] = {}
    with AnyReader([logs[which]], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    assert counts == announced_counts(logs[which]), f"rosbags decoded {counts} of the {which} log"


@pytest.mark.parametrize("which", ["graph", "engine"])
def test_mcap_ros2_support_decodes_every_message(logs, which):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts: dict[str, int] = {}
    with open(logs[which], "rb") as handle:
        for _, channel, _, _ in make_reader(handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts == announced_counts(logs[which]), f"mcap_ros2 decoded {counts} of the {which} log"


@pytest.mark.parametrize("which", ["graph", "engine"])
def test_the_project_reader_decodes_every_message(logs, which):
    from turbswim_ros.io.mcap_read import read_messages

    counts: dict[str, int] = {}
    for message in read_messages(logs[which]):
        assert message.decoded is not None, f"{message.topic}: not decoded"
        counts[message.topic] = counts.get(message.topic, 0) + 1
    assert counts == announced_counts(logs[which]), f"mcap_read decoded {counts} of the {which} log"


@pytest.mark.parametrize("which", ["graph", "engine"])
def test_no_logged_message_holds_uninitialised_bytes(logs, which):
    """Re-encoded, each message gives its logged bytes; the rest may only be < 4 zero bytes."""
    from turbswim_ros.io.cdr import NumpyCdrDecoder, NumpyCdrEncoder
    from turbswim_ros.io.mcap_read import read_messages
    from turbswim_ros.io.msg_schema import schema_text, type_name_from_short

    encoders: dict[str, NumpyCdrEncoder] = {}
    bad: dict[str, str] = {}
    for message in read_messages(logs[which], decode=NumpyCdrDecoder):
        full = type_name_from_short(message.type_name)
        encoder = encoders.setdefault(full, NumpyCdrEncoder(full, schema_text(full)))
        again, raw = encoder(message.decoded), bytes(message.cdr_bytes)
        tail = raw[len(again):]
        if raw[:len(again)] != again and message.topic not in bad:
            where = [i for i in range(min(len(raw), len(again))) if raw[i] != again[i]]
            bad[message.topic] = (f"bytes {where[:8]} differ from the re-encoded message "
                                  f"(padding not zeroed: {raw[where[0]:where[-1] + 1].hex()})")
        elif (len(tail) > 3 or any(tail)) and message.topic not in bad:
            bad[message.topic] = f"{len(tail)} trailing byte(s) {tail[:16].hex()} after the message"
    assert not bad, f"{which} log: messages with uninitialised or trailing bytes: {bad}"
