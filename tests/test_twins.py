"""Twins: a slave that is its master's copy is neither sampled nor integrated, and nothing changes.

``core/twins.py`` skips the slaves whose master swims along T̂ since their last
re-initialisation. Every run here is compared, to the last bit, with the same
run computing every slave (``SwimmerShard.every_slave``: each slave sampled at
its own position and integrated from its own row at every iteration), over
the controllers, 2D and 3D, shard layouts, B = 0 and ties; and the shortcut
must actually be taken (counted rows).
"""

from __future__ import annotations

import numpy as np
import pytest

from turbswim_ros.core.engine import Engine
from turbswim_ros.core.shard import SwimmerShard
from turbswim_ros.core.states import state_space

from test_shard import cellular_samples

L = 2.0 * np.pi


def config(dim: int = 2, controller: str = "adversarial_q", shards: int = 1, tie_break: str = "lowest",
           epsilon: float = 0.2, reorientation: float = 0.2, swimmers: int = 200) -> dict:
    flow = ({"dimension": 2, "n": 32, "nu": 0.01, "forcing_k_min": 2.0, "forcing_k_max": 4.0} if dim == 2
            else {"dimension": 3, "n": 16, "nu": 0.01})
    return {"num_shards": shards, "run": {"seed": 7, "diagnostics_interval": 50}, "flow": flow,
            "swimmers": {"num_swimmers": swimmers, "swim_speed_ratio": 1.5, "reorientation_ratio": reorientation,
                         "controller": controller},
            "learning": {"epsilon": epsilon, "tie_break": tie_break}}


def run(cfg: dict, steps: int, every_slave: bool) -> tuple[Engine, list]:
    engine = Engine(cfg)
    for shard in engine.shards:
        shard.every_slave = every_slave
    return engine, [engine.step() for _ in range(steps)]


def rows(engine: Engine) -> dict[str, np.ndarray]:
    """Every row of every population (the slaves' read through ``shard.slave``: twins written first)."""
    out = {}
    for s in engine.shards:
        for name, pop in zip(("master", "slave", "naive"), s.populations):
            for field in ("position", "direction", "target", "previous_sample", "release_time", "has_history",
                          "frozen"):
                out[f"shard {s.shard_id} {name}.{field}"] = getattr(pop, field).copy()
        out[f"shard {s.shard_id} state"], out[f"shard {s.shard_id} action"] = s.state.copy(), s.action.copy()
    return out


CASES = {
    "2D, ε-greedy, lowest ties": config(),
    "2D, ε-greedy, random ties, 2 shards": config(shards=2, tie_break="random"),
    "2D, greedy (ε = 0)": config(epsilon=0.0, tie_break="random"),
    "2D, B = 0": config(reorientation=0.0, epsilon=0.01, tie_break="random"),
    "2D, naive": config(controller="naive"),
    "2D, surfing": config(controller="surfing"),
    "2D, compensating": config(controller="compensating"),
    "3D, ε-greedy, random ties, 2 shards": config(dim=3, shards=2, tie_break="random", swimmers=120),
}


@pytest.mark.parametrize("name", list(CASES))
def test_skipping_the_twins_gives_bitwise_the_run_that_computes_every_slave(name):
    steps = 250
    fast, fast_records = run(CASES[name], steps, every_slave=False)
    slow, slow_records = run(CASES[name], steps, every_slave=True)
    for a, b in zip(fast_records, slow_records):
        for field in ("swimmer_id", "previous_state", "action", "next_state", "reward", "terminal"):
            assert np.array_equal(getattr(a.state_changes, field), getattr(b.state_changes, field)), (
                f"{name}: iteration {a.step}: state changes' {field} differ with and without the twins")
    for field in ("swimmer_id", "population", "release_time", "arrival_time"):
        assert np.array_equal(getattr(fast.arrivals, field), getattr(slow.arrivals, field)), (
            f"{name}: arrivals.{field} differ with and without the twins")
    assert np.array_equal(fast.learner.q, slow.learner.q), f"{name}: Q differs"
    mine, theirs = rows(fast), rows(slow)
    for key in mine:
        assert np.array_equal(mine[key].view(np.uint8), theirs[key].view(np.uint8)), (
            f"{name}: {key} differs (bit for bit) with and without the twins")
    count = sum(s.num_local for s in fast.shards) * steps
    sampled, integrated = sum(s.slaves_computed for s in fast.shards)
    assert tuple(sum(s.slaves_computed for s in slow.shards)) == (count, count), (
        "every_slave samples and integrates every slave at every iteration")
    assert len(fast.arrivals) > 0 and sum(len(r.state_changes) for r in fast_records) > 50
    if CASES[name]["swimmers"]["controller"] in ("naive", "adversarial_q"):
        assert sampled < 0.9 * count and integrated < 0.9 * count, (
            f"{name}: the twins must be skipped (slaves sampled {sampled}, integrated {integrated} of {count})")


def test_a_naive_controller_makes_every_slave_a_twin_and_samples_only_masters_and_naive():
    engine = Engine(config(controller="naive"))
    shard = engine.shards[0]
    for _ in range(100):
        positions = shard.sample_positions()
        assert len(positions) == 2 * shard.num_local == shard.sample_rows
        engine.step()
    assert tuple(shard.slaves_computed) == (0, 0)


def test_a_parted_slave_swims_on_from_its_masters_row():
    """Masters acting T̂⊥ in even states part from their slaves at once; the slave's step from its
    master's row (with ô = its own T̂) must be what the step of a slave computed all along gives."""
    q = np.zeros((12, 4))
    q[::2, 2] = 1.0
    params = {"num_swimmers": 80, "controller": "adversarial_q", "swim_speed_ratio": 1.0, "reorientation_ratio": 0.5}

    def shard(every: bool) -> SwimmerShard:
        s = SwimmerShard(params, state_space(2), dim=2, length=L, seed=99, u_rms=1.0, omega_rms=1.0, epsilon=0.0,
                         tie_break="lowest")
        s.every_slave = every
        return s

    fast, slow, dt, parted = shard(False), shard(True), 0.02, 0
    for step in range(300):
        for s in (fast, slow):
            s.sense(cellular_samples(s.sample_positions()), step, step * dt, dt, q)
        before = fast.twin.copy()
        for s in (fast, slow):
            s.advance(dt)
        parted += np.count_nonzero(before & ~fast.twin)
        for field in ("position", "direction", "previous_sample", "has_history"):
            assert np.array_equal(getattr(fast.slave, field), getattr(slow.slave, field)), (
                f"step {step}: slave {field} differs between the twin shortcut and every slave computed")
    assert parted > 50, f"expected pairs to part (a master leaving T̂): {parted}"
    assert 0 < fast.twin.mean() < 1


def test_samples_of_every_slave_are_accepted_and_give_the_same_numbers():
    """sense takes the block of sample_positions or all 3·count rows (each slave at its own position)."""
    q = np.zeros((12, 4))
    q[::3, 1] = 1.0
    params = {"num_swimmers": 60, "controller": "adversarial_q"}
    a, b = (SwimmerShard(params, state_space(2), dim=2, length=L, seed=5, u_rms=1.0, omega_rms=1.0, epsilon=0.0,
                         tie_break="lowest") for _ in range(2))
    dt, shorter = 0.02, 0
    for step in range(150):
        compact = a.sample_positions()
        full = np.concatenate([p.position for p in b.populations])
        assert a.sample_rows == len(compact) <= len(full) == 3 * a.num_local
        shorter += len(compact) < len(full)
        ra = a.sense(cellular_samples(compact), step, step * dt, dt, q)
        rb = b.sense(cellular_samples(full), step, step * dt, dt, q)
        for field in ("swimmer_id", "reward", "next_state"):
            assert np.array_equal(getattr(ra.state_changes, field), getattr(rb.state_changes, field))
        a.advance(dt)
        b.advance(dt)
    assert shorter > 100
    with pytest.raises(ValueError, match="rows of sample_positions"):
        a.sample_positions()
        a.sense(cellular_samples(a.sample_positions())[:-1], 150, 150 * dt, dt, q)
