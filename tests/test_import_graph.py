"""The layering of the package (issue #11): no layer imports one above it.

``core`` imports nothing of ``io``, ``report``, ``sweep``, ``cli``, ``nodes``;
``io`` nothing of ``nodes`` or ``cli``; ``nodes`` and ``sweep`` nothing of
``cli``. The graph is read by ``tools/import_graph.py`` from the sources
(imports inside functions included); its checker is itself tested on a tiny
package written to ``tmp_path``, so a clean result means "no upward import",
not "nothing was looked at".
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parent.parent / "tools" / "import_graph.py"


@pytest.fixture(scope="module")
def import_graph():
    spec = importlib.util.spec_from_file_location("import_graph", TOOL)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module             # dataclasses look their module up while it executes
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


def test_no_layer_imports_a_layer_above_it(import_graph):
    imports = import_graph.package_imports()
    assert len(imports) > 50, "the checker found almost no imports in turbswim_ros: it is not looking"
    bad = import_graph.violations(imports)
    assert not bad, "layering: imports against the rules of tools/import_graph.py:\n" + \
        "\n".join(str(item) for item in bad)


def test_core_imports_no_io(import_graph):
    core_io = [i for i in import_graph.package_imports() if (i.source_layer, i.target_layer) == ("core", "io")]
    assert not core_io, "core must not import io:\n" + "\n".join(map(str, core_io))


def _write_package(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / "pkg" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return root / "pkg"


def test_checker_finds_upward_imports_of_every_form(import_graph, tmp_path, capsys):
    package = _write_package(tmp_path, {
        "__init__.py": "",
        "core/__init__.py": "from . import model\n",                       # within core: fine
        "core/model.py": ("import math\n"
                          "from pkg import topics\n"                        # core -> topics: allowed
                          "def f():\n"
                          "    from ..io.log import write\n"                # relative, in a function
                          "    return write\n"),
        "io/__init__.py": "",
        "io/log.py": "from ..core.model import f\nimport pkg.cli.main\n",    # io -> core fine, io -> cli not
        "nodes/__init__.py": "from pkg.cli import main\n",                   # `from package import module`
        "sweep/run.py": "import importlib\nm = importlib.import_module('pkg.cli.main')\n",
        "cli/__init__.py": "",
        "cli/main.py": "from ..nodes import thing\nfrom ..core import model\n",   # cli may import anything
        "topics.py": "",
    })
    imports = import_graph.package_imports(package)
    found = sorted(str(i) for i in import_graph.violations(imports))
    assert found == [
        "pkg/core/model.py:4: pkg.core.model imports pkg.io.log",
        "pkg/io/log.py:2: pkg.io.log imports pkg.cli.main",
        "pkg/nodes/__init__.py:1: pkg.nodes imports pkg.cli.main",
        "pkg/sweep/run.py:2: pkg.sweep.run imports pkg.cli.main",
    ], "the checker must name each upward import (relative, absolute, in a function, by importlib)"
    graph = import_graph.layer_graph(imports)
    assert graph[("cli", "nodes")] == 1 and graph[("core", "topics")] == 1 and graph[("io", "core")] == 1
    assert ("core", "core") not in graph, "arrows within a layer are left out of the graph"

    assert import_graph.main([str(package)]) == 1
    out = capsys.readouterr().out
    assert "core -> io (1)" in out and "pkg/io/log.py:2: pkg.io.log imports pkg.cli.main" in out


def test_checker_passes_a_clean_package(import_graph, tmp_path, capsys):
    package = _write_package(tmp_path, {
        "__init__.py": "",
        "core/__init__.py": "",
        "io/__init__.py": "from ..core import x\n",
        "cli/__init__.py": "from ..io import y\nfrom ..nodes import z\n",
        "nodes/__init__.py": "from ..io import y\n",
    })
    assert import_graph.violations(import_graph.package_imports(package)) == []
    assert import_graph.main([str(package)]) == 0
    assert "layering rules hold" in capsys.readouterr().out
