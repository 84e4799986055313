"""The evaluation phase of a sweep: every trained point's policy, frozen, on fresh seeds.

``sweep evaluate FILE --seeds 101 102 103`` runs, for each completed point,
``python -m turbswim_ros.cli.evaluate`` with the point's own run file
(``point.yaml``) and policy (``learner_checkpoint.npz``) into
``<point>/evaluation/`` (:mod:`turbswim_ros.core.evaluation`): Q frozen and
greedy, the given evaluation seeds, each run as long as the point's
measurement window unless ``--duration`` says otherwise. Points are tasks on
the same Dask cluster as the training (:mod:`.cluster`); a point whose
``evaluation/evaluation.json`` exists is not redone, and a half-done one
(``.evaluation-partial``) is removed first, so the phase is resumable.

:func:`read_evaluation` gives a point's frozen-policy ratio
⟨T⟩_smart/⟨T⟩_naive (mean over the evaluation seeds); the aggregate then
combines the training seeds (:mod:`.aggregate`: ``eval_*`` columns).
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from .grid import Sweep
from .point import MARKER, POINT_FILE, is_complete

__all__ = ["EVALUATION_FOLDER", "evaluate_point", "evaluate_sweep", "read_evaluation"]

EVALUATION_FOLDER = "evaluation"
_PARTIAL = ".evaluation-partial"
POLICY_FILE = "learner_checkpoint.npz"


def read_evaluation(point_folder: str | Path) -> dict[str, Any] | None:
    """A point's ``evaluation/evaluation.json`` (None where the phase has not run)."""
    path = Path(point_folder) / EVALUATION_FOLDER / "evaluation.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def evaluate_point(point_folder: str, seeds: Sequence[int], duration: float | None,
                   python: str = sys.executable) -> dict[str, Any]:
    """Evaluate one completed point's policy (a subprocess of its own); return its evaluation record.

    Runs on a Dask worker or in the driver. Done points return their stored
    record; a failed evaluation raises ``RuntimeError`` with the end of its output.
    """
    folder = Path(point_folder)
    done = read_evaluation(folder)
    if done is not None:
        return done
    if not is_complete(folder):
        raise RuntimeError(f"{folder}: the training point is not complete ({MARKER} missing)")
    meta = json.loads((folder / "point.json").read_text(encoding="utf-8"))
    length = duration if duration is not None else float(meta["measurement_tau"])
    partial = folder / _PARTIAL
    shutil.rmtree(partial, ignore_errors=True)
    command = [python, "-P", "-m", "turbswim_ros.cli.evaluate", "--config", str(folder / POINT_FILE),
               "--policy", str(folder / POLICY_FILE), "--seeds", *map(str, seeds),
               "--duration", repr(float(length)), "--out", str(partial)]
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"{folder.name}: evaluate failed (exit {result.returncode}):\n"
                           f"{result.stderr[-3000:]}")
    target = folder / EVALUATION_FOLDER
    shutil.rmtree(target, ignore_errors=True)
    partial.rename(target)                       # the record appears whole or not at all
    return read_evaluation(folder) or {}


def evaluate_sweep(sweep: Sweep, seeds: Sequence[int], *, duration: float | None = None,
                   cluster: Any = None, say: Callable[[str], None] = print) -> dict[str, dict[str, Any]]:
    """Evaluate every completed point of ``sweep`` on ``seeds``; ``{point name: record}``.

    ``cluster``: a :class:`~.cluster.ClusterSpec` (default: the embedded local
    cluster). Points not trained yet are reported and skipped.
    """
    from distributed import as_completed

    from .cluster import ClusterSpec, connect

    if len(set(seeds)) != len(seeds) or not seeds:
        raise ValueError(f"evaluation seeds must be distinct and at least one: {list(seeds)}")
    folders = {p.name: sweep.point_folder(p).resolve() for p in sweep.points}
    trained = {name: f for name, f in folders.items() if is_complete(f)}
    for name in sorted(set(folders) - set(trained)):
        say(f"evaluate: {name} is not trained yet: skipped")
    todo = {name: f for name, f in trained.items() if read_evaluation(f) is None}
    out = {name: read_evaluation(f) for name, f in trained.items() if name not in todo}
    say(f"evaluate: {len(trained)} trained point(s), {len(out)} already evaluated, {len(todo)} to run "
        f"on seeds {list(seeds)}")
    if not todo:
        return out
    spec = cluster if cluster is not None else ClusterSpec.resolve({})
    started = time.monotonic()
    with connect(spec, points=len(todo), sweep_processes=int(sweep.settings.get("processes", 0))) as conn:
        say(f"evaluate: {conn.kind}; {conn.dashboard}")
        futures = {conn.client.submit(evaluate_point, str(f), list(seeds), duration, pure=False,
                                      key=f"evaluate-{name}-{time.time_ns()}"): name for name, f in todo.items()}
        for k, future in enumerate(as_completed(futures), 1):
            name = futures[future]
            out[name] = future.result()
            ratio = out[name].get("ratio_smart_over_naive", {}).get("mean", math.nan)
            elapsed = time.monotonic() - started
            left = elapsed / k * (len(todo) - k)
            say(f"evaluate: {k}/{len(todo)} {name}: smart/naive {ratio:.3f} "
                f"({elapsed:.0f} s, about {left:.0f} s left)")
    return out


def evaluation_groups(rows: Sequence[Any]) -> list[dict[str, Any]]:
    """Per (variant, B̃, Ṽ_s): the frozen-policy ratio over the training seeds that were evaluated.

    ``rows``: the aggregate's point rows (``folder``, ``variant``, the grid
    values, ``seed``). Each training seed's policy gives one ratio (the mean
    over its evaluation seeds); the group's interval is the t interval over
    training seeds, and the verdict needs it clear of 1.
    """
    from ..core.statistics import t_interval

    groups: dict[tuple[str, float, float], list[tuple[int, dict[str, Any]]]] = {}
    for row in rows:
        record = read_evaluation(row.folder) if row.folder else None
        if record is not None:
            key = (row.variant, row.reorientation_ratio, row.swim_speed_ratio)
            groups.setdefault(key, []).append((row.seed, record))
    out = []
    for (variant, b, vs), members in sorted(groups.items()):
        ratios = [record["ratio_smart_over_naive"]["mean"] for _, record in members]
        mean, low, high = t_interval(ratios)
        if not math.isfinite(low):
            only = members[0][1]["ratio_smart_over_naive"]
            verdict = "1 policy: " + ("smart faster over its evaluation seeds" if only["high"] < 1
                                      else "naive faster over its evaluation seeds" if only["low"] > 1
                                      else "no significant difference over its evaluation seeds")
        else:
            verdict = "smart faster" if high < 1 else "naive faster" if low > 1 else "not resolved"
        out.append({"variant": variant, "reorientation_ratio": b, "swim_speed_ratio": vs,
                    "training_seeds": " ".join(str(seed) for seed, _ in members),
                    "evaluation_seeds": " ".join(str(s["seed"]) for s in members[0][1]["seeds"]),
                    "ratio": mean, "ratio_low": low, "ratio_high": high,
                    "policy_ratios": " ".join(f"{r:.3f}" for r in ratios), "verdict": verdict,
                    "estimator": members[0][1].get("estimator", "")})
    return out


def evaluation_markdown(groups: Sequence[dict[str, Any]]) -> str:
    """The frozen-policy table of a sweep (``evaluation_table.md``)."""
    lines = ["# Frozen-policy evaluation of the sweep's policies", "",
             "Each trained point's Q, frozen and greedy, on fresh seeds (`sweep evaluate`); one ratio per "
             "policy (mean over its evaluation seeds), t interval over the training seeds.", "",
             "| variant | B̃ | Ṽ_s | training seeds | evaluation seeds | ⟨T⟩_smart/⟨T⟩_naive [95 %] | "
             "per policy | verdict |", "|---|---|---|---|---|---|---|---|"]
    for g in groups:
        lines.append(f"| {g['variant']} | {g['reorientation_ratio']:g} | {g['swim_speed_ratio']:g} | "
                     f"{g['training_seeds']} | {g['evaluation_seeds']} | {g['ratio']:.3f} "
                     f"[{g['ratio_low']:.3f}, {g['ratio_high']:.3f}] | {g['policy_ratios']} | {g['verdict']} |")
    return "\n".join(lines) + "\n"
