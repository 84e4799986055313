"""The message validators of the node graph, on rclpy messages built directly (no spinning).

Contract (``turbswim_ros.nodes.graph_io``, ``docs/protocol.md``): a message
from outside a node is either turned into exactly the arrays that were put in
it, or refused as a whole with a :class:`Rejected` whose text names the
problem: a shard id that is not this shard's (or not any shard's), array
lengths that disagree with the shard's swimmer count, non-finite values,
swimmer ids the shard does not own or that repeat, states and actions out of
range, an arrival before its release, an unknown population, a direction that
is not a unit vector, a stale or future step, positions far outside the box, a
wrong dimension or number of fields, a time step that is not finite and
positive. The CDR peeks (``turbswim_ros.io.cdr``) read a serialized message's
stamp and step without decoding it.
"""

from __future__ import annotations

import importlib
import math
import re

import numpy as np
import pytest

from turbswim_ros.core.statistics import MASTER, NAIVE, SLAVE
from turbswim_ros.io.records import NO_STATE
from turbswim_ros.nodes import array_field
from turbswim_ros.nodes.graph_io import (Rejected, arrivals_from_message, check_step, control_from_message,
                                         diagnostics_from_message, positions_from_request, q_from_message,
                                         samples_from_message, state_changes_from_message)

L = 2 * math.pi
NUM_SHARDS = 2
COUNTS = np.array([4, 3])                    # swimmers per shard, as the flow solver sees them
BOUNDS = np.array([0, 50, 100])              # global ids: shard 0 owns [0, 50), shard 1 [50, 100)
NUM_STATES, NUM_ACTIONS = 12, 4
STEP = 4
RNG = np.random.default_rng(11)


@pytest.fixture(scope="module")
def msgs(ros_built):
    return importlib.import_module("turbswim_ros.msg")


def build(cls, **fields):
    """A message of ``cls`` with ``fields``: numpy arrays through ``array.array`` (bools as a list)."""
    msg = cls()
    for name, value in fields.items():
        if isinstance(value, np.ndarray):
            value = value.tolist() if value.dtype == np.bool_ else array_field(value, value.dtype)
        setattr(msg, name, value)
    return msg


def changed(base: dict, **changes) -> dict:
    """``base`` with some fields replaced; a ``(flat index, value)`` tuple edits one entry of an array."""
    fields = dict(base)
    for name, value in changes.items():
        if isinstance(value, tuple):
            index, entry = value
            array = fields[name].copy()
            array.reshape(-1)[index] = entry
            value = array
        fields[name] = value
    return fields


def rejected(call, *texts: str) -> str:
    """Call ``call``; it must raise :class:`Rejected` whose text matches each regular expression of ``texts``."""
    with pytest.raises(Rejected) as caught:
        call()
    message = str(caught.value)
    for text in texts:
        assert re.search(text, message), f"the rejection must say {text!r}; it says {message!r}"
    return message


# ---------------------------------------------------------------------------- check_step
def test_check_step_accepts_the_current_step_and_names_stale_and_future_ones():
    assert check_step(STEP, STEP) is None
    rejected(lambda: check_step(STEP - 1, STEP), re.escape("stale step 3; the node is at step 4"))
    rejected(lambda: check_step(STEP + 1, STEP), re.escape("future step 5; the node is at step 4"))


# ---------------------------------------------------------------------------- SampleRequest
REQUEST = dict(step=STEP, shard_id=1, dimension=2, positions=RNG.uniform(0, L, (3 * COUNTS[1], 2)))


def positions(msg):
    return positions_from_request(msg, num_shards=NUM_SHARDS, dim=2, counts=COUNTS, length=L)


def test_sample_request_positions_come_back_as_sent(msgs):
    out = positions(build(msgs.SampleRequest, **REQUEST))
    np.testing.assert_array_equal(out, REQUEST["positions"])
    assert out.shape == (9, 2), "3·count rows, one column per axis"


@pytest.mark.parametrize("rows", [6, 7, 8])
def test_a_request_without_the_slaves_at_their_masters_is_accepted(msgs, rows):
    """Masters and naive swimmers (2·count rows) and the slaves apart from their master (core/twins.py)."""
    sent = REQUEST["positions"][:rows]
    out = positions(build(msgs.SampleRequest, **changed(REQUEST, positions=sent)))
    np.testing.assert_array_equal(out, sent)


BAD_REQUEST = {
    "shard": (dict(shard_id=2), "shard_id 2 outside \\[0, 1\\]"),
    "dimension": (dict(dimension=3), "dimension 3, the flow has 2"),
    "odd": (dict(positions=np.ones(17)), "positions has 17 entries, expected rows × 2 with 6 ≤ rows ≤ 9"),
    "short": (dict(positions=np.ones(10)), "positions has 10 entries, expected rows × 2 with 6 ≤ rows ≤ 9"),
    "other-shard-count": (dict(positions=np.ones(24)),  # shard 0's
                          "positions has 24 entries, expected rows × 2 with 6 ≤ rows ≤ 9"),
    "nan": (dict(positions=(5, np.nan)), "positions holds non-finite values"),
    "inf": (dict(positions=(0, np.inf)), "positions holds non-finite values"),
    "below": (dict(positions=(3, -L - 0.5)), "positions far outside the periodic box"),
    "above": (dict(positions=(8, 2 * L + 0.5)), "positions far outside the periodic box"),
}


# ---------------------------------------------------------------------------- FlowSamples
SAMPLES = dict(step=STEP, time=0.08, dt=0.02, shard_id=1, dimension=2, num_fields=3,
               field_names=["u_x", "u_y", "omega_z"], values=RNG.standard_normal((3 * COUNTS[1], 3)),
               u_rms=1.0, omega_rms=2.0, final=False)


def samples(msg):
    return samples_from_message(msg, shard_id=1, step=STEP, count=int(COUNTS[1]), rows=3 * int(COUNTS[1]),
                                num_fields=3, dim=2)


def test_flow_samples_come_back_as_sent(msgs):
    out = samples(build(msgs.FlowSamples, **SAMPLES))
    np.testing.assert_array_equal(out, SAMPLES["values"])
    assert out.shape == (9, 3)


BAD_SAMPLES = {
    "shard": (dict(shard_id=0), "shard_id 0, this shard is 1"),
    "num-fields": (dict(num_fields=6), "num_fields 6, expected 3"),
    "dt-zero": (dict(dt=0.0), "dt 0.0 not finite and positive"),
    "dt-negative": (dict(dt=-0.02), "dt -0.02 not finite and positive"),
    "dt-nan": (dict(dt=math.nan), "dt nan not finite and positive"),
    "dt-inf": (dict(dt=math.inf), "dt inf not finite and positive"),
    "time-nan": (dict(time=math.nan), "time nan .* not finite and positive"),
    "odd": (dict(values=np.zeros(26)), "values has 26 entries, expected rows × 3 with 6 ≤ rows ≤ 9"),
    "short": (dict(values=np.zeros(15)), "values has 15 entries, expected rows × 3 with 6 ≤ rows ≤ 9"),
    "other-layout": (dict(values=np.zeros(24)), "values has 8 rows, the SampleRequest of step 4 asked for 9"),
    "nan": (dict(values=(4, np.nan)), "values holds non-finite values"),
    "inf": (dict(values=(26, -np.inf)), "values holds non-finite values"),
    "stale": (dict(step=STEP - 1), "stale step 3; the node is at step 4"),
    "future": (dict(step=STEP + 1), "future step 5; the node is at step 4"),
}


def test_flow_samples_whose_dimension_contradicts_num_fields_are_rejected(msgs):
    """3 fields (u_x, u_y, ω_z) are a 2D flow's: a message saying ``dimension = 3`` is malformed."""
    msg = build(msgs.FlowSamples, **changed(SAMPLES, dimension=3))
    rejected(lambda: samples(msg), "dimension 3")


# ---------------------------------------------------------------------------- QMatrix
Q = dict(version=7, step=STEP, num_states=NUM_STATES, num_actions=NUM_ACTIONS,
         values=RNG.standard_normal((NUM_STATES, NUM_ACTIONS)))


def q_matrix(msg):
    return q_from_message(msg, num_states=NUM_STATES, num_actions=NUM_ACTIONS)


def test_q_matrix_comes_back_as_sent_and_is_a_copy(msgs):
    msg = build(msgs.QMatrix, **Q)
    q = q_matrix(msg)
    np.testing.assert_array_equal(q, Q["values"])
    msg.values[0] = 99.0
    assert q[0, 0] == Q["values"][0, 0], "the Q matrix a shard keeps must not change with the message"


BAD_Q = {
    "states": (dict(num_states=13), "Q is 13×4, expected 12×4"),
    "actions": (dict(num_actions=6), "Q is 12×6, expected 12×4"),
    "short": (dict(values=np.zeros(47)), "values has 47 entries, expected 48"),
    "nan": (dict(values=(17, np.nan)), "values holds non-finite values"),
    "inf": (dict(values=(47, -np.inf)), "values holds non-finite values"),
}


# ---------------------------------------------------------------------------- ControlAction
MASTER_IDS = np.array([50, 52, 57, 61], dtype=np.uint64)      # shard 1's masters, sorted
_ANGLES = np.array([0.3, 2.0, -1.2])
CONTROL = dict(step=STEP, shard_id=1, swimmer_id=np.array([57, 50, 61], dtype=np.uint64),
               control_direction=np.stack([np.cos(_ANGLES), np.sin(_ANGLES)], axis=1),
               action=np.array([-1, 2, -1], dtype=np.int16))


def control(msg, ids=MASTER_IDS):
    return control_from_message(msg, shard_id=1, step=STEP, ids=ids, dim=2, num_actions=NUM_ACTIONS)


def test_control_action_comes_back_as_sent(msgs):
    rows, directions, actions = control(build(msgs.ControlAction, **CONTROL))
    np.testing.assert_array_equal(rows, [2, 0, 3])
    np.testing.assert_array_equal(MASTER_IDS[rows], CONTROL["swimmer_id"])
    np.testing.assert_array_equal(directions, CONTROL["control_direction"])
    np.testing.assert_array_equal(actions, CONTROL["action"])


def test_control_action_without_actions_steers_by_direction(msgs):
    msg = build(msgs.ControlAction, **{k: v for k, v in CONTROL.items() if k != "action"})
    _, directions, actions = control(msg)
    np.testing.assert_array_equal(actions, [-1, -1, -1])
    np.testing.assert_array_equal(directions, CONTROL["control_direction"])


def test_control_direction_of_a_row_with_an_action_is_not_checked(msgs):
    """``control_direction`` is ignored where ``action`` >= 0 (msg/ControlAction.msg)."""
    msg = build(msgs.ControlAction, **changed(CONTROL, control_direction=(2, np.nan)))   # row 1: action 2
    _, _, actions = control(msg)
    np.testing.assert_array_equal(actions, CONTROL["action"])


BAD_CONTROL = {
    "shard": (dict(shard_id=0), "shard_id 0, this shard is 1"),
    "direction-length": (dict(control_direction=np.ones(5)), "control_direction has 5 entries, expected 6"),
    "action-length": (dict(action=np.array([-1, 2], dtype=np.int16)), "action has 2 entries, expected 3"),
    "unknown-id": (dict(swimmer_id=(1, 51)), "1 swimmer id\\(s\\) not owned by shard 1"),
    "id-past-end": (dict(swimmer_id=(2, 99)), "1 swimmer id\\(s\\) not owned by shard 1"),
    "ids-of-shard-0": (dict(swimmer_id=np.array([3, 50, 12], dtype=np.uint64)),
                       "2 swimmer id\\(s\\) not owned by shard 1"),
    "duplicate": (dict(swimmer_id=(2, 57)), "a swimmer id appears twice"),
    "action-high": (dict(action=(1, NUM_ACTIONS)), "action outside \\[-1, 3\\]"),
    "action-low": (dict(action=(0, -2)), "action outside \\[-1, 3\\]"),
    "direction-nan": (dict(control_direction=(0, np.nan)), "control_direction holds non-finite values"),
    "direction-inf": (dict(control_direction=(5, np.inf)), "control_direction holds non-finite values"),
    "not-unit": (dict(control_direction=np.array([[0.6, 0.7], [1, 0], [0, 1]])),
                 "control_direction rows are not unit vectors"),
    "not-unit-by-1e-3": (dict(control_direction=np.array([[1, 0], [1, 0], [0, 1.001]])),   # row 1 has an action
                         "control_direction rows are not unit vectors"),
    "stale": (dict(step=STEP - 1), "stale step 3; the node is at step 4"),
    "future": (dict(step=STEP + 1), "future step 5; the node is at step 4"),
}


def test_control_action_for_a_shard_without_masters_is_rejected(msgs):
    msg = build(msgs.ControlAction, **CONTROL)
    rejected(lambda: control(msg, ids=np.zeros(0, np.uint64)), "3 swimmer id\\(s\\) not owned by shard 1")


# ---------------------------------------------------------------------------- StateChanges
CHANGES = dict(step=STEP, time=0.08, shard_id=1, swimmer_id=np.array([52, 60, 99], dtype=np.uint64),
               previous_state=np.array([0, 11, 3], dtype=np.uint16),
               action=np.array([3, 0, 1], dtype=np.uint16),
               next_state=np.array([5, 2, NO_STATE], dtype=np.uint16),     # the last one is terminal
               reward=np.array([0.1, -0.2, 0.3]), terminal=np.array([False, False, True]),
               num_arrivals=1, final=False)


def state_changes(msg):
    return state_changes_from_message(msg, num_shards=NUM_SHARDS, bounds=BOUNDS, num_states=NUM_STATES,
                                      num_actions=NUM_ACTIONS)


def test_state_changes_come_back_as_sent(msgs):
    out = state_changes(build(msgs.StateChanges, **CHANGES))
    assert out.step == STEP
    for name in ("swimmer_id", "previous_state", "action", "reward", "terminal"):
        np.testing.assert_array_equal(getattr(out, name), CHANGES[name], err_msg=name)
    np.testing.assert_array_equal(out.next_state, [5, 2, -1], err_msg="a terminal row's NO_STATE becomes -1")


BAD_CHANGES = {
    "shard": (dict(shard_id=2), "shard_id 2 outside \\[0, 1\\]"),
    **{f"{name}-length": (dict(**{name: CHANGES[name][:2]}), f"{name} has 2 entries, expected 3")
       for name in ("previous_state", "action", "next_state", "reward", "terminal")},
    "id-below": (dict(swimmer_id=(0, 49)), "swimmer id\\(s\\) outside shard 1's \\[50, 100\\)"),
    "id-above": (dict(swimmer_id=(2, 100)), "swimmer id\\(s\\) outside shard 1's \\[50, 100\\)"),
    "duplicate": (dict(swimmer_id=(2, 52)), "a swimmer has more than one state change"),
    "reward-nan": (dict(reward=(1, np.nan)), "reward holds non-finite values"),
    "reward-inf": (dict(reward=(0, np.inf)), "reward holds non-finite values"),
    "previous-state": (dict(previous_state=(1, NUM_STATES)), "previous_state outside \\[0, 12\\)"),
    "action": (dict(action=(0, NUM_ACTIONS)), "action outside \\[0, 4\\)"),
    "next-state": (dict(next_state=(0, NUM_STATES)), "next_state outside \\[0, 12\\)"),
    "no-state-live": (dict(next_state=(1, NO_STATE)), "next_state outside \\[0, 12\\)"),   # on a live row
}


# ---------------------------------------------------------------------------- Arrivals
ARRIVALS = dict(step=STEP, time=0.08, shard_id=1,
                swimmer_id=np.array([52, 52, 77], dtype=np.uint64),      # master 52 and naive 52: two swimmers
                population=np.array([MASTER, NAIVE, MASTER], dtype=np.uint8),
                release_time=np.array([0.0, 0.5, 1.0]), arrival_time=np.array([1.5, 2.0, 1.25]))


def arrivals(msg):
    return arrivals_from_message(msg, num_shards=NUM_SHARDS, bounds=BOUNDS)


def test_arrivals_come_back_as_sent(msgs):
    out = arrivals(build(msgs.Arrivals, **ARRIVALS))
    for name in ("swimmer_id", "population", "release_time", "arrival_time"):
        np.testing.assert_array_equal(getattr(out, name), ARRIVALS[name], err_msg=name)


BAD_ARRIVALS = {
    "shard": (dict(shard_id=2), "shard_id 2 outside \\[0, 1\\]"),
    **{f"{name}-length": (dict(**{name: ARRIVALS[name][:2]}), f"{name} has 2 entries, expected 3")
       for name in ("population", "release_time", "arrival_time")},
    "id-below": (dict(swimmer_id=(2, 10)), "swimmer id\\(s\\) outside shard 1's \\[50, 100\\)"),
    "id-above": (dict(swimmer_id=(2, 100)), "swimmer id\\(s\\) outside shard 1's \\[50, 100\\)"),
    "slave": (dict(population=(0, SLAVE)), "population must be 0 \\(smart\\) or 2 \\(naive\\)"),
    "population-7": (dict(population=(2, 7)), "population must be 0 \\(smart\\) or 2 \\(naive\\)"),
    "release-nan": (dict(release_time=(1, np.nan)), "release_time holds non-finite values"),
    "arrival-inf": (dict(arrival_time=(2, np.inf)), "arrival_time holds non-finite values"),
    "before-release": (dict(arrival_time=(2, 0.999)), "an arrival precedes its release"),
}


# ---------------------------------------------------------------------------- every rejection
REJECTIONS = [("SampleRequest", REQUEST, positions, BAD_REQUEST),
              ("FlowSamples", SAMPLES, samples, BAD_SAMPLES),
              ("QMatrix", Q, q_matrix, BAD_Q),
              ("ControlAction", CONTROL, control, BAD_CONTROL),
              ("StateChanges", CHANGES, state_changes, BAD_CHANGES),
              ("Arrivals", ARRIVALS, arrivals, BAD_ARRIVALS)]
"""(message type, a valid message's fields, its validator, {rejection id: (changed fields, text)})."""


@pytest.mark.parametrize("type_name, base, validator, changes, text", [
    pytest.param(type_name, base, validator, changes, text, id=f"{type_name}-{case}")
    for type_name, base, validator, table in REJECTIONS for case, (changes, text) in table.items()])
def test_a_bad_message_is_rejected_naming_the_problem(msgs, type_name, base, validator, changes, text):
    msg = build(getattr(msgs, type_name), **changed(base, **changes))
    rejected(lambda: validator(msg), text)


def test_arrivals_naming_one_swimmer_twice_are_rejected(msgs):
    """A swimmer reaches its target at most once per iteration (it is then released again):
    the same (population, swimmer id) twice in one Arrivals message would count one travel time twice."""
    msg = build(msgs.Arrivals, **changed(ARRIVALS, population=(1, MASTER)))      # master 52 twice
    rejected(lambda: arrivals(msg), "(?i)twice|more than once|more than one|duplicate")


# ---------------------------------------------------------------------------- FlowDiagnostics
DIAGNOSTIC_SCALARS = dict(time=0.08, dt=0.02, energy=0.5, enstrophy=12.0, u_rms=0.58, omega_rms=4.1,
                          tau_omega=1 / 4.1, taylor_microscale=0.3, reynolds_lambda=17.0, kmax_eta=1.4,
                          injection_rate=0.9)
DIAGNOSTICS = dict(step=STEP, **DIAGNOSTIC_SCALARS, wavenumber=np.arange(1.0, 6.0),
                   energy_spectrum=RNG.uniform(0, 1, 5))


def test_flow_diagnostics_come_back_as_sent(msgs):
    step, values = diagnostics_from_message(build(msgs.FlowDiagnostics, **DIAGNOSTICS))
    assert step == STEP and values == DIAGNOSTIC_SCALARS


@pytest.mark.parametrize("name", sorted(DIAGNOSTIC_SCALARS))
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_flow_diagnostics_with_a_non_finite_scalar_are_rejected(msgs, name, bad):
    msg = build(msgs.FlowDiagnostics, **changed(DIAGNOSTICS, **{name: bad}))
    rejected(lambda: diagnostics_from_message(msg), "flow diagnostics hold non-finite values")


# ---------------------------------------------------------------------------- CDR peeks
PEEKED = [("FlowSamples", SAMPLES), ("SampleRequest", REQUEST), ("StateChanges", CHANGES),
          ("Arrivals", ARRIVALS), ("ControlAction", CONTROL)]


def serialized(msgs, name, fields, *, sec=0, nanosec=0, frame_id="", step=STEP) -> bytes:
    from rclpy.serialization import serialize_message

    msg = build(getattr(msgs, name), **changed(fields, step=step))
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = sec, nanosec, frame_id
    return serialize_message(msg)


@pytest.mark.parametrize("name, fields", PEEKED, ids=[n for n, _ in PEEKED])
def test_peek_stamp_ns_reads_the_header_stamp_of_a_serialized_message(msgs, name, fields):
    from turbswim_ros.io.cdr import peek_stamp_ns

    for sec, nanosec in ((0, 0), (3, 5), (2**31 - 1, 999_999_999)):
        data = serialized(msgs, name, fields, sec=sec, nanosec=nanosec, frame_id="map")
        assert peek_stamp_ns(data) == sec * 1_000_000_000 + nanosec, f"{name} stamp {sec} s {nanosec} ns"
    assert peek_stamp_ns(memoryview(data)) == (2**31 - 1) * 1_000_000_000 + 999_999_999
    assert peek_stamp_ns(serialized(msgs, name, fields, sec=-1)) is None, "a negative stamp is no stamp"
    assert peek_stamp_ns(serialized(msgs, name, fields, nanosec=1_000_000_000)) is None, \
        "nanosec must lie below 10⁹"
    assert peek_stamp_ns(data[:11]) is None, "too short to hold a stamp"


@pytest.mark.parametrize("name, fields", PEEKED, ids=[n for n, _ in PEEKED])
def test_peek_step_reads_the_step_after_the_header(msgs, name, fields):
    from turbswim_ros.io.cdr import peek_step

    for frame_id in ("", "a", "abc", "abcd", "abcdefg"):            # every padding before the uint64 step
        for step in (0, 4, 2**40 + 3, 2**64 - 1):
            data = serialized(msgs, name, fields, sec=7, nanosec=9, frame_id=frame_id, step=step)
            assert peek_step(data) == step, f"{name}: step {step} after frame_id {frame_id!r}"
    header_end = 4 + 8 + 4 + len("abcdefg") + 1
    assert peek_step(data[:header_end + 4]) is None, "cut inside the step: unreadable"
    assert peek_step(data[:8]) is None, "cut inside the header: unreadable"
