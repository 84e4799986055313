"""Figures and summaries of a run from its MCAP log alone (no rclpy; matplotlib imported lazily).

* :mod:`.rundata` - :func:`load_run`: the log as arrays (:class:`RunData`), damaged files included;
* :mod:`.figures` - the paper's figures as PNG (:func:`make_figures`);
* :mod:`.summary` - ⟨T⟩ of smart and naive swimmers with confidence intervals, the
  final control map and the flow statistics, as JSON and Markdown.

The command is ``python -m turbswim_ros.cli.report RUN.mcap --out DIR``; see ``docs/report.md``.
"""

from .rundata import RefusedFile, RunData, SwimmerSnapshot, VorticityField, load_run

__all__ = ["RefusedFile", "RunData", "SwimmerSnapshot", "VorticityField", "load_run"]
