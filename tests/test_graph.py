"""The ROS 2 node graph (real processes, real DDS) equals the in-process engine bitwise.

Each test starts the whole graph with ``python -m turbswim_ros.cli.launch_graph``
(flow_solver, N swimmer shards, learner, optionally naive_controller, each its
own process) on a small problem (32² grid, 200 smart + 200 naive swimmers, a
few hundred iterations) and compares what the learner logged with what
:class:`turbswim_ros.core.engine.Engine` computes in one process from the same
seed. The MCAP file is read in a separate interpreter with ``mcap-ros2-support``
alone (the script asserts that rclpy was never imported), as a user without ROS
would read it.

Properties checked: the Q history (every applied update: swimmer, state,
action, reward) and the final Q are bitwise the engine's, and so are the
arrivals, for 1, 2 and 4 shards (the lockstep protocol makes the result
independent of the shard layout); an external controller answering ô = T̂
reproduces the internal naive controller's trajectories bitwise; the log has
every topic of the graph with the expected counts and schemas; a run stopped
with SIGINT leaves a file that decodes.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from processes import children, kill_and_list_survivors, orphan_traces

from turbswim_ros import topics
from turbswim_ros.core.row_threads import available_threads

STEPS = 300
NUM_SWIMMERS = 200
SEED = 7
INTERVAL = 50          # diagnostics, swimmer states, sample-traffic logging
GRAPH_TIMEOUT_S = 150

BASE = {
    "run": {"seed": SEED, "duration": 1000.0, "diagnostics_interval": INTERVAL},
    "flow": {"n": 32},
    "swimmers": {"num_swimmers": NUM_SWIMMERS},
}
GRAPH = {"max_steps": STEPS, "progress_interval": 100, "swimmer_states_interval": INTERVAL,
         "snapshot_interval": 100, "log_samples_interval": INTERVAL, "log_clock_interval": 10,
         "log_q_interval": 100, "status_interval": 100, "timeout_s": 60.0}

# Runs in a fresh interpreter: decode the log with mcap-ros2-support only and save arrays.
EXTRACT = r'''
import json, sys
import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

path, out = sys.argv[1], sys.argv[2]
counts, schemas, encodings = {}, {}, {}
q_rows = {k: [] for k in ("version", "swimmer", "state", "action", "reward")}
last_q = (-1, None)
first_q = (None, None)
arrivals = []
states = []
with open(path, "rb") as handle:
    reader = make_reader(handle, decoder_factories=[DecoderFactory()])
    header = reader.get_header()
    for schema, channel, message, decoded in reader.iter_decoded_messages():
        topic = channel.topic
        counts[topic] = counts.get(topic, 0) + 1
        schemas[topic] = schema.name
        encodings[topic] = [schema.encoding, channel.message_encoding]
        if topic == "/turbswim/q_matrix":
            n = len(decoded.updated_swimmer)
            q_rows["version"] += [decoded.version] * n
            q_rows["swimmer"] += list(decoded.updated_swimmer)
            q_rows["state"] += list(decoded.updated_state)
            q_rows["action"] += list(decoded.updated_action)
            q_rows["reward"] += list(decoded.updated_reward)
            values = np.array(decoded.values).reshape(decoded.num_states, -1)
            if decoded.version > last_q[0]:
                last_q = (decoded.version, values)
            if first_q[0] is None or decoded.version < first_q[0]:
                first_q = (decoded.version, values)
        elif topic == "/turbswim/arrivals":
            population = decoded.population
            population = list(population) if not isinstance(population, (bytes, bytearray)) else list(population)
            for i in range(len(decoded.swimmer_id)):
                arrivals.append((decoded.step, population[i], decoded.swimmer_id[i],
                                 decoded.release_time[i], decoded.arrival_time[i]))
        elif topic == "/turbswim/swimmer_states":
            states.append((decoded.step, np.array(decoded.swimmer_id, np.uint64),
                           np.frombuffer(bytes(decoded.population), np.uint8) if isinstance(decoded.population, (bytes, bytearray)) else np.array(decoded.population, np.uint8),
                           np.array(decoded.position).reshape(-1, decoded.dimension),
                           np.array(decoded.direction).reshape(-1, decoded.dimension)))
arrivals.sort(key=lambda row: (row[0], row[1], row[2]))      # the engine's order: step, population, id
assert "rclpy" not in sys.modules, "reading the MCAP log must not need rclpy"
steps = sorted({s[0] for s in states})
position = {}
for step in steps:
    rows = [s for s in states if s[0] == step]
    ids = np.concatenate([r[1] for r in rows]); pop = np.concatenate([r[2] for r in rows])
    pos = np.concatenate([r[3] for r in rows]); dirs = np.concatenate([r[4] for r in rows])
    order = np.lexsort((ids, pop))
    position[f"position_{step}"] = pos[order]
    position[f"direction_{step}"] = dirs[order]
np.savez(out, q_version=np.array(q_rows["version"], np.int64),
         q_swimmer=np.array(q_rows["swimmer"], np.uint64), q_state=np.array(q_rows["state"], np.int64),
         q_action=np.array(q_rows["action"], np.int64), q_reward=np.array(q_rows["reward"], np.float64),
         q_final=last_q[1], q_final_version=np.int64(last_q[0]),
         q_first=first_q[1], q_first_version=np.int64(first_q[0]),
         arrival_step=np.array([a[0] for a in arrivals], np.int64),
         arrival_population=np.array([a[1] for a in arrivals], np.int64),
         arrival_swimmer=np.array([a[2] for a in arrivals], np.uint64),
         arrival_release=np.array([a[3] for a in arrivals], np.float64),
         arrival_time=np.array([a[4] for a in arrivals], np.float64),
         state_steps=np.array(steps, np.int64), **position)
json.dump({"counts": counts, "schemas": schemas, "encodings": encodings, "profile": header.profile},
          open(out + ".json", "w"))
'''


def write_config(folder: Path, sections: dict | None = None, graph: dict | None = None,
                 name: str = "config.yaml") -> Path:
    """A ROS parameter file (``/**: ros__parameters:``) with the test problem."""
    body = {key: dict(value) for key, value in BASE.items()}
    for section, values in (sections or {}).items():
        body.setdefault(section, {}).update(values)
    body["graph"] = {**GRAPH, **(graph or {})}
    path = folder / name
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": body}}), encoding="utf-8")
    return path


def launch_command(config: Path, output: Path, name: str, *extra: str) -> list[str]:
    return ["python", "-P", "-m", "turbswim_ros.cli.launch_graph", "--config", str(config),
            "--output", str(output), "--name", name, "--no-figures", *extra]


def run_graph(run_built, tmp_path: Path, name: str, *extra: str, sections: dict | None = None,
              graph: dict | None = None, timeout: float = GRAPH_TIMEOUT_S) -> Path:
    """Run the graph to completion; return its run folder (fails with the graph's output)."""
    config = write_config(tmp_path, sections, graph, name=f"{name}.yaml")
    result = run_built(launch_command(config, tmp_path / "runs", name, *extra), timeout=timeout)
    assert result.returncode == 0, (f"the node graph '{name}' failed (exit {result.returncode}):\n"
                                    f"{result.stdout[-6000:]}\n{result.stderr[-3000:]}")
    folder = tmp_path / "runs" / name
    assert (folder / "graph.mcap").is_file(), f"no MCAP log in {folder}:\n{result.stdout[-3000:]}"
    return folder


def extract(run_built, tmp_path: Path, folder: Path) -> tuple[dict, dict]:
    """Arrays and counts from the MCAP log, decoded by mcap-ros2-support in an rclpy-free interpreter."""
    script = tmp_path / "extract_mcap.py"
    script.write_text(EXTRACT, encoding="utf-8")
    out = folder / "extracted.npz"
    result = run_built(["python", "-P", str(script), str(folder / "graph.mcap"), str(out)], timeout=60)
    assert result.returncode == 0, f"the MCAP log did not decode without rclpy:\n{result.stderr[-3000:]}"
    with np.load(out) as data:
        arrays = {key: data[key] for key in data.files}
    return arrays, json.loads(Path(str(out) + ".json").read_text())


def engine_reference(controller: str = "adversarial_q", state_steps=(), steps: int = STEPS) -> dict:
    """The in-process engine on the same problem: Q history, final Q, arrivals, swimmer states."""
    from turbswim_ros.core.engine import Engine

    config = {key: dict(value) for key, value in BASE.items()}
    config["swimmers"]["controller"] = controller
    engine = Engine(config)
    states = {}
    for step in range(steps):
        if step in state_steps:
            shard = engine.shards[0]
            states[step] = (np.concatenate([p.position for p in shard.populations]),
                            np.concatenate([p.direction for p in shard.populations]))
        engine.step()
    return {"history": engine.learner.history.updates(), "q": engine.learner.q.copy(),
            "version": engine.learner.version, "arrivals": engine.arrivals.to_arrays(), "states": states}


@pytest.fixture(scope="module")
def reference() -> dict:
    return engine_reference()


def assert_same_learning(got: dict, want: dict, what: str) -> None:
    history = want["history"]
    assert got["q_swimmer"].size == history["swimmer_id"].size, (
        f"{what}: {got['q_swimmer'].size} applied Q updates in the log, the engine applied "
        f"{history['swimmer_id'].size}: the lockstep lost or added iterations")
    for column, key in (("q_swimmer", "swimmer_id"), ("q_state", "state"), ("q_action", "action"),
                        ("q_reward", "reward")):
        assert np.array_equal(got[column], history[key]), (
            f"{what}: Q-update column {key} differs from the engine's: arbitration or the "
            "swimmers' sensing is not bitwise the in-process engine's")
    assert int(got["q_final_version"]) == want["version"], (
        f"{what}: last Q version {int(got['q_final_version'])}, engine {want['version']}")
    assert np.array_equal(got["q_final"], want["q"]), (
        f"{what}: the final Q matrix differs from the engine's (Bellman updates not bitwise equal)")
    arrivals = want["arrivals"]
    for column, key in (("arrival_swimmer", "swimmer_id"), ("arrival_population", "population"),
                        ("arrival_release", "release_time"), ("arrival_time", "arrival_time")):
        assert np.array_equal(got[column], arrivals[key]), (
            f"{what}: arrivals column {key} differs from the engine's: swimmer trajectories are "
            "not bitwise those of the in-process engine")


def test_two_shard_graph_equals_engine_and_logs_every_topic(run_built, ros_built, tmp_path, reference):
    folder = run_graph(run_built, tmp_path, "two", "--shards", "2")
    got, info = extract(run_built, tmp_path, folder)
    assert_same_learning(got, reference, "2 shards")
    assert reference["arrivals"]["swimmer_id"].size > 20, "the test problem must produce arrivals"

    counts, schemas = info["counts"], info["schemas"]
    assert info["profile"] == "ros2", "the MCAP file must use the ROS 2 profile"
    logged_every = -(-STEPS // INTERVAL)                   # steps 0, 50, ..., 250
    expected = {
        # parameters: one message per node (4), and per section (6) plus reference_statistics (1)
        topics.STATE_CHANGES: 2 * STEPS, topics.FLOW_REFERENCE: 1, topics.PARAMETERS: 4 + 6 + 1,
        topics.FLOW_DIAGNOSTICS: logged_every, topics.SWIMMER_STATES: 2 * logged_every,
        topics.SAMPLE_REQUESTS: 2 * logged_every, topics.flow_samples(0): logged_every,
        topics.flow_samples(1): logged_every, topics.VORTICITY_SNAPSHOT: -(-STEPS // 100),
        topics.SHARD_STATUS: 2 * (STEPS // 100),
    }
    for topic, count in expected.items():
        assert counts.get(topic) == count, (f"{topic}: {counts.get(topic)} messages logged, expected "
                                            f"{count} (logging decimation or lockstep lost messages)")
    # /clock of steps 0, 10, ..., 290, and the end time t_300 when it reaches the learner before it stops
    assert counts.get(topics.CLOCK) in (STEPS // 10, STEPS // 10 + 1), (
        f"/clock: {counts.get(topics.CLOCK)} messages logged, expected every 10th of {STEPS + 1}")
    versions_with_updates = np.unique(got["q_version"]).size
    assert counts[topics.Q_MATRIX] >= versions_with_updates + 1, (
        "every Q version that carries an update, and the initial Q, must be logged")
    assert counts[topics.ARRIVALS] == np.unique(
        [(s, i >= NUM_SWIMMERS // 2) for s, i in zip(got["arrival_step"], got["arrival_swimmer"])],
        axis=0).shape[0], "one Arrivals message per shard and step with arrivals"
    for topic in counts:
        assert schemas[topic] == topics.type_of(topic), f"{topic}: schema {schemas[topic]}"
        assert info["encodings"][topic] == ["ros2msg", "cdr"], f"{topic}: encodings {info['encodings'][topic]}"
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["complete"] and summary["counts"]["arrivals"] == reference["arrivals"]["swimmer_id"].size, (
        "the run folder's summary (made from the MCAP log) must count the run's arrivals")
    assert summary["tau_omega_source"] == "parameters of reference_statistics", (
        f"the report must find τ_Ω in the logged reference statistics, not {summary['tau_omega_source']}")
    assert (folder / "params.yaml").is_file() and (folder / "ros_params.yaml").is_file()
    assert (folder / "learner_checkpoint.npz").is_file(), "the learner must checkpoint Q at the end"

    # The engine, recorded, writes the same log (one iteration, one logging policy).
    from turbswim_ros.core.engine import Engine
    from turbswim_ros.io.engine_log import EngineRecorder

    config = {key: dict(value) for key, value in BASE.items()}
    config["graph"] = dict(GRAPH)
    config["num_shards"] = 2
    engine_log = tmp_path / "engine.mcap"
    with EngineRecorder(engine_log, Engine(config)) as recorder:
        recorder.run(steps=STEPS)
    assert_logs_hold_the_same_messages(folder / "graph.mcap", engine_log)


def graph_only(topic: str) -> bool:
    """Topics only the graph logs (docs/mcap.md): the sample traffic between flow solver and shards."""
    return topic == topics.SAMPLE_REQUESTS or any(
        topic in (topics.flow_samples(k), topics.control_observation(k), topics.control_action(k))
        for k in range(8))


def _by_topic(path: Path) -> dict[str, list]:
    """Decoded messages per topic, in a shard-order-free order: (log time, shard, step)."""
    from turbswim_ros.io.mcap_read import read_messages

    out: dict[str, list] = {}
    for m in read_messages(path):
        out.setdefault(m.topic, []).append(m)
    key = lambda m: (m.log_time_ns, getattr(m.decoded, "shard_id", 0), getattr(m.decoded, "step", 0))  # noqa: E731
    return {topic: sorted(messages, key=key) for topic, messages in out.items()}


def _same(a, b, where: str) -> None:
    """Field by field equality of two decoded messages (numpy arrays bitwise)."""
    fields = vars(a) if hasattr(a, "__dict__") else a
    for name, value in fields.items():
        other = getattr(b, name)
        if hasattr(value, "__dict__"):
            _same(value, other, f"{where}.{name}")
        elif isinstance(value, np.ndarray) or isinstance(other, np.ndarray):
            assert np.array_equal(np.asarray(value), np.asarray(other)), f"{where}.{name} differs"
        else:
            assert value == other, f"{where}.{name}: graph {value!r}, engine {other!r}"


def assert_logs_hold_the_same_messages(graph_log: Path, engine_log: Path) -> None:
    """One logging policy: same topics, counts and decoded contents (parameters: the sections' records)."""
    from turbswim_ros.io.records import parameters_from_record

    graph, engine = _by_topic(graph_log), _by_topic(engine_log)
    graph_topics = {t for t in graph if not graph_only(t)}
    assert graph_topics == set(engine), (f"topics differ: graph only {sorted(graph_topics - set(engine))}, "
                                         f"engine only {sorted(set(engine) - graph_topics)}")
    for topic in sorted(set(engine) - {topics.PARAMETERS}):
        assert len(graph[topic]) == len(engine[topic]), (
            f"{topic}: graph logged {len(graph[topic])} messages, engine {len(engine[topic])}: "
            "the two writers do not follow one logging policy")
        for k, (g, e) in enumerate(zip(graph[topic], engine[topic])):
            assert g.log_time_ns == e.log_time_ns, f"{topic}[{k}]: log time differs"
            _same(g.decoded, e.decoded, f"{topic}[{k}]")
    # parameters: the graph adds one record per node; the sections' records and the reference are the engine's
    sections = lambda log: {node: values for m in log[topics.PARAMETERS]  # noqa: E731
                            for node, values in parameters_from_record(m.decoded.data).items()}
    g, e = sections(graph), sections(engine)
    for node in e:
        assert node in g, f"parameters: the graph log lacks the record {node}"
        if node != "flow":                  # the flow solver resolves run.flow_state (same values here)
            assert g[node] == e[node], f"parameters of {node} differ between the logs"


@pytest.mark.parametrize("run_section", [
    {"flow_thread": False}, {"flow_thread": True},
    # slow: on a fresh clone its nodes compile the threaded kernels first (≈ 1.5 min, quiet machine)
    pytest.param({"swimmer_threads": 2}, marks=[pytest.mark.slow,
                                                pytest.mark.skipif(available_threads() < 2, reason="one thread")])],
    ids=["dns_after", "dns_ahead", "swimmer_threads"])
def test_the_study_log_level_is_one_policy_for_graph_and_engine(run_built, ros_built, tmp_path, run_section):
    """graph.log_level study: the graph's log holds the engine's messages (no StateChanges, Q every
    log_q_interval iterations and the first and last). With ``run.flow_thread`` the flow solver steps
    the DNS in a thread while it waits for the shards and serves them from a copy of the fields: the
    same messages (the engine here steps its flow after the swimmers, in one thread). With
    ``run.swimmer_threads`` the nodes' sampling, sense and advance run on numba's threads, as the
    engine's do here (and the engine's are the serial run's: ``tests/test_engine.py``)."""
    from turbswim_ros.core.engine import Engine
    from turbswim_ros.io.engine_log import EngineRecorder

    study = {"log_level": "study", "log_q_interval": 25, "log_samples_interval": 0}
    folder = run_graph(run_built, tmp_path, "study", "--shards", "2", graph=study,
                       sections={"run": run_section}, timeout=600 if "swimmer_threads" in run_section else
                       GRAPH_TIMEOUT_S)
    config = {key: dict(value) for key, value in BASE.items()}
    config["run"].update(run_section)               # the run section's record: the graph's
    config["graph"] = {**GRAPH, **study}
    config["num_shards"] = 2
    engine_log = tmp_path / "engine_study.mcap"
    with EngineRecorder(engine_log, Engine(config)) as recorder:
        recorder.run(steps=STEPS)
    assert_logs_hold_the_same_messages(folder / "graph.mcap", engine_log)
    logged = _by_topic(folder / "graph.mcap")
    assert topics.STATE_CHANGES not in logged and len(logged[topics.Q_MATRIX]) < STEPS // 10
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["counts"]["state_changes"] > 0 and summary["counts"]["q_updates"] is None


@pytest.mark.parametrize("shards", [1, 4])
def test_results_do_not_depend_on_the_number_of_shards(run_built, ros_built, tmp_path, reference, shards):
    folder = run_graph(run_built, tmp_path, f"shards{shards}", "--shards", str(shards),
                       graph={"log_samples_interval": 0, "swimmer_states_interval": 0})
    got, _ = extract(run_built, tmp_path, folder)
    assert_same_learning(got, reference, f"{shards} shard(s)")


def test_external_naive_controller_reproduces_internal_naive_bitwise(run_built, ros_built, tmp_path):
    folder = run_graph(run_built, tmp_path, "external", "--shards", "2", "--controller", "external",
                       "--external-controller", "naive_controller",
                       graph={"swimmer_states_interval": INTERVAL})
    got, info = extract(run_built, tmp_path, folder)
    steps = [int(s) for s in got["state_steps"]]
    want = engine_reference("naive", state_steps=set(steps))
    assert_same_learning(got, want, "external naive_controller vs internal naive")
    assert steps == list(range(0, STEPS, INTERVAL)), f"swimmer states logged at steps {steps}"
    for step in steps:
        position, direction = want["states"][step]
        assert np.array_equal(got[f"position_{step}"], position), (
            f"step {step}: positions under the external naive controller differ from controller naive "
            "(ô = T̂ must be imposed bitwise)")
        assert np.array_equal(got[f"direction_{step}"], direction), (
            f"step {step}: swimming directions differ from controller naive")
    assert info["counts"].get(topics.control_observation(0)) == len(steps), (
        "the per-step control traffic must be logged at the sample decimation")


def wait_for_lockstep(process: subprocess.Popen, step: int = 40, timeout: float = 90.0) -> None:
    """Read the launcher's output until the learner reports ``step`` (fails if the graph ended)."""
    deadline = time.monotonic() + timeout
    lines = []
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        lines.append(line)
        if "[learner] t =" in line and f"step {step:6d}" in line:
            break
        if process.poll() is not None:
            break
    assert process.poll() is None, "the graph ended before it was interrupted:\n" + "".join(lines[-50:])


@pytest.mark.parametrize("flow_thread", [False, True], ids=["dns_after", "dns_ahead"])
def test_sigint_leaves_a_decodable_log(spawn_built, run_built, ros_built, tmp_path, flow_thread):
    """Ctrl-C: every node stops with status 130 and the log decodes; with ``run.flow_thread`` the
    flow solver's DNS thread is waited for, not left running."""
    config = write_config(tmp_path, {"run": {"flow_thread": flow_thread}},
                          graph={"max_steps": 0, "progress_interval": 20})
    process = spawn_built(launch_command(config, tmp_path / "runs", "interrupted", "--shards", "2"))
    folder = tmp_path / "runs" / "interrupted"
    wait_for_lockstep(process)
    process.send_signal(signal.SIGINT)
    try:
        rest, _ = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        pytest.fail("launch_graph did not stop within 60 s of SIGINT", pytrace=False)
    assert process.returncode == 130, f"exit status after SIGINT: {process.returncode}\n{rest[-3000:]}"
    got, info = extract(run_built, tmp_path, folder)
    assert info["counts"].get(topics.STATE_CHANGES, 0) >= 2 * 40, (
        "the interrupted run's log must hold the iterations done before SIGINT")
    assert got["q_swimmer"].size > 0, "the interrupted log must hold Q updates"
    assert (folder / "learner_checkpoint.npz").is_file(), "the learner must checkpoint Q on SIGINT"


def test_nodes_stop_when_the_launcher_is_killed(spawn_built, run_built, ros_built, tmp_path, monkeypatch):
    """SIGKILL of launch_graph forwards nothing; the nodes must still stop, and the log stay readable.

    Law: no orphan outlives its launcher (each node asks for a notice on its
    parent's death and stops at its next safe point; one that cannot is ended
    by its watchdog after lifetime.ORPHAN_EXIT_S, its tracebacks in the ROS log folder).
    """
    logs = tmp_path / "ros_log"
    monkeypatch.setenv("ROS_LOG_DIR", str(logs))
    config = write_config(tmp_path, graph={"max_steps": 0, "progress_interval": 20, "timeout_s": 600.0})
    process = spawn_built(launch_command(config, tmp_path / "runs", "orphaned", "--shards", "2"))
    wait_for_lockstep(process)
    nodes = children(process.pid)
    assert len(nodes) == 4, f"expected flow solver, learner and 2 swimmer processes, found {nodes}"
    left = kill_and_list_survivors(process, nodes)
    traces = orphan_traces(logs) if logs.is_dir() else ""
    assert not left, (f"node processes {left} outlived their killed launcher by 40 s (graph.timeout_s = 600)"
                      f"\n{traces}")
    if traces:                                   # ended by the watchdog, not on their own: say where
        warnings.warn(f"an orphaned node was ended by its watchdog:\n{traces}")
    got, info = extract(run_built, tmp_path, tmp_path / "runs" / "orphaned")
    assert info["counts"].get(topics.STATE_CHANGES, 0) >= 2 * 40, (
        "the orphaned learner must have closed its log with the iterations it recorded")
    assert (tmp_path / "runs" / "orphaned" / "learner_checkpoint.npz").is_file(), (
        "the orphaned learner must checkpoint Q (its close ran to the end)")


def test_learner_resumes_from_a_checkpoint(run_built, ros_built, tmp_path):
    from turbswim_ros.core.learner import Learner
    from turbswim_ros.core.qlearning import StateChanges

    learner = Learner(12, 4, {}, seed=3)                 # a checkpoint with a trained-looking Q
    rng = np.random.default_rng(5)
    for step in range(40):
        ids = np.arange(5, dtype=np.uint64)
        learner.process(StateChanges(step, swimmer_id=ids, previous_state=rng.integers(0, 12, 5),
                                     action=rng.integers(0, 4, 5), next_state=rng.integers(0, 12, 5),
                                     reward=rng.normal(size=5), terminal=np.zeros(5, bool)))
    checkpoint = tmp_path / "checkpoint.npz"
    learner.checkpoint(checkpoint)
    steps = 30
    config = write_config(tmp_path, graph={"max_steps": steps, "swimmer_states_interval": 0,
                                           "log_samples_interval": 0}, name="resume.yaml")
    document = yaml.safe_load(config.read_text())
    document["/**"]["ros__parameters"]["resume"] = str(checkpoint)
    config.write_text(yaml.safe_dump(document))
    result = run_built(launch_command(config, tmp_path / "runs", "resumed", "--shards", "1"),
                       timeout=GRAPH_TIMEOUT_S)
    assert result.returncode == 0, f"the resumed graph failed:\n{result.stdout[-4000:]}"
    got, _ = extract(run_built, tmp_path, tmp_path / "runs" / "resumed")
    assert int(got["q_first_version"]) == learner.version and np.array_equal(got["q_first"], learner.q), (
        "the resumed graph must start from the checkpoint's Q and version")
    assert int(got["q_final_version"]) == learner.version + steps, (
        "a resumed learner must continue the version count of its checkpoint")
    restored = np.load(tmp_path / "runs" / "resumed" / "learner_checkpoint.npz")
    assert int(restored["version"]) == learner.version + steps and restored["history_step"].size > \
        learner.history.updates()["step"].size, "the new checkpoint must extend the resumed history"
    assert not np.array_equal(restored["q"], learner.q), "Q must have kept learning after the resume"
