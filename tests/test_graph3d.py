"""In 3D the ROS 2 node graph (real processes, real DDS) equals the in-process engine bitwise.

The same check as ``tests/test_graph.py``'s two-shard test, for ``dimension: 3``
(``config/graph3d.yaml``: trilinear sampling of velocity and vorticity, the
13-state / 6-action learning): a 32³ flow with ν = 0.01 (resolved at that
size), 100 swimmers split over 2 shards, 150 iterations, ε = 0.2 so that Q
moves. Every applied Q update (swimmer, state, action, reward), the final Q
and every arrival logged by the graph's learner must be bitwise those of
:class:`turbswim_ros.core.engine.Engine` run in one process from the same
seed; the MCAP log is decoded in an rclpy-free interpreter with
``mcap-ros2-support`` alone (``tests/test_graph.py``'s extractor).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from test_graph import assert_same_learning, extract, launch_command

REPO = Path(__file__).resolve().parents[1]
STEPS = 150
NUM_SWIMMERS = 100
SEED = 7
GRAPH_TIMEOUT_S = 240
GRAPH = {"max_steps": STEPS, "progress_interval": 50, "swimmer_states_interval": 50,
         "snapshot_interval": 100, "log_samples_interval": 0, "log_clock_interval": 10,
         "log_q_interval": 50, "status_interval": 50, "timeout_s": 120.0}


def sections() -> dict[str, dict]:
    """config/graph3d.yaml's run sections, scaled down to the test problem."""
    document = yaml.safe_load((REPO / "config" / "graph3d.yaml").read_text(encoding="utf-8"))
    body = document["/**"]["ros__parameters"]
    out = {name: dict(body[name]) for name in ("run", "flow", "swimmers", "states", "learning")}
    # the test problem starts from the initial condition, not from the config's spun-up flow
    out["run"].update({"seed": SEED, "duration": 1000.0, "diagnostics_interval": 50, "flow_state": ""})
    for key in ("output", "name"):
        out["run"].pop(key, None)
    out["flow"].update({"dimension": 3, "n": 32, "nu": 0.01})
    out["swimmers"].update({"num_swimmers": NUM_SWIMMERS})
    out["learning"].update({"epsilon": 0.2})
    return out


@pytest.fixture(scope="module")
def reference() -> dict:
    from turbswim_ros.core.engine import Engine

    engine = Engine(sections())
    for _ in range(STEPS):
        engine.step()
    return {"history": engine.learner.history.updates(), "q": engine.learner.q.copy(),
            "version": engine.learner.version, "arrivals": engine.arrivals.to_arrays()}


def test_3d_two_shard_graph_equals_engine(run_built, ros_built, tmp_path, reference):
    body = {**sections(), "graph": GRAPH}
    config = tmp_path / "graph3d.yaml"
    config.write_text(yaml.safe_dump({"/**": {"ros__parameters": body}}), encoding="utf-8")
    result = run_built(launch_command(config, tmp_path / "runs", "three_d", "--shards", "2"),
                       timeout=GRAPH_TIMEOUT_S)
    assert result.returncode == 0, (f"the 3D node graph failed (exit {result.returncode}):\n"
                                    f"{result.stdout[-6000:]}\n{result.stderr[-3000:]}")
    folder = tmp_path / "runs" / "three_d"
    got, info = extract(run_built, tmp_path, folder)
    assert reference["q"].shape == (13, 6), "3D learning has 13 states and 6 actions"
    assert got["q_final"].shape == (13, 6), f"the logged 3D Q is {got['q_final'].shape}, not 13×6"
    assert reference["history"]["swimmer_id"].size > 50, "ε = 0.2 must make Q move in the test problem"
    assert reference["arrivals"]["swimmer_id"].size > 10, "the 3D test problem must produce arrivals"
    assert np.unique(reference["history"]["state"]).size > 3, "the masters must visit several 3D states"
    assert_same_learning(got, reference, "3D, 2 shards")
    assert info["counts"].get("/turbswim/state_changes") == 2 * STEPS, (
        "both shards must report every one of the 3D graph's iterations")
