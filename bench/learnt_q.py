"""A learnt Q matrix for the benches: the swimmers' cost depends on the policy being followed.

A slave whose master swims along T̂ (action 0) is its master's twin and is
neither sampled nor integrated (``turbswim_ros/core/twins.py``), so an
iteration of a trained point costs less than one of a run's first steps,
where Q = 0 and the random tie-break picks T̂ for a quarter of the states
entered. :data:`LEARNT_Q` is the Q of the paper grid's point Ṽ_s = 1,
B̃ = 0.5, seed 3 at the end of its 1,000 τ_Ω (``docs/reproduction.md``,
section 5: greedy action 0 in 9 of the 12 states, ≈ 73 % of the states
entered in the measurement phase), rounded to three digits.

    --q zero       Q = 0, the start of training (the default)
    --q learnt     :data:`LEARNT_Q`
    --q PATH       the ``q`` of a learner checkpoint (``learner_checkpoint.npz``) or a ``.npy`` file
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

LEARNT_Q = np.array([
    [1.30e-03, 2.16e-02, 2.08e-04, 2.62e-04],
    [2.05e-02, -5.49e-04, -1.14e-02, -1.68e-07],
    [2.17e-02, -6.08e-03, -1.90e-04, -3.98e-04],
    [1.86e-06, -6.98e-05, -6.42e-05, 3.03e-02],
    [1.96e-02, -8.92e-04, -2.94e-04, -1.20e-03],
    [1.95e-02, -9.92e-03, -1.55e-01, -4.21e-03],
    [1.94e-02, -2.30e-03, -4.99e-03, -2.00e-02],
    [2.18e-02, -4.34e-03, -8.85e-03, -1.06e-02],
    [1.95e-02, -7.98e-05, 2.40e-03, -4.91e-04],
    [1.79e-02, -1.06e-03, -8.87e-04, -3.55e-04],
    [2.01e-02, -4.28e-03, -2.27e-03, -2.84e-04],
    [4.13e-05, -1.11e-04, 2.87e-02, -1.56e-02],
])


def add_argument(parser) -> None:
    """The ``--q`` option of a bench (see the module docstring)."""
    parser.add_argument("--q", default="zero", metavar="zero|learnt|PATH",
                        help="the Q matrix the masters follow from the first iteration (default: zero)")


def start_q(spec: str, shape: tuple[int, int]) -> np.ndarray | None:
    """The Q matrix of ``--q spec`` (``None`` for ``zero``: the learner's own start), checked against ``shape``."""
    if spec == "zero":
        return None
    if spec == "learnt":
        q = LEARNT_Q
    else:
        path = Path(spec)
        q = np.load(path)["q"] if path.suffix == ".npz" else np.load(path)
    q = np.asarray(q, dtype=np.float64)
    if q.shape != tuple(shape):
        raise SystemExit(f"--q {spec}: Q has shape {q.shape}, this run's is {tuple(shape)}")
    return q
