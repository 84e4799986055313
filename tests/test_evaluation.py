"""Frozen-policy evaluation: the policy does not move, seeds are fresh, engine and graph agree.

* ``frozen_config`` sets ε = 0, ``update_rule: none`` and the seed, and does
  not touch the caller's configuration.
* A frozen run applies no Bellman update and draws nothing for arbitration;
  its Q at the end is the trained Q.
* The same evaluation seed gives bitwise the same arrivals; another seed
  gives others (new releases, new forcing).
* The verdict over seeds is a Student t interval of the per-seed ratios; a
  single seed gives no verdict.
* ``evaluate`` with the graph runner gives bitwise the arrivals of the engine
  runner for the same seeds (one code path behind both).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from scipy import stats

from turbswim_ros.core.engine import Engine
from turbswim_ros.core.statistics import t_interval
from turbswim_ros.core.evaluation import (FROZEN_LEARNING, PolicyEvaluation, SeedOutcome, frozen_config,
                                          frozen_overrides)
from turbswim_ros.core.statistics import ArrivalLog

CONFIG = {"run": {"seed": 1, "duration": 1000.0}, "flow": {"dimension": 2, "n": 16},
          "swimmers": {"num_swimmers": 60}, "learning": {"epsilon": 0.2}}
TRAIN_STEPS, EVAL_STEPS = 300, 200


def test_frozen_config_freezes_and_reseeds_without_touching_the_input():
    before = json.dumps(CONFIG, sort_keys=True)
    frozen = frozen_config(CONFIG, 42, fresh_flow=True)
    assert json.dumps(CONFIG, sort_keys=True) == before, "frozen_config must not modify its input"
    assert frozen["learning"]["epsilon"] == 0.0 and frozen["learning"]["update_rule"] == "none"
    assert frozen["run"]["seed"] == 42 and frozen["flow"]["seed"] == 42
    assert "seed" not in frozen_config(CONFIG, 42)["flow"], "the flow seed changes only with fresh_flow"
    assert set(frozen_overrides(5)) == {"learning.epsilon=0.0", "learning.update_rule=none", "run.seed=5"}
    assert FROZEN_LEARNING == {"epsilon": 0.0, "update_rule": "none"}


def test_t_interval_is_the_student_interval_over_seeds():
    values = [0.81, 0.93, 0.77, 0.88]
    mean, low, high = t_interval(values, 0.9)
    want = stats.t.interval(0.9, len(values) - 1, loc=np.mean(values), scale=stats.sem(values))
    assert mean == pytest.approx(np.mean(values)) and (low, high) == pytest.approx(want, rel=1e-12)
    assert math.isnan(t_interval([0.8])[1]), "one seed has no interval"


def test_verdict_needs_an_interval_over_seeds_clear_of_one():
    def outcomes(ratios):
        return [SeedOutcome(k, smart=r * 10.0, naive=10.0) for k, r in enumerate(ratios)]
    assert PolicyEvaluation(outcomes([0.7, 0.75, 0.72])).verdict() == "smart faster"
    assert PolicyEvaluation(outcomes([1.3, 1.25, 1.32])).verdict() == "naive faster"
    assert PolicyEvaluation(outcomes([0.7, 1.3, 1.0])).verdict() == "no significant difference"
    assert "no verdict" in PolicyEvaluation(outcomes([0.5])).verdict()
    record = PolicyEvaluation(outcomes([0.7, 0.75, 0.72])).to_dict()
    assert record["ratio_smart_over_naive"]["mean"] == pytest.approx(np.mean([0.7, 0.75, 0.72]))
    assert [s["seed"] for s in record["seeds"]] == [0, 1, 2]


@pytest.fixture(scope="module")
def trained_q() -> np.ndarray:
    engine = Engine(CONFIG)
    engine.run(steps=TRAIN_STEPS)
    assert np.count_nonzero(engine.learner.q) > 0, "the training must have learnt something"
    return engine.learner.q.copy()


def _frozen_run(q: np.ndarray, seed: int) -> tuple[Engine, ArrivalLog]:
    engine = Engine(frozen_config(CONFIG, seed))
    engine.learner.resume_from(q, version=0)
    draws = engine.learner.rng.bit_generator.state
    engine.run(steps=EVAL_STEPS)
    assert engine.learner.rng.bit_generator.state == draws, "a frozen policy draws no arbitration"
    return engine, engine.arrivals


def test_a_frozen_run_keeps_the_trained_q_and_applies_no_update(trained_q):
    engine, arrivals = _frozen_run(trained_q, 11)
    assert np.array_equal(engine.learner.q, trained_q), "the frozen policy's Q must not change"
    assert len(engine.learner.history) == 0, "a frozen run applies no Bellman update"
    assert len(arrivals) > 0, "the evaluation must see arrivals to judge anything"


def test_same_seed_same_arrivals_other_seed_other_arrivals(trained_q):
    _, a = _frozen_run(trained_q, 11)
    _, b = _frozen_run(trained_q, 11)
    _, c = _frozen_run(trained_q, 12)
    for name, column in a.to_arrays().items():
        assert np.array_equal(column, b.to_arrays()[name]), f"same seed, different {name}"
    assert not (len(a) == len(c) and np.array_equal(a.arrival_time, c.arrival_time)), (
        "another evaluation seed must give other releases and forcing")


def test_evaluate_command_engine_and_graph_agree(trained_q, run_built, ros_built, tmp_path):
    from turbswim_ros.core.learner import Learner

    learner = Learner(*trained_q.shape, {}, seed=0)
    learner.resume_from(trained_q, version=TRAIN_STEPS)
    policy = tmp_path / "policy.npz"
    learner.checkpoint(policy)
    body = {**{k: dict(v) for k, v in CONFIG.items()}, "graph": {"timeout_s": 60.0}}
    config = tmp_path / "run.yaml"
    config.write_text(yaml.safe_dump({"/**": {"ros__parameters": body}}), encoding="utf-8")
    results = {}
    for runner in ("engine", "graph"):
        out = tmp_path / runner
        result = run_built(["python", "-P", "-m", "turbswim_ros.cli.evaluate", "--config", str(config),
                            "--policy", str(policy), "--seeds", "21", "22", "--steps", str(EVAL_STEPS),
                            "--runner", runner, "--out", str(out)], timeout=300)
        assert result.returncode == 0, f"evaluate --runner {runner} failed:\n{result.stdout}\n{result.stderr}"
        record = json.loads((out / "evaluation.json").read_text())
        assert [s["seed"] for s in record["seeds"]] == [21, 22]
        ratios = [s["ratio"] for s in record["seeds"]]
        assert record["ratio_smart_over_naive"]["mean"] == pytest.approx(np.mean(ratios))
        results[runner] = record
        for seed in (21, 22):
            summary = json.loads((out / f"seed_{seed}" / "summary.json").read_text())
            assert summary["counts"]["q_updates"] == 0, f"{runner} seed {seed}: the policy learnt"
    for a, b in zip(results["engine"]["seeds"], results["graph"]["seeds"]):
        assert a["arrivals"] == b["arrivals"] and a["smart"] == b["smart"] and a["naive"] == b["naive"], (
            f"seed {a['seed']}: the graph's frozen evaluation must equal the engine's bitwise: {a} vs {b}")
    for seed in (21, 22):
        engine_csv = (tmp_path / "engine" / f"seed_{seed}" / "arrivals.csv").read_text()
        graph_csv = (tmp_path / "graph" / f"seed_{seed}" / "arrivals.csv").read_text()
        assert engine_csv == graph_csv, f"seed {seed}: arrivals differ between engine and graph"


def test_a_frozen_3d_policy_keeps_its_q_and_acts_greedily():
    """3D (13 states × 6 actions): the frozen policy's Q stays, and a master's recorded actions are
    its greedy ones (ε = 0, ties lowest) for the states it left."""
    config = {"run": {"seed": 4}, "flow": {"dimension": 3, "n": 16}, "swimmers": {"num_swimmers": 40},
              "learning": {"tie_break": "lowest"}}
    q = np.random.default_rng(6).normal(size=(13, 6))
    engine = Engine(frozen_config(config, 9))
    engine.learner.resume_from(q, version=0)
    changes = [engine.step().state_changes for _ in range(120)]
    assert np.array_equal(engine.learner.q, q) and len(engine.learner.history) == 0
    previous = np.concatenate([c.previous_state for c in changes])
    actions = np.concatenate([c.action for c in changes])
    assert previous.size > 10, "the test needs state changes"
    np.testing.assert_array_equal(actions, np.argmax(q, axis=1)[previous],
                                  err_msg="a frozen greedy policy must take argmax_a Q(s, a) in every state")
