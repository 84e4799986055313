"""Spin up a statistically steady flow once, measure its statistics, save it where runs look for it.

    python -m turbswim_ros.cli.spinup --config config/graph2d.yaml
    ros2 run turbswim_ros spinup --ros-args --params-file config/graph2d.yaml -p flow.n:=128

Reads a run file in either form (a ROS parameter file ``/**: ros__parameters:``
or the bare ``run:``/``flow:`` sections; ``--set flow.n=128`` overrides),
runs its :class:`~turbswim_ros.core.flow.Flow` for ``run.spinup_time`` (or
``--time``), then keeps running for ``run.spinup_average`` (or ``--average``)
while averaging u_rms, ω_rms, R_λ, … (the flow's *reference statistics*, which
set the swimmers' V_s = Ṽ_s u_rms and B = B̃/ω_rms), and saves the state with
those statistics. Without ``--out`` the file is the one ``run.flow_state:
auto`` looks for: ``<run.cache_dir>/flow<D>d_n<N>_<hash of the flow section
and spin-up times>.npz``, printed at start (``cache_dir`` is relative to the
working directory unless absolute). ``--resume`` continues from a saved flow.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

from ..core.engine import cached_flow_path, spin_up
from ..core.flow import Flow
from ..core.params import ParameterError, describe
from ..core.run_file import load_run_file


def _flow_parameters_help() -> str:
    """The keys of the config file's ``flow:`` section, one table per dimension (with its defaults)."""
    return "\n\n".join(f"flow parameters of a {dim}D flow (the config file's 'flow:' section, "
                         f"dimension: {dim}):\n" + describe(Flow.parameters(dim)) for dim in (2, 3))


def ros_arguments(argv: Sequence[str]) -> tuple[list[str], str | None, list[str]]:
    """Split ``--ros-args --params-file F -p name:=value`` off ``argv`` (what ``ros2 run`` users write).

    Returns (the other arguments, the parameter file or None, ``name=value`` overrides).
    Remappings and log options (``-r``, ``--log-level``) have no meaning here and are refused.
    """
    rest, params_file, overrides = [], None, []
    items = list(argv)
    inside = False
    i = 0
    while i < len(items):
        item = items[i]
        if item == "--ros-args":
            inside = True
        elif item == "--":
            inside = False
        elif inside and item == "--params-file" and i + 1 < len(items):
            params_file = items[i + 1]
            i += 1
        elif inside and item in ("-p", "--param") and i + 1 < len(items):
            name, sep, value = items[i + 1].partition(":=")
            if not sep:
                raise ParameterError(f"-p expects name:=value, got {items[i + 1]!r}")
            overrides.append(f"{name}={value}")
            i += 1
        elif inside:
            raise ParameterError(f"spinup takes --params-file and -p name:=value among the ROS "
                                 f"arguments, not {item!r}")
        else:
            rest.append(item)
        i += 1
    return rest, params_file, overrides


def _overrides(items: Sequence[str]) -> list[str]:
    """``--set`` items; a bare ``key=value`` (the old form) means ``flow.key=value``."""
    out = []
    for item in items:
        key = item.partition("=")[0].strip()
        out.append(item if "." in key or key == "num_shards" else f"flow.{item.strip()}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="spinup", description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=_flow_parameters_help())
    parser.add_argument("--config", help="run file (ROS parameter file or bare sections) with a 'flow:' section")
    parser.add_argument("--time", type=float, help="spin-up duration before averaging (default: run.spinup_time)")
    parser.add_argument("--average", type=float,
                        help="averaging window after spin-up (default: run.spinup_average)")
    parser.add_argument("--out", help="output .npz (default: the cache file of run.flow_state 'auto')")
    parser.add_argument("--report", type=float, default=0.0,
                        help="time between progress lines (default: ten lines over the run)")
    parser.add_argument("--every", type=int, default=10, help="steps between averaged samples")
    parser.add_argument("--resume", default="", help="continue from this saved flow")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override a run-file value (YAML), e.g. flow.n=128, repeatable")
    try:
        rest, params_file, ros_overrides = ros_arguments(sys.argv[1:] if argv is None else argv)
        args = parser.parse_args(rest)
        config = args.config or params_file
        if not config:
            parser.error("give the run file: --config FILE (or --ros-args --params-file FILE)")
        run_file = load_run_file(config, _overrides(args.set) + ros_overrides)
    except ParameterError as exc:
        print(f"spinup: invalid parameter: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"spinup: no such run file: {exc.filename}", file=sys.stderr)
        return 2
    flow_section = dict(run_file.sections.get("flow") or {})
    run = dict(run_file.resolved["run"])
    for key, value in (("spinup_time", args.time), ("spinup_average", args.average)):
        if value is not None:
            if value < 0:
                print(f"spinup: invalid parameter: --{key.split('_')[1]} = {value} must be >= 0", file=sys.stderr)
                return 2
            run[key] = value
    out = Path(args.out) if args.out else cached_flow_path(flow_section, run)
    print(f"flow: {json.dumps(Flow.resolve_parameters(flow_section))}", flush=True)
    print(f"output: {out.resolve()}" + ("" if args.out else " (the cache file of run.flow_state: auto)"),
          flush=True)
    start = Flow.load(args.resume, overrides=flow_section) if args.resume else None
    stats = spin_up(flow_section, run, out, lambda text: print(text, flush=True), start=start,
                    report_every=args.report, every=args.every)
    print("reference statistics: " + json.dumps(stats), flush=True)
    print(f"saved {out}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
