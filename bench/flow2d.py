"""Benchmark: milliseconds per 2D DNS step at 256² against the FFT lower bound.

The bound is the time of the real FFTs one integrating-factor RK3 step needs
(13: at every stage 2 inverse for u, v and 2 forward for Basdevant's products
u v, v² − u², plus the inverse of ω at the first stage for the swimmers' sampling
fields), timed with planned full transforms in the same run. The
solver itself uses truncated transforms (``RealFFT(truncated=True)``: the
pencils the 2/3 rule empties are skipped); their time is printed too, so the
step's own non-FFT overhead is visible. All are medians over ``--repeats``
blocks, measured alternately so that load from other processes affects them
alike. Ends with ``ratio: <step / bound>``
(target ≤ 1.5, issue #14).

    python bench/flow2d.py [--n 256] [--threads 1] [--repeats 7] [--steps 40]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from turbswim_ros.core.fft import RealFFT  # noqa: E402
from turbswim_ros.core.flow import Flow  # noqa: E402

INVERSE, FORWARD = 3 + 2 + 2, 2 + 2 + 2
"""Real transforms of one step: (u, v, ω) + (u, v) + (u, v) inverse, (u v, v² − u²) × 3 forward."""


def fft_bound(fft: RealFFT, inverse: int, forward: int, calls: int) -> float:
    """Seconds for ``inverse`` c2r + ``forward`` r2c transforms (mean over ``calls`` rounds)."""
    start = time.perf_counter()
    for _ in range(calls):
        for _ in range(inverse):
            fft.backward()
        for _ in range(forward):
            fft.forward()
    return (time.perf_counter() - start) / calls


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=256)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--steps", type=int, default=40)
    args = parser.parse_args(argv)

    flow = Flow({"dimension": 2, "n": args.n, "threads": args.threads})
    fft = RealFFT(args.n, 2, batch=1, threads=args.threads)
    truncated = RealFFT(args.n, 2, batch=1, threads=args.threads, truncated=True)
    fft.physical[...] = flow.velocity()[0]
    fft.forward()
    for _ in range(5):  # warm-up: numba kernels, FFTW plans, caches
        flow.step()
    fft_bound(fft, INVERSE, FORWARD, 5)
    fft_bound(truncated, INVERSE, FORWARD, 5)
    dt = flow.cfl_dt()
    steps, bounds, truncated_bounds = [], [], []
    for _ in range(args.repeats):
        start = time.perf_counter()
        for _ in range(args.steps):
            flow.step(dt)
        steps.append((time.perf_counter() - start) / args.steps)
        bounds.append(fft_bound(fft, INVERSE, FORWARD, args.steps))
        truncated_bounds.append(fft_bound(truncated, INVERSE, FORWARD, args.steps))
    step_ms, bound_ms = 1e3 * statistics.median(steps), 1e3 * statistics.median(bounds)
    truncated_ms = 1e3 * statistics.median(truncated_bounds)
    stage_ms = step_ms / 3
    print(f"2D DNS {args.n}², integrating-factor RK3, threads={args.threads}, dt={dt:.3g}")
    print(f"step (median of {args.repeats} x {args.steps}): {step_ms:.3f} ms  ({stage_ms:.3f} ms per stage)")
    print(f"FFT lower bound ({INVERSE + FORWARD} real FFTs, full plans): {bound_ms:.3f} ms")
    print(f"the same {INVERSE + FORWARD} truncated (the solver's plans): {truncated_ms:.3f} ms, "
          f"step/truncated {step_ms / truncated_ms:.3f}")
    ratio = step_ms / bound_ms
    print(f"ratio: {ratio:.3f}")
    return ratio


if __name__ == "__main__":
    main()
