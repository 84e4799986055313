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


# Values computed with the original vectorised-numpy implementation (before the numba
# kernel), as float.hex: the streams must keep giving exactly these numbers, or every
# saved run would change its releases and explorations.
_REFERENCE_IDS = np.array([0, 1, 7, 123456789, 2**40 + 3, 2**64 - 1], dtype=np.uint64)
_REFERENCE = {
    (0, 0, 0, 3): [
        ['0x1.e2b96a69ad7f4p-2', '0x1.4ba6eb172b724p-1', '0x1.3f2457685a6c0p-6'],
        ['0x1.e7753b3d66070p-3', '0x1.ce1d964951058p-1', '0x1.e38906e662700p-7'],
        ['0x1.27e8e093a711bp-1', '0x1.b75357e3352f4p-3', '0x1.4ea773a14a232p-1'],
        ['0x1.8722c422ea710p-1', '0x1.4e6048bd19020p-5', '0x1.11704e4ade96ap-2'],
        ['0x1.80db453f5a3bfp-1', '0x1.e026b267949a3p-1', '0x1.27f8a22c5ecb0p-4'],
        ['0x1.045379aeb1972p-1', '0x1.8804cd08bc0bep-1', '0x1.b17b02c283dc8p-1']],
    (12345, 256, -1, 4): [
        ['0x1.297e7409cbe48p-2', '0x1.35320e4f92274p-1', '0x1.101405236677ap-2', '0x1.e09f868b18385p-1'],
        ['0x1.09dadaff09650p-2', '0x1.7da93a6724d48p-3', '0x1.c88ce62728264p-1', '0x1.47e31df3dab38p-2'],
        ['0x1.c833841971da0p-5', '0x1.08d59a0c4dbd3p-1', '0x1.2ae422b1ba60cp-3', '0x1.882a06ffd58ccp-3'],
        ['0x1.d556d16d606c1p-1', '0x1.da9ee858a95f8p-1', '0x1.8db07bfa9dc2cp-2', '0x1.b5640024fcc08p-4'],
        ['0x1.7bfb01a8fab66p-1', '0x1.d4172ce36ce08p-1', '0x1.9c505226390b3p-1', '0x1.12d3e7e20d6cap-1'],
        ['0x1.8dcfe3eec3830p-3', '0x1.45fd3e41de32cp-1', '0x1.5512e482c3fe4p-2', '0x1.76a28731cd5f0p-4']],
    (2**63 + 5, 514, 987654, 2): [
        ['0x1.682c3bcc84530p-1', '0x1.61abdb47e034ap-1'],
        ['0x1.58c1372f3413cp-1', '0x1.d7101bb7ee995p-1'],
        ['0x1.a44b1d054cc94p-2', '0x1.4286e6cf126c2p-1'],
        ['0x1.56e4c63ced1d3p-1', '0x1.2e06bab2fd480p-8'],
        ['0x1.61eb02646d2cap-2', '0x1.6dc7b29d97763p-1'],
        ['0x1.a7bf72ddd355cp-2', '0x1.7572d3cb1127fp-1']],
}


@pytest.mark.parametrize("key", sorted(_REFERENCE))
def test_streams_reproduce_the_reference_values_bitwise(key):
    seed, stream, step, count = key
    expected = np.array([[float.fromhex(v) for v in row] for row in _REFERENCE[key]])
    got = rs.uniforms(seed, stream, _REFERENCE_IDS, step, count)
    assert np.array_equal(got, expected), (
        f"the counter-based stream (seed={seed}, stream={stream}, step={step}) changed its values: "
        "a run's release geometry and exploration would not be reproducible")
    signed = rs.uniforms(seed, stream, _REFERENCE_IDS[:-1].astype(np.int64), step, count)
    assert np.array_equal(signed, expected[:-1]), "signed ids must hash like the same unsigned ids"
