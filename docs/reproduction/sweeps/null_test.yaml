# Null test with the committed code: the quick preset's Ṽ_s = 1 points with the
# masters forced naive. Smart and naive must then be equal (ratio 1 within the
# intervals): the measurement must not favour either population.
sweep:
  name: null_test
  output: runs/sweeps
  runner: engine
  processes: 1
  n: 128
  num_swimmers: 2000
  cache_dir: cache
  diagnostics_interval: 2000
  swimmer_state_interval: 10000
  swim_speed_ratios: [1.0]
  reorientation_ratios: [0.5, 2.0]
  seeds: [1, 2, 3]
  training_tau: 200.0
  measurement_tau: 150.0
base:
  run: {flow_state: auto, spinup_time: 40.0, spinup_average: 20.0}
  flow: {dimension: 2, nu: 0.002, alpha: 0.05}
  swimmers: {controller: adversarial_q}
  states: {omega0_ratio: 1.0}
  learning: {learning_rate: 0.01, discount: 0.99, epsilon: 0.001, update_rule: one_random, q_initial: 0.0, tie_break: lowest}
variants:
  naive_masters: {swimmers: {controller: naive}}
