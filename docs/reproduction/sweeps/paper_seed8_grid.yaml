# An eighth seed at every point, as config/sweep_paper.yaml runs a seed: one process, its 12
# (Ṽ_s, B̃) points on one DNS (points_per_process: 12), one thread (run.flow_thread off), the
# sweep cluster's housekeeping of SWEEP_DASK_CONFIG. Same name and parameters as
# config/sweep_paper.yaml: the new points count there. docs/reproduction.md 5.15 combines it
# with seeds 1-7 (sweep aggregate of several folders and a points.csv).
#
#   tools/env.sh python -P -m turbswim_ros.cli.sweep run docs/reproduction/sweeps/paper_seed8_grid.yaml
#
# 12 points × 1,000 τ_Ω at 256² with 10,000 + 10,000 swimmers.
sweep:
  name: paper
  output: runs/sweeps_grid
  runner: engine
  processes: 1
  points_per_process: 12
  swim_speed_ratios: [0.5, 1.0, 1.5, 2.0]
  reorientation_ratios: [0.25, 0.5, 2.0]
  seeds: [8]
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
  run: {flow_thread: false, flow_state: auto, spinup_time: 40.0, spinup_average: 20.0}
  flow: {dimension: 2, nu: 0.002, alpha: 0.05}
  swimmers: {controller: adversarial_q}
  states: {omega0_ratio: 1.0}
  learning: {learning_rate: 0.01, discount: 0.99, epsilon: 0.001, update_rule: one_random, q_initial: 0.0, tie_break: random}
