"""Run folders: the resolved parameters, arrivals, Q history and flow diagnostics of a run.

A run folder is what a user keeps from a run of the in-process engine (and,
with the MCAP log beside it, of the node graph): ``params.yaml`` (every
resolved parameter, so the run can be repeated), ``arrivals.csv``,
``q_history.npz``, ``flow_diagnostics.csv``, ``learner_checkpoint.npz`` (the
policy, for ``resume`` and ``evaluate``) and ``summary.json``/``summary.md``.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from .records import plain


def make_run_folder(output: str | Path, name: str) -> Path:
    """Create ``output/name`` (``name-2``, ``name-3``... if it exists) and return it."""
    base = Path(output)
    base.mkdir(parents=True, exist_ok=True)
    folder, k = base / name, 1
    while folder.exists():
        k += 1
        folder = base / f"{name}-{k}"
    folder.mkdir()
    return folder


def write_params(folder: Path, sections: Mapping[str, Mapping[str, Any]]) -> Path:
    """Write the resolved parameters of every section as YAML."""
    import yaml

    path = folder / "params.yaml"
    document = {s: {k: plain(v) for k, v in values.items()} for s, values in sections.items()}
    path.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
    return path


def write_table(path: Path, rows: Iterable[Mapping[str, Any]],
                cell: Callable[[Any], Any] = plain) -> Path:
    """Write dict rows as CSV (columns from the first row), each value through ``cell``."""
    rows = list(rows)
    with open(path, "w", newline="", encoding="utf-8") as handle:
        if rows:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows({k: cell(v) for k, v in r.items()} for r in rows)
    return path


def write_json(path: Path, data: Mapping[str, Any]) -> Path:
    path.write_text(json.dumps(plain(data), indent=2) + "\n", encoding="utf-8")
    return path


def write_run_outputs(folder: Path, arrivals: Any, learner: Any,
                      flow_diagnostics: Iterable[Mapping[str, Any]]) -> None:
    """The plain-array outputs beside a run's log: ``arrivals.csv`` (an
    :class:`~turbswim_ros.core.statistics.ArrivalLog`), ``q_history.npz`` (final Q and
    the learner's update history) and ``flow_diagnostics.csv``."""
    import numpy as np

    arrivals.save(folder / "arrivals.csv")
    np.savez_compressed(folder / "q_history.npz", q=learner.q, **learner.history.to_arrays())
    write_table(folder / "flow_diagnostics.csv", flow_diagnostics)


def record_engine_run(folder: Path, engine: Any, *, policy: Any = None, steps: int | None = None,
                      progress_every: int = 500, on_interrupt: Callable[[], None] | None = None) -> Path:
    """Run ``engine`` with its MCAP log ``folder/run.mcap``, then write the run folder beside it.

    ``policy``: the log's :class:`~.log_policy.LoggingPolicy` (default: the
    engine's); ``steps``: iterations (default: ``run.duration``). An OSError of
    the log names its file. On Ctrl-C the log is finished; with ``on_interrupt``
    it is called and the outputs of what was computed are still written,
    without it the ``KeyboardInterrupt`` goes on (no outputs: e.g. a sweep
    point redone later). Returns the log's path.
    """
    from .engine_log import EngineRecorder

    log_path = Path(folder) / "run.mcap"
    try:
        with EngineRecorder(log_path, engine, policy=policy) as recorder:
            try:
                recorder.run(steps=steps, progress_every=progress_every)
            except KeyboardInterrupt:
                if on_interrupt is None:
                    raise
                on_interrupt()
    except OSError as exc:          # the log's writes go to a descriptor: name the file
        exc.filename = exc.filename or str(log_path)
        raise
    write_engine_run(folder, engine)
    return log_path


def record_shared_flow_runs(folders: Sequence[Path], group: Any, *, policies: Sequence[Any] | None = None,
                            steps: int | None = None, progress_every: int = 500) -> list[Path]:
    """:func:`record_engine_run` for the runs of a :class:`~turbswim_ros.core.flow_sharing.SharedFlowEngines`.

    Run ``k`` is logged to ``folders[k]/run.mcap`` (policy ``policies[k]``, default its
    engine's) and its run folder written beside it, exactly as if it had run alone. On
    Ctrl-C every log is finished (readable) and the ``KeyboardInterrupt`` goes on.
    """
    from contextlib import ExitStack

    from .engine_log import EngineRecorder

    paths = [Path(folder) / "run.mcap" for folder in folders]
    policies = [None] * len(paths) if policies is None else list(policies)
    if not len(paths) == len(policies) == len(group.engines):
        raise ValueError(f"{len(group.engines)} runs need as many folders and policies, "
                         f"got {len(paths)} and {len(policies)}")
    with ExitStack() as recorders:
        opened = []
        for path, engine, policy in zip(paths, group.engines, policies):
            try:
                opened.append(recorders.enter_context(EngineRecorder(path, engine, policy=policy)))
            except OSError as exc:          # name the log that could not be opened
                exc.filename = exc.filename or str(path)
                raise

        def record(records: list[Any]) -> None:
            for recorder, step_record in zip(opened, records):
                recorder.record(step_record)

        group.run(steps=steps, progress_every=progress_every, on_step=record)
    for folder, engine in zip(folders, group.engines):
        write_engine_run(Path(folder), engine)
    return paths


def write_engine_run(folder: Path, engine: Any) -> None:
    """``params.yaml``, the plain-array outputs and the learner checkpoint of an in-process
    engine run (beside its log), as the graph's learner writes them."""
    from .checkpoint import save_checkpoint
    from .engine_log import REFERENCE_NODE, resolved_parameters

    resolved = {section: values for section, values in resolved_parameters(engine).items()
                if section != REFERENCE_NODE}
    write_params(folder, resolved)
    write_run_outputs(folder, engine.arrivals, engine.learner, engine.flow_diagnostics)
    save_checkpoint(engine.learner, folder)
