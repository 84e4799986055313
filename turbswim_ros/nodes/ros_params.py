"""ROS 2 parameters of the graph's nodes, declared from the core's :class:`Parameter` declarations.

Every node reads one parameter file in ROS format::

    /**:
      ros__parameters:
        num_shards: 2
        run:      {seed: 1, duration: 50.0, ...}
        flow:     {n: 256, ...}
        swimmers: {num_swimmers: 1000, controller: adversarial_q, ...}
        states:   {omega0_ratio: 1.0}
        learning: {epsilon: 0.001, ...}
        graph:    {max_steps: 0, timeout_s: 60.0, ...}

Nested mappings become dotted ROS parameter names (``flow.n``). The sections
are those of the in-process engine's run files (:data:`turbswim_ros.core.run_file.SECTIONS`)
plus ``graph`` (:data:`GRAPH_PARAMETERS`, the node graph's own settings), so an
engine run file wrapped in ``/**: ros__parameters:`` is a valid parameter file.

A node declares only the sections it needs (:func:`declare_sections`). Values
given in the file are validated by :func:`turbswim_ros.core.params.resolve`
(the same code that validates the engine's run files), so an invalid value stops
the node at start-up with the parameter's name and its allowed range; the
values not given are then declared with their resolved defaults (dynamic
typing), so ``ros2 param get`` shows what the node really uses. An unknown key
inside a declared section is an error too (a typo must not be ignored).
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping

from ..core import engine as engine_module
from ..core import learner as learner_module
from ..core import shard as shard_module
from ..core.flow import Flow
from ..core.params import Parameter, ParameterError, resolve
from ..core.run_file import GRAPH_SECTION, SECTIONS, ros_parameter_file, unwrap_ros_parameters
from ..core.states import parameters as state_parameters
from ..io.mcap_log import MCAP_LOGGER_PARAMETERS

#: The node graph's own settings (section ``graph`` of the parameter file).
GRAPH_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("max_steps", 0, "stop after this many iterations even if run.duration is not reached "
              "(0: run until t >= t0 + run.duration·τ_Ω, as the engine does)", unit="iterations",
              kind="int", low=0),
    Parameter("timeout_s", 60.0, "longest wait for a message the lockstep needs (or for a peer to "
              "appear) before a node exits with an error instead of hanging", unit="s", low=0.0,
              low_open=True),
    Parameter("control_timeout_s", 2.0, "longest wait of a shard for its external controller's "
              "ControlAction; then a warning and the naive fallback ô = T̂ for that step", unit="s",
              low=0.0, low_open=True),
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
    Parameter("log_q_interval", 100, "log the Q matrix every this many iterations besides every "
              "version that carries an applied update", unit="iterations", kind="int", low=1),
    Parameter("checkpoint_interval", 1000, "iterations between Q checkpoints of the learner "
              "(0: only at the end)", unit="iterations", kind="int", low=0),
) + MCAP_LOGGER_PARAMETERS

#: Node-level parameters (outside the sections) that more than one node reads.
NUM_SHARDS = Parameter("num_shards", 1, "number of swimmer shards in the graph", kind="int", low=1,
                       high=1024)


def declarations(section: str, dim: int = 2) -> tuple[Parameter, ...]:
    """The declarations of one section (``states`` depends on the flow's dimension)."""
    if section == "run":
        return engine_module.RUN_PARAMETERS
    if section == "flow":
        return Flow.PARAMETERS
    if section == "swimmers":
        return shard_module.PARAMETERS
    if section == "states":
        return state_parameters(dim)
    if section == "learning":
        return learner_module.PARAMETERS
    if section == GRAPH_SECTION:
        return GRAPH_PARAMETERS
    raise ParameterError(f"unknown section {section!r}; known: {', '.join(SECTIONS)}")


def resolve_section(section: str, given: Mapping[str, Any], dim: int = 2) -> dict[str, Any]:
    """Validate one section's given values and fill in its defaults (the flow's 3D defaults too)."""
    if section == "flow":
        return Flow.resolve_parameters(given)
    return resolve(declarations(section, dim), given, section=section).as_dict()


def resolve_sections(config: Mapping[str, Mapping[str, Any]],
                     sections: Iterable[str] = SECTIONS) -> dict[str, dict[str, Any]]:
    """Resolve several sections of a nested config; ``states`` follows ``flow.dimension``."""
    sections = list(sections)
    unknown = sorted(set(config) - set(SECTIONS))
    if unknown:
        raise ParameterError(f"unknown section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS)}")
    out: dict[str, dict[str, Any]] = {}
    try:
        flow = Flow.resolve_parameters(config.get("flow") or {})
    except ParameterError as exc:
        raise ParameterError(qualified(exc, "flow")) from None
    for section in sections:
        try:
            out[section] = (flow if section == "flow" else
                            resolve_section(section, config.get(section) or {}, flow["dimension"]))
        except ParameterError as exc:
            raise ParameterError(qualified(exc, section)) from None
    return out


def _ros_value(value: Any) -> Any:
    """A resolved value in a type ROS parameters hold (inf as a float, tuples as lists)."""
    if isinstance(value, tuple):
        return list(value)
    return value


def declare_sections(node: Any, sections: Iterable[str]
                     ) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
    """Declare and read the parameters of ``sections`` on an rclpy node: (resolved, given).

    ``given`` holds only the values the parameter file set (what the engine's
    constructors take: e.g. ``Flow.load`` must not see defaults as overrides).

    The node must be created with ``automatically_declare_parameters_from_overrides=True``
    so that the values of the parameter file are already declared; this
    function validates them section by section (raising :class:`ParameterError`
    naming ``section.key`` and its allowed range), rejects unknown keys inside
    the declared sections, and declares the remaining ones with their resolved
    defaults and their documentation as descriptor.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    sections = list(sections)
    given: dict[str, dict[str, Any]] = {section: {} for section in sections}
    for name, parameter in node.get_parameters_by_prefix("").items():
        section, dot, key = name.partition(".")
        if dot and section in given:
            given[section][key] = parameter.value
    # the flow's dimension decides the states' declarations
    flow_given = {name.partition(".")[2]: parameter.value
                  for name, parameter in node.get_parameters_by_prefix("").items()
                  if name.startswith("flow.")}
    try:
        dim = Flow.resolve_parameters(flow_given)["dimension"]
    except ParameterError as exc:
        raise ParameterError(qualified(exc, "flow")) from None
    resolved: dict[str, dict[str, Any]] = {}
    for section in sections:
        try:
            resolved[section] = resolve_section(section, given[section], dim)
        except ParameterError as exc:
            raise ParameterError(qualified(exc, section)) from None
        docs = {p.name: p for p in declarations(section, dim)}
        for key, value in resolved[section].items():
            name = f"{section}.{key}"
            if not node.has_parameter(name):
                p = docs.get(key)
                descriptor = ParameterDescriptor(
                    name=name, dynamic_typing=True,
                    description=(f"{p.doc} [{p.unit}]; {p.allowed()}" if p is not None and p.unit
                                 else f"{p.doc}; {p.allowed()}" if p is not None else ""))
                node.declare_parameter(name, _ros_value(value), descriptor)
    return resolved, given


def qualified(exc: ParameterError, section: str) -> str:
    """A core ParameterError message with the parameter named ``section.key`` (its ROS name)."""
    text = str(exc)
    if text.startswith("parameter '"):
        name, _, rest = text[len("parameter '"):].partition("'")
        return f"parameter '{section}.{name}'{rest}"
    return text


def declare_node_parameter(node: Any, parameter: Parameter, default: Any = None) -> Any:
    """Declare (if needed) and validate one node-level parameter; return its value."""
    from rcl_interfaces.msg import ParameterDescriptor

    if node.has_parameter(parameter.name):
        value = node.get_parameter(parameter.name).value
    else:
        value = parameter.default if default is None else default
        node.declare_parameter(parameter.name, _ros_value(value),
                               ParameterDescriptor(name=parameter.name, dynamic_typing=True,
                                                   description=f"{parameter.doc}; {parameter.allowed()}"))
    return resolve((parameter,), {parameter.name: value}).as_dict()[parameter.name]



__all__ = [
    "GRAPH_PARAMETERS", "GRAPH_SECTION", "NUM_SHARDS", "SECTIONS", "declarations",
    "declare_node_parameter", "declare_sections", "qualified", "resolve_section", "resolve_sections",
    "ros_parameter_file", "unwrap_ros_parameters",
]
