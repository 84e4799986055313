"""Slaves that are bitwise copies of their masters: sampled and integrated once for both.

A slave is re-initialised to its master at each of the master's state changes
(and at each release) and then swims along its own T̂, naively. Until the next
change its master holds the action it chose on entering the state; where that
action is T̂ (action 0, the learnt choice in most states of the paper's control
maps, ``docs/reproduction.md``), master and slave obey the same equations
from the same row and stay bitwise equal: the flow sampled at the slave's
position is the master's sample, the slave's step is the master's step, its
reward ``|X^Sl − X^T| − |X − X^T|`` is 0. Such a slave (a *twin*) is neither
sampled nor integrated, and its row is not even written: it *is* its master's
row until the pair parts.

The shard keeps a flag per pair (:attr:`.shard.SwimmerShard.twin`), by
induction: set where the slave is re-initialised to its master (a state
change, a release: the re-initialisation is the flag), kept through a step
only where the master's ô is the slave's, i.e. the master's T̂ at sensing, bit
for bit (:func:`part_pairs`; the other inputs of the step, X, p̂, the history,
u and ω, are then equal by construction). Where the pair parts, the slave's
row is written from its master's, as it stands before the step, and from then
on the slave is computed. Nothing is assumed about the controller: ε-greedy,
surfing, compensating or an external ô, a slave is skipped only where
computing it would give its master's numbers exactly (``tests/test_twins.py``
checks it against runs that compute every slave).

* :func:`sample_layout` — before sampling: the row of each slave's sample in
  the shard's sample block ``[masters, slaves apart from their master, naive]``;
* :func:`part_pairs` — before the step: the twins whose master leaves T̂ get
  their own row;
* :func:`write_twins` — whenever the slaves' rows are read from outside (a
  log of swimmer states, an environment): every twin's row from its master's.
"""

from __future__ import annotations

import numba
import numpy as np

from .sensing import copy_row, copy_rows

__all__ = ["part_pairs", "sample_layout", "write_twins"]


def sample_layout(twin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sample row of each slave, and the mask of the slaves to sample (those apart from their master).

    ``rows[i]`` is ``i`` (its master's row) for a twin, else ``count + j`` for
    the j-th slave apart, in id order: the rows of the block
    ``[masters (count), slaves apart, naive (count)]`` that
    :meth:`.shard.SwimmerShard.sample_positions` asks for.
    """
    count = len(twin)
    apart = ~twin
    rows = np.arange(count, dtype=np.int64)
    rows[apart] = count + np.arange(count - np.count_nonzero(twin), dtype=np.int64)
    return rows, apart


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _part_pairs(master, slave, target_direction, target_bits, control_bits, twin, every, dims):
    m_frozen, m_velocity, m_vorticity = master.frozen, master.velocity, master.vorticity
    s_control, s_velocity, s_vorticity = slave.control, slave.velocity, slave.vorticity
    for i in range(twin.shape[0]):
        if not twin[i] or (m_frozen[i] and not every):  # a frozen pair (a release) sits still: ô is not read
            continue
        same = not every
        for k in range(control_bits.shape[1]):   # branch-free: an early exit ran several times slower
            same &= control_bits[i, k] == target_bits[i, k]
        if not same:   # the slave's own row: its master's before the step, ô = its T̂, the master's samples
            twin[i] = False
            copy_row(slave, master, i, dims)
            for k in range(len(dims)):
                s_control[i, k] = target_direction[i, k]
                s_velocity[i, k] = m_velocity[i, k]
            for k in range(m_vorticity.shape[1]):
                s_vorticity[i, k] = m_vorticity[i, k]


def part_pairs(master, slave, target_direction: np.ndarray, twin: np.ndarray, dims: tuple, *,
               every: bool = False) -> None:
    """Before the step: the twins whose master's ô is not its T̂ (``target_direction``, at sensing) part.

    ``master``, ``slave``: :class:`.sensing.PopulationArrays` after the sense
    pass; ``twin`` (bool, per pair) is updated in place. A parting slave's row
    is written from its master's as it stands before the step (X, p̂, target,
    clock, history, flags), with the master's samples and ô = T̂: what it
    would hold had it been computed all along.
    Rare (a fraction of the state changes), so the rows are copied one by one.
    ``every=True`` parts every pair (the reference the shortcut is tested against).
    """
    _part_pairs(master, slave, target_direction, target_direction.view(np.int64),
                master.control.view(np.int64), twin, bool(every), dims)


def write_twins(master, slave, twin: np.ndarray, dims: tuple) -> None:
    """Every twin's row (X, p̂, target, clock, history, flags) := its master's, for a reader of the slaves."""
    if twin.any():
        copy_rows(slave, master, np.flatnonzero(twin), dims)
