"""Several runs on one DNS (core/flow_sharing.py): each run bitwise the run it is alone.

The swimmers do not act on the flow, so runs that share their ``flow`` section
and seed swim in the same flow step for step; one DNS serves them all. Checked
here on the core (2D and 3D, the leader's forcing stream included) and through
the sweep (``sweep.points_per_process``: the points of one seed in one
process give the same result files and summaries as one process each).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from sweep_points import point_results, run_serially

from turbswim_ros.core.engine import Engine
from turbswim_ros.core.flow_sharing import SharedFlowEngines, flow_key
from turbswim_ros.core.params import ParameterError
from turbswim_ros.sweep.grid import load_sweep, share_groups
from turbswim_ros.sweep.point import MARKER
from turbswim_ros.sweep.runner import SweepRunner

REPO = Path(__file__).resolve().parents[1]
GRID = [(0.5, 0.25), (1.0, 0.5), (2.0, 2.0)]


def configs(dim: int, n: int, flow_state: str = "") -> list[dict]:
    base = {"num_shards": 1, "run": {"seed": 5, "flow_state": flow_state},
            "flow": {"dimension": dim, "n": n}, "learning": {"epsilon": 0.05}}
    out = []
    for vs, b in GRID:
        c = copy.deepcopy(base)
        c["swimmers"] = {"num_swimmers": 300, "swim_speed_ratio": vs, "reorientation_ratio": b}
        out.append(c)
    return out


def state(engine: Engine) -> dict[str, np.ndarray]:
    shard = engine.shards[0]
    arrays = {"q": engine.learner.q, "flow": engine.flow.state_hat, "state": shard.state, "action": shard.action,
              "arrival_time": engine.arrivals.arrival_time, "arrival_id": engine.arrivals.swimmer_id,
              "history": engine.learner.history.to_arrays()["history_q_new"]}
    for name, population in zip(("master", "slave", "naive"), shard.populations):
        arrays[f"{name}_position"], arrays[f"{name}_direction"] = population.position, population.direction
    return arrays


@pytest.mark.parametrize("dim, n, steps, flow_thread", [(2, 64, 200, False), (3, 16, 25, False),
                                                      (2, 64, 120, True)])
def test_runs_on_one_dns_are_bitwise_the_runs_alone(dim, n, steps, flow_thread):
    """Law: one-way coupling. Three (Ṽ_s, B̃) runs of one seed on one flow end bitwise where each
    ends alone: Q and its update history, every swimmer, the arrivals, and the flow itself (also
    with the shared DNS stepping in a thread of its own, ``run.flow_thread``, against runs alone
    without it)."""
    shared_configs = configs(dim, n)
    for c in shared_configs:
        c["run"]["flow_thread"] = flow_thread
    group = SharedFlowEngines(shared_configs)
    for _ in range(steps):
        group.step()
    arrivals, updates = 0, 0
    assert all(e.flow is group.flow for e in group.engines)
    for config, shared in zip(configs(dim, n), group.engines):
        alone = Engine(config)
        for _ in range(steps):
            alone.step()
        expected, got = state(alone), state(shared)
        for name in expected:
            assert np.array_equal(expected[name], got[name]), \
                f"{dim}D Ṽ_s, B̃ = {config['swimmers']['swim_speed_ratio']}, " \
                f"{config['swimmers']['reorientation_ratio']}: {name} differs from the run alone"
        arrivals += len(alone.arrivals)
        updates += len(expected["history"])
    assert updates > 0 and (arrivals > 0 or dim == 3), "the runs must learn (and in 2D arrive) to compare"


def test_runs_that_do_not_share_their_flow_are_refused_by_name():
    a, b = configs(2, 64)[:2]
    b["run"]["seed"] = 6
    with pytest.raises(ParameterError, match=r"runs \[1\] do not share run 0's flow.*seed"):
        SharedFlowEngines([a, b])
    c = copy.deepcopy(a)
    c["run"]["name"], c["run"]["diagnostics_interval"] = "elsewhere", 7   # where and how often it logs
    assert flow_key(a) == flow_key(c)
    c["flow"]["nu"] = 0.01
    assert flow_key(a) != flow_key(c)


def grid(tmp: Path, cache: Path, **overrides) -> dict:
    data = yaml.safe_load((REPO / "config" / "sweep_tiny.yaml").read_text(encoding="utf-8"))
    data["sweep"].update(name="shared", output=str(tmp / "runs"), cache_dir=str(cache), n=16, num_swimmers=20,
                         swim_speed_ratios=[1.0, 2.0], reorientation_ratios=[0.5], seeds=[1, 2],
                         training_tau=3.0, measurement_tau=3.0, diagnostics_interval=50)
    data["sweep"].update(overrides)
    data["base"]["run"].update(spinup_time=2.0, spinup_average=1.0)
    return data


def test_share_groups_put_the_points_of_one_seed_together_up_to_the_size(tmp_path):
    sweep = load_sweep(grid(tmp_path, tmp_path / "cache", points_per_process=3, reorientation_ratios=[0.5, 2.0]))
    groups = [[p.name for p in g] for g in share_groups(sweep, sweep.points)]
    assert sorted(map(len, groups)) == [1, 1, 3, 3], groups      # 4 points a seed, at most 3 a process
    for group in groups:
        assert len({name.split("_seed")[1] for name in group}) == 1, f"a group mixes seeds: {group}"
    assert sorted(sum(groups, [])) == sorted(p.name for p in sweep.points)
    one = load_sweep(grid(tmp_path, tmp_path / "cache"))
    assert [[p.name for p in g] for g in share_groups(one, one.points)] == [[p.name] for p in one.points]


def test_a_sweep_with_shared_dns_gives_each_point_its_result_alone(tmp_path):
    """Each seed's points in one process (sweep.points_per_process) are bitwise the points run one per
    process, and their markers say which points shared the DNS."""
    cache = tmp_path / "cache"
    reference = run_serially(load_sweep(grid(tmp_path / "alone", cache)))

    shared = load_sweep(grid(tmp_path / "shared", cache, points_per_process=4))
    log = tmp_path / "driver.log"
    with open(log, "w") as out:
        outcome = SweepRunner(shared, processes=1, out=out, report_every_s=1.0).run()
    assert outcome.status == 0, log.read_text()
    assert "4 points in 2 process(es)" in log.read_text()
    for point in shared.points:
        folder = shared.point_folder(point)
        assert point_results(folder) == reference[point.name], f"{point.name} differs from its run alone"
        marker = json.loads((folder / MARKER).read_text())
        assert point.name in marker["shared_flow"] and len(marker["shared_flow"]) == 2
