"""``spinup`` reads the run files the nodes read and saves the flow where ``flow_state: auto`` looks.

Found: ``ros2 run turbswim_ros spinup`` ignored the values of a ROS-format
parameter file (asked for n = 32, printed n = 256), needed ``--out``, and
nothing said which file ``flow_state: auto`` looks for.
"""

from __future__ import annotations

import yaml

from turbswim_ros.cli import spinup
from turbswim_ros.core.engine import build_flow, cached_flow_path
from turbswim_ros.core.flow import Flow
from turbswim_ros.core.run_file import load_run_file

import numpy as np


def ros_file(tmp_path, n: int = 32):
    body = {"run": {"flow_state": "auto", "spinup_time": 0.3, "spinup_average": 0.1,
                    "cache_dir": str(tmp_path / "cache")},
            "flow": {"dimension": 2, "n": n, "nu": 0.02, "alpha": 0.05, "dt_max": 0.01}}
    path = tmp_path / "graph.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": body}}))
    return path


def test_a_ros_parameter_file_is_read_and_the_flow_lands_where_auto_looks(tmp_path, capsys):
    path = ros_file(tmp_path, n=32)
    status = spinup.main(["--ros-args", "--params-file", str(path), "-p", "flow.n:=16"])
    out = capsys.readouterr().out
    assert status == 0, out
    assert '"n": 16' in out, f"the -p override must reach the flow:\n{out}"
    run_file = load_run_file(path, ["flow.n=16"])
    expected = cached_flow_path(run_file.sections["flow"], run_file.resolved["run"])
    assert f"output: {expected.resolve()}" in out, f"the cache file must be named at start:\n{out}"
    assert expected.is_file()
    saved = Flow.load(expected)
    assert saved.n == 16 and saved.reference_statistics["u_rms"] > 0
    assert not list(expected.parent.glob(".*")), "no temporary file may be left"

    stamp = expected.stat().st_mtime_ns          # a run with flow_state auto takes it as it is
    flow = build_flow(run_file.sections["flow"], run_file.resolved["run"], np.random.default_rng(0))
    assert flow.n == 16 and expected.stat().st_mtime_ns == stamp
    assert np.array_equal(flow.reference_statistics["u_rms"], saved.reference_statistics["u_rms"])


def test_the_file_values_are_used_without_ros_arguments(tmp_path, capsys):
    path = ros_file(tmp_path, n=16)
    out_file = tmp_path / "flow.npz"
    assert spinup.main(["--config", str(path), "--time", "0.2", "--average", "0.05",
                        "--out", str(out_file), "--set", "nu=0.03"]) == 0
    out = capsys.readouterr().out
    assert '"n": 16' in out and '"nu": 0.03' in out, out
    assert Flow.load(out_file).n == 16


def test_bad_values_are_refused_with_the_parameter_name(tmp_path, capsys):
    path = ros_file(tmp_path)
    assert spinup.main(["--ros-args", "--params-file", str(path), "-p", "flow.n:=-4"]) == 2
    err = capsys.readouterr().err
    assert "flow.n" in err and "invalid parameter" in err, err
    assert spinup.main(["--config", str(tmp_path / "missing.yaml")]) == 2
    assert "no such run file" in capsys.readouterr().err
    assert spinup.main(["--config", str(path), "--time", "-1"]) == 2
    assert "--time" in capsys.readouterr().err
