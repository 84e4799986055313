"""Planned FFTs: numpy conventions, aligned reused buffers, bitwise reproducibility across processes."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pyfftw
import pytest

from turbswim_ros.core.fft import RealFFT

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("n,dim,batch", [(16, 2, 3), (8, 3, 2)])
def test_transforms_follow_numpy_rfftn_conventions(n, dim, batch):
    rng = np.random.default_rng(1)
    fft = RealFFT(n, dim, batch=batch)
    data = rng.standard_normal(fft.physical.shape)
    fft.physical[...] = data
    fft.forward()
    axes = tuple(range(1, dim + 1))
    expected = np.fft.rfftn(data, axes=axes)
    assert np.allclose(fft.spectral, expected, rtol=0, atol=1e-12 * np.abs(expected).max()), \
        "forward transform must equal numpy.fft.rfftn (unnormalised)"
    fft.spectral[...] = expected
    fft.backward()
    assert np.allclose(fft.physical, n**dim * data, rtol=0, atol=1e-11 * n**dim), \
        "backward transform must invert forward up to the factor n^dim"


@pytest.mark.parametrize("n,dim", [(16, 2), (18, 2), (256, 2), (12, 3), (32, 3)])
def test_truncated_transforms_are_exact_on_dealiased_fields(n, dim):
    """Law: pruning the pencils the 2/3 rule empties changes nothing but rounding — backward of a
    dealiased spectrum, and forward on the kept modes, equal numpy's full transforms; and a
    mode just outside the kept band is indeed dropped (so the test sees the pruning)."""
    from turbswim_ros.core.fft import kept_index
    from turbswim_ros.core.grid import SpectralGrid

    grid, rng, batch = SpectralGrid(n, dim), np.random.default_rng(3), 2
    axes = tuple(range(1, dim + 1))
    data = rng.standard_normal((batch,) + (n,) * dim)
    dealiased = np.fft.rfftn(data, axes=axes) * grid.kept
    fft = RealFFT(n, dim, batch=batch, truncated=True)
    fft.spectral[...] = dealiased
    expected = np.fft.irfftn(dealiased, s=(n,) * dim, axes=axes) * n**dim
    assert np.abs(fft.backward() - expected).max() <= 1e-13 * np.abs(expected).max()
    fft.physical[...] = data
    full = np.fft.rfftn(data, axes=axes)
    error = np.abs((fft.forward() - full) * grid.kept).max()
    assert error <= 1e-13 * np.abs(full).max(), "forward must be exact on every kept mode"
    assert kept_index(n) == max(k for k in range(n) if 3 * k < n)
    beyond = np.zeros_like(dealiased)
    beyond[(0,) + (1,) * (dim - 1) + (kept_index(n) + 1,)] = 1.0      # the first last-axis mode cut
    fft.spectral[...] = beyond
    plane_wave = np.fft.irfftn(beyond, s=(n,) * dim, axes=axes) * n**dim
    assert np.abs(fft.backward() - plane_wave).max() > 0.5, (
        "outside the kept band the first-axis transform must be skipped (this test would not see it)")


def test_buffers_are_aligned_and_reused():
    fft = RealFFT(32, 2, batch=2)
    physical, spectral = fft.physical, fft.spectral
    assert pyfftw.is_byte_aligned(physical) and pyfftw.is_byte_aligned(spectral), \
        "FFT buffers must be SIMD-aligned (else pyFFTW copies)"
    fft.physical[...] = 1.0
    assert fft.forward() is spectral and fft.backward() is physical, \
        "transforms must run in the preallocated buffers, not allocate new ones"


_CHILD = textwrap.dedent("""
    import hashlib, sys
    import numpy as np
    from turbswim_ros.core.flow import Flow
    digest = hashlib.sha256()
    for params, steps in (({"n": 32, "seed": 3}, 6), ({"dimension": 3, "n": 16, "seed": 3}, 4)):
        flow = Flow(params)
        for _ in range(steps):
            flow.step()
        digest.update(flow.state_hat.tobytes())
        digest.update(flow.sampling_fields().tobytes())
    print(digest.hexdigest())
""")


def _child(wisdom: Path) -> str:
    env = dict(os.environ, TURBSWIM_FFTW_WISDOM=str(wisdom), PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True,
                          text=True, timeout=120, check=True)
    return done.stdout.strip()


def test_two_processes_give_bitwise_identical_flows(tmp_path):
    wisdom = tmp_path / "wisdom.pickle"
    first = _child(wisdom)   # plans with FFTW_MEASURE and writes the wisdom
    assert wisdom.exists(), "planning must store its wisdom for other processes"
    second = _child(wisdom)  # plans from the stored wisdom
    assert len(first) == 64 and first == second, \
        "reproducibility: two processes with the same parameters must give bitwise identical flows"
