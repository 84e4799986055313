"""The paper's claim, as a test that fails if learning breaks (slow: ``make test-slow``, ~3–5 min).

At Ṽ_s = 1, B̃ = 0.5 (the paper's main point) a policy trained by the
adversarial master–slave scheme, frozen and run greedily on three fresh seeds,
brings smart swimmers to their targets sooner than naive ones in the same
flow: the t interval over seeds of ⟨T⟩_smart/⟨T⟩_naive lies below 1.

Small settings, so that it runs in minutes: a 64² flow of the paper's
parameters (ν = 0.002, α = 0.05; k_max η ≈ 0.64 at this resolution), 1,000
smart and 1,000 naive swimmers, 200 τ_Ω of training with ε_g = 0.01 and every
state change updating Q (``update_rule: all``: the variants of
``docs/reproduction.md`` that learn reliably within a short training; the
literal reading needs far longer runs), evaluation over 100 τ_Ω per seed.
Measured here: frozen smart ⟨T⟩ ≈ 20.6 τ_Ω against naive ≈ 49 τ_Ω, ratio 0.42
[0.34, 0.50] over the three seeds (``docs/evaluation.md``).
"""

from __future__ import annotations

import json

import pytest
import yaml

pytestmark = pytest.mark.slow

TRAINING = {
    "run": {"seed": 1, "duration": 200.0, "flow_state": "auto", "spinup_time": 40.0,
            "spinup_average": 20.0, "diagnostics_interval": 1000, "name": "train"},
    "flow": {"dimension": 2, "n": 64, "nu": 0.002, "alpha": 0.05},
    "swimmers": {"num_swimmers": 1000, "swim_speed_ratio": 1.0, "reorientation_ratio": 0.5},
    "learning": {"epsilon": 0.01, "update_rule": "all"},
    "graph": {"swimmer_states_interval": 0, "snapshot_interval": 0},
}
EVALUATION_SEEDS = ("101", "102", "103")


def test_frozen_smart_policy_beats_naive_over_seeds(run_built, tmp_path):
    body = {section: dict(values) for section, values in TRAINING.items()}
    body["run"].update(cache_dir=str(tmp_path / "cache"), output=str(tmp_path / "runs"))
    config = tmp_path / "claim.yaml"
    config.write_text(yaml.safe_dump(body), encoding="utf-8")
    trained = run_built(["python", "-P", "-m", "turbswim_ros.cli.train", "--config", str(config),
                         "--no-figures"], timeout=1200)
    assert trained.returncode == 0, f"training failed:\n{trained.stdout[-3000:]}\n{trained.stderr[-3000:]}"
    policy = tmp_path / "runs" / "train" / "learner_checkpoint.npz"
    assert policy.is_file(), "the training run folder must hold the learnt policy"
    out = tmp_path / "evaluation"
    evaluated = run_built(["python", "-P", "-m", "turbswim_ros.cli.evaluate", "--config", str(config),
                           "--policy", str(policy), "--seeds", *EVALUATION_SEEDS, "--duration", "100",
                           "--out", str(out)], timeout=1200)
    assert evaluated.returncode == 0, f"evaluation failed:\n{evaluated.stdout}\n{evaluated.stderr[-3000:]}"
    record = json.loads((out / "evaluation.json").read_text())
    ratio = record["ratio_smart_over_naive"]
    assert ratio["high"] < 1.0, (
        f"the frozen smart policy must beat naive over seeds (interval below 1): {ratio}, per seed "
        f"{[(s['seed'], round(s['ratio'], 3)) for s in record['seeds']]}\n{evaluated.stdout}")
    assert record["verdict"] == "smart faster"
