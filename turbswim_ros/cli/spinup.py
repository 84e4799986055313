"""Spin up a statistically steady flow once, measure its statistics, save it.

    python -m turbswim_ros.cli.spinup --config config/flow2d.yaml \
        --time 200 --average 100 --out cache/flow2d_256.npz

Runs the :class:`~turbswim_ros.core.flow.Flow` of the run file's ``flow:``
section (keys: ``Flow.parameters(dimension)``, listed by ``--help``) for ``--time`` time units,
printing diagnostics every ``--report`` time units, then keeps running for
``--average`` more while averaging u_rms, ω_rms, R_λ, … (the flow's
*reference statistics*, which set the swimmers' V_s = Ṽ_s u_rms and
B = B̃/ω_rms), and saves the state with those statistics to ``--out``.
``--resume`` continues from a saved flow instead of the initial condition.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from ..core.flow import Flow
from ..core.params import describe

_REPORT_KEYS = ("energy", "u_rms", "omega_rms", "reynolds_lambda", "kmax_eta", "injection_rate",
                "dissipation_viscous", "dissipation_friction", "dt")


def read_flow_section(path: str | Path) -> dict[str, Any]:
    """The ``flow:`` section of a YAML run file (empty if absent)."""
    with open(path) as fh:
        document = yaml.safe_load(fh) or {}
    return dict(document.get("flow") or {})


def _flow_parameters_help() -> str:
    """The keys of the config file's ``flow:`` section, one table per dimension (with its defaults)."""
    return "\n\n".join(f"flow parameters of a {dim}D flow (the config file's 'flow:' section, "
                         f"dimension: {dim}):\n" + describe(Flow.parameters(dim)) for dim in (2, 3))


def _line(flow: Flow, wall: float) -> str:
    d = flow.diagnostics()
    parts = [f"t={flow.time:9.3f}", f"step={flow.step_index:7d}"]
    parts += [f"{k}={d[k]:.4g}" for k in _REPORT_KEYS]
    parts.append(f"wall={wall:7.1f}s")
    return "  ".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m turbswim_ros.cli.spinup", description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=_flow_parameters_help())
    parser.add_argument("--config", required=True, help="YAML run file with a 'flow:' section")
    parser.add_argument("--time", type=float, required=True, help="spin-up duration before averaging")
    parser.add_argument("--average", type=float, required=True, help="averaging window after spin-up")
    parser.add_argument("--out", required=True, help="output .npz")
    parser.add_argument("--report", type=float, default=5.0, help="time between progress lines")
    parser.add_argument("--every", type=int, default=10, help="steps between averaged samples")
    parser.add_argument("--resume", default="", help="continue from this saved flow")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a flow parameter (YAML value), repeatable")
    args = parser.parse_args(argv)

    section = read_flow_section(args.config)
    for item in args.set:
        key, _, value = item.partition("=")
        section[key.strip()] = yaml.safe_load(value)
    flow = Flow.load(args.resume, overrides=section) if args.resume else Flow(section)
    print(f"flow: {json.dumps(flow.params)}", flush=True)
    start = time.perf_counter()
    next_report = [flow.time + args.report]

    def progress(f: Flow) -> None:
        if f.time >= next_report[0]:
            print(_line(f, time.perf_counter() - start), flush=True)
            next_report[0] += args.report

    print(_line(flow, 0.0), flush=True)
    flow.run(args.time, progress)
    print(f"averaging over {args.average} time units", flush=True)
    stats = flow.measure_reference_statistics(args.average, every=args.every, callback=progress)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    flow.save(out)
    print("reference statistics: " + json.dumps(stats), flush=True)
    print(f"saved {out} at t={flow.time:.3f} after {time.perf_counter() - start:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
