"""``evaluate``: judge a trained Q as a frozen greedy policy on fresh seeds, smart against naive.

    python -m turbswim_ros.cli.evaluate --config config/graph2d.yaml \\
        --policy runs/graph2d/learner_checkpoint.npz --seeds 101 102 103 [--duration 100] \\
        [--fresh-flows] [--runner engine|graph] [--shards 2] [--out runs/evaluation] [--set K=V ...]

``--policy`` is a learner checkpoint (``learner_checkpoint.npz``) or a run's
MCAP log (its last Q, or the Q at ``--policy-time``). Every seed is one run of
the file with the policy frozen (:mod:`turbswim_ros.core.evaluation`), by the
in-process engine or the node graph (``launch_graph``), into
``<out>/seed_<s>/`` with its own MCAP log; ⟨T⟩ of both populations comes from
that log alone (the report's censoring-aware estimator, every trip from the
start since a frozen policy has no learning transient). The folder ``<out>``
receives ``evaluation.json`` and ``evaluation.md``: the per-seed numbers and
⟨T⟩_smart/⟨T⟩_naive with a t interval over seeds.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..core.evaluation import PolicyEvaluation, SeedOutcome, frozen_config, frozen_overrides
from ..core.params import ParameterError
from ..core.run_file import load_run_file
from ..core.states import state_space
from ..io.checkpoint import learner_for_run

#: ⟨T⟩ of a seed: the summary's Kaplan–Meier mean, trips still under way at the end censored
#: (``core/survival.py``); the window mean would drop the long trips a short run cannot finish.
ESTIMATOR_KEY = "kaplan_meier"
ESTIMATOR = "Kaplan–Meier mean, unfinished trips censored, every trip from the start"


def _policy(path: str, policy_time: float, resolved: dict[str, dict[str, Any]]) -> tuple[np.ndarray, int]:
    """Q and its version from a checkpoint or an MCAP log, checked against the run's state space
    (the graph's learner resumes from the same file the same way)."""
    space = state_space(resolved["flow"]["dimension"], **resolved["states"])
    shape = (space.num_states, space.num_actions)
    learner = learner_for_run(shape, resolved["learning"], np.random.default_rng(0), resume=path,
                              resume_time=policy_time).learner
    return learner.q, learner.version


def _run_engine(config: dict[str, Any], policy: tuple[np.ndarray, int], seed: int, folder: Path,
                fresh_flow: bool, steps: int | None) -> Path:
    from ..core.engine import Engine
    from ..io.run_folder import record_engine_run

    engine = Engine(frozen_config(config, seed, fresh_flow=fresh_flow),
                    messages=lambda text: print(text, file=sys.stderr, flush=True))
    engine.learner.resume_from(*policy)
    return record_engine_run(folder, engine, steps=steps)


def _run_graph(args: argparse.Namespace, seed: int, folder: Path) -> Path:
    command = [sys.executable, "-P", "-m", "turbswim_ros.cli.launch_graph", "--config", args.config,
               "--output", str(folder.parent), "--name", folder.name, "--no-figures"]
    for item in list(args.set) + frozen_overrides(seed, fresh_flow=args.fresh_flows) + [
            f"resume={Path(args.policy).resolve()}"] + (
            [f"resume_time={args.policy_time}"] if math.isfinite(args.policy_time) else []):
        command += ["--set", item]
    if args.shards:
        command += ["--shards", str(args.shards)]
    if args.steps:
        command += ["--steps", str(args.steps)]
    result = subprocess.run(command, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"evaluate: the graph run of seed {seed} failed (exit {result.returncode})")
    return folder / "graph.mcap"


def outcome(seed: int, log: Path, wall_s: float) -> SeedOutcome:
    """⟨T⟩ of both populations of one evaluation run, from its log alone (every trip counts);
    the run's ``summary.json``/``summary.md`` are written beside the log."""
    from ..report.rundata import load_run
    from ..report.summary import summarize, write_summary

    summary = summarize(load_run(log), steady_from=0.0)
    write_summary(summary, log.parent)
    # None where the run is too short for the estimate (no arrival at all): NaN, left out over seeds
    smart, naive = (summary["estimators"][p].get(ESTIMATOR_KEY) or {} for p in ("smart", "naive"))
    nan2 = [math.nan, math.nan]
    return SeedOutcome(seed, smart.get("value_over_tau", math.nan), naive.get("value_over_tau", math.nan),
                       tuple(smart.get("interval_over_tau", nan2)), tuple(naive.get("interval_over_tau", nan2)),
                       (summary["smart"]["arrivals"], summary["naive"]["arrivals"]),
                       summary["simulated_time_tau_omega"], wall_s)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="evaluate", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", required=True, help="the run file the policy was trained with")
    parser.add_argument("--policy", required=True, help="learner_checkpoint.npz or a run's MCAP log")
    parser.add_argument("--policy-time", type=float, default=math.inf,
                        help="with an MCAP log: the Q in force at this simulation time (default: the last)")
    parser.add_argument("--seeds", type=int, nargs="+", required=True, help="evaluation run seeds (distinct)")
    parser.add_argument("--duration", type=float, default=None, help="run.duration of each seed, in τ_Ω")
    parser.add_argument("--steps", type=int, default=None, help="iterations per seed instead of the duration")
    parser.add_argument("--fresh-flows", action="store_true",
                        help="each seed spins up a flow of its own (flow.seed = the seed)")
    parser.add_argument("--runner", choices=("engine", "graph"), default="engine")
    parser.add_argument("--shards", type=int, default=0, help="graph runner: swimmer shards")
    parser.add_argument("--out", default="runs/evaluation", help="folder of the evaluation")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override one parameter of the run file (repeatable)")
    args = parser.parse_args(argv)
    if len(set(args.seeds)) != len(args.seeds):
        parser.error(f"--seeds must be distinct: {args.seeds}")
    if args.duration is not None:
        args.set.append(f"run.duration={args.duration}")
    try:
        run_file = load_run_file(args.config, args.set)
        policy = _policy(args.policy, args.policy_time, run_file.resolved)
    except (ParameterError, FileNotFoundError) as exc:
        print(f"evaluate: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    outcomes = []
    for k, seed in enumerate(args.seeds):
        folder = out / f"seed_{seed}"
        if folder.exists():
            print(f"evaluate: {folder} exists; choose another --out", file=sys.stderr)
            return 2
        print(f"evaluate: seed {seed} ({k + 1}/{len(args.seeds)}) with the {args.runner} -> {folder}",
              file=sys.stderr, flush=True)
        started = time.monotonic()
        if args.runner == "engine":
            folder.mkdir()
            log = _run_engine(run_file.engine_config(), policy, seed, folder, args.fresh_flows, args.steps)
        else:
            log = _run_graph(args, seed, folder)
        outcomes.append(outcome(seed, log, time.monotonic() - started))
        s = outcomes[-1]
        print(f"evaluate: seed {seed}: ⟨T⟩/τ_Ω smart {s.smart:.4g}, naive {s.naive:.4g}, "
              f"ratio {s.ratio:.3f}", file=sys.stderr, flush=True)
    evaluation = PolicyEvaluation(outcomes, estimator=ESTIMATOR)
    record = {"config": args.config, "policy": args.policy, "runner": args.runner,
              "fresh_flows": args.fresh_flows, **evaluation.to_dict()}
    from ..report.summary import finite_json

    (out / "evaluation.json").write_text(json.dumps(finite_json(record), indent=2) + "\n",
                                         encoding="utf-8")
    text = evaluation.markdown()
    (out / "evaluation.md").write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
