# The quick grid with the paper's table (ε_g = 0.001, one randomly chosen
# state change per iteration updates Q) but with ties of the greedy argmax
# broken at random (learning.tie_break: random) instead of to the lowest index:
# from Q = 0 the smart swimmers then start with random actions, which the
# paper's control-map figure suggests ("initially, Q-learning explores
# different strategies"), instead of starting naive with rewards exactly 0.
sweep:
  name: quick_ties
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
  seeds: [1, 2, 3, 4, 5, 6]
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
  ties: {learning: {tie_break: random}}
