"""Periodic bilinear / trilinear interpolation of stacked fields (core/sampling.py)."""

import numpy as np
import pytest

from turbswim_ros.core.sampling import interpolate

L = 2.0 * np.pi


def _grid_coordinates(n: int, dim: int) -> list[np.ndarray]:
    axis = np.arange(n) * L / n
    return np.meshgrid(*([axis] * dim), indexing="ij")


@pytest.mark.parametrize("dim,n", [(2, 16), (3, 8)])
def test_exact_at_grid_points_and_their_periodic_images(dim, n):
    rng = np.random.default_rng(1)
    fields = rng.standard_normal((4,) + (n,) * dim)
    index = rng.integers(0, n, size=(200, dim))
    shift = rng.integers(-3, 4, size=(200, dim))  # whole periods, negative ones included
    positions = index * (L / n) + shift * L
    got = interpolate(fields, positions, L)
    expected = fields[(slice(None),) + tuple(index.T)].T
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12,
                               err_msg="interpolation must reproduce the collocation values at grid "
                                       "points and their periodic images")


@pytest.mark.parametrize("dim,n", [(2, 16), (3, 8)])
def test_exact_for_multilinear_fields_within_a_cell(dim, n):
    """Bi/trilinear interpolation reproduces a + Σ b_i x_i + products of distinct x_i exactly."""
    rng = np.random.default_rng(2)
    coords = _grid_coordinates(n, dim)
    a, b, c = rng.standard_normal(3)
    if dim == 2:
        x, y = coords
        field = a + b * x - c * y + 0.3 * x * y
        law = lambda p: a + b * p[:, 0] - c * p[:, 1] + 0.3 * p[:, 0] * p[:, 1]  # noqa: E731
    else:
        x, y, z = coords
        field = a + b * x - c * y + 0.5 * z + 0.2 * x * y * z - 0.1 * y * z
        law = lambda p: (a + b * p[:, 0] - c * p[:, 1] + 0.5 * p[:, 2]  # noqa: E731
                         + 0.2 * p[:, 0] * p[:, 1] * p[:, 2] - 0.1 * p[:, 1] * p[:, 2])
    # Stay off the last cell, where the periodic field jumps back to its x = 0 value.
    positions = rng.uniform(0.0, (n - 1) * L / n, size=(500, dim))
    got = interpolate(field[None], positions, L)[:, 0]
    np.testing.assert_allclose(got, law(positions), rtol=0, atol=1e-11,
                               err_msg="interpolation must be exact for fields multilinear in a cell")


@pytest.mark.parametrize("dim,n", [(2, 12), (3, 6)])
def test_periodic_across_the_boundary(dim, n):
    rng = np.random.default_rng(3)
    fields = rng.standard_normal((2,) + (n,) * dim)
    h = L / n
    # A point in the last cell along axis 0 interpolates between index n-1 and index 0.
    t = 0.3
    position = np.zeros((1, dim))
    position[0, 0] = (n - 1 + t) * h
    got = interpolate(fields, position, L)[0]
    expected = (1 - t) * fields[(slice(None), n - 1) + (0,) * (dim - 1)] + t * fields[(slice(None), 0) + (0,) * (dim - 1)]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12,
                               err_msg="the last cell must close periodically onto index 0")
    # Shifting by whole periods (either sign) changes nothing beyond round-off.
    positions = rng.uniform(0, L, size=(300, dim))
    images = positions + rng.integers(-5, 6, size=(300, dim)) * L
    np.testing.assert_allclose(interpolate(fields, images, L), interpolate(fields, positions, L),
                               rtol=0, atol=1e-12, err_msg="interpolation must be L-periodic")
    # Continuity across x = 0: approaching from both sides gives the grid value.
    eps = 1e-9
    sides = np.array([[-eps] + [0.0] * (dim - 1), [eps] + [0.0] * (dim - 1)])
    values = interpolate(fields, sides, L)
    np.testing.assert_allclose(values, np.repeat(fields[(slice(None),) + (0,) * dim][None], 2, 0),
                               rtol=0, atol=1e-7, err_msg="interpolant must be continuous across x = 0")


@pytest.mark.parametrize("dim,n,count", [(2, 32, 5000), (3, 16, 5000)])
def test_batching_is_bitwise_invariant(dim, n, count):
    """interpolate(f, X)[a:b] == interpolate(f, X[a:b]) exactly, serial or threaded, in any order."""
    rng = np.random.default_rng(4)
    fields = rng.standard_normal((dim + (1 if dim == 2 else 3),) + (n,) * dim)
    positions = rng.uniform(-L, 2 * L, size=(count, dim))
    full = interpolate(fields, positions, L)
    for a, b in [(0, 1), (7, 1000), (100, 4100), (0, count)]:  # below and above the 3D sorting threshold
        assert np.array_equal(interpolate(fields, positions[a:b], L), full[a:b]), \
            f"samples of rows {a}:{b} depend on the batch they were computed in"
    perm = rng.permutation(count)
    assert np.array_equal(interpolate(fields, positions[perm], L), full[perm]), \
        "samples depend on the order of the swimmers"
    assert np.array_equal(interpolate(fields, positions, L, threads=2), full), \
        "threaded sampling must give bitwise the serial numbers"


def test_each_field_of_the_stack_is_sampled_independently():
    rng = np.random.default_rng(5)
    fields = rng.standard_normal((3, 8, 8, 8))
    positions = rng.uniform(0, L, size=(50, 3))
    stacked = interpolate(fields, positions, L)
    for f in range(3):
        assert np.array_equal(interpolate(fields[f:f + 1], positions, L)[:, 0], stacked[:, f]), \
            "a field's samples must not depend on the other fields of the stack"
    assert interpolate(fields, np.empty((0, 3)), L).shape == (0, 3)


def test_rejects_bad_input():
    fields = np.zeros((3, 8, 8))
    with pytest.raises(ValueError, match="positions"):
        interpolate(fields, np.zeros((4, 3)), L)
    with pytest.raises(ValueError, match="finite"):
        interpolate(fields, np.array([[np.nan, 0.0]]), L)
    with pytest.raises(ValueError, match="shape"):
        interpolate(np.zeros((3, 8, 4)), np.zeros((4, 2)), L)
