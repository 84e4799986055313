"""Torus geometry: wrapping, minimum image, distances, unit vectors (core/geometry.py)."""

import itertools
import warnings

import numpy as np

from turbswim_ros.core import geometry

L = 2.0 * np.pi


def test_wrap_lands_in_the_half_open_box():
    x = np.array([-1e-20, -L, 0.0, L, 3.5 * L, -7.25 * L, L - 1e-15, 12.0])
    w = geometry.wrap(x, L)
    assert np.all((w >= 0) & (w < L)), "wrapped positions must lie in [0, L)"
    assert w[0] == 0.0, "a tiny negative position rounds onto L and must become 0, not L"
    np.testing.assert_allclose(np.cos(w), np.cos(x), atol=1e-12,
                               err_msg="wrapping must move a position by whole periods only")


def test_minimum_image_interval_and_equivalence():
    rng = np.random.default_rng(0)
    d = rng.uniform(-10 * L, 10 * L, size=(10000, 3))
    m = geometry.minimum_image(d, L)
    assert np.all((m >= -L / 2) & (m < L / 2)), "minimum-image components must lie in [-L/2, L/2)"
    periods = (d - m) / L
    np.testing.assert_allclose(periods, np.round(periods), atol=1e-9,
                               err_msg="the minimum image must differ from d by whole periods")
    half = geometry.minimum_image(np.array([L / 2, -L / 2]), L)
    assert np.all(half == -L / 2), "exactly half a period apart maps to -L/2 (half-open convention)"


def test_torus_distance_is_the_shortest_over_periodic_images():
    rng = np.random.default_rng(1)
    for dim in (2, 3):
        a = rng.uniform(0, L, size=(500, dim))
        b = rng.uniform(0, L, size=(500, dim))
        brute = np.min([np.linalg.norm(b + np.array(s) * L - a, axis=1)
                        for s in itertools.product((-1, 0, 1), repeat=dim)], axis=0)
        got = geometry.torus_distance(a, b, L)
        np.testing.assert_allclose(got, brute, rtol=1e-13,
                                   err_msg="torus distance must be the shortest distance between images")
        np.testing.assert_array_equal(got, geometry.torus_distance(b, a, L),
                                      err_msg="torus distance must be symmetric")
        assert np.all(got <= np.sqrt(dim) * L / 2 + 1e-12), "no two points are further than √dim L/2"
        sep = geometry.torus_separation(a, b, L)
        np.testing.assert_allclose(geometry.wrap(a + sep, L), b, atol=1e-12,
                                   err_msg="a + separation(a, b) must land on b")


def test_unit_handles_zero_vectors_without_warnings():
    v = np.array([[3.0, 4.0], [0.0, 0.0], [-1e-200, 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(divide="raise", invalid="raise"):
            u = geometry.unit(v)
            f = geometry.unit(v, fallback=np.array([0.0, 1.0]))
    np.testing.assert_allclose(u[0], [0.6, 0.8], err_msg="unit() must normalise a nonzero vector")
    assert np.all(u[1] == 0.0), "a zero vector has no direction: unit() leaves it zero"
    assert np.all(f[1] == [0.0, 1.0]), "a zero vector takes the fallback direction"
    assert np.all(f[0] == u[0]), "the fallback must not touch nonzero vectors"


def test_kernels_give_the_numpy_formulas_bitwise_and_do_not_depend_on_the_batch():
    """wrap = mod(x, L) (never L) and minimum image = d − L floor(d/L + 1/2) (fixed up), bit for bit."""
    rng = np.random.default_rng(2)
    x = np.concatenate([rng.uniform(-L, 2 * L, 20000), rng.uniform(-50, 50, 2000),
                        [0.0, -0.0, L, -L, 2 * L, -1e-300, np.nextafter(L, 0), np.nextafter(-L, 0)]])
    reference = np.mod(x, L)
    reference = np.where(reference >= L, 0.0, reference)
    assert np.array_equal(geometry.wrap(x, L).view(np.int64), reference.view(np.int64)), \
        "wrap must be numpy's mod onto [0, L) bit for bit (positions of saved runs would move)"
    d = np.concatenate([rng.uniform(-L, L, 20000), rng.uniform(-50, 50, 2000),
                        [L / 2, -L / 2, np.nextafter(L / 2, 0), np.nextafter(-L / 2, -4), L, -L]])
    image = d - L * np.floor(d / L + 0.5)
    image = np.where(image >= L / 2, image - L, image)
    image = np.where(image < -L / 2, image + L, image)
    assert np.array_equal(geometry.minimum_image(d, L), image), \
        "the minimum image must be d − L floor(d/L + 1/2), corrected into [−L/2, L/2), bit for bit"
    for dim in (2, 3):
        a, b = rng.uniform(0, L, (3001, dim)), rng.uniform(0, L, (3001, dim))
        full = geometry.torus_distance(a, b, L)
        units = geometry.unit(b - a)
        for lo, hi in [(0, 1), (5, 77), (100, 3001)]:
            assert np.array_equal(geometry.torus_distance(a[lo:hi], b[lo:hi], L), full[lo:hi]), \
                "torus distances must not depend on the batch"
            assert np.array_equal(geometry.unit(b[lo:hi] - a[lo:hi]), units[lo:hi]), \
                "unit vectors must not depend on the batch"


def test_branch_free_minimum_image_picks_exactly_d_or_d_plus_minus_l():
    """Law: for |d| < L the image is one of d, d − L, d + L bitwise, in [−L/2, L/2)."""
    length = 2.0 * np.pi
    rng = np.random.default_rng(5)
    a, b = rng.uniform(0.0, length, (20_000, 2)), rng.uniform(0.0, length, (20_000, 2))
    d = b - a
    expected = np.where(d >= length / 2, d - length, np.where(d < -length / 2, d + length, d))
    got = geometry.torus_separation(a, b, length)
    assert np.array_equal(got, expected)
    assert np.all((got >= -length / 2) & (got < length / 2))
