"""Sweeps over Ṽ_s × B̃ × seeds: the paper's figure of ⟨T⟩ against Ṽ_s, run and aggregated.

- :mod:`.grid` — the sweep file (grid, training length, measurement window,
  resolution, swimmers, runner, processes), validated with the core's
  parameter declarations; one run file per point.
- :mod:`.runner` — the driver: every pending point one Dask task, progress,
  stop; skipping completed points, resumable after an interruption.
- :mod:`.cluster` — where the tasks run: an embedded LocalCluster (default),
  an existing scheduler, or Slurm through dask-jobqueue.
- :mod:`.task` — the task on a worker: the point's process, watched and stopped.
- :mod:`.point` — a point's folder, process, summary and completed marker.
- :mod:`.aggregate` — the points' summaries, seed statistics, Markdown/CSV tables.
- :mod:`.figure` — ⟨T⟩/τ_Ω against Ṽ_s per B̃, smart solid against naive dotted,
  with the CCDF inset.

Command line: ``python -m turbswim_ros.cli.sweep run FILE`` and ``... aggregate FILE|DIR``.
"""

from .grid import Point, Sweep, load_sweep, read_sweep_file

__all__ = ["Point", "Sweep", "load_sweep", "read_sweep_file"]
