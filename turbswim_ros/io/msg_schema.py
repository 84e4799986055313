"""ROS 2 message definitions as MCAP ``ros2msg`` schemas, built without rclpy.

An MCAP file in the ROS 2 profile carries, for every message type, one Schema
record whose name is ``pkg/msg/Type``, whose encoding is ``ros2msg`` and whose
data is the "complete message definition": the ``.msg`` text of the type,
followed, for each type it depends on (transitively, each once), by a line of 80
``=``, a line ``MSG: pkg/Type`` and that type's ``.msg`` text. This module builds
that text exactly as rosbag2 does (``rosbag2_cpp/message_definitions/
local_message_definition_source.cpp``; format in rosbag2's
``docs/message_definition_encoding.md``):

* dependencies are found with rosbag2's regular expression on field lines
  (``pkg/Type``, ``Type``, ``Type[]``, ``Type[<=N]``, ``Type[N]``); a name without
  a package belongs to the package of the message that uses it (so ``Header``
  inside ``std_msgs`` is ``std_msgs/Header``);
* the dependencies of one message are visited in sorted order (rosbag2 keeps them
  in a ``std::set``), depth first, each type only the first time it is met;
* each part is the file's text unchanged, joined with ``"\\n"`` before every
  delimiter.

Readers (Foxglove, ``mcap-ros2-support``, rosbags) split this text on the
delimiter lines to decode CDR payloads from the file alone.

``.msg`` files are looked up as ``<prefix>/share/<pkg>/msg/<Type>.msg`` under
explicit search paths, then each prefix of ``AMENT_PREFIX_PATH``, then the
running interpreter's prefix (a virtual environment with ROS 2 wheels is a
prefix), then this repository's own ``msg/`` folder for package ``turbswim_ros``.
"""

from __future__ import annotations

import json
import os
import re
import sys
from functools import lru_cache
from pathlib import Path
from typing import Iterable, Sequence

PACKAGE_NAME = "turbswim_ros"
"""The ROS 2 package whose interfaces live in this repository's ``msg/`` folder."""

DELIMITER = "=" * 80
"""The separator line rosbag2 puts before each dependency (exactly 80 ``=``)."""

# rosbag2: R"((?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+)"
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")

# rosbag2's list, plus ``wstring`` (a primitive rosbag2 forgets: it would look for
# a file ``<pkg>/msg/wstring.msg`` and fall back to IDL).
PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})

_ROS_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_NAME = re.compile(rf"^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$")

_REPO_ROOT = Path(__file__).resolve().parents[2]


class MessageDefinitionError(LookupError):
    """A message type name is malformed or its ``.msg`` file cannot be found."""


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'msg', 'Type')``."""
    match = _TYPE_NAME.match(type_name.strip())
    if not match:
        raise MessageDefinitionError(
            f"message type name {type_name!r} is not of the form 'pkg/msg/Type' or 'pkg/Type'")
    package, namespace, name = match.groups()
    return package, namespace or "msg", name


@lru_cache(maxsize=1024)
def type_name_from_short(type_name: str) -> str:
    """The full ROS 2 name ``pkg/msg/Type`` (the MCAP schema name) of ``pkg/Type`` or ``pkg/msg/Type``."""
    package, namespace, name = split_type_name(type_name)
    return f"{package}/{namespace}/{name}"


@lru_cache(maxsize=1024)
def type_name_to_short(type_name: str) -> str:
    """The ``.msg`` field form ``pkg/Type`` (used after ``MSG:``) of ``pkg/msg/Type`` or ``pkg/Type``."""
    package, _, name = split_type_name(type_name)
    return f"{package}/{name}"


def default_search_prefixes(search_paths: Sequence[Path | str] | None = None) -> list[Path]:
    """Where ``.msg`` files are looked for, in order (see the module docstring)."""
    prefixes: list[Path] = [Path(p) for p in (search_paths or ())]
    for entry in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if entry:
            prefixes.append(Path(entry))
    prefixes.append(Path(sys.prefix))
    out: list[Path] = []
    for prefix in prefixes:
        if prefix not in out:
            out.append(prefix)
    return out


def _candidate_files(package: str, namespace: str, name: str, extension: str,
                     prefixes: Iterable[Path]) -> Iterable[Path]:
    for prefix in prefixes:
        # an install prefix (share/<pkg>/msg), a folder of package sources (<pkg>/msg),
        # or the package source folder itself (msg/ beside package.xml)
        yield prefix / "share" / package / namespace / f"{name}{extension}"
        yield prefix / package / namespace / f"{name}{extension}"
        if _package_name_of(prefix) == package:
            yield prefix / namespace / f"{name}{extension}"
    if package == PACKAGE_NAME:
        yield _REPO_ROOT / namespace / f"{name}{extension}"


@lru_cache(maxsize=64)
def _package_name_of(folder: Path) -> str | None:
    manifest = folder / "package.xml"
    try:
        text = manifest.read_text(encoding="utf-8")
    except OSError:
        return None
    match = re.search(r"<name>\s*([^<\s]+)\s*</name>", text)
    return match.group(1) if match else None


def find_definition_file(type_name: str, search_paths: Sequence[Path | str] | None = None,
                         extension: str = ".msg") -> Path:
    """The file defining ``type_name`` (``.msg`` by default; ``.json`` for type hashes)."""
    package, namespace, name = split_type_name(type_name)
    prefixes = default_search_prefixes(search_paths)
    for candidate in _candidate_files(package, namespace, name, extension, prefixes):
        if candidate.is_file():
            return candidate
    raise MessageDefinitionError(
        f"no {extension} file for {type_name!r}: looked for {package}/{namespace}/{name}{extension} "
        f"under {', '.join(str(p) for p in prefixes)} and {_REPO_ROOT / namespace} "
        "(set AMENT_PREFIX_PATH or pass search_paths)")


def message_text(type_name: str, search_paths: Sequence[Path | str] | None = None) -> str:
    """The unchanged ``.msg`` text of one type (no dependencies)."""
    return find_definition_file(type_name, search_paths).read_text(encoding="utf-8")


def msg_dependencies(text: str, package_context: str) -> list[str]:
    """The non-primitive field types of one ``.msg`` text as ``pkg/Type``, sorted as rosbag2 does."""
    found: set[str] = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        found.add(field_type if "/" in field_type else f"{package_context}/{field_type}")
    return sorted(found)


def schema_text(type_name: str, search_paths: Sequence[Path | str] | None = None) -> str:
    """The complete ``ros2msg`` definition of ``type_name``: its text, then each dependency once.

    Equal, byte for byte, to what rosbag2 stores for the same ``.msg`` files.
    Raises :class:`MessageDefinitionError` if a type (or a dependency) has no ``.msg`` file.
    """
    seen: set[str] = set()
    paths = tuple(search_paths or ())

    def append_recursive(name: str, depth: int) -> str:
        if depth <= 0:
            raise MessageDefinitionError(
                f"recursion too deep resolving the definition of {type_name!r}")
        package = split_type_name(name)[0]
        text = message_text(name, paths)
        result = text
        for dependency in msg_dependencies(text, package):
            key = type_name_to_short(dependency)
            if key not in seen:
                seen.add(key)
                result += "\n" + DELIMITER + "\nMSG: " + dependency + "\n"
                result += append_recursive(dependency, depth - 1)
        return result

    return append_recursive(type_name, 50)


def split_schema_text(text: str) -> dict[str, str]:
    """Inverse of :func:`schema_text`: ``{'pkg/Type': msg text}``, the root under key ``''``.

    Used by tests and by readers that want one definition out of a schema.
    """
    parts = text.split("\n" + DELIMITER + "\n")
    out = {"": parts[0]}
    for part in parts[1:]:
        header, _, body = part.partition("\n")
        if not header.startswith("MSG: "):
            raise MessageDefinitionError(f"schema part does not start with 'MSG: pkg/Type': {header!r}")
        out[header[len("MSG: "):].strip()] = body
    return out


def type_hash(type_name: str, search_paths: Sequence[Path | str] | None = None) -> str:
    """The ROS 2 type description hash (``RIHS01_...``) from the generated ``.json`` beside the ``.msg``.

    rosbag2 stores it as channel metadata ``topic_type_hash``; returns ``''``
    when no generated ``.json`` is found (e.g. interfaces not built yet).
    """
    try:
        path = find_definition_file(type_name, search_paths, extension=".json")
        data = json.loads(path.read_text(encoding="utf-8"))
    except (MessageDefinitionError, OSError, ValueError):
        return ""
    full = type_name_from_short(type_name)
    for entry in data.get("type_hashes", ()):
        if entry.get("type_name") == full:
            return str(entry.get("hash_string", ""))
    return ""


__all__ = [
    "DELIMITER", "PACKAGE_NAME", "PRIMITIVE_TYPES", "MessageDefinitionError",
    "default_search_prefixes", "find_definition_file", "message_text", "msg_dependencies",
    "schema_text", "split_schema_text", "split_type_name", "type_hash",
    "type_name_from_short", "type_name_to_short",
]
