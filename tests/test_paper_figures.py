"""The paper's figures 3(b), 4, 5, 7 from MCAP logs alone, and the ``figures`` command.

Four short 2D engine runs (32², 120 swimmers per population, 300 iterations)
at four (Ṽ_s, B̃) — the first learning (adversarial Q), the others naive —
and a 3D one (16³, 13 states × 6 actions) are recorded with
:class:`~turbswim_ros.io.engine_log.EngineRecorder`. Each figure function
must draw a real PNG and return what it plotted: the trajectories are naive
swimmers' paths of one trip (one target) and continuous once unwrapped; the
collapse of fig. 4 divides by the Kaplan–Meier mean of exactly the run's naive
trips; the 3D control map is 13 × 6. The command writes every figure it can
and names the reason for each one it cannot.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from turbswim_ros import topics
from turbswim_ros.cli.figures import FILES, main as figures_main
from turbswim_ros.core.engine import Engine
from turbswim_ros.core.statistics import NAIVE
from turbswim_ros.core.survival import km_mean
from turbswim_ros.io.engine_log import EngineRecorder
from turbswim_ros.report import load_run
from turbswim_ros.report.figures import STYLE, NotEnoughData, control_map, learning_curve
from turbswim_ros.report.paper_figures import (naive_tails, naive_track, naive_trajectories, tail_point,
                                               unwrap_periodic)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
POINTS = ((1.0, 0.5), (0.5, 0.5), (1.0, 2.0), (2.0, 0.5))


def record(path: Path, config: dict, steps: int) -> Path:
    with EngineRecorder(path, Engine(config), chunk_size=1 << 15) as recorder:
        recorder.run(steps=steps)
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("paper_figures")
    runs = []
    for k, (vs, b) in enumerate(POINTS):
        runs.append(record(folder / f"run{k}.mcap", {
            "run": {"seed": 3 + k, "diagnostics_interval": 50},
            "flow": {"dimension": 2, "n": 32, "dt_max": 0.02},
            "swimmers": {"num_swimmers": 120, "release_distance": 0.15, "target_radius": 0.04,
                         "swim_speed_ratio": vs, "reorientation_ratio": b,
                         "controller": "adversarial_q" if k == 0 else "naive"},
            "learning": {"epsilon": 0.1, "learning_rate": 0.1},
            "graph": {"swimmer_states_interval": 5, "snapshot_interval": 50},
        }, 300))
    three_d = record(folder / "run3d.mcap", {
        "run": {"seed": 4, "diagnostics_interval": 20}, "flow": {"dimension": 3, "n": 16},
        "swimmers": {"num_swimmers": 40, "release_distance": 0.15, "target_radius": 0.05,
                     "swim_speed_ratio": 1.5, "reorientation_ratio": 0.5},
        "learning": {"epsilon": 0.01, "update_rule": "all"},
        "graph": {"swimmer_states_interval": 20, "snapshot_interval": 40},
    }, 120)
    return {"folder": folder, "runs": runs, "run3d": three_d}


def is_png(path: Path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == PNG_MAGIC


def test_unwrapped_path_is_continuous_and_wraps_back_to_the_logged_positions():
    L = 2 * np.pi
    true = np.cumsum(np.full((40, 2), 0.3), axis=0)               # crosses the box several times
    wrapped = np.mod(true, L)
    unwrapped = unwrap_periodic(wrapped, L)
    assert np.max(np.abs(np.diff(unwrapped, axis=0))) < 0.31, "no periodic jump left in the path"
    assert np.allclose(np.mod(unwrapped, L), wrapped), "the unwrapped path is the same positions mod L"
    assert np.allclose(unwrapped - unwrapped[0], true - true[0])


def test_fig3b_draws_the_requested_naive_trajectories_each_within_one_trip(logs, tmp_path):
    import matplotlib

    run = load_run(logs["runs"][1])
    with matplotlib.rc_context(STYLE):
        notes = naive_trajectories(run, tmp_path / "fig3b.png", count=3, at_tau=5.0)
    assert is_png(tmp_path / "fig3b.png")
    assert notes["trajectories"] == len(notes["swimmers"]) == 3
    times, ids, positions, targets = naive_track(run.swimmer_states)
    assert notes["naive_swimmers"] == ids.size == 120
    L = run.length
    for swimmer in notes["swimmers"]:
        j = int(np.flatnonzero(ids == swimmer["id"])[0])
        assert swimmer["records"] >= 3
        end = int(np.flatnonzero(np.isclose(times, run.start_time + notes["snapshot_time_tau_omega"]
                                             * run.tau_omega))[0])
        trip = targets[end - swimmer["records"] + 1:end + 1, j]
        assert np.all(trip == trip[-1]), "a drawn path keeps one target (one trip)"
        steps = np.diff(unwrap_periodic(positions[end - swimmer["records"] + 1:end + 1, j], L), axis=0)
        assert np.max(np.linalg.norm(steps, axis=1)) < 0.5, "the unwrapped path has no periodic jump"


def test_fig4_collapse_divides_by_the_kaplan_meier_mean_of_each_runs_naive_trips(logs, tmp_path):
    import matplotlib

    points = [tail_point(load_run(p)) for p in logs["runs"]]
    with matplotlib.rc_context(STYLE):
        notes = naive_tails(points, tmp_path / "fig4.png")
    assert is_png(tmp_path / "fig4.png")
    assert {(r["swim_speed_ratio"], r["reorientation_ratio"]) for r in notes["points"]} == set(POINTS)
    for row in notes["points"]:
        run = load_run(logs["runs"][POINTS.index((row["swim_speed_ratio"], row["reorientation_ratio"]))])
        trips = run.trips(NAIVE)
        assert row["trips"] == len(trips) and row["arrivals"] == int(trips.observed.sum())
        assert row["km_mean"] == pytest.approx(km_mean(trips)[0].value, rel=1e-12), \
            "the collapse's ⟨T⟩ is the Kaplan–Meier mean of the run's naive trips"
        arrivals_only = load_run(run.path, (topics.ARRIVALS,))
        assert (arrivals_only.start_time, arrivals_only.end_time) == (run.start_time, run.end_time)
        assert np.array_equal(arrivals_only.trips(NAIVE).duration, trips.duration), \
            "reading arrivals alone (as for a sweep) gives the same trips"
    with pytest.raises(NotEnoughData, match="needs ≥ 4"):
        naive_tails(points[:3] + [points[0]], tmp_path / "three.png")


def test_fig7_3d_control_map_is_13_states_by_6_actions(logs, tmp_path):
    import matplotlib

    run = load_run(logs["run3d"])
    assert run.dimension == 3
    times, maps = run.control_maps()
    assert run.q_values.shape[1:] == (13, 6) and maps.shape == (times.size, 13)
    assert len(run.state_labels) == 13 and len(run.action_labels) == 6
    with matplotlib.rc_context(STYLE):
        notes = control_map(run, tmp_path / "map.png")
        learning_curve(run, tmp_path / "curve.png")
    assert notes["shape"] == [13, 6] and notes["q_matrices"] == times.size
    assert is_png(tmp_path / "map.png") and is_png(tmp_path / "curve.png")


def test_figures_command_writes_every_figure_it_can_and_says_why_not_for_the_others(logs, tmp_path, capsys):
    out = tmp_path / "all"
    argv = ["--out", str(out), "--quiet", "--run3d", str(logs["run3d"])]
    for p in logs["runs"]:
        argv += ["--run", str(p)]
    assert figures_main(argv) == 0
    printed = capsys.readouterr().out
    for name in ("fig3b", "fig4", "fig5", "fig7"):
        for file in FILES[name]:
            assert is_png(out / file), f"{file} missing or not a PNG"
    assert not (out / FILES["fig6"][0]).exists()
    assert "could not make fig. 6: needs --sweep" in printed
    record = json.loads((out / "figures.json").read_text())
    assert set(record["made"]) == {"fig3b", "fig4", "fig5", "fig7"} and set(record["skipped"]) == {"fig6"}
    assert record["notes"]["fig3b"]["trajectories"] == 5

    few = tmp_path / "few"
    assert figures_main(["--out", str(few), "--quiet", "--run", str(logs["runs"][1]),
                         "--run", str(logs["runs"][2])]) == 0
    printed = capsys.readouterr().out
    assert "could not make fig. 4: fig. 4 needs ≥ 4 (Ṽ_s, B̃) points; got 2" in printed
    assert "could not make fig. 5" in printed and "could not make fig. 7 (3D): needs --run3d" in printed
    assert is_png(few / FILES["fig3b"][0]) and not (few / FILES["fig4"][0]).exists()


def test_figures_command_takes_fig4_and_fig6_from_a_sweep_folder(logs, tmp_path, capsys):
    import shutil

    from turbswim_ros.sweep.grid import DEFAULT_VARIANT
    from turbswim_ros.sweep.point import META_FILE, finish_point

    sweep = tmp_path / "sweep"
    for k, ((vs, b), log) in enumerate(zip(POINTS, logs["runs"])):
        folder = sweep / "points" / f"p{k}"
        folder.mkdir(parents=True)
        shutil.copyfile(log, folder / "run.mcap")
        meta = {"name": f"p{k}", "runner": "engine", "training_tau": 0.0, "measurement_tau": 1.0,
                "steady_from": 0.0, "config_hash": "test",
                "point": {"variant": DEFAULT_VARIANT, "swim_speed_ratio": vs, "reorientation_ratio": b, "seed": 1}}
        (folder / META_FILE).write_text(json.dumps(meta))
        finish_point(folder, folder / "run.mcap", meta, wall_s=1.0)
    out = tmp_path / "from_sweep"
    assert figures_main(["--out", str(out), "--quiet", "--sweep", str(sweep)]) == 0
    printed = capsys.readouterr().out
    assert is_png(out / FILES["fig4"][0]) and is_png(out / FILES["fig6"][0]), printed
    record = json.loads((out / "figures.json").read_text())
    assert record["notes"]["fig6"]["points"] == len(POINTS)
    sources = sorted(Path(r["source"]).parent.name for r in record["notes"]["fig4"]["points"])
    assert sources == [f"p{k}" for k in range(len(POINTS))], "one fig. 4 point per (Ṽ_s, B̃) of the sweep"
