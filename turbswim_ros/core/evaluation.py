"""Frozen-policy evaluation: a learnt Q judged greedily on fresh seeds, against naive swimmers.

Reinforcement-learning results are reported for the policy a training
produced, not for the exploring, still-learning swimmers of the training run
itself. An evaluation run is a run of the same file with the policy frozen
(:func:`frozen_config`: ``epsilon = 0``, ``update_rule = 'none'``, so no
Bellman update and no arbitration draw; greedy ties as the file says), the
trained Q as its start (``resume``), and a new run seed, so the forcing
history, the targets and the releases are new; with ``fresh_flow`` the flow
section's ``seed`` is the evaluation seed too, so that each seed starts from a
flow spun up on its own (``run.flow_state: auto``). Smart (greedy-Q masters)
and naive swimmers share each run, as in training.

Each seed's log gives ⟨T⟩ of both populations (its summary, censoring-aware)
and their ratio; the verdict (:class:`PolicyEvaluation`) is a Student t
interval of the per-seed ratios over seeds, never an interval over the
arrivals of one run, which are correlated through the flow.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Mapping

from .statistics import t_interval

__all__ = ["FROZEN_LEARNING", "PolicyEvaluation", "SeedOutcome", "frozen_config", "frozen_overrides"]

#: The learning parameters of a frozen greedy policy.
FROZEN_LEARNING: dict[str, Any] = {"epsilon": 0.0, "update_rule": "none"}


def frozen_config(config: Mapping[str, Any], seed: int, *, fresh_flow: bool = False) -> dict[str, Any]:
    """A configuration (engine config or run-file body) of ``config`` with the policy frozen, run seed ``seed``.

    ``fresh_flow``: the flow section's ``seed`` (the forcing of the spin-up) is
    ``seed`` too, so that a run with ``run.flow_state: auto`` starts from a
    flow of its own.
    """
    out = copy.deepcopy(dict(config))
    out.setdefault("learning", {}).update(FROZEN_LEARNING)
    out.setdefault("run", {})["seed"] = int(seed)
    if fresh_flow:
        out.setdefault("flow", {})["seed"] = int(seed)
    return out


def frozen_overrides(seed: int, *, fresh_flow: bool = False) -> list[str]:
    """:func:`frozen_config` as ``--set`` strings (for ``launch_graph`` and ``train``)."""
    body = frozen_config({}, seed, fresh_flow=fresh_flow)
    return [f"{section}.{key}={value}" for section, values in body.items() for key, value in values.items()]


@dataclass(frozen=True)
class SeedOutcome:
    """⟨T⟩ (in τ_Ω) of both populations in one evaluation run, with the estimator's interval."""

    seed: int
    smart: float
    naive: float
    smart_interval: tuple[float, float] = (math.nan, math.nan)
    naive_interval: tuple[float, float] = (math.nan, math.nan)
    arrivals: tuple[int, int] = (0, 0)            # (smart, naive) arrivals in the run
    duration: float = math.nan                    # τ_Ω
    wall_s: float = math.nan

    @property
    def ratio(self) -> float:
        """⟨T⟩_smart / ⟨T⟩_naive of this seed."""
        return self.smart / self.naive if self.naive > 0 else math.nan


@dataclass
class PolicyEvaluation:
    """Per-seed outcomes and the verdict over seeds."""

    seeds: list[SeedOutcome]
    confidence: float = 0.95
    estimator: str = ""

    def ratio(self) -> tuple[float, float, float]:
        """Mean of the per-seed ratios ⟨T⟩_smart/⟨T⟩_naive and its t interval over seeds."""
        return t_interval([s.ratio for s in self.seeds], self.confidence)

    def mean(self, population: str) -> tuple[float, float, float]:
        """Mean over seeds of ⟨T⟩ of ``population`` ('smart' or 'naive') and its t interval."""
        return t_interval([getattr(s, population) for s in self.seeds], self.confidence)

    def verdict(self) -> str:
        """'smart faster', 'naive faster', 'no significant difference', or why there is no verdict."""
        _, low, high = self.ratio()
        if not math.isfinite(low):
            return f"{len(self.seeds)} seed(s): no verdict (an interval over seeds needs at least 2)"
        if high < 1.0:
            return "smart faster"
        if low > 1.0:
            return "naive faster"
        return "no significant difference"

    def to_dict(self) -> dict[str, Any]:
        """Everything, JSON-ready (NaN where undefined)."""
        ratio, low, high = self.ratio()
        return {"estimator": self.estimator, "confidence": self.confidence,
                "ratio_smart_over_naive": {"mean": ratio, "low": low, "high": high},
                "smart_tau_omega": dict(zip(("mean", "low", "high"), self.mean("smart"))),
                "naive_tau_omega": dict(zip(("mean", "low", "high"), self.mean("naive"))),
                "verdict": self.verdict(),
                "seeds": [{"seed": s.seed, "ratio": s.ratio, "smart": s.smart, "naive": s.naive,
                           "smart_interval": list(s.smart_interval),
                           "naive_interval": list(s.naive_interval), "arrivals": list(s.arrivals),
                           "duration_tau_omega": s.duration, "wall_s": s.wall_s} for s in self.seeds]}

    def markdown(self) -> str:
        """A short table: one row per seed, then the verdict over seeds."""
        ratio, low, high = self.ratio()
        lines = [f"# Frozen-policy evaluation ({len(self.seeds)} seeds, {self.estimator})", "",
                 "| seed | ⟨T⟩ smart / τ_Ω | ⟨T⟩ naive / τ_Ω | smart/naive | arrivals (smart, naive) | "
                 "τ_Ω run | wall s |", "|---|---|---|---|---|---|---|"]
        for s in self.seeds:
            lines.append(f"| {s.seed} | {s.smart:.4g} | {s.naive:.4g} | {s.ratio:.3f} | "
                         f"{s.arrivals[0]}, {s.arrivals[1]} | {s.duration:.4g} | {s.wall_s:.0f} |")
        lines += ["", f"smart/naive over seeds: {ratio:.3f} [{low:.3f}, {high:.3f}] "
                      f"({100 * self.confidence:g} % t interval); verdict: **{self.verdict()}**", ""]
        return "\n".join(lines)
