"""The summary and figures of a run folder, made from its MCAP log alone.

Called at the end of every run (``train``, the graph's learner, a sweep point)
and by ``python -m turbswim_ros.cli.report``.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["write_report"]


def write_report(log_path: Path, folder: Path, *, figures: bool = True) -> str:
    """Write ``summary.json``/``summary.md`` (and the PNG figures) into ``folder``; return the Markdown."""
    from .figures import make_figures
    from .rundata import load_run
    from .summary import summarize, summary_markdown, write_summary

    run = load_run(log_path)
    made = make_figures(run, folder) if figures else None
    summary = summarize(run, figures=made)
    write_summary(summary, folder)
    return summary_markdown(summary)
