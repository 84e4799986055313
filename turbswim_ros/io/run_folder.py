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
from contextlib import ExitStack, contextmanager
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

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
    def run(on_step: Callable[[list[Any]], None]) -> None:
        engine.run(steps=steps, progress_every=progress_every, on_step=lambda record: on_step([record]))

    return _record_runs([folder], [engine], run, [policy], on_interrupt)[0]


def record_shared_flow_runs(folders: Sequence[Path], group: Any, *, policies: Sequence[Any] | None = None,
                            steps: int | None = None, progress_every: int = 500) -> list[Path]:
    """:func:`record_engine_run` for the runs of a :class:`~turbswim_ros.core.flow_sharing.SharedFlowEngines`.

    Run ``k`` is logged to ``folders[k]/run.mcap`` (policy ``policies[k]``, default its
    engine's) and its run folder written beside it, exactly as if it had run alone. On
    Ctrl-C every log is finished (readable) and the ``KeyboardInterrupt`` goes on.
    """
    policies = [None] * len(folders) if policies is None else list(policies)
    if not len(folders) == len(policies) == len(group.engines):
        raise ValueError(f"{len(group.engines)} runs need as many folders and policies, "
                         f"got {len(folders)} and {len(policies)}")

    def run(on_step: Callable[[list[Any]], None]) -> None:
        group.run(steps=steps, progress_every=progress_every, on_step=on_step)

    return _record_runs(folders, group.engines, run, policies, None)


@contextmanager
def _naming(path: Path) -> Iterator[None]:
    """An OSError of a log names its file (the log's writes go to a descriptor)."""
    try:
        yield
    except OSError as exc:
        exc.filename = exc.filename or str(path)
        raise


@contextmanager
def _named_log(path: Path, engine: Any, policy: Any) -> Iterator[Any]:
    from .engine_log import EngineRecorder

    with _naming(path), EngineRecorder(path, engine, policy=policy) as recorder:
        yield recorder


def _record_runs(folders: Sequence[Path], engines: Sequence[Any], run: Callable[[Callable[[list[Any]], None]], None],
                 policies: Sequence[Any], on_interrupt: Callable[[], None] | None) -> list[Path]:
    """One MCAP log per engine (``folders[k]/run.mcap``) while ``run(on_step)`` steps them (``on_step`` takes
    the iteration's records, one per engine), then each run folder; Ctrl-C as :func:`record_engine_run`."""
    paths = [Path(folder) / "run.mcap" for folder in folders]
    with ExitStack() as logs:
        recorders = [logs.enter_context(_named_log(path, engine, policy))
                     for path, engine, policy in zip(paths, engines, policies)]

        def record(records: list[Any]) -> None:
            for path, recorder, step_record in zip(paths, recorders, records):
                with _naming(path):
                    recorder.record(step_record)

        try:
            run(record)
        except KeyboardInterrupt:
            if on_interrupt is None:
                raise
            on_interrupt()
    for folder, engine in zip(folders, engines):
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
