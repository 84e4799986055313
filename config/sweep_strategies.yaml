# Built-in strategies against each other (docs/strategies.md): adversarial Q (the paper),
# surfing (Monthiller et al. 2022) and the vorticity-compensating heuristic, each against
# the naive swimmers of the same runs, at 2 Ṽ_s × 2 B̃ points of the quick grid's flow.
#
#   python -m turbswim_ros.cli.sweep run config/sweep_strategies.yaml
#   python -m turbswim_ros.cli.sweep evaluate config/sweep_strategies.yaml --seeds 101 102 103 --duration 100
#   python -m turbswim_ros.cli.sweep aggregate config/sweep_strategies.yaml
#
# Every variant trains (only adversarial_q learns; the others run the same time, so the
# training-run columns are comparable), then each variant's frozen controller is judged on
# the evaluation seeds: ⟨T⟩ (Kaplan–Meier, unfinished trips censored) of its smart
# swimmers against the naive swimmers of the same flows. About 35 minutes here with 2
# worker processes (AMD EPYC, 2 cores). Settings and limits as config/sweep_quick.yaml
# (128², 2,000 + 2,000 swimmers, δt from the CFL condition), with a shorter training.
sweep:
  name: strategies
  output: runs/sweeps
  runner: engine
  processes: 0
  swim_speed_ratios: [1.0, 2.0]
  reorientation_ratios: [0.5, 2.0]
  seeds: [1]
  training_tau: 200.0
  measurement_tau: 50.0
  n: 128
  num_swimmers: 2000
  cache_dir: cache
  diagnostics_interval: 2000
  swimmer_state_interval: 10000
  inset_swim_speed_ratio: 1.0
  inset_reorientation_ratio: 0.5
base:
  run:
    flow_state: auto
    spinup_time: 40.0
    spinup_average: 20.0
  flow:
    dimension: 2
    nu: 0.002
    alpha: 0.05
  states:
    omega0_ratio: 1.0
  learning:
    learning_rate: 0.01
    discount: 0.99
    epsilon: 0.001
    update_rule: one_random
    q_initial: 0.0
    tie_break: random
variants:
  adversarial_q: {swimmers: {controller: adversarial_q}}
  surfing: {swimmers: {controller: surfing, surfing_time: 1.0}}
  compensating: {swimmers: {controller: compensating, compensation_gain: 1.0}}
