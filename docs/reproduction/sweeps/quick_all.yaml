# The quick grid with every state change of an iteration updating Q (update_rule
# all) instead of one chosen at random (the paper's rule), everything else the
# paper's table (ε_g = 0.001). Tests whether the number of Q updates per τ_Ω is
# what limits learning: with δt = 0.01 and 2,000 swimmers an iteration has ≈ 44
# state changes, so 'all' gives ≈ 2,000 updates per τ_Ω, the order of the
# paper's ≈ 900 (one per iteration at its δt = 5·10⁻⁴).
sweep:
  name: quick_all
  output: runs/sweeps
  runner: engine
  processes: 1
  n: 128
  num_swimmers: 2000
  cache_dir: cache
  diagnostics_interval: 2000
  swimmer_state_interval: 10000
  swim_speed_ratios: [0.5, 1.0, 2.0]
  reorientation_ratios: [0.5, 2.0]
  seeds: [1, 2, 3]
  training_tau: 200.0
  measurement_tau: 150.0
  inset_swim_speed_ratio: 1.0
  inset_reorientation_ratio: 0.5
base:
  run: {flow_state: auto, spinup_time: 40.0, spinup_average: 20.0}
  flow: {dimension: 2, nu: 0.002, alpha: 0.05}
  swimmers: {controller: adversarial_q}
  states: {omega0_ratio: 1.0}
  learning: {learning_rate: 0.01, discount: 0.99, epsilon: 0.001, update_rule: one_random, q_initial: 0.0, tie_break: lowest}
variants:
  all: {learning: {update_rule: all}}
