"""The node graph on two hosts over DDS equals the in-process engine bitwise.

Two Linux network namespaces joined by a veth pair (``tools/netns.sh``:
``TAG-a`` 10.77.0.1/24, ``TAG-b`` 10.77.0.2/24, loopback up in each, nothing
routed elsewhere) stand for two hosts. The flow solver and the learner run in
``TAG-a``, two swimmer shards in ``TAG-b`` (``ip netns exec NS tools/env.sh
EXE --ros-args ...``, each node its own process). Fast DDS is limited to its
UDPv4 transport (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``): its shared-memory
transport would otherwise carry the data through ``/dev/shm``, which the
namespaces share, and the veth would only see discovery. Under
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (``static_peers``) rmw_fastrtps
ignores that variable and adds a shared-memory transport of its own; there the
namespaces' different addresses keep the data off ``/dev/shm`` (Fast DDS
accepts a peer's shared-memory locator only from its own host id, a hash of the
interfaces' IPv4 addresses). Every mode asserts the bytes that crossed the veth.

Discovery between the two hosts, each checked on its own:

- ``subnet_multicast``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and nothing
  else (ROS 2's default: SPDP announcements multicast on the link);
- ``static_peers``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and
  ``ROS_STATIC_PEERS`` = the other host's address: unicast only (no multicast
  leaves either host), what works where multicast does not cross the network;
- ``discovery_server``: ``fastdds discovery -i 0 -l 10.77.0.1 -p 11811`` in
  ``TAG-a`` and every node a client with ``ROS_DISCOVERY_SERVER=10.77.0.1:11811``.

Laws checked: the Q history, the final Q and the arrivals logged by the
learner are bitwise those of :class:`turbswim_ros.core.engine.Engine` on the
same problem (the lockstep makes the result independent of where the shards
run); the flow samples really crossed the veth (its byte counters exceed the
samples' payload); ``TAG-a``'s veth received UDP multicast in ``subnet_multicast``
mode only (counted from the frames, ``tools/udp_multicast_count.py``: the
kernel's IGMP membership reports, sent in every mode, are not SPDP). Skipped, with the reason, where namespaces cannot be made (not root, no
``ip``, no CAP_NET_ADMIN). ``bench/two_hosts.py`` times the same runs against
the one-host graph; ``docs/distributed.md``.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

import pytest

# slow (three two-namespace graph runs: about 1.5 min): `make test-slow` runs it, `make test` leaves it out (pytest.ini)
pytestmark = pytest.mark.slow

REPO_ROOT = Path(__file__).resolve().parent.parent
ENV_SCRIPT = REPO_ROOT / "tools" / "env.sh"
NETNS_SCRIPT = REPO_ROOT / "tools" / "netns.sh"
MULTICAST_COUNTER = REPO_ROOT / "tools" / "udp_multicast_count.py"
NODE_DIR = REPO_ROOT / ".ws" / "install" / "turbswim_ros" / "lib" / "turbswim_ros"

ADDRESS = {"a": "10.77.0.1", "b": "10.77.0.2"}
SERVER_PORT = 11811
SHARDS = 2
MODES = ("subnet_multicast", "static_peers", "discovery_server")
"""Discovery between hosts; ``localhost`` (every node on this host) is the one-host graph."""
PLACEMENT = {"flow_solver": "a", "learner": "a", **{f"swimmer_{k}": "b" for k in range(SHARDS)}}
NODE_TIMEOUT_S = 240.0
DISCOVERY_VARIABLES = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY",
                       "ROS_DISCOVERY_SERVER", "ROS_SUPER_CLIENT", "FASTDDS_BUILTIN_TRANSPORTS",
                       "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def namespaces_unavailable() -> str | None:
    """Why two network namespaces cannot be made here, or None when they can."""
    if shutil.which("ip") is None:
        return "no 'ip' command (iproute2) to make network namespaces"
    if os.geteuid() != 0:
        return "network namespaces need root (CAP_NET_ADMIN, CAP_SYS_ADMIN); not root here"
    tag = f"tsp{uuid.uuid4().hex[:8]}"
    probe = subprocess.run([str(NETNS_SCRIPT), "up", tag], capture_output=True, text=True)
    subprocess.run([str(NETNS_SCRIPT), "down", tag], capture_output=True)
    if probe.returncode != 0:
        return f"cannot make a veth-joined pair of network namespaces: {probe.stderr.strip()}"
    return None


@dataclass(frozen=True)
class Hosts:
    """Two namespaces ``TAG-a``, ``TAG-b`` joined by a veth, addresses :data:`ADDRESS`."""

    tag: str

    def namespace(self, host: str) -> str:
        return f"{self.tag}-{host}"

    def veth_bytes(self) -> int:
        """Bytes in and out of ``TAG-a``'s end of the veth so far."""
        out = subprocess.run([str(NETNS_SCRIPT), "counters", self.tag], capture_output=True, text=True,
                             check=True).stdout.split()
        return int(out[0]) + int(out[1])

    def count_udp_multicast(self) -> "subprocess.Popen":
        """Start counting the UDP multicast datagrams that reach ``TAG-a``'s veth end
        (tools/udp_multicast_count.py: IGMP membership reports, which every group join sends,
        are not counted); :func:`stop_counting` ends it."""
        counter = subprocess.Popen(["ip", "netns", "exec", self.namespace("a"), sys.executable,
                                    str(MULTICAST_COUNTER), self.namespace("a")],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        ready = counter.stdout.readline().strip()
        assert ready == "ready", f"the multicast counter did not start: {ready}{counter.stdout.read()}"
        return counter


def stop_counting(counter: "subprocess.Popen") -> tuple[int, list[str]]:
    """(UDP multicast datagrams counted, up to five ``src -> group:port`` of them)."""
    counter.send_signal(signal.SIGTERM)
    out, _ = counter.communicate(timeout=30)
    lines = out.splitlines()
    return int(lines[0]), lines[1:]


@contextmanager
def two_hosts() -> Iterator[Hosts]:
    """Make the namespace pair (a tag unique to this run) and remove it afterwards, even on failure."""
    hosts = Hosts(f"tsw{uuid.uuid4().hex[:8]}")
    try:
        subprocess.run([str(NETNS_SCRIPT), "up", hosts.tag, ADDRESS["a"], ADDRESS["b"]],
                       capture_output=True, text=True, check=True)
        yield hosts
    finally:
        subprocess.run([str(NETNS_SCRIPT), "down", hosts.tag], capture_output=True)


def dds_environment(mode: str, host: str) -> dict[str, str]:
    """The environment of a node on ``host`` ('a' or 'b') for a discovery ``mode``.

    The test process's own discovery settings (tests/conftest.py: LOCALHOST)
    are replaced, not inherited; ``ROS_DOMAIN_ID`` is kept.
    """
    env = {key: value for key, value in os.environ.items() if key not in DISCOVERY_VARIABLES}
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    if mode == "localhost":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    elif mode == "subnet_multicast":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    elif mode == "static_peers":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["ROS_STATIC_PEERS"] = ADDRESS["b" if host == "a" else "a"]
    elif mode == "discovery_server":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
        env["ROS_DISCOVERY_SERVER"] = f"{ADDRESS['a']}:{SERVER_PORT}"
    else:
        raise ValueError(f"discovery mode {mode!r}: allowed localhost, {', '.join(MODES)}")
    return env


def node_command(name: str, config: Path, output: Path) -> list[str]:
    """The command line of one node of the graph (as launch_graph starts it)."""
    ros = ["--ros-args", "--params-file", str(config), "-p", f"num_shards:={SHARDS}"]
    if name.startswith("swimmer_"):
        return [str(NODE_DIR / "swimmer"), *ros, "-r", f"__node:={name}", "-p", f"shard_id:={name[8:]}"]
    if name == "learner":
        return [str(NODE_DIR / "learner"), *ros, "-p", f"output_dir:={output}"]
    return [str(NODE_DIR / name), *ros]


@dataclass
class GraphRun:
    """What a run of the graph left: exit statuses, output, learner progress marks, veth traffic."""

    returncodes: dict[str, int | None] = field(default_factory=dict)
    output: dict[str, str] = field(default_factory=dict)
    progress: list[tuple[int, float]] = field(default_factory=list)
    veth_bytes: int = 0
    veth_multicast: int = 0
    multicast_seen: list = field(default_factory=list)

    def failure(self) -> str:
        """'' when every node exited 0, else each failed node's status and output tail."""
        failed = {name: code for name, code in self.returncodes.items() if code != 0}
        return "".join(f"\n--- {name}: exit {code}\n{self.output.get(name, '')[-2500:]}"
                       for name, code in failed.items())


class _Process:
    """A command in its own session, output collected by a thread (progress lines time-stamped)."""

    def __init__(self, command: Sequence[str], env: dict[str, str], cwd: Path, namespace: str | None):
        prefix = ["ip", "netns", "exec", namespace] if namespace else []
        self.popen = subprocess.Popen([*prefix, str(ENV_SCRIPT), *command], env=env, cwd=cwd,
                                      stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, start_new_session=True)
        self.lines: list[str] = []
        self.progress: list[tuple[int, float]] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.popen.stdout:
            self.lines.append(line)
            words = line.split()
            if line.startswith("t = ") and "step" in words:
                self.progress.append((int(words[words.index("step") + 1]), time.perf_counter()))

    def stop(self) -> None:
        """SIGINT to its session (what Ctrl-C sends), SIGKILL after 10 s."""
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, signal.SIGINT)
                self.popen.wait(timeout=10)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                try:
                    os.killpg(self.popen.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.popen.wait()
        self.reader.join(timeout=5)


def run_graph(config: Path, output: Path, mode: str, hosts: Hosts | None = None,
              timeout: float = NODE_TIMEOUT_S) -> GraphRun:
    """Run flow solver, learner and :data:`SHARDS` swimmers to the end; the learner logs to ``output``.

    With ``hosts``, nodes run in the namespaces of :data:`PLACEMENT` (and, for
    ``discovery_server``, a Fast DDS discovery server in ``TAG-a``); without,
    every node runs on this host (``mode`` 'localhost': the one-host graph).
    """
    output.mkdir(parents=True, exist_ok=True)
    server = None
    nodes: dict[str, _Process] = {}
    run = GraphRun()
    before = hosts.veth_bytes() if hosts else 0
    counter = hosts.count_udp_multicast() if hosts else None
    try:
        if mode == "discovery_server":
            assert hosts is not None, "the discovery server mode needs two hosts"
            server = _Process(["fastdds", "discovery", "-i", "0", "-l", ADDRESS["a"], "-p", str(SERVER_PORT)],
                              dds_environment("localhost", "a"), output, hosts.namespace("a"))
            _wait_for(lambda: any("Server started" in line for line in server.lines), 60,
                      lambda: f"the discovery server did not start:\n{''.join(server.lines)}")
        for name, host in PLACEMENT.items():
            nodes[name] = _Process(node_command(name, config, output), dds_environment(mode, host), output,
                                   hosts.namespace(host) if hosts else None)
        deadline = time.monotonic() + timeout
        for name, process in nodes.items():
            try:
                run.returncodes[name] = process.popen.wait(timeout=max(deadline - time.monotonic(), 1))
            except subprocess.TimeoutExpired:
                run.returncodes[name] = None
                break
    finally:
        for process in [*nodes.values(), *([server] if server else [])]:
            process.stop()
        run.output = {name: "".join(process.lines) for name, process in nodes.items()}
        if "learner" in nodes:
            run.progress = nodes["learner"].progress
        if hosts:
            run.veth_bytes = hosts.veth_bytes() - before
        if counter is not None:
            run.veth_multicast, run.multicast_seen = stop_counting(counter)
    return run


def _wait_for(condition, timeout: float, message) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(message())
        time.sleep(0.1)


# ---- the tests --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def hosts() -> Iterator[Hosts]:
    reason = namespaces_unavailable()
    if reason:
        pytest.skip(reason)
    with two_hosts() as made:
        yield made


@pytest.fixture(scope="module")
def reference() -> dict:
    from test_graph import engine_reference

    return engine_reference()


@pytest.mark.parametrize("mode", MODES)
def test_graph_with_shards_on_another_host_equals_engine(ros_built, run_built, tmp_path, hosts, reference,
                                                         mode):
    from test_graph import NUM_SWIMMERS, STEPS, assert_same_learning, extract, write_config

    config = write_config(tmp_path, graph={"timeout_s": 90.0})
    output = tmp_path / "out"
    run = run_graph(config, output, mode, hosts)
    assert not run.failure(), (f"the graph across two hosts ({mode}) did not complete: the shards in "
                               f"{hosts.namespace('b')} and the nodes in {hosts.namespace('a')} must "
                               f"find each other over the veth{run.failure()}")
    # Every step, the flow samples of every swimmer (u_x, u_y, ω: 3 float64) go from host a to b.
    payload = STEPS * NUM_SWIMMERS * 3 * 8
    assert run.veth_bytes > payload, (
        f"{mode}: only {run.veth_bytes} bytes crossed the veth, less than the flow samples' "
        f"{payload}: the data did not travel between the hosts over UDP")
    assert (run.veth_multicast > 0) == (mode == "subnet_multicast"), (
        f"{mode}: {hosts.namespace('a')} received {run.veth_multicast} UDP multicast datagrams "
        f"({', '.join(run.multicast_seen)}); SPDP multicast is expected in subnet_multicast mode only "
        "(static peers and the server are unicast)")
    got, _ = extract(run_built, tmp_path, output)
    assert_same_learning(got, reference, f"2 shards on another host ({mode})")
