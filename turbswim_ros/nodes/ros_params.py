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

Nested mappings become dotted ROS parameter names (``flow.n``). Every name,
its declaration and range live in :mod:`turbswim_ros.core.run_file` (the
sections of :data:`SECTIONS`, the node-level :data:`NODE_PARAMETERS`, the
graph's own :data:`GRAPH_PARAMETERS`), re-exported here for the nodes; this
module adds only what needs rclpy: declaring them on a node.

A node declares only the sections it needs (:func:`declare_sections`). Values
given in the file are validated by :func:`turbswim_ros.core.run_file.resolve_sections`
(the same function that checks the engine's run files and ``launch_graph``'s),
so an invalid value stops the node at start-up with the parameter's name and
its allowed range; the values not given are then declared with their resolved
defaults (dynamic typing), so ``ros2 param get`` shows what the node really
uses. An unknown name is an error too (a typo must not be ignored): a key
inside a declared section, a section, or a node-level name (``num_shard``).
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping

from ..core.params import Parameter, resolve
from ..core.run_file import (GRAPH_PARAMETERS, GRAPH_SECTION, NODE_PARAMETERS, NUM_SHARDS, OUTPUT_DIR, RESUME,
                             RESUME_TIME, SECTIONS, SHARD_ID, check_names, declarations, flow_dimension,
                             qualified, resolve_section, resolve_sections, ros_parameter_file,
                             unwrap_ros_parameters)

ROS_OWN_PARAMETERS: tuple[str, ...] = ("use_sim_time", "start_type_description_service")
"""Parameters rclpy declares on every node itself (and ``qos_overrides.*``): not the run file's."""


def check_node_names(values: Mapping[str, Any], source: str = "") -> None:
    """Refuse a parameter of a node that the run file does not know (a typo such as ``num_shard``).

    ``values``: the node's parameters by name. Every name must be
    ``section.key`` of a known section (the key is checked with its section),
    a node parameter (:data:`NODE_PARAMETERS`) or rclpy's own.
    """
    heads: dict[str, Any] = {}
    for name, value in values.items():
        if name in ROS_OWN_PARAMETERS or name.startswith("qos_overrides."):
            continue
        head, dot, _ = name.partition(".")
        heads[head] = {} if dot else value
    check_names(heads, SECTIONS, NODE_PARAMETERS, source)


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
    function rejects names the run file does not know (:func:`check_node_names`),
    validates the sections with :func:`~turbswim_ros.core.run_file.resolve_sections`
    (raising :class:`ParameterError` naming ``section.key`` and its allowed
    range or the allowed keys), and declares the remaining ones with their
    resolved defaults and their documentation as descriptor.
    """
    sections = list(sections)
    values = {name: parameter.value for name, parameter in node.get_parameters_by_prefix("").items()}
    check_node_names(values, f"the parameters of node '{node.get_name()}'")
    given_all: dict[str, dict[str, Any]] = {section: {} for section in SECTIONS}
    for name, value in values.items():
        section, dot, key = name.partition(".")
        if dot and section in given_all:
            given_all[section][key] = value
    resolved = resolve_sections(given_all, sections)
    dim = flow_dimension(given_all)
    for section in sections:
        docs = {p.name: p for p in declarations(section, dim)}
        for key, value in resolved[section].items():
            name = f"{section}.{key}"
            if not node.has_parameter(name):
                node.declare_parameter(name, _ros_value(value), _descriptor(name, docs[key]))
    return resolved, {section: given_all[section] for section in sections}


def declare_node_parameter(node: Any, parameter: Parameter, default: Any = None) -> Any:
    """Declare (if needed) and validate one node-level parameter; return its value."""
    if node.has_parameter(parameter.name):
        value = node.get_parameter(parameter.name).value
    else:
        value = parameter.default if default is None else default
        node.declare_parameter(parameter.name, _ros_value(value), _descriptor(parameter.name, parameter))
    return resolve((parameter,), {parameter.name: value}).as_dict()[parameter.name]


def _descriptor(name: str, parameter: Parameter) -> Any:
    """The ROS descriptor of a declared parameter: its documentation, unit and allowed values."""
    from rcl_interfaces.msg import ParameterDescriptor

    unit = f" [{parameter.unit}]" if parameter.unit else ""
    return ParameterDescriptor(name=name, dynamic_typing=True,
                               description=f"{parameter.doc}{unit}; {parameter.allowed()}")


__all__ = [
    "GRAPH_PARAMETERS", "GRAPH_SECTION", "NODE_PARAMETERS", "NUM_SHARDS", "OUTPUT_DIR", "RESUME",
    "RESUME_TIME", "ROS_OWN_PARAMETERS", "SECTIONS", "SHARD_ID", "check_node_names", "declarations",
    "declare_node_parameter", "declare_sections", "qualified", "resolve_section", "resolve_sections",
    "ros_parameter_file", "unwrap_ros_parameters",
]
