# Sensitivity to the initial Q (docs/reproduction.md, section 3): the paper does not state
# it. The quick grid's settings (random ties, the paper's learning table) at Ṽ_s = 1,
# B̃ = 0.5, three seeds, three starts:
#   zero        Q = 0 everywhere (the presets' choice)
#   random      Q(s, a) = 10⁻³·U(−1, 1): the order of the learnt |Q| (10⁻⁴–3·10⁻²)
#   optimistic  Q = 10⁻² everywhere: above every learnt value, so untried actions stay
#               preferred until tried (systematic exploration)
#
#   python -m turbswim_ros.cli.sweep run docs/reproduction/sweeps/q_initial.yaml
sweep:
  name: q_initial
  output: runs/sweeps
  runner: engine
  processes: 0
  n: 128
  num_swimmers: 2000
  cache_dir: cache
  swim_speed_ratios: [1.0]
  reorientation_ratios: [0.5]
  seeds: [1, 2, 3]
  training_tau: 200.0
  measurement_tau: 150.0
  diagnostics_interval: 2000
  swimmer_state_interval: 10000
base:
  run: {flow_state: auto, spinup_time: 40.0, spinup_average: 20.0}
  flow: {dimension: 2, nu: 0.002, alpha: 0.05}
  swimmers: {controller: adversarial_q}
  states: {omega0_ratio: 1.0}
  learning: {learning_rate: 0.01, discount: 0.99, epsilon: 0.001, update_rule: one_random, tie_break: random}
variants:
  zero: {learning: {q_initial: 0.0}}
  random: {learning: {q_initial: 0.0, q_initial_spread: 0.001}}
  optimistic: {learning: {q_initial: 0.01}}
