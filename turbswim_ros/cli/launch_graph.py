"""``launch_graph``: start the whole node graph from one YAML file, as separate processes.

    python -m turbswim_ros.cli.launch_graph --config config/graph2d.yaml [--shards N]
        [--controller external [--external-controller naive_controller]] [--steps N]
        [--set section.key=value ...]

The YAML file is a ROS parameter file (``/**: ros__parameters: {run: ..., flow:
..., swimmers: ..., states: ..., learning: ..., graph: ...}``) or a plain engine
run file (the same sections without the wrapper). It is resolved and checked
first (an invalid value stops here, exit status 2, with the parameter's name
and allowed range), and so are, before any node starts (:func:`preflight`),
a writable output folder with room, the memory the swimmers and the grid
need, and a readable ``resume`` file; then the run folder ``<run.output>/<run.name>`` receives
``params.yaml`` (every resolved parameter) and ``ros_params.yaml`` (the file the
nodes read), and the nodes start: ``flow_solver``, ``swimmer`` × N
(``-r __node:=swimmer_k -p shard_id:=k``), ``learner`` (which writes
``graph.mcap``, ``arrivals.csv``, ``q_history.npz`` and ``summary.md/json``
there) and, only when asked (``--external-controller naive_controller``), the
example controller ``naive_controller`` for ``controller: external`` shards; otherwise
the shards wait for yours (``docs/protocol.md``). At the end the
report module adds the figures made from the MCAP log (``--no-figures``: not). Each node's
output is prefixed with its name; the learner's progress lines show the
simulated time, the arrivals and the current mean T of smart and naive
swimmers.

Ctrl-C (SIGINT) or SIGTERM is forwarded to every node as SIGINT (the learner
then finishes its MCAP file). The first node that fails stops the others; the
command then names it and its exit status and, after a timeout, the node whose
message was missing. The nodes get a Fast DDS profile (``fastdds_profile.xml``
in the run folder) whose participant lease outlasts ``graph.timeout_s``, so a
node paused for less than the timeout loses no message. DDS isolation comes from the
environment like for any ROS program (``ROS_DOMAIN_ID``);
``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST`` when unset.

Exit status: 0 the run completed, 1 a node failed, 2 invalid parameters,
130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import yaml

from ..core.params import ParameterError
from ..core.run_file import NUM_SHARDS, load_run_file, resolve_sections, ros_parameter_file, saved_flow_shape
from ..core.shard import CONTROLLERS
from ..io import run_folder
from ..dds_profile import profile_environment, write_dds_profile
from ..lifetime import PARENT_ENV

PACKAGE = "turbswim_ros"
OPTIONAL_NODES = ("naive_controller",)
"""Nodes that serve others and are stopped once the essential ones (solver, shards, learner) are done."""
STOP_GRACE_S = 15.0
_WAITED_FOR = ((re.compile(r"from the flow solver|the flow solver's"), "flow_solver"),
               (re.compile(r"from the learner|the learner's"), "learner"),
               (re.compile(r"external controller"), "your controller"))


def waited_for(reason: str) -> set[str]:
    """The nodes a timeout line says it waited for: ``missing [0, 2]`` of a per-shard
    message → swimmer_0, swimmer_2; "from the flow solver" → flow_solver; ..."""
    names = {name for pattern, name in _WAITED_FOR if pattern.search(reason)}
    for listed in re.findall(r"missing \[([0-9, ]*)\]", reason):
        names.update(f"swimmer_{k.strip()}" for k in listed.split(",") if k.strip())
    return names


def silent_nodes(timeouts: dict[str, str], stopped: Sequence[str] = ()) -> list[str]:
    """Whose message is missing: a stopped process, else the nodes others waited for that
    were not themselves waiting (the start of the chain), else all the nodes waited for."""
    if stopped:
        return sorted(stopped)
    waited = set().union(*map(waited_for, timeouts.values())) if timeouts else set()
    roots = waited - set(timeouts)
    return sorted(roots or waited)


def process_stopped(pid: int) -> bool:
    """True when ``pid`` is stopped (SIGSTOP, a debugger): state T or t in /proc."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] in ("T", "t")
    except (OSError, IndexError):
        return False


@dataclass
class GraphPlan:
    """What will run: the resolved sections, the nodes' parameter file, the commands."""

    sections: dict[str, dict[str, Any]]
    ros_parameters: dict[str, Any]
    num_shards: int
    folder: Path | None = None
    commands: dict[str, list[str]] = field(default_factory=dict)


def plan_graph(sections: dict[str, dict[str, Any]], node_values: dict[str, Any], *,
               shards: int | None = None, controller: str | None = None,
               steps: int | None = None) -> GraphPlan:
    """Resolve and check everything before any process starts (ParameterError names the parameter)."""
    sections = {name: dict(values or {}) for name, values in sections.items()}
    if controller is not None:                    # checked with the others by resolve_sections
        sections.setdefault("swimmers", {})["controller"] = controller
    if steps is not None:
        sections.setdefault("graph", {})["max_steps"] = int(steps)
    flow_state = (sections.get("run") or {}).get("flow_state")
    if flow_state and flow_state != "auto":
        for key, value in saved_flow_shape(flow_state).items():
            sections.setdefault("flow", {}).setdefault(key, value)
    resolved = resolve_sections(sections)
    num_shards = NUM_SHARDS.validate(shards if shards is not None else
                                     node_values.get(NUM_SHARDS.name, NUM_SHARDS.default))
    if num_shards > resolved["swimmers"]["num_swimmers"]:
        raise ParameterError(f"parameter 'num_shards' = {num_shards} is invalid: allowed at most "
                             f"swimmers.num_swimmers = {resolved['swimmers']['num_swimmers']}")
    values = {k: v for k, v in node_values.items() if k not in ("num_shards", "shard_id")}
    values["num_shards"] = num_shards
    ros_parameters = ros_parameter_file({name: sections[name] for name in sections if sections[name]},
                                        values)
    return GraphPlan(resolved, ros_parameters, num_shards)


def preflight(plan: GraphPlan, node_values: dict[str, Any], output: str | None = None) -> None:
    """What can be checked before any node starts (ParameterError naming the parameter):
    the output folder is writable with room (:mod:`turbswim_ros.core.preflight`), the
    machine has the memory the swimmers and the grid need, ``run.swimmer_threads`` fits
    numba's pool (the nodes inherit this environment), and ``resume`` is a readable
    checkpoint or log of this state space (the learner's own check, made here first)."""
    from ..core.engine import split_seeds
    from ..core.preflight import check_memory, check_output_folder
    from ..core.row_threads import check_threads
    from ..core.run_file import RESUME, RESUME_TIME
    from ..core.states import state_space
    from ..io.checkpoint import learner_for_run

    sections = plan.sections
    check_output_folder(output or sections["run"]["output"])
    flow = sections["flow"]
    check_memory(flow["dimension"], flow["n"], sections["swimmers"]["num_swimmers"], graph=True)
    check_threads(sections["run"]["swimmer_threads"])
    resume = RESUME.validate(node_values.get(RESUME.name, RESUME.default))
    if resume:
        space = state_space(flow["dimension"], **sections["states"])
        learner_for_run((space.num_states, space.num_actions), sections["learning"],
                        split_seeds(sections["run"]["seed"])["arbitration"], resume,
                        RESUME_TIME.validate(node_values.get(RESUME_TIME.name, RESUME_TIME.default)))


def ensure_flow_state(flow_section: dict[str, Any], run: dict[str, Any]) -> None:
    """With ``run.flow_state: auto``, spin the flow up here, before any node starts.

    A spin-up takes far longer than the nodes wait for each other; done once by
    the launcher, the flow_solver then finds the cached flow at once.
    """
    from ..core.engine import cached_flow_path, spin_up

    if run["flow_state"] != "auto":
        return
    path = cached_flow_path(flow_section, run)
    if not path.exists():
        spin_up(flow_section, run, path, lambda text: print(f"launch_graph: {text}", flush=True))


def executable(name: str) -> list[str]:
    """The command of one installed node: ``<prefix>/lib/turbswim_ros/<name>`` (ros2 run's lookup)."""
    try:
        from ament_index_python.packages import get_package_prefix

        path = Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE / name
        if path.is_file() and os.access(path, os.X_OK):
            return [str(path)]
    except Exception:                       # no ament index: run the module with this interpreter
        pass
    return [sys.executable, "-m", f"{PACKAGE}.nodes.{name}"]


def node_commands(plan: GraphPlan, params_file: Path, folder: Path,
                  external_controller: str = "none") -> dict[str, list[str]]:
    """``{node name: argv}`` for every process of the graph (``external_controller``: the node that
    answers ``controller: external`` shards, or ``none``, the default: the user runs their own)."""
    ros = ["--ros-args", "--params-file", str(params_file)]
    commands = {"flow_solver": executable("flow_solver") + ros}
    for k in range(plan.num_shards):
        commands[f"swimmer_{k}"] = executable("swimmer") + ros + ["-r", f"__node:=swimmer_{k}",
                                                                  "-p", f"shard_id:={k}"]
    commands["learner"] = executable("learner") + ros + ["-p", f"output_dir:={folder}"]
    if plan.sections["swimmers"]["controller"] == "external" and external_controller != "none":
        commands[external_controller] = executable(external_controller) + ros
    return commands


def prepare_run_folder(plan: GraphPlan, output: str | None = None, name: str | None = None,
                       external_controller: str = "none") -> Path:
    """Create the run folder and write ``params.yaml`` and ``ros_params.yaml``; fill ``plan.commands``."""
    run = plan.sections["run"]
    folder = run_folder.make_run_folder(output or run["output"], name or run["name"])
    run_folder.write_params(folder, {**plan.sections, "graph_nodes": {"num_shards": plan.num_shards}})
    params_file = folder / "ros_params.yaml"
    params_file.write_text(yaml.safe_dump(plan.ros_parameters, sort_keys=False), encoding="utf-8")
    plan.folder = folder.resolve()
    plan.commands = node_commands(plan, params_file.resolve(), plan.folder, external_controller)
    return folder


class GraphProcesses:
    """The running nodes: output prefixed, first failure stops all, signals forwarded."""

    def __init__(self, commands: dict[str, list[str]], out=sys.stdout,
                 environment: dict[str, str] | None = None) -> None:
        self.commands, self.out, self.environment = commands, out, dict(environment or {})
        self.processes: dict[str, subprocess.Popen] = {}
        self.threads: list[threading.Thread] = []
        self.interrupted: int | None = None
        self.timeouts: dict[str, str] = {}      # node -> its "timed out ... waiting for ..." line
        self._lock = threading.Lock()

    def _pump(self, name: str, stream) -> None:
        for line in stream:
            if "timed out after" in line and "waiting for" in line:
                self.timeouts[name] = line.strip()
            with self._lock:
                self.out.write(f"[{name}] {line}" if line.endswith("\n") else f"[{name}] {line}\n")
                self.out.flush()
        stream.close()

    def start(self) -> None:
        env = os.environ.copy()
        for key, value in self.environment.items():      # the user's own settings win
            env.setdefault(key, value)
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        env["PYTHONUNBUFFERED"] = "1"
        env[PARENT_ENV] = str(os.getpid())       # the nodes stop if we die (turbswim_ros.lifetime)
        env.setdefault("RCUTILS_CONSOLE_OUTPUT_FORMAT", "[{severity}] {message}")
        for name, command in self.commands.items():
            # own session: a terminal's Ctrl-C reaches the nodes once, through us
            process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                       stderr=subprocess.STDOUT, text=True, env=env,
                                       start_new_session=True, bufsize=1)
            self.processes[name] = process
            thread = threading.Thread(target=self._pump, args=(name, process.stdout), daemon=True)
            thread.start()
            self.threads.append(thread)

    def signal_all(self, signum: int = signal.SIGINT, names: Sequence[str] | None = None) -> None:
        for name, process in self.processes.items():
            if (names is None or name in names) and process.poll() is None:
                try:
                    process.send_signal(signum)
                except ProcessLookupError:
                    pass

    def stop_all(self, names: Sequence[str] | None = None) -> None:
        """SIGINT, then SIGTERM, then SIGKILL, each after a grace period."""
        for signum, grace in ((signal.SIGINT, STOP_GRACE_S), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
            self.signal_all(signum, names)
            deadline = time.monotonic() + grace
            while time.monotonic() < deadline and any(
                    p.poll() is None for n, p in self.processes.items() if names is None or n in names):
                time.sleep(0.05)

    def say(self, text: str) -> None:
        with self._lock:
            self.out.write(f"launch_graph: {text}\n")
            self.out.flush()

    def wait(self) -> int:
        """Until the essential nodes are done (0), a node fails (1) or a signal arrives (130)."""
        essential = [n for n in self.processes if n not in OPTIONAL_NODES]
        while True:
            if self.interrupted is not None:
                self.say(f"signal {self.interrupted}: stopping every node")
                self.stop_all()
                return 130
            for name, process in self.processes.items():
                code = process.poll()
                if code not in (None, 0):
                    self.say(f"node '{name}' failed with exit code {code}{self._blame(name)}; "
                             "stopping the others")
                    self.stop_all()
                    return 1
            if all(self.processes[n].poll() == 0 for n in essential):
                others = [n for n in self.processes if n not in essential]
                if others:
                    self.stop_all(others)
                return 0
            time.sleep(0.05)

    def _blame(self, failed: str, settle_s: float = 3.0) -> str:
        """After a timeout: which node's message was missing (let the others' timeouts come in)."""
        deadline = time.monotonic() + settle_s
        while failed not in self.timeouts and time.monotonic() < deadline:
            time.sleep(0.05)                  # its last lines may still be in the pipe
        if failed not in self.timeouts:
            return ""
        time.sleep(max(0.0, deadline - time.monotonic()))
        stopped = [n for n, p in self.processes.items() if p.poll() is None and process_stopped(p.pid)]
        silent = silent_nodes(dict(self.timeouts), stopped)
        what = "stopped (SIGSTOP)" if stopped else "sent nothing"
        return (f" (a timeout: the message missing is from {', '.join(silent)}, which {what} for "
                "graph.timeout_s)") if silent else ""

    def join_output(self) -> None:
        for thread in self.threads:
            thread.join(timeout=5.0)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="launch_graph", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", required=True, help="ROS parameter file or engine run file (YAML)")
    parser.add_argument("--shards", type=int, default=None, help="number of swimmer shards "
                        "(default: num_shards of the file, else 1)")
    parser.add_argument("--controller", default=None, help="swimmers.controller: "
                        + ", ".join(CONTROLLERS) + " (external: the shards wait for a controller "
                        "on /turbswim/shard_<k>/control_action)")
    parser.add_argument("--external-controller", default="none", choices=("naive_controller", "none"),
                        help="with controller external: also start this example controller "
                        "(default none: you run your own; one controller per shard)")
    parser.add_argument("--steps", type=int, default=None, help="graph.max_steps")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override one parameter (repeatable)")
    parser.add_argument("--output", default=None, help="parent folder of the run folder (run.output)")
    parser.add_argument("--name", default=None, help="run folder name (run.name)")
    parser.add_argument("--no-figures", action="store_true", help="keep the learner's text summary; "
                        "make no figures from the MCAP log at the end")
    parser.add_argument("--dry-run", action="store_true", help="write the run folder and print the "
                        "node commands without starting them")
    args = parser.parse_args(argv)
    try:
        run_file = load_run_file(args.config, args.set)
        sections = run_file.sections
        plan = plan_graph(sections, run_file.node_values, shards=args.shards, controller=args.controller,
                          steps=args.steps)
        preflight(plan, run_file.node_values, args.output)
        folder = prepare_run_folder(plan, args.output, args.name, args.external_controller)
    except (ParameterError, FileNotFoundError, yaml.YAMLError) as exc:
        print(f"launch_graph: invalid parameter: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:                     # the folder became unwritable or full meanwhile
        print(f"launch_graph: cannot write the run folder: {exc.strerror or exc}: "
              f"{exc.filename or args.output}", file=sys.stderr)
        return 2
    print(f"launch_graph: run folder {folder}", flush=True)
    if args.dry_run:
        for name, command in plan.commands.items():
            print(f"{name}: {' '.join(command)}")
        return 0
    ensure_flow_state(sections.get("flow") or {}, plan.sections["run"])
    profile = write_dds_profile(folder, plan.sections["graph"]["timeout_s"])
    graph = GraphProcesses(plan.commands, environment=profile_environment(profile))

    def forward(signum: int, frame: Any) -> None:
        graph.interrupted = signum

    previous = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        graph.start()
        status = graph.wait()
    finally:
        graph.join_output()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    summary = folder / "summary.md"
    if status == 0 and not args.no_figures and (folder / "graph.mcap").is_file():
        from ..report.run_report import write_report

        try:                                      # the report module, from the MCAP log alone
            write_report(folder / "graph.mcap", folder, figures=True)
        except Exception as exc:
            print(f"launch_graph: no figures: {type(exc).__name__}: {exc}", flush=True)
    if status == 0 and summary.is_file():
        print(summary.read_text(encoding="utf-8"), flush=True)
    print(f"launch_graph: {'done' if status == 0 else 'stopped'}; run folder {folder}", flush=True)
    return status


if __name__ == "__main__":
    sys.exit(main())
