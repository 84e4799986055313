"""Run files: one YAML format for the in-process engine and every node of the graph.

A run file is either the engine's bare form ``{run: ..., flow: ..., swimmers:
..., states: ..., learning: ..., graph: ...}`` or a ROS 2 parameter file
``{/**: {ros__parameters: {...}}}`` (or per-node entries) holding the same
sections, so ``train``, ``launch_graph`` and ``ros2 run ... --params-file``
read the same file. Nested sections become dotted ROS parameter names
(``flow.n``). No rclpy here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping

from .params import ParameterError

#: The engine's sections, and the node graph's own.
ENGINE_SECTIONS: tuple[str, ...] = ("run", "flow", "swimmers", "states", "learning")
GRAPH_SECTION = "graph"
SECTIONS: tuple[str, ...] = ENGINE_SECTIONS + (GRAPH_SECTION,)


def load_run_file(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """(sections, node-level values) of a run file in either form."""
    import yaml

    with open(path, encoding="utf-8") as handle:
        document = yaml.safe_load(handle) or {}
    if not isinstance(document, Mapping):
        raise ParameterError(f"{path}: a run file must be a mapping of sections {', '.join(SECTIONS)}")
    return unwrap_ros_parameters(document)


def unwrap_ros_parameters(document: Mapping[str, Any], sections_known: Iterable[str] = SECTIONS
                          ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a ROS parameter file (or a plain engine run file) into (sections, node-level values).

    Accepts ``{/**: {ros__parameters: {...}}}``, ``{node_name: {ros__parameters: {...}}}``
    (the entries of every node are merged in file order) and the engine's bare
    ``{run: ..., flow: ...}``. Dotted keys (``flow.n: 64``) are nested.
    """
    if not isinstance(document, Mapping):
        raise ParameterError("a parameter file must be a mapping")
    bodies = [body["ros__parameters"] for body in document.values()
              if isinstance(body, Mapping) and "ros__parameters" in body]
    if not bodies:
        bodies = [document]
    sections: dict[str, dict[str, Any]] = {}
    node_values: dict[str, Any] = {}
    for body in bodies:
        for key, value in (body or {}).items():
            head, dot, rest = str(key).partition(".")
            if dot:
                sections.setdefault(head, {})[rest] = value
            elif head in sections_known:
                if value is not None and not isinstance(value, Mapping):
                    raise ParameterError(f"section '{head}' must be a mapping, got {value!r}")
                sections.setdefault(head, {}).update(value or {})
            else:
                node_values[head] = value
    return sections, node_values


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
