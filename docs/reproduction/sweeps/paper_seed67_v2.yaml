# A sixth and a seventh seed of the paper's point (Ṽ_s, B̃) = (2, 0.5)
# (config/sweep_paper.yaml: same name and parameters, so the points land in the
# paper sweep's folder and count there), the only point of the B̃ = 0.5 row whose
# five seeds left its KM ratio unresolved (docs/reproduction.md 5.9). Two seeds
# swim in two flows: one process each, on the two cores at once.
#
#   tools/env.sh python -P -m turbswim_ros.cli.sweep run docs/reproduction/sweeps/paper_seed67_v2.yaml
#
# 2 points × 1,000 τ_Ω at 256² with 10,000 + 10,000 swimmers, the DNS step in a
# thread of its own (run.flow_thread: true; bitwise the same runs, outside the
# points' config hash).
sweep:
  name: paper
  output: runs/sweeps
  runner: engine
  processes: 2
  points_per_process: 1
  swim_speed_ratios: [2.0]
  reorientation_ratios: [0.5]
  seeds: [6, 7]
  training_tau: 600.0
  measurement_tau: 400.0
  n: 256
  num_swimmers: 10000
  cache_dir: cache
  diagnostics_interval: 5000
  swimmer_state_interval: 20000
  inset_swim_speed_ratio: 1.0
  inset_reorientation_ratio: 0.5
base:
  graph: {log_level: study}
  run: {flow_thread: true, flow_state: auto, spinup_time: 40.0, spinup_average: 20.0}
  flow: {dimension: 2, nu: 0.002, alpha: 0.05}
  swimmers: {controller: adversarial_q}
  states: {omega0_ratio: 1.0}
  learning: {learning_rate: 0.01, discount: 0.99, epsilon: 0.001, update_rule: one_random, q_initial: 0.0, tie_break: random}
