#!/usr/bin/env python3
"""The package-level import graph of ``turbswim_ros`` and the layering rules it must obey.

Every module of the package is parsed with :mod:`ast` (nothing is imported):
absolute and relative imports, at module level or inside functions, and
``importlib.import_module``/``__import__`` calls with a literal name. Each
import is reduced to an arrow between layers, the first component below the
package (``core``, ``io``, ``report``, ``sweep``, ``cli``, ``nodes``,
``lifetime``, ``topics``, ``envs``, ...; the generated ``msg`` counts as one
too), and printed as ``A -> B (count)``.

The rules (issue #11, ``docs/architecture.md``): the ROS-free core knows
nothing above it, and the command-line layer sits on top.

* ``core`` imports nothing of ``io``, ``report``, ``sweep``, ``cli``, ``nodes``;
* ``io`` imports nothing of ``nodes`` or ``cli``;
* ``nodes`` and ``sweep`` import nothing of ``cli``.

usage: tools/import_graph.py [PACKAGE_DIR]   (default: turbswim_ros/ beside tools/)
Exit status 1 with one ``file:line: module imports target`` line per violating
import, 0 when the graph is clean.
"""

from __future__ import annotations

import ast
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

LAYER_ORDER = ("core", "io", "report", "sweep", "cli", "nodes", "lifetime", "topics", "envs", "msg")
"""Print order of the layers; layers not listed (and the package root) follow, sorted."""

FORBIDDEN: dict[str, frozenset[str]] = {
    "core": frozenset({"io", "report", "sweep", "cli", "nodes"}),
    "io": frozenset({"nodes", "cli"}),
    "nodes": frozenset({"cli"}),
    "sweep": frozenset({"cli"}),
}
"""Layers each layer must not import."""

DEFAULT_PACKAGE = Path(__file__).resolve().parent.parent / "turbswim_ros"


@dataclass(frozen=True)
class Import:
    """One import of a package module by a package module, resolved to the imported module."""

    file: str       # path of the importing file, relative to the package's parent folder
    line: int
    module: str     # dotted name of the importing module
    target: str     # dotted name of the imported module (or package)

    @property
    def source_layer(self) -> str:
        return layer_of(self.module)

    @property
    def target_layer(self) -> str:
        return layer_of(self.target)

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.module} imports {self.target}"


def layer_of(module: str) -> str:
    """``pkg.core.engine`` -> ``core``; the package itself is its own layer."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def package_modules(package_dir: Path) -> dict[str, Path]:
    """Dotted name -> file of every module under ``package_dir`` (``__init__`` names its package)."""
    package_dir = Path(package_dir)
    modules = {}
    for path in sorted(package_dir.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        parts = path.relative_to(package_dir.parent).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def _imported_names(node: ast.AST, module: str, is_package: bool, root: str,
                    known: set[str]) -> Iterator[str]:
    """The package modules one AST node imports (none for nodes that are not imports)."""
    if isinstance(node, ast.Import):
        yield from (alias.name for alias in node.names)
    elif isinstance(node, ast.ImportFrom):
        if node.level:
            base = module.split(".") if is_package else module.split(".")[:-1]
            base = base[:len(base) - (node.level - 1)]
            parent = ".".join(base + ([node.module] if node.module else []))
        else:
            parent = node.module or ""
        if parent == root or parent.startswith(root + "."):
            for alias in node.names:                # `from pkg import topics` imports pkg.topics
                child = f"{parent}.{alias.name}"
                yield child if child in known else parent
    elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
          and isinstance(node.args[0].value, str)
          and getattr(node.func, "id", getattr(node.func, "attr", "")) in ("__import__", "import_module")):
        yield node.args[0].value


def package_imports(package_dir: Path = DEFAULT_PACKAGE) -> list[Import]:
    """Every import of a module of the package by a module of the package, in file and line order."""
    package_dir = Path(package_dir)
    root = package_dir.name
    modules = package_modules(package_dir)
    known = set(modules)
    found = []
    for module, path in modules.items():
        is_package = path.name == "__init__.py"
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        file = path.relative_to(package_dir.parent).as_posix()
        for node in ast.walk(tree):
            for target in _imported_names(node, module, is_package, root, known):
                if target == root or target.startswith(root + "."):
                    found.append(Import(file, node.lineno, module, target))
    return sorted(set(found), key=lambda i: (i.file, i.line, i.target))


def layer_graph(imports: Sequence[Import]) -> Counter[tuple[str, str]]:
    """(source layer, target layer) -> number of imports, arrows within one layer left out."""
    return Counter((i.source_layer, i.target_layer) for i in imports if i.source_layer != i.target_layer)


def violations(imports: Sequence[Import]) -> list[Import]:
    """The imports that break a rule of :data:`FORBIDDEN`."""
    return [i for i in imports if i.target_layer in FORBIDDEN.get(i.source_layer, ())]


def _layer_key(layer: str) -> tuple[int, str]:
    return (LAYER_ORDER.index(layer), "") if layer in LAYER_ORDER else (len(LAYER_ORDER), layer)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the graph and the violations; 1 if there are any, 0 otherwise."""
    args = sys.argv[1:] if argv is None else list(argv)
    package_dir = Path(args[0]) if args else DEFAULT_PACKAGE
    imports = package_imports(package_dir)
    graph = layer_graph(imports)
    for source, target in sorted(graph, key=lambda e: (_layer_key(e[0]), _layer_key(e[1]))):
        print(f"{source} -> {target} ({graph[source, target]})")
    bad = violations(imports)
    core_io = [i for i in imports if (i.source_layer, i.target_layer) == ("core", "io")]
    print(f"\ncore -> io: {len(core_io)} import(s)")
    if bad:
        print(f"\n{len(bad)} layering violation(s):")
        for item in bad:
            print(item)
        return 1
    print("layering rules hold")
    return 0


if __name__ == "__main__":
    sys.exit(main())
