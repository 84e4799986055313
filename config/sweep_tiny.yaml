# A tiny sweep for the tests (tests/test_sweep.py): 2 Ṽ_s × 2 B̃ × 2 seeds on a
# 32² flow with a larger viscosity (32² cannot resolve the paper's ν = 0.002),
# 100 swimmers and a few τ_Ω per point. It checks the machinery (runner,
# resume, aggregation, figure), not the physics: nothing is learnt in 8 τ_Ω.
#
#   python -m turbswim_ros.cli.sweep run config/sweep_tiny.yaml
sweep:
  name: tiny
  output: runs/sweeps
  runner: engine
  processes: 2
  swim_speed_ratios: [1.0, 2.0]
  reorientation_ratios: [0.5, 2.0]
  seeds: [1, 2]
  training_tau: 4.0
  measurement_tau: 4.0
  n: 32
  num_swimmers: 100
  cache_dir: cache
  diagnostics_interval: 100
base:
  run:
    spinup_time: 5.0
    spinup_average: 2.0
  flow:
    dimension: 2
    nu: 0.02
    alpha: 0.05
    dt_max: 0.02
  states:
    omega0_ratio: 1.0
  learning:
    learning_rate: 0.01
    discount: 0.99
    epsilon: 0.001
    update_rule: one_random
