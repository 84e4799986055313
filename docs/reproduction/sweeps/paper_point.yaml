# One point of config/sweep_paper.yaml (same name and parameters, so it lands
# in the paper sweep's folder and counts there): Ṽ_s = 1, B̃ = 0.5, seed 1.
sweep:
  name: paper
  output: runs/sweeps
  runner: engine
  processes: 1
  swim_speed_ratios: [1.0]
  reorientation_ratios: [0.5]
  seeds: [1]
  training_tau: 600.0
  measurement_tau: 400.0
  n: 256
  num_swimmers: 10000
  cache_dir: cache
  diagnostics_interval: 5000
  swimmer_state_interval: 20000
base:
  run: {flow_state: auto, spinup_time: 40.0, spinup_average: 20.0}
  flow: {dimension: 2, nu: 0.002, alpha: 0.05}
  swimmers: {controller: adversarial_q}
  states: {omega0_ratio: 1.0}
  learning: {learning_rate: 0.01, discount: 0.99, epsilon: 0.001, update_rule: one_random, q_initial: 0.0, tie_break: random}
