"""Benchmark: time per 3D DNS step at 64³ and 128³ against the FFT lower bound.

The bound is the time of the real FFTs one exponential Adams–Bashforth step
needs in rotational form: 6 inverse (u, ω) and 3 forward (u × ω), timed with
planned full transforms of the same sizes in the same run. The solver
itself uses truncated transforms (``RealFFT(truncated=True)``: the pencils
the 2/3 rule empties are skipped); their time is printed beside, so the
step's own non-FFT overhead is visible too. Step and bounds are medians over
``--repeats`` blocks, measured alternately. Ends with ``ratio: <number>``,
step over the full-FFT bound, the worse (larger) of the two sizes (target
≤ 1.5, issue #14).

    python bench/flow3d.py [--sizes 64 128] [--threads 1] [--repeats 5]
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


def fft_bound(fft: RealFFT, calls: int) -> float:
    """Seconds for 6 c2r + 3 r2c transforms (mean over ``calls`` rounds)."""
    start = time.perf_counter()
    for _ in range(calls):
        for _ in range(6):
            fft.backward()
        for _ in range(3):
            fft.forward()
    return (time.perf_counter() - start) / calls


def measure(n: int, threads: int, repeats: int, steps: int) -> tuple[float, float, float, float]:
    flow = Flow({"dimension": 3, "n": n, "threads": threads})
    fft = RealFFT(n, 3, batch=1, threads=threads)
    truncated = RealFFT(n, 3, batch=1, threads=threads, truncated=True)
    fft.physical[...] = flow.velocity()[0]
    fft.forward()
    for _ in range(3):  # warm-up: numba kernels, plans, φ-function cache
        flow.step()
    dt = flow.cfl_dt()
    flow.step(dt)
    fft_bound(fft, 1)
    fft_bound(truncated, 1)
    step_s, bound_s, truncated_s = [], [], []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            flow.step(dt)
        step_s.append((time.perf_counter() - start) / steps)
        bound_s.append(fft_bound(fft, steps))
        truncated_s.append(fft_bound(truncated, steps))
    return statistics.median(step_s), statistics.median(bound_s), statistics.median(truncated_s), dt


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 128])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    worst = 0.0
    for n in args.sizes:
        steps = max(2, int(round(10 * (64 / n) ** 3)))
        step, bound, truncated, dt = measure(n, args.threads, args.repeats, steps)
        ratio = step / bound
        worst = max(worst, ratio)
        print(f"3D DNS {n}³, ETD-AB2, threads={args.threads}, dt={dt:.3g}: step {1e3 * step:.1f} ms, "
              f"FFT bound (9 real FFTs) {1e3 * bound:.1f} ms, ratio {ratio:.3f}; the same 9 truncated "
              f"{1e3 * truncated:.1f} ms, step/truncated {step / truncated:.3f}  "
              f"(medians of {args.repeats} x {steps} steps)", flush=True)
    print(f"ratio: {worst:.3f}")
    return worst


if __name__ == "__main__":
    main()
