"""Counter-based random streams keyed by (seed, stream, swimmer id, step, index)."""

import numpy as np
import pytest
from scipy import stats

from turbswim_ros.core import random_streams as rs


def test_deterministic_and_in_unit_interval():
    ids = np.arange(1000)
    a = rs.uniforms(7, rs.RELEASE, ids, 3, 5)
    b = rs.uniforms(7, rs.RELEASE, ids, 3, 5)
    assert a.shape == (1000, 5)
    assert np.array_equal(a, b), "the same key must give the same numbers"
    assert np.all((a >= 0) & (a < 1)), "uniforms must lie in [0, 1)"


def test_split_and_order_invariance():
    """A swimmer's draws depend on its id only, not on the shard it is in or the call order."""
    ids = np.arange(0, 3000, 3, dtype=np.uint64)
    full = rs.uniforms(11, rs.EXPLORATION, ids, 42, 4)
    shards = np.array_split(np.arange(len(ids)), 7)
    for part in reversed(shards):
        assert np.array_equal(rs.uniforms(11, rs.EXPLORATION, ids[part], 42, 4), full[part]), \
            "draws must not depend on how swimmers are split into shards"
    perm = np.random.default_rng(0).permutation(len(ids))
    assert np.array_equal(rs.uniforms(11, rs.EXPLORATION, ids[perm], 42, 4), full[perm]), \
        "draws must not depend on the order of swimmers"
    assert np.array_equal(rs.uniforms(11, rs.EXPLORATION, ids.astype(np.int64), 42, 4), full), \
        "signed and unsigned ids are the same swimmers"
    assert np.array_equal(rs.uniforms(11, rs.EXPLORATION, ids, 42, 2), full[:, :2]), \
        "index k must not depend on how many numbers are drawn"


def test_uniformity():
    u = rs.uniforms(1, rs.RELEASE, np.arange(20000), 0, 5).ravel()
    assert stats.kstest(u, "uniform").pvalue > 1e-4, "draws must be uniform on [0, 1) (KS test)"
    counts = np.bincount((u * 50).astype(int), minlength=50)
    assert stats.chisquare(counts).pvalue > 1e-4, "draws must fill [0, 1) evenly (χ² test, 50 bins)"
    # Low bits matter too: the finest bins of a uniform must be filled evenly.
    fine = np.bincount((u * 2 ** 20).astype(np.int64) % 16, minlength=16)
    assert stats.chisquare(fine).pvalue > 1e-4, "low-order bits of the draws must be uniform"


@pytest.mark.parametrize("change", ["id", "step", "stream", "seed", "index"])
def test_independence_between_neighbouring_keys(change):
    n = 20000
    ids = np.arange(n)
    base = rs.uniforms(5, rs.RELEASE, ids, 10, 2)
    other = {
        "id": rs.uniforms(5, rs.RELEASE, ids + 1, 10, 2)[:, 0],
        "step": rs.uniforms(5, rs.RELEASE, ids, 11, 2)[:, 0],
        "stream": rs.uniforms(5, rs.EXPLORATION, ids, 10, 2)[:, 0],
        "seed": rs.uniforms(6, rs.RELEASE, ids, 10, 2)[:, 0],
        "index": base[:, 1],
    }[change]
    r = np.corrcoef(base[:, 0], other)[0, 1]
    assert abs(r) < 5 / np.sqrt(n), f"draws of neighbouring {change}s must be uncorrelated (r = {r:.4f})"
    # Stronger than uncorrelated: the pairs fill the unit square evenly.
    counts, *_ = np.histogram2d(base[:, 0], other, bins=10, range=[[0, 1], [0, 1]])
    assert stats.chisquare(counts.ravel()).pvalue > 1e-4, \
        f"pairs of draws of neighbouring {change}s must be independent (χ² on a 10×10 grid)"
    assert not np.any(base[:, 0] == other), f"a change of {change} must change the numbers"


def test_negative_steps_and_stream_keys():
    ids = np.arange(100)
    a = rs.uniforms(1, rs.RELEASE, ids, -1, 3)
    assert np.all((a >= 0) & (a < 1)) and not np.array_equal(a, rs.uniforms(1, rs.RELEASE, ids, 0, 3)), \
        "step -1 (before the first step) is a key of its own"
    keys = {rs.stream_key(p, pop) for p in (rs.RELEASE, rs.EXPLORATION) for pop in (0, 1, 2)}
    assert len(keys) == 6, "each (purpose, population) must have its own stream"
    with pytest.raises(ValueError):
        rs.uniforms(1, rs.RELEASE, np.array([-1]), 0, 1)


def test_unit_vectors_are_uniform_on_circle_and_sphere():
    u = rs.uniforms(3, rs.RELEASE, np.arange(20000), 0, 2)
    v2 = rs.unit_vectors(u, 2)
    v3 = rs.unit_vectors(u, 3)
    for v in (v2, v3):
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-15,
                                   err_msg="unit_vectors must have norm 1")
        assert np.all(np.abs(v.mean(axis=0)) < 5 / np.sqrt(len(v))), "isotropy: the mean direction is 0"
    angle = np.arctan2(v2[:, 1], v2[:, 0])
    assert stats.kstest(angle, stats.uniform(-np.pi, 2 * np.pi).cdf).pvalue > 1e-4, \
        "the polar angle on the circle must be uniform"
    for k in range(3):  # Archimedes: every Cartesian component is uniform on [-1, 1] on the sphere
        assert stats.kstest(v3[:, k], stats.uniform(-1, 2).cdf).pvalue > 1e-4, \
            f"component {k} of a uniform point on the sphere must be uniform on [-1, 1]"
