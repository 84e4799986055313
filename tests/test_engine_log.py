"""The in-process engine's MCAP log: the graph's topics, types and encodings, lossless, on simulation time.

A short 2D engine run (32² flow, 200 smart + 200 naive swimmers, 300
iterations, ε = 0.1 so that Q moves) is recorded with
:class:`turbswim_ros.io.engine_log.EngineRecorder`. The file must give back
exactly the engine's arrival log and every Q matrix, decode with
``mcap-ros2-support`` alone, carry the ROS 2 profile, stamp every message with
its simulation time, and recording must not change the run. No rclpy here.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from turbswim_ros import topics
from turbswim_ros.core.engine import Engine
from turbswim_ros.io import read_parameters, summary
from turbswim_ros.io.engine_log import ENGINE_TOPICS, EngineRecorder, resolved_parameters
from turbswim_ros.io.records import (NO_STATE, arrivals_record, clock_record, flow_diagnostics_record,
                                     nanoseconds_from_stamp, parameters_from_record, parameters_record,
                                     plain, q_matrix_record, stamp_from_time, state_changes_record,
                                     swimmer_states_record, vorticity_snapshot_record)

REPO = Path(__file__).resolve().parents[1]
STEPS = 300
DECIMATION = 2
GRAPH = {"snapshot_interval": 50, "swimmer_states_interval": 10, "log_clock_interval": 10,
         "snapshot_decimation": DECIMATION, "status_interval": 100}


def run_config() -> dict:
    return {
        "run": {"seed": 11, "diagnostics_interval": 20},
        "flow": {"dimension": 2, "n": 32, "dt_max": 0.02},
        "swimmers": {"num_swimmers": 200, "release_distance": 0.15, "target_radius": 0.04},
        "learning": {"epsilon": 0.1, "learning_rate": 0.1},
        "graph": dict(GRAPH),
    }


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The recorded run: path, engine at the end, and Q after every iteration that updated it."""
    path = tmp_path_factory.mktemp("engine_log") / "run.mcap"
    engine = Engine(run_config())
    q_initial = engine.learner.q.copy()
    shard = engine.shards[0]
    start = {"time": engine.flow.time, "vorticity": engine.flow.vorticity().copy(),
             "diagnostics": engine.flow.diagnostics(), "dt": engine.flow.cfl_dt(),
             "position": np.concatenate([p.position for p in shard.populations]),
             "state": shard.state.copy()}
    q_after: list[tuple[int, np.ndarray, object]] = []
    with EngineRecorder(path, engine, chunk_size=1 << 14) as recorder:
        for i in range(STEPS):
            record = engine.step()
            recorder.record(record, final=i == STEPS - 1)
            if len(record.applied):
                q_after.append((record.step, engine.learner.q.copy(), record.applied))
    return {"path": path, "engine": engine, "q_initial": q_initial, "q_after": q_after,
            "counts": recorder.counts, "start": start}


def decoded(path: Path, topic: str | None = None) -> list[tuple[str, object, object]]:
    """(topic, mcap message, decoded ROS message) with the mcap and mcap-ros2-support libraries only."""
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        return [(channel.topic, message, ros_msg) for _, channel, message, ros_msg in
                reader.iter_decoded_messages(topics=None if topic is None else [topic])]


def msg_fields(name: str) -> list[str]:
    """Field names of ``msg/<name>.msg`` (constants and comments skipped)."""
    out = []
    for line in (REPO / "msg" / f"{name}.msg").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line and "=" not in line:
            out.append(line.split()[1])
    return out


def test_arrivals_in_the_file_are_the_engine_arrival_log_exactly(recorded):
    engine = recorded["engine"]
    messages = [m for _, _, m in decoded(recorded["path"], topics.ARRIVALS)]
    assert len(engine.arrivals) > 50, "the test run must produce arrivals to compare"
    got = {
        "swimmer_id": np.concatenate([np.asarray(m.swimmer_id, np.uint64) for m in messages]),
        "population": np.concatenate([np.frombuffer(m.population, np.uint8) for m in messages]),
        "release_time": np.concatenate([np.asarray(m.release_time, np.float64) for m in messages]),
        "arrival_time": np.concatenate([np.asarray(m.arrival_time, np.float64) for m in messages]),
    }
    want = engine.arrivals.to_arrays()
    for name in want:
        np.testing.assert_array_equal(got[name], want[name].astype(got[name].dtype),
                                      err_msg=f"arrival column {name}: the log must hold every arrival "
                                      "bit for bit, in the engine's order")
    for m in messages:
        assert np.all(np.asarray(m.arrival_time) == m.time), \
            "an Arrivals message holds the arrivals detected at its own iteration time"


def test_q_messages_reproduce_every_q_matrix_of_the_learner(recorded):
    engine, q_after = recorded["engine"], recorded["q_after"]
    messages = [m for _, _, m in decoded(recorded["path"], topics.Q_MATRIX)]
    assert len(messages) == 1 + len(q_after), \
        "one QMatrix at start plus one per iteration that applied an update"
    first = messages[0]
    assert first.version == 0 and len(first.updated_swimmer) == 0, "the first QMatrix is version 0, no update"
    np.testing.assert_array_equal(np.reshape(first.values, (first.num_states, first.num_actions)),
                                  recorded["q_initial"], err_msg="the initial Q matrix must be logged")
    assert not np.all(q_after[-1][1] == recorded["q_initial"]), "ε = 0.1 must make Q move in the test run"
    for msg, (step, q, applied) in zip(messages[1:], q_after):
        assert msg.step == step, "QMatrix.step is the iteration whose update it carries"
        np.testing.assert_array_equal(np.reshape(msg.values, q.shape), q,
                                      err_msg=f"QMatrix at step {step} differs from the learner's Q")
        np.testing.assert_array_equal(np.asarray(msg.updated_state), applied.state,
                                      err_msg="updated_state must name the updated entries")
        np.testing.assert_array_equal(np.asarray(msg.updated_reward), applied.reward,
                                      err_msg="updated_reward must be the rewards used")
    versions = [m.version for m in messages]
    assert versions == sorted(set(versions)), "versions increase strictly"
    np.testing.assert_array_equal(np.reshape(messages[-1].values, engine.learner.q.shape), engine.learner.q,
                                  err_msg="the last QMatrix is the learner's final Q")
    assert list(first.state_labels) == engine.state_space.state_labels
    assert list(first.action_labels) == engine.state_space.action_labels


def test_file_is_a_ros2_profile_mcap_that_mcap_ros2_decodes_alone(recorded):
    path = recorded["path"]
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        header = reader.get_header()
        info = reader.get_summary()
    assert header.profile == "ros2", "the ROS 2 profile, as rosbag2 and the node graph write it"
    assert header.library.startswith("turbswim_ros/"), "the io layer's library string identifies our logs"
    assert {c.message_encoding for c in info.channels.values()} == {"cdr"}
    assert {s.encoding for s in info.schemas.values()} == {"ros2msg"}
    channel_types = {c.topic: info.schemas[c.schema_id].name for c in info.channels.values()}
    assert set(channel_types) == set(ENGINE_TOPICS)
    for topic, type_name in channel_types.items():
        assert type_name == topics.type_of(topic), f"{topic} must carry its type from topics.py"
    everything = decoded(path)
    assert len(everything) == info.statistics.message_count == sum(recorded["counts"].values()), \
        "every message decodes from the file's schemas alone"
    for topic in ENGINE_TOPICS:
        assert recorded["counts"][topic] > 0, f"the engine run writes {topic}"


def test_every_timestamp_is_the_simulation_time(recorded):
    everything = decoded(recorded["path"])
    log_times = [message.log_time for _, message, _ in everything]
    assert log_times == sorted(log_times), "messages are written in simulation-time order"
    for topic, message, ros_msg in everything:
        assert message.publish_time == message.log_time, "publish_time = log_time = simulation time"
        if topic == topics.CLOCK:
            assert nanoseconds_from_stamp(ros_msg.clock) == message.log_time
        elif topic != topics.PARAMETERS:
            assert nanoseconds_from_stamp(ros_msg.header.stamp) == message.log_time, \
                f"{topic}: the MCAP time is the header stamp"
            assert ros_msg.header.frame_id == ""
            if hasattr(ros_msg, "time"):
                assert abs(message.log_time * 1e-9 - ros_msg.time) <= 1e-9, \
                    f"{topic}: the stamp is the message's simulation time to 1 ns"
    clock = [message.log_time for topic, message, _ in everything if topic == topics.CLOCK]
    step_times = {m.step: message.log_time for topic, message, m in everything if topic == topics.STATE_CHANGES}
    end = nanoseconds_from_stamp({"sec": 0, "nanosec": 0}) + round(recorded["engine"].flow.time * 1e9)
    assert clock[:-1] == [step_times[n] for n in range(0, STEPS, GRAPH["log_clock_interval"])], \
        "/clock: the time t_n of every log_clock_interval-th iteration n < N (the logging policy)"
    assert abs(clock[-1] - end) <= 1 and clock[-1] == log_times[-1], "a last /clock at the end t_N"


def test_state_changes_announce_the_arrivals_and_the_final_iteration(recorded):
    changes = [m for _, _, m in decoded(recorded["path"], topics.STATE_CHANGES)]
    arrivals = {(m.step, m.shard_id): len(m.swimmer_id)
                for _, _, m in decoded(recorded["path"], topics.ARRIVALS)}
    announced = {(m.step, m.shard_id): m.num_arrivals for m in changes if m.num_arrivals}
    assert announced == arrivals, "StateChanges.num_arrivals counts the Arrivals of its (step, shard)"
    assert [m.final for m in changes] == [False] * (len(changes) - 1) + [True], \
        "only the last iteration's StateChanges is final"
    assert changes[-1].step == STEPS - 1


@pytest.mark.parametrize("time, sec, nanosec", [
    (0.0, 0, 0), (1.5, 1, 500_000_000), (2.25e-9, 0, 2), (3.0000000004, 3, 0),
    (1.9999999999, 1, 999_999_999), (7.999999999999917, 7, 999_999_999)])
def test_stamp_is_floor_seconds_and_rounded_clipped_nanoseconds(time, sec, nanosec):
    assert stamp_from_time(time) == {"sec": sec, "nanosec": nanosec}, \
        "sec = floor(t), nanosec = round((t − sec)·1e9) clipped below 1e9"


def test_negative_or_nonfinite_time_is_not_a_stamp():
    for bad in (-1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="simulation time"):
            stamp_from_time(bad)


def test_records_carry_exactly_the_msg_fields(recorded):
    engine = recorded["engine"]
    shard, flow, space = engine.shards[0], engine.flow, engine.state_space
    step, _, applied = recorded["q_after"][-1]
    from turbswim_ros.core.qlearning import StateChanges
    from turbswim_ros.core.shard import Arrivals

    changes = StateChanges(step, swimmer_id=[3, 5], previous_state=[1, 2], action=[0, 1],
                           next_state=[4, -1], reward=[0.1, 0.2], terminal=[False, True])
    arrivals = Arrivals(np.array([5], np.uint64), np.array([0], np.uint8), np.array([0.5]), np.array([1.0]))
    diag = {**flow.diagnostics(), "dt": flow.cfl_dt()}
    k, E = flow.spectrum()
    records = {
        "StateChanges": state_changes_record(changes, 1.0),
        "Arrivals": arrivals_record(arrivals, step, 1.0, 0),
        "QMatrix": q_matrix_record(engine.learner, step, applied, space.state_labels, space.action_labels,
                                   time=1.0),
        "FlowDiagnostics": flow_diagnostics_record(diag, k, E, engine.step_index),
        "VorticitySnapshot": vorticity_snapshot_record(flow, engine.step_index, 2),
        "SwimmerStates": swimmer_states_record(shard, engine.step_index, flow.time),
    }
    for name, record in records.items():
        assert list(record) == msg_fields(name), f"{name}: record keys must be the .msg fields, in order"
        assert list(record["header"]) == ["stamp", "frame_id"]
    assert records["StateChanges"]["next_state"].tolist() == [4, NO_STATE], \
        "a terminal change has no next state: NO_STATE in the uint16 field"
    assert list(clock_record(1.0)) == ["clock"]
    assert list(parameters_record("x", {"a": 1})) == ["data"]
    dtypes = {"swimmer_id": np.uint64, "population": np.uint8, "state": np.uint16, "position": np.float64}
    for field_name, dtype in dtypes.items():
        assert records["SwimmerStates"][field_name].dtype == dtype, f"{field_name} must be {dtype}"
    assert records["VorticitySnapshot"]["data"].dtype == np.float32


def test_parameters_are_metadata_and_a_topic_and_equal_the_resolved_ones(recorded):
    engine = recorded["engine"]
    want = plain(resolved_parameters(engine))
    from_metadata = read_parameters(recorded["path"])
    on_topic: dict = {}
    for _, _, msg in decoded(recorded["path"], topics.PARAMETERS):
        document = yaml.safe_load(msg.data)
        assert set(document) == {next(iter(document))} and "ros__parameters" in next(iter(document.values())), \
            "the topic carries ROS 2 parameter-file YAML: {node: {ros__parameters: ...}}"
        on_topic.update(parameters_from_record(msg.data))
    assert on_topic == want, "the PARAMETERS topic holds every resolved parameter"
    assert from_metadata == want, "the parameters/<node> Metadata records hold every resolved parameter"
    assert want["reference_statistics"]["tau_omega"] == engine.tau_omega


def test_first_records_are_the_engine_state_at_the_start(recorded):
    start, engine = recorded["start"], recorded["engine"]
    states = [m for _, _, m in decoded(recorded["path"], topics.SWIMMER_STATES)]
    assert [m.step for m in states] == list(range(0, STEPS, GRAPH["swimmer_states_interval"])), \
        "swimmer states of every swimmer_states_interval-th iteration (the logging policy)"
    first, shard = states[0], engine.shards[0]
    assert first.step == 0 and first.time == start["time"]
    population = np.frombuffer(first.population, np.uint8)
    np.testing.assert_array_equal(np.bincount(population), [shard.num_local] * 3,
                                  err_msg="masters, slaves and naive swimmers are all logged")
    np.testing.assert_array_equal(np.reshape(first.position, (-1, 2)), start["position"],
                                  err_msg="logged positions are the swimmers' positions X_n")
    np.testing.assert_array_equal(np.asarray(first.state[:shard.num_local]),
                                  np.where(start["state"] < 0, NO_STATE, start["state"]))
    snapshots = [m for _, _, m in decoded(recorded["path"], topics.VORTICITY_SNAPSHOT)]
    assert [m.step for m in snapshots] == list(range(0, STEPS, GRAPH["snapshot_interval"]))
    snapshot = snapshots[0]
    assert snapshot.decimation == DECIMATION and snapshot.slice == "full"
    field = np.reshape(np.asarray(snapshot.data, np.float32), tuple(snapshot.shape))
    np.testing.assert_array_equal(field, start["vorticity"][::DECIMATION, ::DECIMATION].astype(np.float32),
                                  err_msg="the snapshot is the decimated ω field, axis order (x, y)")
    diagnostics = [m for _, _, m in decoded(recorded["path"], topics.FLOW_DIAGNOSTICS)]
    assert [m.step for m in diagnostics] == list(range(0, STEPS, 20)), "every run.diagnostics_interval"
    diag = diagnostics[0]
    for key in ("energy", "u_rms", "omega_rms", "reynolds_lambda"):
        assert getattr(diag, key) == start["diagnostics"][key], f"logged {key} is the flow's diagnostic"
    assert diag.dt == start["dt"], "FlowDiagnostics.dt is the step the flow takes next"
    assert abs(sum(diag.energy_spectrum) - diag.energy) <= 1e-12 * diag.energy, "Σ_k E(k) = energy"
    status = [m for _, _, m in decoded(recorded["path"], topics.SHARD_STATUS)]
    assert [m.step for m in status] == [99, 199, 299], "shard status every status_interval and at the end"
    changes = [m for _, _, m in decoded(recorded["path"], topics.STATE_CHANGES)]
    assert status[-1].state_changes == sum(len(m.swimmer_id) for m in changes), \
        "the status counts every state change the shard reported"


def test_recording_does_not_change_the_run(recorded):
    twin = Engine(run_config())
    twin.run(steps=STEPS)
    engine = recorded["engine"]
    for name, column in engine.arrivals.to_arrays().items():
        np.testing.assert_array_equal(twin.arrivals.to_arrays()[name], column,
                                      err_msg=f"recording changed the run ({name} of the arrivals)")
    np.testing.assert_array_equal(twin.learner.q, engine.learner.q, err_msg="recording changed Q")


def test_the_finished_file_reads_back_complete(recorded):
    info = summary(recorded["path"], verify=True)
    assert info.recovery.ok and info.recovery.finished, info.recovery.message()
    assert {name: t.message_count for name, t in info.topics.items()} == recorded["counts"]


def test_invalid_interval_is_rejected_and_zero_switches_a_record_off(tmp_path):
    from turbswim_ros.core.params import ParameterError

    with pytest.raises(ParameterError, match="graph.snapshot_interval"):
        Engine({**run_config(), "graph": {"snapshot_interval": -1}})
    engine = Engine({**run_config(), "swimmers": {"num_swimmers": 4}, "graph": {"snapshot_interval": 0}})
    with EngineRecorder(tmp_path / "x.mcap", engine) as recorder:
        recorder.run(steps=3)
    assert recorder.counts.get(topics.VORTICITY_SNAPSHOT, 0) == 0, "snapshot_interval 0: no snapshots"


def test_train_writes_run_mcap_with_the_arrivals_of_its_run_folder(tmp_path):
    from turbswim_ros.cli import train

    config = run_config()
    config["run"].update(output=str(tmp_path), name="t")
    config["swimmers"]["num_swimmers"] = 50
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(config), encoding="utf-8")
    assert train.main(["--config", str(path), "--steps", "40", "--progress-every", "1000"]) == 0
    folder = tmp_path / "t"
    log = folder / "run.mcap"
    assert log.is_file(), "train leaves run.mcap in the run folder"
    from turbswim_ros.core.statistics import ArrivalLog

    csv = ArrivalLog.load(folder / "arrivals.csv")
    messages = [m for _, _, m in decoded(log, topics.ARRIVALS)]
    ids = np.concatenate([np.asarray(m.swimmer_id, np.uint64) for m in messages]) if messages \
        else np.zeros(0, np.uint64)
    np.testing.assert_array_equal(ids, csv.swimmer_id, err_msg="run.mcap and arrivals.csv hold the same arrivals")
    assert summary(log).recovery.ok
    assert re.match(r"turbswim_ros/", summary(log).library)


def _for_mcap_ros2(value):
    """A decoded message as the types mcap-ros2-support's own serializer takes (lists, bytes, dicts)."""
    if hasattr(value, "__dict__"):
        return {key: _for_mcap_ros2(item) for key, item in vars(value).items()}
    if isinstance(value, list):
        return [_for_mcap_ros2(item) for item in value]
    if isinstance(value, np.ndarray):
        return value.tobytes() if value.dtype == np.uint8 else value.tolist()
    return value


def test_numpy_cdr_encoder_writes_the_bytes_of_mcap_ros2s_serializer(recorded):
    """Law: every logged message, decoded and encoded again, is the same bytes with our encoder and
    with mcap-ros2-support's dynamic serializer (the reference), up to the 4-byte DDS padding."""
    from mcap_ros2._dynamic import serialize_dynamic

    from turbswim_ros.io.cdr import NumpyCdrDecoder, NumpyCdrEncoder

    seen: dict[str, int] = {}
    codecs: dict[str, tuple] = {}
    with open(recorded["path"], "rb") as handle:
        reader = make_reader(handle)
        for schema, channel, message in reader.iter_messages():
            if schema.name not in codecs:
                text = schema.data.decode()
                codecs[schema.name] = (NumpyCdrDecoder(schema.name, text), NumpyCdrEncoder(schema.name, text),
                                       serialize_dynamic(schema.name, text)[schema.name])
            decode, encode, reference = codecs[schema.name]
            if seen.get(channel.topic, 0) >= 25:
                continue
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            value = decode(message.data)
            ours, theirs = encode(value), reference(_for_mcap_ros2(value))
            assert ours == theirs, f"{channel.topic} ({schema.name}): encodings differ"
            assert message.data == ours + bytes(-len(ours) % 4), f"{channel.topic}: not the logged bytes"
    assert set(seen) == set(ENGINE_TOPICS), f"topics checked: {sorted(seen)}"


def test_numpy_cdr_encoder_refuses_values_its_field_cannot_hold():
    from turbswim_ros.io.cdr import NumpyCdrEncoder
    from turbswim_ros.io.msg_schema import schema_text

    name = "turbswim_ros/msg/StateChanges"
    encode = NumpyCdrEncoder(name, schema_text(name))
    good = {"step": 3, "previous_state": np.array([0, 11]), "action": [1, 2], "next_state": [4, 5],
            "swimmer_id": np.array([7, 8], np.uint64), "reward": [0.5, -0.25], "terminal": [False, True]}
    assert encode(good)[:4] == b"\x00\x01\x00\x00"
    with pytest.raises(ValueError, match="previous_state.*outside"):
        encode({**good, "previous_state": np.array([-1, 2])})
    with pytest.raises(ValueError, match="action.*non-integer"):
        encode({**good, "action": [0.5, 1.0]})


def test_the_study_level_keeps_what_a_study_needs_at_a_fraction_of_the_size(tmp_path):
    """graph.log_level study (#14): no per-iteration StateChanges, Q every log_q_interval iterations
    (and the first and last); the arrivals, the estimates of ⟨T⟩ and the state-change count (from the
    shards' status) are those of the full log."""
    from turbswim_ros.report.rundata import load_run
    from turbswim_ros.report.summary import summarize

    runs = {}
    for level in ("full", "study"):
        config = run_config()
        config["graph"].update(log_level=level, log_q_interval=50, swimmer_states_interval=0,
                               snapshot_interval=0)
        engine = Engine(config)
        path = tmp_path / f"{level}.mcap"
        with EngineRecorder(path, engine) as recorder:
            recorder.run(steps=STEPS)
        runs[level] = (path, load_run(path), engine)
    (full_path, full, engine), (study_path, study, _) = runs["full"], runs["study"]
    assert topics.STATE_CHANGES not in study.topic_counts and full.topic_counts[topics.STATE_CHANGES] == STEPS
    version0 = engine.learner.version - STEPS
    expected_q = {version0} | {v for v in range(version0 + 1, version0 + STEPS + 1) if v % 50 == 0} \
        | {version0 + STEPS}
    assert set(study.q_versions.tolist()) == expected_q, sorted(study.q_versions.tolist())
    assert np.array_equal(study.q_values[-1], full.q_values[-1]), "the last Q must be logged at either level"
    for column in ("swimmer_id", "population", "release_time", "arrival_time"):
        assert np.array_equal(getattr(study.arrivals, column), getattr(full.arrivals, column))
    assert study.state_changes == full.state_changes > 0 and study.q_updates is None
    a, b = summarize(full), summarize(study)
    for population in ("smart", "naive"):
        assert a["estimators"][population] == b["estimators"][population], population
        assert a[population]["mean_T"] == b[population]["mean_T"]
    assert a["counts"]["state_changes"] == b["counts"]["state_changes"]
    # here diagnostics and /clock weigh more than at the paper's population (bench/paper_point.py: ≈ 20×)
    assert study_path.stat().st_size < 0.7 * full_path.stat().st_size, (
        study_path.stat().st_size, full_path.stat().st_size)
