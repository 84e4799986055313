"""Configuration in one place (turbswim_ros/core/run_file.py): one table of names, one loader.

The contract: a run file, bare or ROS-wrapped, is read by one loader
(:func:`load_run_file`) that knows every name there is, the six sections and
the node-level parameters, from one table; a name it does not know is an
error that lists the allowed ones (a typo must never be silently ignored),
and a value out of range is an error naming ``section.key`` and the range.
``num_shards`` is one node-level parameter, read by the graph's nodes and by
the in-process engine alike. No rclpy here.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from turbswim_ros.core import learner as learner_module
from turbswim_ros.core import shard as shard_module
from turbswim_ros.core.learner import Learner
from turbswim_ros.core.params import ParameterError
from turbswim_ros.core.run_file import (GRAPH_PARAMETERS, MCAP_LOGGER_PARAMETERS, NODE_PARAMETERS,
                                        NUM_SHARDS, SECTIONS, declarations, load_run_file,
                                        validate_config)

REPO = Path(__file__).resolve().parents[1]
BODY = {
    "num_shards": 2,
    "run": {"seed": 3, "duration": 5.0},
    "flow": {"n": 32, "nu": 0.01},
    "swimmers": {"num_swimmers": 40},
    "learning": {"epsilon": 0.1},
    "graph": {"max_steps": 10},
}
ALLOWED = ("allowed: run, flow, swimmers, states, learning, graph; "
           "node parameters: num_shards, shard_id, output_dir, resume, resume_time")


def write(folder: Path, document: dict, name: str = "run.yaml") -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
    return path


def ros(body: dict) -> dict:
    return {"/**": {"ros__parameters": body}}


def rejected(path: Path, *overrides: str) -> str:
    with pytest.raises(ParameterError) as info:
        load_run_file(path, overrides)
    return str(info.value)


# ---------------------------------------------------------------------------- unknown names
@pytest.mark.parametrize("form", ["bare", "ros"])
def test_an_unknown_section_is_rejected_with_the_allowed_names(tmp_path, form):
    body = {**BODY, "swimers": {"num_swimmers": 10}}
    path = write(tmp_path, body if form == "bare" else ros(body))
    message = rejected(path)
    assert message == f"unknown section 'swimers' in {path}; {ALLOWED}", (
        f"a misspelt section ({form} form) must be refused, naming it, the file and every allowed name")


def test_an_unknown_node_level_name_is_rejected(tmp_path):
    path = write(tmp_path, ros({**BODY, "num_shard": 7}))
    assert rejected(path) == f"unknown node parameter 'num_shard' in {path}; {ALLOWED}", (
        "a misspelt node parameter must be refused, not passed on to the nodes and ignored")


def test_a_dotted_key_of_an_unknown_section_is_rejected(tmp_path):
    path = write(tmp_path, ros({**BODY, "swimers.num_swimmers": 10}))
    assert "unknown section 'swimers'" in rejected(path)


def test_an_entry_of_a_ros_file_without_ros_parameters_is_rejected(tmp_path):
    path = write(tmp_path, {**ros(BODY), "swimmers": {"num_swimmers": 10}})
    message = rejected(path)
    assert "'swimmers'" in message and "ros__parameters" in message, (
        "beside node entries, a ROS parameter file holds nothing a node would read: refuse it")


@pytest.mark.parametrize("form", ["bare", "ros"])
def test_an_unknown_key_in_a_section_is_rejected_naming_section_dot_key(tmp_path, form):
    body = {**BODY, "learning": {"epsilonn": 0.1}}
    path = write(tmp_path, body if form == "bare" else ros(body))
    message = rejected(path)
    allowed = ", ".join(p.name for p in learner_module.PARAMETERS)
    assert message == (f"unknown parameter 'learning.epsilonn' in {path}; "
                       f"allowed in section 'learning': {allowed}"), message


def test_a_key_of_the_other_dimension_is_rejected_saying_so(tmp_path):
    path = write(tmp_path, {**BODY, "states": {"omega1_ratio": 0.5}})
    assert rejected(path) == (f"unknown parameter 'states.omega1_ratio' (a 3D key; this flow has "
                              f"dimension 2) in {path}; allowed in section 'states': omega0_ratio")
    three_d = load_run_file(write(tmp_path, {**BODY, "flow": {"dimension": 3, "n": 16},
                                             "states": {"omega1_ratio": 0.5}}, "3d.yaml"))
    assert three_d.resolved["states"]["omega1_ratio"] == 0.5


def test_the_old_spelling_run_num_shards_is_rejected(tmp_path):
    path = write(tmp_path, {**BODY, "run": {"num_shards": 2}})
    assert "unknown parameter 'run.num_shards'" in rejected(path), (
        "num_shards is one node-level parameter; run.num_shards is not a second spelling of it")


# ---------------------------------------------------------------------------- values
@pytest.mark.parametrize("value", [0, 1025, 2.5, "two"])
def test_num_shards_out_of_range_is_rejected_with_its_range(tmp_path, value):
    path = write(tmp_path, ros({**BODY, "num_shards": value}))
    message = rejected(path)
    assert "'num_shards'" in message and "an integer in [1, 1024]" in message, message


def test_learning_errors_name_the_learning_section(tmp_path):
    path = write(tmp_path, {**BODY, "learning": {"epsilon": 2.0}})
    assert rejected(path).startswith("parameter 'learning.epsilon' = 2.0 is invalid: allowed [0, 1]")
    with pytest.raises(ParameterError, match="in section 'learning'"):
        Learner(4, 2, {"nonsense": 1})       # the YAML's name for the section, not 'learner'


def test_the_graph_section_holds_the_mcap_logger_settings(tmp_path):
    assert set(MCAP_LOGGER_PARAMETERS) <= set(GRAPH_PARAMETERS)
    path = write(tmp_path, {**BODY, "graph": {"mcap_compression": "gzip"}})
    assert rejected(path).startswith("parameter 'graph.mcap_compression' = 'gzip' is invalid")


# ---------------------------------------------------------------------------- forms and overrides
def test_a_bare_file_and_its_ros_wrapped_twin_load_the_same(tmp_path):
    bare = load_run_file(write(tmp_path, BODY, "bare.yaml"))
    dotted = {"num_shards": 2, "run.seed": 3, "run.duration": 5.0, "flow.n": 32, "flow.nu": 0.01,
              "swimmers": {"num_swimmers": 40}, "learning.epsilon": 0.1, "graph": {"max_steps": 10}}
    for name, document in (("ros.yaml", ros(BODY)), ("dotted.yaml", ros(dotted)),
                           ("nodes.yaml", {"flow_solver": {"ros__parameters": {"flow": BODY["flow"]}},
                                           "/**": {"ros__parameters": {k: v for k, v in BODY.items()
                                                                       if k != "flow"}}})):
        wrapped = load_run_file(write(tmp_path, document, name))
        assert (wrapped.sections, wrapped.node_values) == (bare.sections, bare.node_values), name
        assert (wrapped.resolved, wrapped.node) == (bare.resolved, bare.node), name
    assert bare.node["num_shards"] == 2 and bare.resolved["flow"]["n"] == 32
    assert bare.resolved["states"] == {"omega0_ratio": 1.0}, "sections not given get their defaults"


def test_set_overrides_apply_to_sections_and_node_parameters(tmp_path):
    path = write(tmp_path, ros(BODY))
    loaded = load_run_file(path, ["swimmers.num_swimmers=500", "flow.n=64", "num_shards=4",
                                  "states.omega0_ratio=0.5"])
    assert loaded.sections["swimmers"]["num_swimmers"] == 500 and loaded.resolved["flow"]["n"] == 64
    assert loaded.sections["states"] == {"omega0_ratio": 0.5}
    assert loaded.node["num_shards"] == 4
    assert loaded.engine_config()["num_shards"] == 4, "the engine reads the same num_shards"
    assert "unknown parameter 'swimmers.num_swimers'" in rejected(path, "swimmers.num_swimers=5")
    assert "unknown node parameter 'shards'" in rejected(path, "shards=4")
    assert "'flow.n'" in rejected(path, "flow.n=33")
    with pytest.raises(ParameterError, match="--set expects"):
        load_run_file(path, ["flow.n"])


def test_the_engine_config_carries_the_sections_as_given_and_num_shards(tmp_path):
    loaded = load_run_file(write(tmp_path, ros(BODY)))
    config = loaded.engine_config()
    assert config["num_shards"] == 2 and config["flow"] == {"n": 32, "nu": 0.01}, (
        "constructors take the given values (Flow.load must not see defaults as overrides)")
    assert validate_config(config)["learning"] == {"epsilon": 0.1}
    with pytest.raises(ParameterError, match="'shard_id'.*node parameters: num_shards$"):
        validate_config({**config, "shard_id": 1})     # a node-level name the engine has no use for


def test_every_shipped_run_file_loads(tmp_path):
    for path in sorted((REPO / "config").glob("graph*.yaml")):
        loaded = load_run_file(path)
        assert loaded.node["num_shards"] >= 1 and set(loaded.resolved) == set(SECTIONS), path


# ---------------------------------------------------------------------------- one table
def test_one_table_declares_each_section_and_node_parameter_once():
    assert SECTIONS == ("run", "flow", "swimmers", "states", "learning", "graph")
    assert declarations("swimmers") is shard_module.PARAMETERS
    assert declarations("learning") is learner_module.PARAMETERS
    assert {p.name for p in declarations("states", 3)} == {"omega0_ratio", "omega1_ratio"}
    node_names = [p.name for p in NODE_PARAMETERS]
    assert node_names == ["num_shards", "shard_id", "output_dir", "resume", "resume_time"]
    assert not set(node_names) & set(SECTIONS)
    run_names = {p.name for p in declarations("run")}
    assert NUM_SHARDS.name not in run_names, "num_shards is declared once, as a node parameter"


def test_a_node_refuses_a_name_the_run_file_does_not_know():
    from turbswim_ros.nodes.ros_params import check_node_names

    check_node_names({"use_sim_time": False, "start_type_description_service": True,
                      "qos_overrides./clock.publisher.depth": 1, "num_shards": 2, "shard_id": 1,
                      "flow.n": 32, "graph.timeout_s": 5.0})
    with pytest.raises(ParameterError, match="unknown node parameter 'num_shard'"):
        check_node_names({"flow.n": 32, "num_shard": 7})
    with pytest.raises(ParameterError, match="unknown section 'swimers'"):
        check_node_names({"swimers.num_swimmers": 10})
