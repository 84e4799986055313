"""The launch files and the README's ``ros2 run`` lines name executables and parameters that exist.

Law: every executable that ``launch/graph2d.launch.py`` and ``graph3d.launch.py``
start, and every ``ros2 run turbswim_ros X ... -p name:=value`` of README.md and
docs/*.md, is a script in ``scripts/`` and an executable of the built install
(``.ws/install/turbswim_ros/lib/turbswim_ros/``), and every parameter passed to
it is one that node declares (its sections' keys from
:mod:`turbswim_ros.core.run_file`, its node parameters, or its own table, e.g.
replay's ``PARAMETERS``). A parameter no node declares is silently ignored or
refused only at run time, so a wrong name in a document (replay's ``path``
for ``file``) must fail here.

``launch`` and ``launch_ros`` are not installed: the files are read with
``ast``, never imported; so are the node modules (their ``SECTIONS``,
``declare_node_parameter(self, NAME)`` calls and ``PARAMETERS`` tables).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from turbswim_ros.core import run_file

ROOT = Path(__file__).resolve().parent.parent
LAUNCH = ROOT / "launch"
INSTALL_LIB = ROOT / ".ws" / "install" / "turbswim_ros" / "lib" / "turbswim_ros"
ROS_RUN = re.compile(r"ros2 run turbswim_ros (\S+)(.*)")


# ---------------------------------------------------------------------------- what exists
def script_module(executable: str) -> str | None:
    """The module whose ``main`` the script ``scripts/<executable>`` runs (``None``: no such script)."""
    path = ROOT / "scripts" / executable
    if not path.is_file():
        return None
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and any(alias.name == "main" for alias in node.names):
            return node.module
    return None


def declared_parameters(executable: str) -> set[str]:
    """The ROS parameter names the node behind ``executable`` declares (empty: not a ROS node)."""
    module = script_module(executable)
    if module == "turbswim_ros.cli.spinup":                  # a tool that reads the run file's names
        return accepted_parameters()
    if module is None or not module.startswith("turbswim_ros.nodes."):
        return set()
    path = ROOT / (module.replace(".", "/") + ".py")
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in tree.body:                                   # SECTIONS = (...), PARAMETERS = (Parameter(...), ...)
        target = node.targets[0] if isinstance(node, ast.Assign) else getattr(node, "target", None)
        if isinstance(node, (ast.Assign, ast.AnnAssign)) and isinstance(target, ast.Name):
            target, value = target.id, node.value
            if target == "SECTIONS" and isinstance(value, ast.Tuple):
                names |= _section_keys(element.value for element in value.elts)
            elif target == "PARAMETERS" and isinstance(value, ast.Tuple):
                names |= {call.args[0].value for call in value.elts
                          if isinstance(call, ast.Call) and call.args and isinstance(call.args[0], ast.Constant)}
    for call in ast.walk(tree):       # declare_node_parameter(self, NUM_SHARDS), declare_sections(self, (...))
        function = getattr(call.func, "id", "") if isinstance(call, ast.Call) else ""
        if function == "declare_node_parameter":
            names.add(getattr(run_file, call.args[1].id).name)
        elif function == "declare_sections" and isinstance(call.args[1], ast.Tuple):
            names |= _section_keys(element.value for element in call.args[1].elts)
    return names


def _section_keys(sections) -> set[str]:
    return {f"{section}.{p.name}" for section in sections for dim in (2, 3)
            for p in run_file.declarations(section, dim)}


def accepted_parameters() -> set[str]:
    """Names every graph node accepts (and ignores if it does not declare them): the run file's."""
    return _section_keys(run_file.SECTIONS) | {p.name for p in run_file.NODE_PARAMETERS}


def assert_executable(executable: str, where: str) -> None:
    assert script_module(executable) is not None, f"{where}: no script scripts/{executable}"
    assert (INSTALL_LIB / executable).is_file(), (
        f"{where}: {executable} is not in the built install {INSTALL_LIB} (run 'make setup')")


# ---------------------------------------------------------------------------- launch files
def _string_keys(expression: ast.AST) -> set[str]:
    """String keys of the dict literals in ``expression`` (``{"a": 1}``, ``**({"b": x} if c else {})``)."""
    return {key.value for node in ast.walk(expression) if isinstance(node, ast.Dict)
            for key in node.keys if isinstance(key, ast.Constant) and isinstance(key.value, str)}


def launched_nodes(path: Path) -> list[tuple[str, set[str], set[str]]]:
    """``(executable, its own parameter names, the names given to every node)`` of each node started.

    A node starts where a helper that returns ``Node(...)`` is called (the
    executable is its first argument); its parameters are the helper's keyword
    arguments and dict keys, and the keys given to the dicts the helper passes
    in ``parameters=`` (``common = {...}``, ``common["a.b"] = ...``). An
    executable given by a launch argument takes the values the file's docstring
    shows (``external_controller:=naive_controller``).
    """
    text = path.read_text(encoding="utf-8")
    tree = ast.parse(text)
    helpers, shared = set(), set()
    for function in (n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)):
        for call in ast.walk(function):
            if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "Node":
                helpers.add(function.name)
                for keyword in call.keywords:
                    if keyword.arg == "parameters":
                        shared |= {n.id for n in ast.walk(keyword.value) if isinstance(n, ast.Name)}
    common: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign):
            target = node.targets[0]
            if isinstance(target, ast.Name) and target.id in shared:
                common |= _string_keys(node.value)
            elif (isinstance(target, ast.Subscript) and getattr(target.value, "id", "") in shared
                  and isinstance(target.slice, ast.Constant)):
                common.add(target.slice.value)
    docstring = ast.get_docstring(tree) or ""
    found = []
    for call in ast.walk(tree):
        if not (isinstance(call, ast.Call) and getattr(call.func, "id", "") in helpers and call.args):
            continue
        first = call.args[0]
        if isinstance(first, ast.Constant):
            executables = [first.value]
        else:
            executables = re.findall(rf"{first.id}:=(\w+)", docstring)
            assert executables, (f"{path.name}: executable {first.id} is a launch argument its "
                                 "docstring never shows")
        names = {k.arg for k in call.keywords if k.arg} | _string_keys(call)
        found += [(executable, names, common) for executable in executables]
    return found


def test_the_launch_files_start_existing_nodes_with_declared_parameters():
    """A node's own parameters are declared by it; those given to every node alike (like the
    parameter file) are declared by one of them and accepted by the others (run-file names)."""
    nodes = launched_nodes(LAUNCH / "graph2d.launch.py")
    assert {e for e, _, _ in nodes} >= {"flow_solver", "swimmer", "learner", "naive_controller"}, nodes
    for executable, own, common in nodes:
        assert_executable(executable, f"graph2d.launch.py starts {executable}")
        declared = declared_parameters(executable)
        unknown = (own - declared) | (common - declared - accepted_parameters())
        assert not unknown, (f"graph2d.launch.py passes {sorted(unknown)} to {executable}, which does not "
                             f"declare them (declared: {sorted(declared)})")
    common = set().union(*(c for _, _, c in nodes))
    declared_somewhere = set().union(*(declared_parameters(e) for e, _, _ in nodes))
    assert common <= declared_somewhere, f"parameters no launched node declares: {common - declared_somewhere}"
    passed = common | set().union(*(own for _, own, _ in nodes))
    assert {"num_shards", "shard_id", "output_dir", "swimmers.controller"} <= passed, passed


def test_the_3d_launch_file_includes_the_2d_one_with_its_arguments():
    text = (LAUNCH / "graph3d.launch.py").read_text(encoding="utf-8")
    included = set(re.findall(r'"(\w+\.launch\.py)"', text))
    assert included == {"graph2d.launch.py"}, f"graph3d.launch.py includes {included}"
    tree = ast.parse(text)
    arguments = next(node.value for node in ast.walk(tree) if isinstance(node, ast.Assign)
                     and getattr(node.targets[0], "id", "") == "arguments")
    passed = _string_keys(arguments)
    declared = {call.args[0].value for call in ast.walk(ast.parse((LAUNCH / "graph2d.launch.py").read_text()))
                if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "DeclareLaunchArgument"}
    assert passed == declared, (f"graph3d.launch.py passes {sorted(passed)}, graph2d.launch.py declares "
                                f"{sorted(declared)}")
    for config in re.findall(r'"(graph\w+\.yaml)"', (LAUNCH / "graph2d.launch.py").read_text() + text):
        assert (ROOT / "config" / config).is_file(), f"a launch file uses config/{config}, which is missing"


# ---------------------------------------------------------------------------- documents
def ros_run_lines(text: str) -> list[tuple[str, list[str]]]:
    """``(executable, parameter names)`` of each ``ros2 run turbswim_ros`` command (continued lines joined)."""
    joined = re.sub(r"\\\n\s*", " ", text)
    out = []
    for executable, rest in ROS_RUN.findall(joined):
        rest = rest.split("`")[0]                          # inline code ends at the backtick
        out.append((executable, re.findall(r"-p\s+([\w.]+):=", rest)))
    return out


def check_ros_run(executable: str, names: list[str], where: str) -> list[str]:
    """What is wrong with one ``ros2 run`` command (empty: nothing)."""
    if not re.fullmatch(r"\w+", executable):                 # a placeholder such as <node>
        return []
    if script_module(executable) is None or not (INSTALL_LIB / executable).is_file():
        return [f"{where}: 'ros2 run turbswim_ros {executable}': no such executable"]
    declared = declared_parameters(executable)
    return [f"{where}: 'ros2 run turbswim_ros {executable} ... -p {name}:=': {executable} declares no "
            f"parameter '{name}' (it declares: {', '.join(sorted(declared)) or 'none, not a ROS node'})"
            for name in names if name not in declared]


DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda p: p.name)
def test_ros_run_commands_in_the_documents_name_declared_parameters(document):
    problems = [problem for executable, names in ros_run_lines(document.read_text(encoding="utf-8"))
                for problem in check_ros_run(executable, names, document.name)]
    assert not problems, "\n".join(problems)


def test_the_document_check_catches_a_wrong_parameter_name():
    text = "ros2 run turbswim_ros replay --ros-args -p path:=runs/graph2d/graph.mcap -p rate:=1.0\n" \
           "ros2 run turbswim_ros learner --ros-args --params-file c.yaml \\\n    -p resume:=x -p num_shard:=2\n" \
           "`ros2 run turbswim_ros teleport --ros-args -p x:=1`"
    problems = [p for e, names in ros_run_lines(text) for p in check_ros_run(e, names, "example")]
    assert len(problems) == 3 and "'path'" in problems[0] and "'num_shard'" in problems[1] \
        and "teleport" in problems[2], problems
