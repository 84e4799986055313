"""The sweep file: a grid of (Ṽ_s, B̃, seed) points over one base run file.

The paper's main figure (⟨T⟩ against Ṽ_s, one curve per B̃, smart against
naive) needs one training run per (Ṽ_s, B̃) and, to know how far a difference
is beyond chance, several seeds of each. A sweep file names that grid::

    sweep:
      name: quick                  # the sweep folder is <output>/<name>
      output: runs/sweeps
      runner: engine               # engine (in-process) | graph (ROS 2 node graph)
      processes: 2                 # points at once on this machine (0: one per core)
      points_per_process: 1        # engine points of one seed on one DNS (results unchanged)
      swim_speed_ratios: [0.5, 1.0, 2.0]     # Ṽ_s = V_s/u_rms
      reorientation_ratios: [0.5, 2.0]       # B̃ = B/τ_Ω
      seeds: [1, 2, 3]
      training_tau: 300            # τ_Ω of learning before the measurement window
      measurement_tau: 200         # τ_Ω over which ⟨T⟩ = ⟨T|t→∞,Δ⟩ is measured
      n: 128                       # flow resolution (points per side)
      num_swimmers: 2000           # smart swimmers (as many naive ones beside them)
    base:                          # sections of a run file, applied to every point
      flow: {dimension: 2, nu: 0.002, alpha: 0.05}
      learning: {epsilon: 0.001}
    variants:                      # optional: named overrides, each its own set of curves
      paper: {}
      explore: {learning: {epsilon: 0.01, update_rule: all}}

Every point runs ``training_tau + measurement_tau`` τ_Ω; learning goes on
during the measurement window (as in the paper, whose ⟨T⟩ is the late-time
mean of a single epoch), and ⟨T⟩ is the mean travel time of the arrivals in
that window: the summary's ``steady_from`` is ``training/(training + measurement)``.

The ``sweep`` section is validated against :data:`SWEEP_PARAMETERS`, and
every point's run file against the engine's own declarations, before
anything runs, so a typo stops the sweep at once with the parameter's name.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ..core.run_file import RUN_PARAMETERS, validate_config
from ..core.flow import Flow
from ..core.params import Parameter, ParameterError, resolve
from ..core.states import state_space as make_state_space

RUNNERS: tuple[str, ...] = ("engine", "graph")
DEFAULT_VARIANT = "default"

SWEEP_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("name", "sweep", "name of the sweep folder (<output>/<name>)", kind="str"),
    Parameter("output", "runs/sweeps", "folder under which the sweep folder is created", kind="str"),
    Parameter("runner", "engine", "how a point runs: engine (in-process, python -m "
              "turbswim_ros.cli.sweep point) or graph (python -m turbswim_ros.cli.launch_graph)",
              kind="str", choices=RUNNERS),
    Parameter("processes", 0, "worker processes of the embedded Dask LocalCluster, i.e. points run at the "
              "same time (0: one per core; never more than the points to run; --processes overrides)",
              kind="int", low=0),
    Parameter("points_per_process", 1, "engine points that share a flow (same seed: the whole (Ṽ_s, B̃) grid "
              "of one seed) run in one process on one DNS, up to this many: each point's results are bitwise "
              "those of a process of its own, at a fraction of the cost (core/flow_sharing.py)",
              kind="int", low=1),
    Parameter("swim_speed_ratios", [1.0], "Ṽ_s = V_s/u_rms values of the grid", kind="float_list",
              low=0.0, low_open=True),
    Parameter("reorientation_ratios", [0.5], "B̃ = B/τ_Ω values of the grid", kind="float_list",
              low=0.0, allow_inf=True),
    Parameter("seeds", [1], "run seeds (each point of the grid runs once per seed)", kind="float_list",
              low=0.0),
    Parameter("training_tau", 100.0, "training time before the measurement window", unit="tau_omega",
              low=0.0),
    Parameter("measurement_tau", 50.0, "measurement window at the end of each run: ⟨T⟩ is the mean "
              "travel time of the arrivals in it", unit="tau_omega", low=0.0, low_open=True),
    Parameter("n", 128, "flow resolution: collocation points per side", kind="int", low=8, even=True),
    Parameter("num_swimmers", 1000, "smart swimmers per point (as many naive ones run beside them)",
              kind="int", low=1),
    Parameter("cache_dir", "cache", "folder of the spun-up flows shared by all points", kind="str"),
    Parameter("diagnostics_interval", 1000, "steps between logged flow diagnostics", kind="int", low=1),
    Parameter("swimmer_state_interval", 0, "steps between logged swimmer states "
              "(0: ten times diagnostics_interval; they dominate the log size)", kind="int", low=0),
    Parameter("point_figures", False, "draw each point's own report figures (slower)", kind="bool"),
    Parameter("graph_shards", 1, "swimmer shards (processes) of a point run by the node graph",
              kind="int", low=1),
    Parameter("inset_swim_speed_ratio", math.nan, "Ṽ_s of the point whose P^>(T) is the figure's "
              "inset (default: the grid value closest to 1)", kind="float"),
    Parameter("inset_reorientation_ratio", math.nan, "B̃ of the inset point (default: the first B̃)",
              kind="float"),
)
"""The ``sweep`` section; NaN defaults of the inset choice mean 'pick one'."""

# NaN is the "pick one" default of the inset, but validate() rejects NaN: accept it explicitly.
_NAN_DEFAULTS = {"inset_swim_speed_ratio", "inset_reorientation_ratio"}


@dataclass(frozen=True)
class Point:
    """One run of the sweep: a variant, Ṽ_s, B̃ and seed."""

    variant: str
    swim_speed_ratio: float
    reorientation_ratio: float
    seed: int

    @property
    def name(self) -> str:
        """Folder name, readable and unique within the sweep: ``Vs1.00_B0.50_seed1``."""
        core = f"Vs{_tag(self.swim_speed_ratio)}_B{_tag(self.reorientation_ratio)}_seed{self.seed}"
        return core if self.variant == DEFAULT_VARIANT else f"{self.variant}__{core}"

    def as_dict(self) -> dict[str, Any]:
        return {"variant": self.variant, "swim_speed_ratio": self.swim_speed_ratio,
                "reorientation_ratio": self.reorientation_ratio, "seed": self.seed}


def _tag(value: float) -> str:
    return "inf" if math.isinf(value) else f"{value:.2f}" if abs(value - round(value, 2)) < 1e-12 else f"{value:g}"


@dataclass
class Sweep:
    """A validated sweep file: its settings, base run file, variants and points."""

    settings: dict[str, Any]
    base: dict[str, Any]
    variants: dict[str, dict[str, Any]]
    source: str = ""
    points: list[Point] = field(default_factory=list)

    @property
    def folder(self) -> Path:
        return Path(self.settings["output"]) / self.settings["name"]

    @property
    def points_folder(self) -> Path:
        return self.folder / "points"

    @property
    def duration_tau(self) -> float:
        return float(self.settings["training_tau"] + self.settings["measurement_tau"])

    @property
    def steady_from(self) -> float:
        """Fraction of each run after which arrivals count for ⟨T⟩ (start of the measurement window)."""
        return float(self.settings["training_tau"]) / self.duration_tau

    def point_folder(self, point: Point) -> Path:
        return self.points_folder / point.name

    def point_config(self, point: Point) -> dict[str, Any]:
        """The run file of one point: base, then the variant, then the grid's own values."""
        s = self.settings
        config = _deep_merge(copy.deepcopy(self.base), self.variants[point.variant])
        for section in ("run", "flow", "swimmers", "states", "learning"):
            config.setdefault(section, {})
            if config[section] is None:
                config[section] = {}
        folder = self.point_folder(point).resolve()
        run = config["run"]
        run.setdefault("flow_state", "auto")
        run.update(seed=point.seed, duration=self.duration_tau, name=folder.name,
                   output=str(folder.parent), cache_dir=str(Path(s["cache_dir"]).resolve()),
                   diagnostics_interval=s["diagnostics_interval"])
        if s["runner"] == "graph":   # launch_graph makes <output>/<name>: the log goes to <point>/graph
            run.update(output=str(folder), name="graph")
        config["flow"]["n"] = s["n"]
        config["swimmers"].update(num_swimmers=s["num_swimmers"], swim_speed_ratio=point.swim_speed_ratio,
                                  reorientation_ratio=point.reorientation_ratio)
        return config

    def runner_config(self, point: Point) -> dict[str, Any]:
        """The run file written for the point's runner.

        The engine takes :meth:`point_config` as it is. The node graph does not
        spin flows up itself, so its file names the cached flow that
        ``flow_state: auto`` stands for (the runner spins it up before any
        point starts); the two files describe the same run.
        """
        config = self.point_config(point)
        if self.settings["runner"] == "graph" and config["run"].get("flow_state") == "auto":
            from ..core.engine import cached_flow_path

            run = resolve(RUN_PARAMETERS, config["run"], section="run").as_dict()
            config["run"]["flow_state"] = str(cached_flow_path(config["flow"], run).resolve())
        return config

    def point_meta(self, point: Point) -> dict[str, Any]:
        """What the point worker and the aggregation need beside the run file."""
        s = self.settings
        interval = s["swimmer_state_interval"] or 10 * s["diagnostics_interval"]
        return {"point": point.as_dict(), "name": point.name, "runner": s["runner"],
                "training_tau": float(s["training_tau"]), "measurement_tau": float(s["measurement_tau"]),
                "steady_from": self.steady_from, "swimmer_state_interval": int(interval),
                "point_figures": bool(s["point_figures"]), "graph_shards": int(s["graph_shards"]),
                "config_hash": config_hash(self.point_config(point))}

    def inset_choice(self) -> tuple[float, float]:
        """(Ṽ_s, B̃) of the figure's inset CCDF."""
        s = self.settings
        vs = s["inset_swim_speed_ratio"]
        if math.isnan(vs):
            vs = min(s["swim_speed_ratios"], key=lambda v: (abs(v - 1.0), v))
        b = s["inset_reorientation_ratio"]
        if math.isnan(b):
            b = s["reorientation_ratios"][0]
        return float(vs), float(b)


def share_groups(sweep: "Sweep", points: list[Point]) -> list[list[Point]]:
    """``points`` in groups that run in one process on one DNS, in the sweep's order.

    Engine points whose run files share their flow
    (:func:`~turbswim_ros.core.flow_sharing.flow_key`) go together, at most
    ``sweep.points_per_process`` a group; graph points, and every point with
    ``points_per_process: 1``, form groups of one.
    """
    size = int(sweep.settings["points_per_process"])
    if size <= 1 or sweep.settings["runner"] != "engine":
        return [[p] for p in points]
    from ..core.flow_sharing import flow_key

    by_flow: dict[str, list[list[Point]]] = {}
    groups: list[list[Point]] = []
    for point in points:
        chain = by_flow.setdefault(flow_key(sweep.point_config(point)), [])
        if not chain or len(chain[-1]) >= size:
            chain.append([])
            groups.append(chain[-1])
        chain[-1].append(point)
    return groups


def config_hash(config: Mapping[str, Any]) -> str:
    """A digest of what determines a point's results (not where its files go, nor whether its DNS
    steps in a thread of its own or its swimmers on several: ``run.flow_thread`` and
    ``run.swimmer_threads`` change no bit)."""
    physics = copy.deepcopy(dict(config))
    run = dict(physics.get("run") or {})
    for key in ("output", "name", "cache_dir", "flow_thread", "swimmer_threads"):
        run.pop(key, None)
    physics["run"] = run
    text = json.dumps(physics, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _deep_merge(into: dict[str, Any], extra: Mapping[str, Any] | None) -> dict[str, Any]:
    for key, value in (extra or {}).items():
        if isinstance(value, Mapping) and isinstance(into.get(key), Mapping):
            into[key] = _deep_merge(dict(into[key]), value)
        else:
            into[key] = copy.deepcopy(value)
    return into


def _seeds(values: list[float]) -> list[int]:
    out = []
    for v in values:
        if not float(v).is_integer():
            raise ParameterError(f"parameter 'seeds' = {values!r} is invalid: allowed non-negative integers")
        out.append(int(v))
    if len(set(out)) != len(out):
        raise ParameterError(f"parameter 'seeds' = {values!r} is invalid: seeds repeat")
    return out


def resolve_settings(given: Mapping[str, Any] | None) -> dict[str, Any]:
    """Validate the ``sweep`` section and fill in defaults."""
    given = dict(given or {})
    for key in _NAN_DEFAULTS:   # null: pick one (the NaN default)
        if key in given and given[key] is None:
            del given[key]
    values = resolve(SWEEP_PARAMETERS, given, section="sweep").as_dict()
    values["seeds"] = _seeds(values["seeds"])
    for key in ("swim_speed_ratios", "reorientation_ratios"):
        if len(set(values[key])) != len(values[key]):
            raise ParameterError(f"parameter '{key}' = {values[key]!r} is invalid: values repeat")
    if "/" in values["name"] or values["name"] in ("", ".", ".."):
        raise ParameterError(f"parameter 'name' = {values['name']!r} is invalid: allowed a plain folder name")
    return values


def _check_variant_name(name: str) -> None:
    if not name or "/" in name or "__" in name or name.startswith("."):
        raise ParameterError(f"variant name {name!r} is invalid: allowed a plain name without '/' or '__'")


def validate_point_config(config: Mapping[str, Any]) -> None:
    """Check one point's run file with the engine's declarations (run, flow, swimmers, states, learning)."""
    sections = validate_config(config)
    flow = Flow.resolve_parameters(sections["flow"])
    make_state_space(flow["dimension"], **sections["states"])


def load_sweep(data: Mapping[str, Any], source: str = "") -> Sweep:
    """Build a :class:`Sweep` from a parsed sweep file; every point's run file is validated."""
    if not isinstance(data, Mapping):
        raise ParameterError(f"{source or 'sweep file'}: must be a mapping with sections sweep, base, variants")
    unknown = sorted(set(data) - {"sweep", "base", "variants"})
    if unknown:
        raise ParameterError(f"unknown section(s) {', '.join(unknown)} in {source or 'sweep file'}; "
                             "known: sweep, base, variants")
    settings = resolve_settings(data.get("sweep"))
    base = copy.deepcopy(dict(data.get("base") or {}))
    raw_variants = data.get("variants") or {DEFAULT_VARIANT: {}}
    if not isinstance(raw_variants, Mapping):
        raise ParameterError("section 'variants' must map a name to overrides of the base sections")
    variants = {}
    for name, overrides in raw_variants.items():
        name = str(name)
        _check_variant_name(name)
        variants[name] = copy.deepcopy(dict(overrides or {}))
    sweep = Sweep(settings, base, variants, source=source)
    sweep.points = [Point(v, vs, b, seed) for v in variants for b in settings["reorientation_ratios"]
                    for vs in settings["swim_speed_ratios"] for seed in settings["seeds"]]
    for point in sweep.points[:: max(1, len(settings["seeds"]))]:
        try:
            validate_point_config(sweep.point_config(point))
        except ParameterError as exc:
            raise ParameterError(f"point {point.name}: {exc}") from None
    return sweep


def read_sweep_file(path: str | Path) -> Sweep:
    """Read and validate a sweep YAML file."""
    import yaml

    with open(path, encoding="utf-8") as handle:
        data = yaml.safe_load(handle) or {}
    return load_sweep(data, source=str(path))


__all__ = ["DEFAULT_VARIANT", "RUNNERS", "SWEEP_PARAMETERS", "Point", "Sweep", "config_hash", "load_sweep",
           "share_groups",
           "read_sweep_file", "resolve_settings", "validate_point_config"]
