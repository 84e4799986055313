"""The completed points of one or several sources, as one list of :class:`~.aggregate.PointRow` s.

A sweep's seeds need not run in one folder, nor on one machine: one host
runs seeds 1–4 into its folder, another seeds 5–8 into its own, and a run
whose folder is gone survives as the rows of the ``points.csv`` that an
earlier aggregate wrote. :func:`read_sources` takes any mix of

- a **sweep file** (only its grid's points; those not completed are listed as
  missing),
- a **sweep folder** (every completed point under ``points/``),
- a **points.csv** as :func:`~.aggregate.aggregate` writes it (floats at full
  precision, so the numbers come back to the last bit). Its rows carry their
  numbers only: their ``folder`` is cleared (the recorded one need not exist
  here, or may hold another run), so the figures draw no arrivals of them;
  ``source`` names the file and the folder it recorded,

and combines them. A point (by name) found in two sources counts once when both
give the same numbers (the same run copied, or re-run bitwise; the copy with
its folder is kept, for the figures' arrivals); with different
numbers the sources disagree about one run and :class:`SourceConflict` names
both. Points of one (variant, B̃, Ṽ_s) must share their training and
measurement windows: seeds of different protocols are never averaged.
"""

from __future__ import annotations

import csv
import math
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any, Iterable, Sequence

from .aggregate import PointRow, collect_points, resolve_target
from .grid import Sweep

__all__ = ["SourceConflict", "Sources", "Target", "read_points_csv", "read_sources", "read_target", "same_run"]

# what may differ between two copies of one run: where it lies, what it cost, where it was read
_PLACE_FIELDS = frozenset({"folder", "log", "wall_s", "source"})


class SourceConflict(ValueError):
    """Two sources give different numbers for one point, or mix protocols within a (Ṽ_s, B̃)."""


@dataclass
class Sources:
    """What :func:`read_sources` read: the rows, the points missing from sweep files, the sweeps."""

    rows: list[PointRow]
    missing: list[str]                    # points of a sweep file's grid that no source holds completed
    sweeps: list[Sweep]                   # the sweeps of the sweep files and folders, in order
    folders: list[Path]                   # the sweep folders read
    duplicates: list[str]                 # point names read from more than one source (same numbers)


def _value(text: str, kind: Any) -> Any:
    if kind in (float, "float"):
        return math.nan if text == "" else float(text)
    if kind in (int, "int"):
        return int(text)
    return text


def read_points_csv(path: str | Path) -> list[PointRow]:
    """The rows of a ``points.csv`` written by :func:`~.aggregate.aggregate` (``ValueError`` if it is not one)."""
    path = Path(path)
    kinds = {f.name: f.type for f in fields(PointRow)}
    required = {f.name for f in fields(PointRow) if f.default is MISSING and f.default_factory is MISSING}
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        columns = set(reader.fieldnames or ())
        if reader.fieldnames is not None and not required <= columns:
            raise ValueError(f"{path} is not a sweep's points.csv: no column(s) "
                             f"{', '.join(sorted(required - columns))}")
        rows = []
        for number, record in enumerate(reader, start=2):
            try:
                values = {name: _value(text or "", kinds[name]) for name, text in record.items() if name in kinds}
            except ValueError as exc:
                raise ValueError(f"{path}, line {number}: {exc}") from None
            recorded = values.get("folder", "")
            values["folder"], values["log"] = "", ""
            values["source"] = f"{path}" + (f" (folder {recorded})" if recorded else "")
            rows.append(PointRow(**values))
    return rows


def same_run(a: PointRow, b: PointRow) -> list[str]:
    """The fields (other than place and cost) in which two rows of one point differ; [] for one run."""
    out = []
    for f in fields(PointRow):
        if f.name in _PLACE_FIELDS:
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if not (x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))):
            out.append(f.name)
    return out


def _check_protocols(rows: Sequence[PointRow]) -> None:
    windows: dict[tuple[str, float, float], tuple[tuple[float, float], PointRow]] = {}
    for r in rows:
        key = (r.variant, r.reorientation_ratio, r.swim_speed_ratio)
        window = (r.training_tau, r.measurement_tau)
        first = windows.setdefault(key, (window, r))
        if first[0] != window:
            raise SourceConflict(
                f"{r.name} ({r.source}) has training_tau, measurement_tau = {window}, but "
                f"{first[1].name} ({first[1].source}) has {first[0]}: seeds of different protocols are "
                "not averaged")


@dataclass
class Target:
    """One source as :func:`read_target` read it."""

    label: str                            # its sweep folder, or the points.csv's path
    rows: list[PointRow]
    missing: list[str]                    # a sweep file's grid points not completed there
    folder: Path | None                   # None for a points.csv
    sweep: Sweep | None


def read_target(target: str | Path, *, grid_only: bool = True) -> Target:
    """The completed points of one sweep file, sweep folder or points.csv (``FileNotFoundError`` if none).

    A sweep file gives its grid's points only (``grid_only``; else every point
    of its folder, as ``sweep compare`` reads it); each row's ``source`` says
    where it was read.
    """
    target = Path(target)
    if not target.exists():
        raise FileNotFoundError(f"{target}: no such sweep file, sweep folder or points.csv")
    if target.is_file() and target.suffix == ".csv":
        return Target(str(target), read_points_csv(target), [], None, None)
    folder, sweep = resolve_target(target)
    names = [p.name for p in sweep.points] if grid_only and sweep is not None and not target.is_dir() else None
    rows, missing = collect_points(folder, names)
    for row in rows:
        row.source = str(folder)
    return Target(str(folder), rows, missing, folder, sweep)


def read_sources(targets: str | Path | Iterable[str | Path]) -> Sources:
    """Every completed point of ``targets`` (sweep files, sweep folders, points.csv files), combined.

    ``FileNotFoundError`` for a target that does not exist; :class:`SourceConflict`
    when two sources disagree about one point or mix protocols.
    """
    if isinstance(targets, (str, Path)):
        targets = [targets]
    by_name: dict[str, PointRow] = {}
    missing: list[str] = []
    sweeps: list[Sweep] = []
    folders: list[Path] = []
    duplicates: list[str] = []
    for target in targets:
        read = read_target(target)
        missing.extend(n for n in read.missing if n not in missing)
        if read.folder is not None:
            folders.append(read.folder)
        if read.sweep is not None:
            sweeps.append(read.sweep)
        for row in read.rows:
            kept = by_name.get(row.name)
            if kept is None:
                by_name[row.name] = row
                continue
            differing = same_run(kept, row)
            if differing:
                raise SourceConflict(f"point {row.name}: {kept.source} and {row.source} differ in "
                                     f"{', '.join(differing[:6])}{' …' if len(differing) > 6 else ''}; "
                                     "one run cannot have two results")
            if not kept.folder and row.folder:     # the copy with its folder: its arrivals draw too
                by_name[row.name] = row
            if row.name not in duplicates:
                duplicates.append(row.name)
    rows = list(by_name.values())             # in the order read (a sweep file's: its grid's)
    _check_protocols(rows)
    missing = [n for n in missing if n not in by_name]
    return Sources(rows, missing, sweeps, folders, duplicates)
