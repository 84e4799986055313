# The point of paper_seed4_point.yaml again, its swimmers' sampling, sense and advance
# on two of numba's threads (run.swimmer_threads: 2, docs/performance.md), in a folder of
# its own: what a point costs alone on the two cores, and an end-to-end check that the
# threads change no bit (its arrivals.csv and q_history.npz against the serial run's).
#
#   tools/env.sh python -P -m turbswim_ros.cli.sweep run docs/reproduction/sweeps/paper_seed4_point_threads.yaml
#
# 1 point × 1,000 τ_Ω at 256² with 10,000 + 10,000 swimmers.
sweep:
  name: paper
  output: runs/sweeps_threads
  runner: engine
  processes: 1
  points_per_process: 1
  swim_speed_ratios: [1.0]
  reorientation_ratios: [0.5]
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
  run: {flow_state: auto, spinup_time: 40.0, spinup_average: 20.0, swimmer_threads: 2}
  flow: {dimension: 2, nu: 0.002, alpha: 0.05}
  swimmers: {controller: adversarial_q}
  states: {omega0_ratio: 1.0}
  learning: {learning_rate: 0.01, discount: 0.99, epsilon: 0.001, update_rule: one_random, q_initial: 0.0, tie_break: random}
