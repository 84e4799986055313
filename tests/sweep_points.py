"""Helpers of the sweep tests: what must be bitwise equal between two runs of a point, and a serial reference."""

from __future__ import annotations

import json
from pathlib import Path

from turbswim_ros.sweep.point import prepare_point, run_point

RESULT_FILES = ("arrivals.csv", "q_history.npz")


def point_results(folder: Path) -> dict[str, object]:
    """A point's result files and summary, less the summary's fields on the log file itself: its
    name, and the recovery line, which counts chunks (closed after run.mcap_flush_interval of wall
    time, so it varies with the machine's load)."""
    summary = json.loads((folder / "summary.json").read_text())
    summary.pop("file")
    summary.pop("recovery")
    return {**{name: (folder / name).read_bytes() for name in RESULT_FILES}, "summary": summary}


def run_serially(sweep) -> dict[str, dict[str, object]]:
    """Every point of ``sweep`` run in this process, one after the other: ``{name: point_results}``."""
    reference = {}
    for point in sweep.points:
        folder = prepare_point(sweep, point)
        with open(folder / "worker.log", "w") as log:
            assert run_point(folder, out=log) == 0, (folder / "worker.log").read_text()
        reference[point.name] = point_results(folder)
    return reference
