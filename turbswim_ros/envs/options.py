"""The environments' own parameters, and the run file they hand to the engine.

The environments take the engine's run file (sections ``run``, ``flow``,
``swimmers``, ``states``, ``learning``) unchanged, except that the masters'
controller is the environment itself (``swimmers.controller: external``) and
that a run without ``run.duration`` lasts :data:`ENGINE_DURATION` τ_Ω, so the
live DNS never ends under an agent. The options below are declared once
(:class:`~turbswim_ros.core.params.Parameter`) and an invalid one is refused
with its name and allowed range, as every parameter of the package.
"""

from __future__ import annotations

import copy
from typing import Any, Mapping

from ..core.params import Parameter, ParameterError, ParameterSet, resolve

#: ``run.duration`` [τ_Ω] of the engine when the run file gives none: the DNS outlives any training.
ENGINE_DURATION = 1.0e9

ENV_PARAMETERS = (
    Parameter("action_type", "discrete", "discrete: the paper's actions (Discrete(4) in 2D: T̂, −T̂, "
              "T̂⊥, −T̂⊥; Discrete(6) in 3D); continuous: ô itself, a Box in [−1, 1]^dim normalised "
              "to a unit vector (the zero vector means ô = T̂)", kind="str",
              choices=("discrete", "continuous")),
    Parameter("reward", "progress", "progress: decrease of the minimum-image distance to the target "
              "over the step; adversarial: the paper's R^AD = |X^Sl − X^T| − |X − X^T| at each state "
              "change (and arrival), 0 otherwise", kind="str", choices=("progress", "adversarial")),
    Parameter("reward_unit", "swim_step", "unit of the reward: swim_step (V_s·dt of the step, so "
              "swimming straight at the target in still fluid earns 1 per step) or length (the box "
              "side L)", kind="str", choices=("swim_step", "length")),
    Parameter("episode_time", 100.0, "time limit of one swimmer's episode, from its release; "
              "reaching it truncates the episode (inf: never)", unit="tau_omega", low=0.0,
              low_open=True, allow_inf=True),
    Parameter("velocity_gradient", True, "observe the velocity gradient ∂u_i/∂x_j·τ_Ω (dim² entries; "
              "costs dim² inverse FFTs per step)", kind="bool"),
)


def resolve_options(options: Mapping[str, Any]) -> ParameterSet:
    """The environment options, validated (:data:`ENV_PARAMETERS`, section ``env``)."""
    return resolve(ENV_PARAMETERS, options, section="env")


def engine_config(config: Mapping[str, Any], num_swimmers: int | None = None) -> dict[str, Any]:
    """The run file for the engine under an environment: a deep copy with the controller external.

    A run file that names another controller is refused (the environment *is*
    the controller). ``num_swimmers`` fills ``swimmers.num_swimmers`` when the
    run file leaves it out (the single-swimmer environment asks for 1).
    """
    prepared = copy.deepcopy(dict(config))
    swimmers = dict(prepared.get("swimmers") or {})
    controller = swimmers.get("controller", "external")
    if controller != "external":
        raise ParameterError(f"parameter 'swimmers.controller' = {controller!r} is invalid under an "
                             "environment: the environment is the controller (leave it out or set "
                             "'external')")
    swimmers["controller"] = "external"
    if num_swimmers is not None:
        swimmers.setdefault("num_swimmers", num_swimmers)
    prepared["swimmers"] = swimmers
    run = dict(prepared.get("run") or {})
    run.setdefault("duration", ENGINE_DURATION)
    prepared["run"] = run
    return prepared


def with_seed(config: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """``config`` with ``run.seed = seed`` (a shallow copy of the top level and of ``run``)."""
    out = dict(config)
    out["run"] = {**dict(config.get("run") or {}), "seed": int(seed)}
    return out
