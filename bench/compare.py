"""Every bench of this checkout against another checkout of the project, side by side in one run.

    tools/env.sh python bench/compare.py OTHER [--benches flow2d flow3d swimmers2d graph] [--rounds 2]

``OTHER`` is a second checkout, built (``make setup`` there, or a ``.venv``
link to this one's and ``tools/build.sh``), e.g. the commit before a change::

    git worktree add /tmp/before <rev> && ln -s "$PWD/.venv" /tmp/before/.venv
    (cd /tmp/before && tools/build.sh) && tools/env.sh python bench/compare.py /tmp/before

Each bench runs in each checkout's own environment (its ``tools/env.sh``),
alternately (other, this, other, this, ...) so that a change of machine load
falls on both; the figure of a line ``name: value`` is the median over the
rounds. Every ``<number> ms`` (lower is better) and ``<number> steps/s``
(higher is better) of a bench's output is a figure. Printed: one table per
bench with both medians and the speed of this checkout relative to the other
(1.0: no change, < 1: slower now), and ``ratio: <the lowest speed>`` over the
figures of at least 1 ms or 1 step/s.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
BENCHES = ("flow2d", "flow3d", "swimmers2d", "graph")
FIGURE = re.compile(r"(?P<value>\d+\.\d+|\d+)\s*(?P<unit>ms|steps/s)(?![\w/])")


def figures(text: str) -> dict[str, tuple[float, str]]:
    """Every ``<number> ms`` and ``<number> steps/s`` of a bench's output, named by its line.

    The name is the line's start and the words just before the number, so that
    e.g. the 64³ and the 128³ step of ``flow3d`` are told apart.
    """
    out: dict[str, tuple[float, str]] = {}
    for line in text.splitlines():
        for match in FIGURE.finditer(line):
            before = line[:match.start()].strip()
            head, tail = before[:14].strip(), before[-26:].strip()
            name = tail if len(before) <= 40 else f"{head} … {tail}"
            out.setdefault(name, (float(match["value"]), match["unit"]))
    return out


def run_bench(checkout: Path, bench: str) -> str:
    """The output of ``bench/<bench>.py`` run in ``checkout``'s environment (defaults)."""
    command = [str(checkout / "tools" / "env.sh"), "python", str(checkout / "bench" / f"{bench}.py")]
    result = subprocess.run(command, cwd=checkout, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise SystemExit(f"compare: {bench} failed in {checkout} (exit {result.returncode}):\n"
                         f"{result.stdout[-2000:]}\n{result.stderr[-2000:]}")
    return result.stdout


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("other", type=Path, help="the checkout to compare with (built)")
    parser.add_argument("--benches", nargs="+", default=list(BENCHES), choices=BENCHES)
    parser.add_argument("--rounds", type=int, default=2, help="runs of each bench in each checkout")
    args = parser.parse_args(argv)
    other = args.other.resolve()
    if not (other / "tools" / "env.sh").exists():
        parser.error(f"{other} is not a checkout of this project (no tools/env.sh)")
    cpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
    model = next((line.split(":", 1)[1].strip() for line in cpu.splitlines()
                  if line.startswith("Model name")), "unknown CPU")
    print(f"compare: {HERE} against {other}; {model}; {args.rounds} round(s)", flush=True)
    worst, worst_name = float("inf"), ""
    for bench in args.benches:
        runs: dict[str, list[dict[str, tuple[float, str]]]] = {"other": [], "this": []}
        start = time.monotonic()
        for _ in range(args.rounds):
            runs["other"].append(figures(run_bench(other, bench)))
            runs["this"].append(figures(run_bench(HERE, bench)))
        print(f"\n== {bench} ({time.monotonic() - start:.0f} s); speed: other/this for ms, this/other "
              f"for steps/s (< 1: slower now)\n{'figure':<44} {'other':>9} {'this':>9} {'speed':>7}")
        names = [name for name in runs["this"][0] if all(name in r for r in runs["other"] + runs["this"])]
        for name in names:
            unit = runs["this"][0][name][1]
            a = statistics.median(r[name][0] for r in runs["other"])
            b = statistics.median(r[name][0] for r in runs["this"])
            speed = (a / b if unit == "ms" else b / a) if a and b else float("nan")
            print(f"{name:<44} {a:>9.4g} {b:>9.4g} {speed:>7.3f}   {unit}")
            # the headline figures: whole steps, not their small parts (< 1 ms is noise-bound)
            if max(a, b) >= 1.0 and speed < worst:
                worst, worst_name = speed, f"{bench}: {name}"
        sys.stdout.flush()
    print(f"\nslowest figure (of those >= 1 ms or steps/s): {worst_name}")
    print(f"ratio: {worst:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
