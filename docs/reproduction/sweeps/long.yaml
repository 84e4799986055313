# Longer training with the paper's table (ε_g = 0.001, one update per
# iteration): 1,200 τ_Ω of training + 150 τ_Ω of measurement, 4× the quick
# preset, at Ṽ_s = 1, B̃ = 0.5.
sweep:
  name: long
  output: runs/sweeps
  runner: engine
  processes: 1
  n: 128
  num_swimmers: 2000
  cache_dir: cache
  diagnostics_interval: 2000
  swimmer_state_interval: 10000
  swim_speed_ratios: [1.0]
  reorientation_ratios: [0.5]
  seeds: [1, 2, 3]
  training_tau: 1200.0
  measurement_tau: 150.0
base:
  run: {flow_state: auto, spinup_time: 40.0, spinup_average: 20.0}
  flow: {dimension: 2, nu: 0.002, alpha: 0.05}
  swimmers: {controller: adversarial_q}
  states: {omega0_ratio: 1.0}
  learning: {learning_rate: 0.01, discount: 0.99, epsilon: 0.001, update_rule: one_random, q_initial: 0.0, tie_break: lowest}
