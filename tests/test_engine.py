"""The in-process engine: reproducibility, shard invariance, the paper's arbitration."""

from __future__ import annotations

import time

import numpy as np
import pytest

from turbswim_ros.core.engine import Engine, build_flow, cached_flow_path, split_seeds
from turbswim_ros.core.params import ParameterError
from turbswim_ros.core.row_threads import available_threads

needs_two_threads = pytest.mark.skipif(available_threads() < 2, reason="numba has one thread here")


def config(seed: int = 7, *, shards: int = 1, **learning) -> dict:
    return {
        "num_shards": shards,
        "run": {"seed": seed, "diagnostics_interval": 50},
        "flow": {"n": 32, "nu": 0.01, "forcing_k_min": 2.0, "forcing_k_max": 4.0},
        "swimmers": {"num_swimmers": 120, "swim_speed_ratio": 1.5, "reorientation_ratio": 0.2},
        "learning": {"epsilon": 0.2, **learning},
    }


def run(cfg: dict, steps: int = 250) -> Engine:
    engine = Engine(cfg)
    records = [engine.step() for _ in range(steps)]
    engine.records = records
    return engine


def history(engine: Engine) -> dict[str, np.ndarray]:
    return engine.learner.history.updates()


def test_same_seed_gives_bitwise_identical_arrivals_and_q_history():
    a, b = run(config()), run(config())
    assert len(a.arrivals) > 0 and len(history(a)["step"]) > 50
    for name in ("swimmer_id", "population", "release_time", "arrival_time"):
        assert np.array_equal(getattr(a.arrivals, name), getattr(b.arrivals, name)), (
            f"reproducibility: arrivals.{name} differ for the same seed")
    for name, column in history(a).items():
        assert np.array_equal(column, history(b)[name]), f"reproducibility: Q history '{name}' differs"
    assert np.array_equal(a.learner.q, b.learner.q)
    assert np.array_equal(a.flow.state_hat, b.flow.state_hat)


def test_different_seed_gives_a_different_run():
    a, b = run(config(7), 150), run(config(8), 150)
    assert not np.array_equal(a.flow.state_hat, b.flow.state_hat), "the forcing stream must follow the seed"
    assert not np.array_equal(a.shards[0].master.target, b.shards[0].master.target), (
        "the swimmers' release stream must follow the seed")


def test_results_do_not_depend_on_the_number_of_in_process_shards():
    one, three = run(config(shards=1)), run(config(shards=3))
    for name, column in history(one).items():
        assert np.array_equal(column, history(three)[name]), (
            f"shard invariance: Q history '{name}' differs between 1 and 3 shards")
    for name in ("swimmer_id", "population", "release_time", "arrival_time"):
        assert np.array_equal(getattr(one.arrivals, name), getattr(three.arrivals, name)), (
            f"shard invariance: arrivals.{name} differ between 1 and 3 shards")


def test_exactly_one_update_per_iteration_with_state_changes():
    engine = run(config(), 200)
    with_changes = [r for r in engine.records if len(r.state_changes)]
    without = [r.step for r in engine.records if not len(r.state_changes)]
    crowded = [r for r in with_changes if len(r.state_changes) > 1]
    assert len(with_changes) >= 20 and len(crowded) >= 20, (
        f"the run must have iterations with (several) state changes to test the arbitration: "
        f"{len(with_changes)} with changes, {len(crowded)} with more than one")
    assert without, "the run must also have iterations without state changes (no update there)"
    updates = history(engine)
    assert list(updates["step"]) == [r.step for r in with_changes], (
        "arbitration: exactly one Bellman update in each iteration that has state changes, none otherwise")
    for record, swimmer in zip(with_changes, updates["swimmer_id"]):
        assert swimmer in record.state_changes.swimmer_id, (
            f"iteration {record.step}: the update must apply one of that iteration's state changes")


def test_all_rule_applies_every_state_change():
    engine = run(config(update_rule="all"), 120)
    per_step = {r.step: len(r.state_changes) for r in engine.records if len(r.state_changes)}
    assert sum(per_step.values()) >= 20 and sum(per_step.values()) > len(per_step), (
        "the run must have iterations with several state changes, or 'all' equals one per iteration")
    steps, counts = np.unique(history(engine)["step"], return_counts=True)
    assert dict(zip(steps.tolist(), counts.tolist())) == per_step, (
        "update rule 'all': one Bellman update per state change, in the iteration that sensed it")


def test_actions_use_the_q_matrix_of_earlier_iterations():
    """Q semantics shared with the node graph: actions at iteration n see the updates of iterations < n."""
    engine = Engine(config())
    shard, learner = engine.shards[0], engine.learner
    seen, after_update = [], []
    sense, process = shard.sense, learner.process

    def spy_sense(samples, step, time, dt, q):
        seen.append(q.copy())
        return sense(samples, step, time, dt, q)

    def spy_process(changes):
        applied = process(changes)
        after_update.append(learner.q.copy())
        return applied

    shard.sense, learner.process = spy_sense, spy_process
    for _ in range(150):
        engine.step()
    assert np.array_equal(seen[0], np.zeros_like(seen[0]))
    for n in range(1, len(seen)):
        assert np.array_equal(seen[n], after_update[n - 1]), (
            f"iteration {n}: actions must use Q after the update of iteration {n - 1}, before {n}'s")
    assert any(not np.array_equal(a, b) for a, b in zip(seen[1:], seen[:-1])), "Q never changed"


def test_invalid_run_sections_are_rejected_by_name():
    with pytest.raises(ParameterError, match="unknown section"):
        Engine({"flows": {}})
    with pytest.raises(ParameterError, match="num_swimmers"):
        Engine({"swimmers": {"num_swimmers": 0}})
    with pytest.raises(ParameterError, match="epsilon"):
        Engine({"learning": {"epsilon": 2.0}})


def test_auto_flow_state_spins_up_once_and_is_reused(tmp_path):
    run_params = {"flow_state": "auto", "spinup_time": 0.5, "spinup_average": 0.2,
                  "cache_dir": str(tmp_path)}
    section = {"n": 32, "nu": 0.01}
    path = cached_flow_path(section, run_params)
    assert not path.exists()
    first = build_flow(section, run_params, split_seeds(1)["flow"])
    assert path.exists(), "the spun-up flow must be cached"
    stamp = path.stat().st_mtime_ns
    second = build_flow(section, run_params, split_seeds(1)["flow"])
    assert path.stat().st_mtime_ns == stamp, "a cached flow must be reused, not spun up again"
    assert np.array_equal(first.state_hat, second.state_hat)
    assert first.reference_statistics["averaging_time"] > 0
    assert cached_flow_path({**section, "nu": 0.02}, run_params) != path, (
        "different flow parameters must not share a cached flow")


@pytest.mark.parametrize("flow_thread", [True, False])
def test_the_engine_times_each_part_of_an_iteration(flow_thread):
    """The stopwatch behind bench/paper_point.py: every part of step() charged, nothing twice
    (with the DNS step in its own thread, its time overlaps the caller's parts, never the wall's)."""
    cfg = config(shards=2)
    cfg["run"]["flow_thread"] = flow_thread
    engine = Engine(cfg)
    engine.step()
    engine.stopwatch.reset()
    start = time.perf_counter()
    for _ in range(20):
        engine.step()
    wall = time.perf_counter() - start
    parts = dict(engine.stopwatch.seconds)
    assert {"flow step", "sampling", "sense", "learner", "advance", "statistics"} <= set(parts), parts
    assert ("flow wait" in parts) == flow_thread, parts
    assert all(seconds > 0 for seconds in parts.values()), parts
    flow_step = parts.pop("flow step") if flow_thread else 0.0
    assert sum(parts.values()) <= wall, "the parts must not overlap (each lap starts where the last ended)"
    assert flow_step <= wall, "the DNS steps ran within the iterations"


@pytest.mark.parametrize("setting, dimension", [
    (("flow_thread", True), 2),
    pytest.param(("swimmer_threads", 2), 2, marks=needs_two_threads),
    pytest.param(("swimmer_threads", 2), 3, marks=[needs_two_threads, pytest.mark.slow]),
], ids=["dns_thread", "swimmer_threads_2d", "swimmer_threads_3d"])
def test_threads_change_nothing(setting, dimension):
    """run.flow_thread (the DNS step beside the swimmers' work) and run.swimmer_threads (the
    swimmers' kernels on numba's threads) give the serial run bitwise (2 shards: Q history,
    arrivals of both populations, every swimmer, the flow)."""
    runs = []
    for threaded in (True, False):
        cfg = config(shards=2, epsilon=0.3)
        if dimension == 3:
            cfg["flow"] = {"dimension": 3, "n": 16, "nu": 0.01}
        if threaded:
            cfg["run"][setting[0]] = setting[1]
        runs.append(run(cfg, steps=120))
    threaded, serial = runs
    assert len(history(serial)["step"]) > 20 and len(serial.arrivals) > 0
    assert len(set(serial.arrivals.population.tolist())) == 2, "both populations must arrive"
    for key, column in history(serial).items():
        assert np.array_equal(history(threaded)[key], column), key
    for name in ("swimmer_id", "population", "release_time", "arrival_time"):
        assert np.array_equal(getattr(threaded.arrivals, name), getattr(serial.arrivals, name)), name
    for a, b in zip(threaded.shards, serial.shards):
        for p, r in zip(a.populations, b.populations):
            assert np.array_equal(p.position, r.position) and np.array_equal(p.direction, r.direction)
        assert np.array_equal(a.state, b.state) and np.array_equal(a.action, b.action)
    assert np.array_equal(threaded.flow.state_hat, serial.flow.state_hat) and threaded.flow.time == serial.flow.time


def test_swimmer_threads_beyond_numbas_pool_are_refused_at_start_up():
    """run.swimmer_threads above NUMBA_NUM_THREADS: a ParameterError naming it and the allowed range,
    before any flow is built; 0 is refused where the run file is read."""
    top = available_threads()
    cfg = config()
    cfg["run"]["swimmer_threads"] = top + 1
    with pytest.raises(ParameterError, match=rf"'run.swimmer_threads' = {top + 1} is invalid: allowed an "
                                             rf"integer in \[1, {top}\]"):
        Engine(cfg)
    cfg["run"]["swimmer_threads"] = 0
    with pytest.raises(ParameterError, match="swimmer_threads"):
        Engine(cfg)


def test_an_engine_dropped_with_its_dns_thread_leaves_no_thread_behind():
    """Environments make a new engine at each reset: a threaded engine's worker must end with it."""
    import gc
    import threading

    cfg = config()
    cfg["run"]["flow_thread"] = True
    for _ in range(3):
        engine = Engine(cfg)
        engine.step()
        del engine
        gc.collect()
    deadline = time.monotonic() + 10
    while any(t.name.startswith("dns-step") for t in threading.enumerate()) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [t.name for t in threading.enumerate() if t.name.startswith("dns-step")]
