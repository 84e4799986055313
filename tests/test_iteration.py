"""The one definition of an iteration (turbswim_ros.core.iteration): its order and its refusals.

The engine and the graph's nodes both run these objects, so their checks are
the graph's protection against messages out of order: a report of the wrong
step or a second one, arrivals that come before their report or after a
later step, counts that disagree. No rclpy here.
"""

from __future__ import annotations

import numpy as np
import pytest

from turbswim_ros.core.iteration import (ArrivalJoiner, FlowSide, LearnerSide, ProtocolError, RunClock, reward_bound,
                                         ShardReport, merge_arrivals)
from turbswim_ros.core.learner import Learner
from turbswim_ros.core.qlearning import StateChanges
from turbswim_ros.core.shard import Arrivals
from turbswim_ros.core.statistics import MASTER, NAIVE


def batch(ids, population, release=0.0, arrival=1.0) -> Arrivals:
    ids = np.asarray(ids, np.uint64)
    return Arrivals(ids, np.full(ids.size, population, np.uint8), np.full(ids.size, release),
                    np.full(ids.size, arrival))


def report(shard: int, step: int, num_arrivals: int = 0, final: bool = False, ids=(), time=None,
           reward: float = 1.0) -> ShardReport:
    ids = np.asarray(ids, np.uint64)
    n = ids.size
    changes = StateChanges(step, swimmer_id=ids, previous_state=np.zeros(n, np.int64),
                           action=np.zeros(n, np.int64), next_state=np.ones(n, np.int64),
                           reward=np.full(n, reward), terminal=np.zeros(n, bool))
    return ShardReport(shard, step, 0.5 * step if time is None else time, changes, num_arrivals, final)


def test_run_clock_ends_at_the_first_step_that_reaches_the_end_time_or_max_steps():
    clock = RunClock(end_time=1.0)
    assert not clock.is_final(0, 0.5, 0.25) and clock.is_final(1, 0.75, 0.25), "t_n + dt_n >= end"
    assert RunClock(end_time=1e9, max_steps=3).is_final(2, 0.0, 0.1), "the max_steps-th iteration is final"
    assert not RunClock(end_time=1e9, max_steps=0).is_final(10**6, 0.0, 0.1), "max_steps 0: no limit"


def test_arrivals_out_of_order_are_joined_in_step_order_and_engine_order():
    joiner = ArrivalJoiner()
    joiner.add(1, 1, batch([7], NAIVE))                 # step 1 arrives before step 0 is reported
    joiner.expect(1, {0: 0, 1: 1})
    assert joiner.completed() == [], "step 1 must wait for step 0"
    joiner.add(0, 1, batch([9, 5], NAIVE))
    joiner.expect(0, {0: 1, 1: 2})
    assert joiner.completed() == [], "step 0 waits for shard 0's announced arrival"
    joiner.add(0, 0, batch([3], MASTER))
    done = joiner.completed()
    assert [step for step, _, _ in done] == [0, 1], "steps come out in order once complete"
    merged = done[0][1]
    assert merged.swimmer_id.tolist() == [3, 5, 9] and merged.population.tolist() == [MASTER, NAIVE, NAIVE], \
        "within a step: ordered by (population, swimmer id), as the engine orders them"
    assert done[0][2] == [0, 1] and done[1][2] == [1], "which shards' batches were used"
    assert not joiner.waiting


def test_arrivals_that_contradict_their_report_are_refused():
    joiner = ArrivalJoiner()
    joiner.expect(0, {0: 2})
    with pytest.raises(ProtocolError, match="the shard reported 2"):
        joiner.check(0, 0, batch([1], MASTER), latest_step=1)
    with pytest.raises(ProtocolError, match="future step 5"):
        joiner.check(5, 0, batch([1], MASTER), latest_step=1)
    with pytest.raises(ProtocolError, match="no arrivals"):
        joiner.check(0, 0, batch([], MASTER), latest_step=1)
    joiner.add(1, 0, batch([4, 6], MASTER))             # came early, and disagrees with its report
    joiner.add(0, 0, batch([1, 2], MASTER))
    joiner.expect(1, {0: 1})
    done = joiner.completed()
    assert [len(m) for _, m, _ in done] == [2, 0] and joiner.rejected == [(1, 0, "2 arrivals, the shard reported 1")]
    with pytest.raises(ProtocolError, match="stale step 0"):
        joiner.check(0, 0, batch([1], MASTER), latest_step=3)


def test_learner_side_refuses_stale_future_duplicate_and_late_reports():
    side = LearnerSide(Learner(4, 2, seed=1), num_shards=2)
    side.add(report(0, 0))
    with pytest.raises(ProtocolError, match="second message"):
        side.add(report(0, 0))
    with pytest.raises(ProtocolError, match="future step 1"):
        side.add(report(1, 1))
    with pytest.raises(ProtocolError, match="outside"):
        side.add(report(2, 0))
    assert not side.ready and side.missing() == [1]
    side.add(report(1, 0, ids=[3]))
    result = side.process()
    assert result.step == 0 and len(result.applied) == 1 and side.learner.version == 1
    with pytest.raises(ProtocolError, match="stale step 0"):
        side.add(report(0, 0))
    side.add(report(0, 1, final=True))
    with pytest.raises(ProtocolError, match="disagree with shard 0"):
        side.add(report(1, 1))                   # every shard has t_n and final from the same start
    side.add(report(1, 1, final=True))
    assert side.process().final
    with pytest.raises(ProtocolError, match="the run is over"):
        side.add(report(0, 2))


def test_learner_side_refuses_what_no_iteration_of_the_run_can_report():
    """Semantic checks on what enters Q: a time that goes back, a `final` the run's clock denies
    (or omits where the run ends), a reward beyond the physical bound |R^AD| <= L√d/2."""
    bound = reward_bound(2, 2 * np.pi)
    assert bound == pytest.approx(np.pi * np.sqrt(2))
    assert reward_bound(3, 2 * np.pi) == pytest.approx(np.pi * np.sqrt(3))
    side = LearnerSide(Learner(4, 2, seed=1), num_shards=1, reward_limit=bound)
    side.clock, side.dt_max = RunClock(end_time=2.0, max_steps=0), 0.25
    with pytest.raises(ProtocolError, match="beyond the physical bound"):
        side.add(report(0, 0, ids=[1], reward=1.01 * bound))
    with pytest.raises(ProtocolError, match="beyond the physical bound"):
        side.add(report(0, 0, ids=[1], reward=np.nan))
    with pytest.raises(ProtocolError, match="before the run's end"):
        side.add(report(0, 0, final=True, time=1.0))          # 1.0 + dt_max < 2.0: cannot be the last
    side.add(report(0, 0, ids=[1], reward=-0.99 * bound, time=1.0))
    side.process()
    with pytest.raises(ProtocolError, match="not after"):
        side.add(report(0, 1, time=1.0))
    with pytest.raises(ProtocolError, match="where the run ends"):
        side.add(report(0, 1, time=2.0))                      # t >= t_end: this step is the last
    side.add(report(0, 1, final=True, time=1.8))              # 1.8 + dt >= 2.0 for some dt <= 0.25
    assert side.process().final

    side = LearnerSide(Learner(4, 2, seed=1), num_shards=1)
    side.clock, side.dt_max = RunClock(end_time=np.inf, max_steps=2), 0.25
    with pytest.raises(ProtocolError, match="before the run's end"):
        side.add(report(0, 0, final=True))
    side.add(report(0, 0)), side.process()
    with pytest.raises(ProtocolError, match="where the run ends"):
        side.add(report(0, 1))                                # the max_steps-th step is final
    side.add(report(0, 1, final=True))
    assert side.process().final


def test_learner_side_joins_reports_sorted_by_swimmer_id_whatever_their_order():
    a, b = LearnerSide(Learner(4, 2, seed=3), 2), LearnerSide(Learner(4, 2, seed=3), 2)
    a.add(report(0, 0, ids=[1, 2])), a.add(report(1, 0, ids=[5]))
    b.add(report(1, 0, ids=[5])), b.add(report(0, 0, ids=[1, 2]))
    ra, rb = a.process(), b.process()
    assert ra.changes.swimmer_id.tolist() == rb.changes.swimmer_id.tolist() == [1, 2, 5]
    assert ra.applied.swimmer_id.tolist() == rb.applied.swimmer_id.tolist(), \
        "arbitration must not depend on the order in which shards report"


class _Flow:
    """A stand-in flow with a known CFL step (the protocol, not the DNS, is under test)."""

    def __init__(self) -> None:
        self.time, self.steps = 0.0, []

    def cfl_dt(self) -> float:
        return 0.25

    def step(self, dt: float) -> None:
        self.steps.append(dt)
        self.time += dt

    def sample(self, positions):
        return positions


def test_flow_side_announces_time_dt_and_final_then_advances():
    flow = _Flow()
    side = FlowSide(flow, RunClock(end_time=0.6))
    starts = []
    while True:
        start = side.begin()
        starts.append(start)
        side.advance()
        if start.final:
            break
    assert [(s.step, s.time, s.final) for s in starts] == [(0, 0.0, False), (1, 0.25, False), (2, 0.5, True)]
    assert flow.steps == [0.25] * 3 and side.step == 3
    with pytest.raises(ProtocolError):
        side.advance()


@pytest.mark.parametrize("dim, gradient", [(2, False), (2, True), (3, True)])
def test_held_fields_sample_what_the_flow_sampled_after_it_steps_on(dim, gradient):
    """FlowSide.hold: the samples of iteration n taken from the copy, after the DNS has stepped to
    t_{n+1}, are bitwise what FlowSide.sample gave at t_n (the graph's flow solver stepping ahead)."""
    from turbswim_ros.core.flow import Flow

    flow = Flow({"dimension": dim, "n": 16, "seed": 3})
    side = FlowSide(flow, RunClock(end_time=1.0), gradient=gradient)
    positions = np.random.default_rng(5).uniform(-1.0, 7.0, (57, dim))
    side.begin()
    held = side.hold()
    before = side.sample(positions)
    side.advance()
    moved = side.sample(positions)
    after = held.sample(positions)
    assert after.shape == before.shape == (57, (dim + (1 if dim == 2 else 3)) + (dim * dim if gradient else 0))
    assert np.array_equal(after, before), "the held fields' samples differ from the flow's at t_n"
    assert not np.array_equal(moved, before), "the flow did not step on: the test would prove nothing"


def test_merge_of_no_batches_is_empty():
    assert len(merge_arrivals([])) == 0
