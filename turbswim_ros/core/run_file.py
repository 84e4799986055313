"""Run files: every configuration name, its declaration and the one loader, for the engine and the graph.

A run file is either the engine's bare form ``{num_shards: 2, run: ..., flow:
..., swimmers: ..., states: ..., learning: ..., graph: ...}`` or a ROS 2
parameter file ``{/**: {ros__parameters: {...}}}`` (or per-node entries)
holding the same names, so ``train``, ``launch_graph``, the sweep runner and
``ros2 run ... --params-file`` read the same file. Nested sections become
dotted ROS parameter names (``flow.n``). This module holds, in one place:

- :data:`SECTIONS`: each section's name and its declarations
  (:func:`declarations`), and :data:`NODE_PARAMETERS`, the names outside the
  sections (``num_shards`` is one of them: the number of swimmer shards, the
  graph's processes or the engine's in-process shards, whose results do not
  depend on it);
- :func:`load_run_file`: the one loader (either form, ``--set`` overrides),
  returning a checked :class:`RunFile`;
- :func:`resolve_sections`: the one resolution of sections (defaults filled,
  each value checked), used by the engine, ``launch_graph``, the sweep and the
  nodes (:mod:`turbswim_ros.nodes.ros_params`).

Any unknown name is an error that lists the allowed ones: a top-level section
(``swimers:``), a node-level key (``num_shard: 7``), a key inside a section
(``learning.epsilonn``). No rclpy here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from . import learner as learner_module
from . import shard as shard_module
from .flow import Flow
from .params import Parameter, ParameterError, resolve
from .states import parameters as state_parameters

# ----------------------------------------------------------------------------- declarations
RUN_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("seed", 1, "run seed: flow forcing, arbitration and swimmer streams derive from it",
              kind="int", low=0),
    Parameter("duration", 50.0, "length of the run in units of τ_Ω = 1/ω_rms", low=0.0, low_open=True),
    Parameter("flow_state", "", "saved statistically steady flow to start from (.npz); 'auto': spun "
              "up once from the flow section (spinup_time, then spinup_average) and cached in "
              "cache_dir; empty: start from the flow section's initial condition", kind="str"),
    Parameter("spinup_time", 40.0, "with flow_state 'auto': time to reach the statistically steady "
              "state before averaging", unit="time", low=0.0),
    Parameter("spinup_average", 20.0, "with flow_state 'auto': averaging window of the reference "
              "statistics (u_rms, ω_rms set V_s and B)", unit="time", low=0.0, low_open=True),
    Parameter("cache_dir", "cache", "folder of spun-up flows (flow_state 'auto')", kind="str"),
    Parameter("diagnostics_interval", 200, "steps between recorded flow diagnostics", kind="int", low=1),
    Parameter("flow_thread", False, "take each DNS step in a thread of its own: in the engine while "
              "the swimmers sense, learn and advance, in the graph's flow_solver while it waits for and "
              "serves the shards' requests (bitwise the same run; faster only where a core is free: "
              "slower where every core is busy)", kind="bool"),
    Parameter("swimmer_threads", 1, "numba threads for the swimmers' row kernels (sampling, sense, advance), "
              "at most NUMBA_NUM_THREADS: bitwise the same run for any number; faster only where cores are "
              "free, so 1 where other processes (the graph's nodes, a sweep's points) use them",
              kind="int", low=1, high=256),
    Parameter("output", "runs", "folder under which the run folder is created", kind="str"),
    Parameter("name", "run", "name of the run folder", kind="str"),
)
"""Section ``run``: what the run is (seed, length, starting flow) and where its folder goes."""

MCAP_LOGGER_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("mcap_compression", "zstd", "chunk compression (both codecs come with mcap 1.6.0: "
              "lz4 and zstandard are its required dependencies)", kind="str",
              choices=("zstd", "lz4", "none")),
    Parameter("mcap_chunk_size", 1 << 20, "uncompressed size at which a chunk is closed and "
              "written; a killed writer loses at most this much", unit="byte", kind="int",
              low=1024, high=1 << 28),
    Parameter("mcap_flush_interval", 2.0, "wall time after which the open chunk is closed and "
              "written even if it is not full (0: only by size)", unit="s", low=0.0,
              allow_inf=True),
)
"""The MCAP writer's settings (:class:`turbswim_ros.io.mcap_log.McapLogger`), part of section ``graph``."""

GRAPH_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("max_steps", 0, "stop after this many iterations even if run.duration is not reached "
              "(0: run until t >= t0 + run.duration·τ_Ω, as the engine does)", unit="iterations",
              kind="int", low=0),
    Parameter("timeout_s", 60.0, "longest wait for a message the lockstep needs (or for a peer to "
              "appear) before a node exits with an error instead of hanging", unit="s", low=0.0,
              low_open=True),
    Parameter("startup_timeout_s", 3600.0, "longest wait of the swimmers and the learner for the run's "
              "first messages while the flow solver is up but still building its flow (with "
              "run.flow_state auto, a first run spins it up: about a minute at 256² on one core); a "
              "progress line every graph.timeout_s", unit="s", low=0.0, low_open=True),
    Parameter("clock_observers", 0, "subscribers of /clock besides the learner that the flow "
              "solver waits for before iteration 0, e.g. 1 for a monitor or `ros2 bag record` "
              "started beside the graph, so that it misses nothing (0: do not wait)", kind="int",
              low=0),
    Parameter("paused", False, "hold the lockstep before the flow solver serves its next iteration; "
              "set live (ros2 param set /flow_solver graph.paused true, then false): every node spins "
              "meanwhile, its DDS untouched (a SIGSTOP freezes the node's transport too), so a pause "
              "longer than graph.timeout_s ends the run as a lost peer would", kind="bool"),
    Parameter("pin_publishers", True, "accept the graph's messages only from its own nodes (flow_solver, "
              "learner, swimmer_<k>), one publisher per name pinned by GID at its first message; false: "
              "from any publisher on the domain (a stand-in node of another name; the checks on "
              "contents still apply)", kind="bool"),
    Parameter("control_timeout_s", 2.0, "longest wait of a shard for its external controller's "
              "ControlAction; then a warning and the naive fallback ô = T̂ for that step", unit="s",
              low=0.0, low_open=True),
    Parameter("control_max_timeouts", 10, "consecutive control timeouts after which a shard "
              "declares its external controller lost (then graph.on_controller_loss)",
              unit="iterations", kind="int", low=1),
    Parameter("on_controller_loss", "stop", "what a shard does when its external controller is lost: "
              "stop (exit 1 naming the controller) or naive (a warning naming it, then ô = T̂ for "
              "the rest of the run without waiting)", kind="str", choices=("stop", "naive")),
    Parameter("progress_interval", 200, "iterations between the learner's progress lines "
              "(0: none)", unit="iterations", kind="int", low=0),
    Parameter("swimmer_states_interval", 100, "iterations between SwimmerStates messages of each "
              "shard (0: none)", unit="iterations", kind="int", low=0),
    Parameter("status_interval", 100, "iterations between ShardStatus messages of each shard "
              "(the last iteration always sends one)", unit="iterations", kind="int", low=1),
    Parameter("snapshot_interval", 1000, "iterations between vorticity snapshots (0: none)",
              unit="iterations", kind="int", low=0),
    Parameter("snapshot_decimation", 0, "keep every k-th grid point of a snapshot along each axis "
              "(0: at most 128 points per side)", kind="int", low=0),
    Parameter("log_samples_interval", 0, "log the per-step sample traffic (SampleRequest, "
              "FlowSamples, ControlObservation/Action) every this many iterations (0: never; the "
              "learner then does not subscribe to it at all)", unit="iterations", kind="int", low=0),
    Parameter("log_clock_interval", 10, "log /clock every this many iterations", unit="iterations",
              kind="int", low=1),
    Parameter("log_level", "full", "what the log holds besides the intervals below: full (every "
              "iteration's StateChanges and every Q version that carries an update: what replay, "
              "resume at any time and the engine-graph comparisons need) or study (what a study's "
              "figures need: arrivals, Q every log_q_interval iterations and the first and last, "
              "diagnostics, snapshots, shard status with the state-change counts; ≈ 20× smaller "
              "at the paper's population)", kind="str", choices=("full", "study")),
    Parameter("log_q_interval", 100, "log the Q matrix every this many iterations besides every "
              "version that carries an applied update", unit="iterations", kind="int", low=1),
    Parameter("checkpoint_interval", 1000, "iterations between Q checkpoints of the learner "
              "(0: only at the end)", unit="iterations", kind="int", low=0),
) + MCAP_LOGGER_PARAMETERS
"""Section ``graph``: the node graph's own settings (the engine has none of them)."""

NUM_SHARDS = Parameter("num_shards", 1, "number of swimmer shards: the graph's swimmer processes, "
                       "or the shards the engine runs in-process (results do not depend on it)",
                       kind="int", low=1, high=1024)
SHARD_ID = Parameter("shard_id", 0, "index of this swimmer node's shard, in [0, num_shards - 1]",
                     kind="int", low=0)
OUTPUT_DIR = Parameter("output_dir", "", "run folder for the learner's MCAP log, checkpoints and "
                       "summary (empty: a new folder run.output/run.name)", kind="str")
RESUME = Parameter("resume", "", "where the learner continues from: a Q checkpoint "
                   "(learner_checkpoint.npz of an earlier run) or an earlier run's MCAP log "
                   "(graph.mcap or run.mcap: its Q at resume_time) (empty: a fresh Q)", kind="str")
RESUME_TIME = Parameter("resume_time", math.inf, "with resume:=<MCAP log>: the recorded simulation "
                        "time whose Q to continue from (the last QMatrix logged at or before it; "
                        "inf: the end of the log)", unit="s", low=0.0, allow_inf=True)

NODE_PARAMETERS: tuple[Parameter, ...] = (NUM_SHARDS, SHARD_ID, OUTPUT_DIR, RESUME, RESUME_TIME)
"""Names outside the sections (``-p num_shards:=2`` on a node's command line)."""
ENGINE_NODE_PARAMETERS: tuple[Parameter, ...] = (NUM_SHARDS,)
"""The node-level parameters the in-process engine reads too."""


def flow_parameters(dim: int = 2) -> tuple[Parameter, ...]:
    """Section ``flow``: the declarations of a ``dim``-dimensional flow (the flow declares its own)."""
    return Flow.parameters(dim)


_SECTION_DECLARATIONS: dict[str, Callable[[int], tuple[Parameter, ...]]] = {
    "run": lambda dim: RUN_PARAMETERS,
    "flow": flow_parameters,
    "swimmers": lambda dim: shard_module.PARAMETERS,
    "states": state_parameters,
    "learning": lambda dim: learner_module.PARAMETERS,
    "graph": lambda dim: GRAPH_PARAMETERS,
}
_DIMENSION = next(p for p in flow_parameters() if p.name == "dimension")
DIMENSIONS: tuple[int, ...] = tuple(range(int(_DIMENSION.low), int(_DIMENSION.high) + 1))
"""The flow's space dimensions (the range of ``flow.dimension``): ``flow`` and ``states`` depend on it."""

#: Every section of a run file, in file order (the engine reads ``graph`` for its log only).
SECTIONS: tuple[str, ...] = tuple(_SECTION_DECLARATIONS)
GRAPH_SECTION = "graph"


def declarations(section: str, dim: int = 2) -> tuple[Parameter, ...]:
    """The declarations of one section for a flow of dimension ``dim`` (``flow``, ``states`` depend on it)."""
    if section not in _SECTION_DECLARATIONS:
        raise ParameterError(f"unknown section {section!r}; allowed: {', '.join(SECTIONS)}")
    return _SECTION_DECLARATIONS[section](dim)


# ----------------------------------------------------------------------------- checks
def check_names(document: Mapping[str, Any], sections: Sequence[str] = SECTIONS,
                node_level: Sequence[Parameter] = NODE_PARAMETERS, source: str = "") -> None:
    """Refuse a top-level name that is neither one of ``sections`` nor a node parameter.

    The message lists the allowed names, e.g. ``unknown section 'swimers' in
    FILE; allowed: run, flow, ...; node parameters: num_shards, ...``.
    """
    allowed = set(sections) | {p.name for p in node_level}
    unknown = [str(name) for name in document if name not in allowed]
    if not unknown:
        return
    kinds = {"section" if isinstance(document[name], Mapping) else "name" if document[name] is None
             else "node parameter" for name in unknown}
    what = kinds.pop() if len(kinds) == 1 else "name"
    where = f" in {source}" if source else ""
    names = f"; node parameters: {', '.join(p.name for p in node_level)}" if node_level else ""
    raise ParameterError(f"unknown {what}{'s' if len(unknown) > 1 else ''} "
                         f"{', '.join(map(repr, unknown))}{where}; allowed: {', '.join(sections)}{names}")


def _check_section_keys(section: str, given: Mapping[str, Any], dim: int, source: str) -> None:
    """Refuse a key the declarations of ``section`` for dimension ``dim`` do not know, naming it
    ``section.key`` (and the dimension it belongs to, if another one's)."""
    own = [p.name for p in declarations(section, dim)]
    unknown = sorted(str(key) for key in given if key not in own)
    if not unknown:
        return
    others = {d: {p.name for p in declarations(section, d)} for d in DIMENSIONS if d != dim}
    named = [repr(f"{section}.{key}") + "".join(f" (a {d}D key; this flow has dimension {dim})"
                                                for d, names in others.items() if key in names)
             for key in unknown]
    where = f" in {source}" if source else ""
    raise ParameterError(f"unknown parameter{'s' if len(unknown) > 1 else ''} {', '.join(named)}{where}; "
                         f"allowed in section '{section}': {', '.join(own)}")


def qualified(exc: ParameterError, section: str) -> str:
    """A core ParameterError message with the parameter named ``section.key`` (its ROS name)."""
    text = str(exc)
    if text.startswith("parameter '"):
        name, _, rest = text[len("parameter '"):].partition("'")
        if "." not in name:                   # not yet qualified
            return f"parameter '{section}.{name}'{rest}"
    return text


def _section(config: Mapping[str, Any], name: str) -> dict[str, Any]:
    """The given values of one section of ``config`` (empty when absent or ``null``)."""
    values = config.get(name)
    if values is not None and not isinstance(values, Mapping):
        raise ParameterError(f"section '{name}' must be a mapping, got {values!r}")
    return dict(values or {})


# ----------------------------------------------------------------------------- resolution
def saved_flow_shape(path: str | Path) -> dict[str, Any]:
    """``dimension`` and ``n`` of a saved flow (``run.flow_state``), which the shards must know."""
    import json

    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as data:
            saved = json.loads(str(data["params"]))
    except FileNotFoundError:
        raise ParameterError(f"parameter 'run.flow_state' = {str(path)!r} is invalid: no such file") from None
    return {"dimension": saved["dimension"], "n": saved["n"]}


def flow_dimension(config: Mapping[str, Any]) -> int:
    """The space dimension of a config: ``flow.dimension``, else that of the saved flow
    ``run.flow_state`` names (when the file exists), else the default 2."""
    flow = _section(config, "flow")
    if "dimension" in flow:
        try:
            return _DIMENSION.validate(flow["dimension"])
        except ParameterError as exc:
            raise ParameterError(qualified(exc, "flow")) from None
    state = _section(config, "run").get("flow_state")
    if isinstance(state, str) and state not in ("", "auto") and Path(state).is_file():
        return int(saved_flow_shape(state)["dimension"])
    return int(_DIMENSION.default)


def resolve_section(section: str, given: Mapping[str, Any], dim: int = 2, source: str = "") -> dict[str, Any]:
    """Check one section's given values and fill in its defaults; errors name ``section.key``."""
    given = dict(given)
    if section == "flow" and "dimension" in given:
        dim = flow_dimension({"flow": given})
    _check_section_keys(section, given, dim, source)
    try:
        if section == "flow":
            return Flow.resolve_parameters({"dimension": dim, **given})
        return resolve(declarations(section, dim), given, section=section).as_dict()
    except ParameterError as exc:
        raise ParameterError(qualified(exc, section)) from None


def resolve_sections(config: Mapping[str, Any], sections: Iterable[str] = SECTIONS,
                     source: str = "") -> dict[str, dict[str, Any]]:
    """Resolve ``sections`` of a config; ``flow``/``states`` follow :func:`flow_dimension`.

    Node-level names (``num_shards``) may stand beside the sections; they are
    not resolved here (:func:`node_parameters`). Any other name is an error.
    """
    check_names(config, source=source)
    dim = flow_dimension(config)
    return {section: resolve_section(section, _section(config, section), dim, source)
            for section in sections}


def node_parameters(config: Mapping[str, Any],
                    node_declarations: Sequence[Parameter] = NODE_PARAMETERS) -> dict[str, Any]:
    """The node-level values of ``config`` (its names outside the sections), checked, defaults filled."""
    names = {p.name for p in node_declarations}
    return resolve(node_declarations, {k: v for k, v in config.items() if k in names}).as_dict()


def validate_config(config: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Check the engine's config: a bare run file's sections and ``num_shards``.

    Returns every section as a plain dict, defaults not yet filled (what the
    engine's constructors take). ``flow`` and ``states`` are checked by the
    flow and the state space the engine builds (a saved flow gives the dimension).
    """
    check_names(config, SECTIONS, ENGINE_NODE_PARAMETERS)
    out = {name: _section(config, name) for name in SECTIONS}
    for name in ("run", "swimmers", "learning", GRAPH_SECTION):
        resolve_section(name, out[name])
    node_parameters(config, ENGINE_NODE_PARAMETERS)
    return out


# ----------------------------------------------------------------------------- the file
@dataclass(frozen=True)
class RunFile:
    """A checked run file: the values it gives (sections, node level) and all of them resolved."""

    source: str
    sections: dict[str, dict[str, Any]]
    """Given values by section (only the sections the file has): what constructors take as overrides."""
    node_values: dict[str, Any]
    """Given node-level values (``num_shards``, ...)."""
    resolved: dict[str, dict[str, Any]]
    """Every section, defaults filled."""
    node: dict[str, Any]
    """Every node-level parameter, defaults filled."""

    def engine_config(self) -> dict[str, Any]:
        """What :class:`~.engine.Engine` takes: the sections as given, and ``num_shards`` if given."""
        config: dict[str, Any] = {name: dict(self.sections.get(name) or {}) for name in SECTIONS}
        config.update({p.name: self.node_values[p.name] for p in ENGINE_NODE_PARAMETERS
                       if p.name in self.node_values})
        return config


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``--set`` strings as a bare run-file body: ``section.key=value`` or ``num_shards=2`` (YAML values)."""
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ParameterError(f"--set expects section.key=value (or a node parameter: "
                                 f"num_shards=2), got {item!r}")
        out[key.strip()] = yaml.safe_load(value)
    return out


def load_run_file(path: str | Path, overrides: Sequence[str] = ()) -> RunFile:
    """Read a run file in either form, apply ``--set`` ``overrides`` and check every name and value.

    Raises :class:`ParameterError` naming the offending name (``section.key``)
    and the allowed names or range, and FileNotFoundError for a missing file.
    """
    import yaml

    source = str(path)
    with open(path, encoding="utf-8") as handle:
        document = yaml.safe_load(handle) or {}
    if not isinstance(document, Mapping):
        raise ParameterError(f"{source}: a run file must be a mapping of sections {', '.join(SECTIONS)}")
    sections, node_values = unwrap_ros_parameters(document, source)
    _merge_body(sections, node_values, parse_overrides(overrides))
    check_names({**sections, **node_values}, source=f"{source} with --set" if overrides else source)
    resolved = resolve_sections(sections, source=source)
    return RunFile(source, sections, node_values, resolved, node_parameters(node_values))


def unwrap_ros_parameters(document: Mapping[str, Any], source: str = ""
                          ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a ROS parameter file (or a bare run file) into (sections, node-level values), names checked.

    Accepts ``{/**: {ros__parameters: {...}}}``, ``{node_name: {ros__parameters: {...}}}``
    (the entries of every node are merged in file order) and the bare
    ``{run: ..., flow: ...}``. Dotted keys (``flow.n: 64``) are nested. An
    entry of a ROS file without ``ros__parameters`` and any unknown name are errors.
    """
    if not isinstance(document, Mapping):
        raise ParameterError("a parameter file must be a mapping")
    entries = [name for name, body in document.items()
               if isinstance(body, Mapping) and "ros__parameters" in body]
    strays = [str(name) for name in document if name not in entries]
    if entries and strays:
        where = f" in {source}" if source else ""
        raise ParameterError(f"{', '.join(map(repr, strays))}{where}: a ROS parameter file holds only "
                             "node entries NODE: {ros__parameters: {...}} (e.g. /**)")
    sections: dict[str, Any] = {}
    node_values: dict[str, Any] = {}
    for body in [document[name]["ros__parameters"] for name in entries] or [document]:
        if body is not None and not isinstance(body, Mapping):
            raise ParameterError(f"ros__parameters must be a mapping, got {body!r}")
        _merge_body(sections, node_values, body or {})
    check_names({**sections, **node_values}, source=source)
    return sections, node_values


def _merge_body(sections: dict[str, Any], node_values: dict[str, Any], body: Mapping[str, Any]) -> None:
    """Add one parameter body (bare names, nested or dotted sections) to ``sections``/``node_values``."""
    node_names = {p.name for p in NODE_PARAMETERS}
    for key, value in body.items():
        head, dot, rest = str(key).partition(".")
        if dot:
            sections.setdefault(head, {})[rest] = value
        elif head in node_names or not (head in SECTIONS or isinstance(value, Mapping)):
            node_values[head] = value
        else:
            sections.setdefault(head, {}).update(_section(body, key))


def ros_parameter_file(sections: Mapping[str, Mapping[str, Any]],
                       node_values: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``/**: ros__parameters:`` document of resolved sections and node-level values."""
    body: dict[str, Any] = dict(node_values or {})
    for section, values in sections.items():
        body[section] = {key: _plain(value) for key, value in values.items()}
    return {"/**": {"ros__parameters": body}}


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return list(value)
    if hasattr(value, "item"):
        return value.item()
    return value


__all__ = [
    "DIMENSIONS", "ENGINE_NODE_PARAMETERS", "GRAPH_PARAMETERS", "GRAPH_SECTION",
    "MCAP_LOGGER_PARAMETERS", "NODE_PARAMETERS", "NUM_SHARDS", "OUTPUT_DIR", "RESUME", "RESUME_TIME",
    "RUN_PARAMETERS", "RunFile", "SECTIONS", "SHARD_ID", "check_names", "declarations",
    "flow_dimension", "flow_parameters", "load_run_file", "node_parameters", "parse_overrides",
    "qualified", "resolve_section", "resolve_sections", "ros_parameter_file", "saved_flow_shape",
    "unwrap_ros_parameters", "validate_config",
]
