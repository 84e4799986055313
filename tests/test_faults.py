"""Faults a careless user meets end in one line, before any node starts, leaving nothing behind.

Laws checked (docs/protocol.md, fault table):
- an output folder that cannot be written (read-only file system) or has no
  room (a 2 MB tmpfs) stops ``launch_graph`` and ``train`` with exit 2 and
  one line naming the folder and the OS error, before any node starts;
- a disk that fills during an engine run ends it with one line (path, OS
  error), exit 1, and no temporary checkpoint file;
- a damaged checkpoint given as ``resume`` (empty, text, truncated) is
  refused by ``launch_graph`` with exit 2 before any node starts;
- flow values that make the integrating-factor RK3 scheme blow up are
  refused with the allowed range, and every value the bound accepts is
  stable (measured on a small grid);
- more swimmers than the machine's memory holds are refused naming
  ``swimmers.num_swimmers`` and ``flow.n``.

The launcher runs in-process: every check here happens before it starts a
process, so a test that saw a node start would fail on its output.
"""

from __future__ import annotations

import contextlib
import math
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from turbswim_ros.core import preflight
from turbswim_ros.core.flow import RK3_STIFFNESS_LIMIT, Flow
from turbswim_ros.core.params import ParameterError

BASE = {"run": {"seed": 7, "duration": 5.0}, "flow": {"n": 32}, "swimmers": {"num_swimmers": 40},
        "graph": {"max_steps": 5, "timeout_s": 30.0}}


def write_config(folder: Path, output: Path, **sections: dict) -> Path:
    body = {key: dict(value) for key, value in BASE.items()}
    body["run"]["output"] = str(output)
    for name, values in sections.items():
        body.setdefault(name, {}).update(values)
    path = folder / "config.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": body}}), encoding="utf-8")
    return path


def launch(config: Path, capsys, *extra: str) -> tuple[int, str, str]:
    from turbswim_ros.cli.launch_graph import main

    status = main(["--config", str(config), "--name", "run", "--no-figures", *extra])
    out = capsys.readouterr()
    return status, out.out, out.err


def assert_refused_before_start(status: int, out: str, err: str, *words: str) -> None:
    assert status == 2, f"exit status {status}, expected 2 (invalid parameter):\n{out}\n{err}"
    assert "[learner]" not in out and "[flow_solver]" not in out, f"nodes started:\n{out}"
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, f"expected one error line, got:\n{err}"
    for word in words:
        assert word in lines[0], f"the error line must name {word!r}: {lines[0]!r}"


@pytest.fixture
def tmpfs(tmp_path: Path):
    """``mount(options)``: a tmpfs under tmp_path (root only), unmounted at teardown."""
    mounted: list[Path] = []

    def mount(options: str) -> Path:
        folder = tmp_path / f"mnt{len(mounted)}"
        folder.mkdir()
        result = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                                capture_output=True, text=True)
        if result.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here (needs root): {result.stderr.strip()}")
        mounted.append(folder)
        return folder

    yield mount
    for folder in reversed(mounted):
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def test_a_read_only_output_folder_is_refused_before_start(tmp_path, tmpfs, capsys):
    output = tmpfs("ro,size=1m")
    status, out, err = launch(write_config(tmp_path, output), capsys)
    assert_refused_before_start(status, out, err, str(output), "Read-only file system")


def test_a_full_disk_is_refused_before_start(tmp_path, tmpfs, capsys):
    output = tmpfs("size=2m")
    status, out, err = launch(write_config(tmp_path, output), capsys)
    assert_refused_before_start(status, out, err, str(output), "MiB free")
    assert not list(output.iterdir()), f"files left in the output folder: {list(output.iterdir())}"

    from turbswim_ros.cli.train import main as train

    status = train(["--config", str(write_config(tmp_path, output)), "--no-figures"])
    err = capsys.readouterr().err
    assert status == 2 and "MiB free" in err and "Traceback" not in err, f"train: {status}\n{err}"


def test_a_disk_that_fills_during_a_run_ends_it_in_one_line(tmp_path, tmpfs, capsys, monkeypatch):
    output = tmpfs("size=2m")
    (output / "ballast").write_bytes(b"\1" * (2 * 2**20 - 48 * 1024))     # ~48 kB left
    monkeypatch.setattr(preflight, "MIN_FREE_BYTES", 0)    # let it start; the log then fills the disk
    from turbswim_ros.cli.train import main as train

    config = write_config(tmp_path, output, swimmers={"num_swimmers": 400})
    status = train(["--config", str(config), "--steps", "400", "--no-figures"])
    err = capsys.readouterr().err
    assert status == 1, f"a full disk must end the run with exit 1, got {status}:\n{err[-3000:]}"
    assert "Traceback" not in err, f"a full disk gave a traceback:\n{err[-3000:]}"
    last = err.strip().splitlines()[-1]
    assert "No space left on device" in last and str(output) in last, f"last line: {last!r}"
    left = [p.name for p in output.rglob(".*")]
    assert not left, f"temporary files left behind: {left}"


@pytest.mark.parametrize("damage", ["empty", "text", "truncated"])
def test_a_damaged_checkpoint_is_refused_before_any_node_starts(tmp_path, capsys, damage):
    from turbswim_ros.core.learner import Learner

    checkpoint = tmp_path / "checkpoint.npz"
    if damage == "empty":
        checkpoint.write_bytes(b"")
    elif damage == "text":
        checkpoint.write_text("this is not a checkpoint\n")
    else:
        Learner(12, 4, {}, seed=3).checkpoint(checkpoint)
        checkpoint.write_bytes(checkpoint.read_bytes()[: checkpoint.stat().st_size // 2])
        with pytest.raises(zipfile.BadZipFile):
            zipfile.ZipFile(checkpoint)
    config = write_config(tmp_path, tmp_path / "runs")
    document = yaml.safe_load(config.read_text())
    document["/**"]["ros__parameters"]["resume"] = str(checkpoint)
    config.write_text(yaml.safe_dump(document))
    status, out, err = launch(config, capsys)
    assert_refused_before_start(status, out, err, "'resume'", str(checkpoint))
    assert not (tmp_path / "runs" / "run").exists(), "the run folder was made before the check"


@pytest.mark.parametrize("values, name", [({"nu": 1e6}, "'flow.nu'"), ({"alpha": 1e5}, "'flow.alpha'"),
                                          ({"nu": 10.0, "dt_max": 0.1}, "'flow.nu'"),
                                          ({"initial_energy": 0.0}, "'flow.initial_energy'")])
def test_flow_values_that_blow_up_are_refused_with_the_allowed_range(tmp_path, capsys, values, name):
    status, out, err = launch(write_config(tmp_path, tmp_path / "runs", flow=values), capsys)
    assert_refused_before_start(status, out, err, name, "allowed")


@pytest.mark.parametrize("key", ["nu", "alpha"])
def test_every_value_the_stability_bound_accepts_is_stable(key):
    """Law: (ν k²_max + α)·dt_max at the bound keeps the rk3 flow finite (measured blow-up: 295 and 50)."""
    n, dt_max, dim = 32, 0.01, 2
    k2_max = dim * (n / 2) ** 2
    value = 0.999 * RK3_STIFFNESS_LIMIT / dt_max / (k2_max if key == "nu" else 1.0)
    flow = Flow({"n": n, "dt_max": dt_max, "scheme": "rk3", key: value, "initial_energy": 2.0})
    for _ in range(50):
        flow.step()
    energy = float(flow.diagnostics()["energy"])
    assert math.isfinite(energy) and energy < 2.0, (
        f"{key} = {value:.4g} at the stability bound: energy {energy} after 50 steps (must decay, finite)")
    with pytest.raises(ParameterError, match=f"'{key}'"):
        Flow.resolve_parameters({"n": n, "dt_max": dt_max, "scheme": "rk3", key: 1.01 * value})
    Flow.resolve_parameters({"n": n, "dt_max": dt_max, "scheme": "etd_ab2", key: 100 * value})


def test_more_swimmers_than_memory_are_refused_naming_the_parameters(tmp_path, capsys):
    status, out, err = launch(write_config(tmp_path, tmp_path / "runs",
                                           swimmers={"num_swimmers": 10**12}), capsys)
    assert_refused_before_start(status, out, err, "swimmers.num_swimmers", "flow.n", "MemAvailable")
    needed = preflight.memory_needed(2, 256, 10**6, graph=True)
    assert 1e9 < needed < 4e9, f"a million 2D swimmers on 256² estimated at {needed / 2**30:.2f} GiB"
    with pytest.raises(ParameterError, match="num_swimmers"):
        preflight.check_memory(3, 128, 1000, available=2**20)
    assert preflight.check_memory(2, 32, 100, available=2**30) == preflight.memory_needed(2, 32, 100)
    assert np.isclose(preflight.memory_needed(2, 32, 0), preflight.BYTES_PER_GRID_POINT * 32**2)


def fill_up(path) -> None:
    """Write until the file system is full (the learner keeps writing meanwhile: no size is known)."""
    import os

    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        while True:
            os.write(fd, b"\1" * 65536)
    except OSError:                      # ENOSPC: full, which is what the test wants
        pass
    finally:
        os.close(fd)


def test_a_disk_that_fills_under_the_graph_stops_it_in_one_line(spawn_built, ros_built, tmp_path, tmpfs):
    """The learner names the path and the OS error once, no traceback, no temporary checkpoint."""
    import time

    output = tmpfs("size=20m")
    config = write_config(tmp_path, output, graph={"max_steps": 0, "progress_interval": 20,
                                                   "timeout_s": 60.0, "checkpoint_interval": 50},
                          run={"duration": 1e6}, swimmers={"num_swimmers": 400})
    process = spawn_built(["python", "-P", "-m", "turbswim_ros.cli.launch_graph", "--config", str(config),
                           "--name", "run", "--no-figures", "--shards", "1"])
    lines, deadline = [], time.monotonic() + 180
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        lines.append(line)
        if "[learner] t =" in line or not line:
            break
    assert "[learner] t =" in lines[-1], "the graph did not start:\n" + "".join(lines[-30:])
    fill_up(output / "ballast")
    try:
        rest, err = process.communicate(timeout=150)
    except subprocess.TimeoutExpired:
        process.kill()
        pytest.fail("the graph did not stop on a full disk", pytrace=False)
    text = "".join(lines) + rest + err
    assert process.returncode == 1, f"exit {process.returncode} on a full disk:\n{text[-4000:]}"
    assert "Traceback" not in text, f"a full disk gave a traceback:\n{text[-4000:]}"
    said = [line for line in text.splitlines() if "No space left on device" in line]
    assert said and all("cannot write" in line and str(output) in line for line in said), (
        f"the learner must name the path and the OS error: {said}\n{text[-3000:]}")
    left = [p.name for p in output.rglob(".*")]
    assert not left, f"temporary files left behind: {left}"


@pytest.mark.parametrize("fault, raised", [(OSError(28, "No space left on device"), True),
                                           (ValueError("absurd contents"), False)])
def test_a_callback_whose_own_output_fails_stops_the_node_and_drops_nothing(rclpy_context, fault, raised):
    """A subscription's callback that cannot write (a full disk) is the node's fault, not the message's:
    the spin raises the ``OSError`` (the run ends with its one line) and nothing is counted as dropped;
    any other exception is the message's, counted and dropped, and the spin goes on."""
    import time

    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from turbswim_ros.nodes.runner import GraphNode, StopFlag

    topic = "/turbswim_test/callback_fault"
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node = GraphNode("callback_fault", StopFlag(), context=rclpy_context)
    sender = rclpy.create_node("callback_fault_sender", context=rclpy_context)
    calls = []

    def callback(msg) -> None:
        calls.append(msg.data)
        raise fault

    try:
        node.subscribe(String, topic, callback, qos)
        sender.create_publisher(String, topic, qos).publish(String(data="a state change"))
        deadline = time.monotonic() + 60
        with pytest.raises(OSError) if raised else contextlib.nullcontext():
            while not calls and time.monotonic() < deadline:
                node.spin_once(0.1)
        assert calls == ["a state change"], "the message never reached the callback"
        assert node.dropped == (0 if raised else 1), node.rejections.text()
    finally:
        sender.destroy_node()
        node.destroy_node()
