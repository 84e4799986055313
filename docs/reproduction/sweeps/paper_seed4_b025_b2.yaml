# A fourth seed at the six points of the B̃ = 0.25 and B̃ = 2 rows that had three
# (config/sweep_paper.yaml: same name and parameters, so the points land in the
# paper sweep's folder and count there; Ṽ_s = 1 has four seeds already, section 5.7).
# The six swim in one flow (seed 4): two processes of three points, each on one DNS.
#
#   tools/env.sh python -P -m turbswim_ros.cli.sweep run docs/reproduction/sweeps/paper_seed4_b025_b2.yaml
#
# 6 points × 1,000 τ_Ω at 256² with 10,000 + 10,000 swimmers, the DNS step in a
# thread of its own (run.flow_thread: true; bitwise the same runs, outside the
# points' config hash).
sweep:
  name: paper
  output: runs/sweeps
  runner: engine
  processes: 2
  points_per_process: 3
  swim_speed_ratios: [0.5, 1.5, 2.0]
  reorientation_ratios: [0.25, 2.0]
  seeds: [4]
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
