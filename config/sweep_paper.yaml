# The paper's figure ⟨T⟩/τ_Ω against Ṽ_s at the paper's resolution and
# population: 256² (ν = 0.002, α = 0.05), 10,000 smart swimmers and 10,000
# naive ones, the paper's learning table, 3 seeds.
#
#   python -m turbswim_ros.cli.sweep run config/sweep_paper.yaml
#
# Cost per point, measured on this 2-core machine (AMD EPYC, 2026-12-17, the grid
# of docs/reproduction.md section 5): ≈ 74,000 iterations a point of 1,000 τ_Ω
# (δt from the CFL condition ≈ 0.0061 ≈ τ_Ω/74), 14-34 MB of MCAP log at
# graph.log_level: study. One point alone: ≈ 11 min on a quiet core, 20-23 min
# with tests beside it; two points at once on the two cores: 24-27 min each
# (slower in total than one after the other here). The 12 points of a seed on
# one DNS (points_per_process: 12) cost each ≈ 1/1.5 of a point alone
# (bench/paper_point.py --share 12). Measured again 2026-12-24 (quiet, with
# the twins of docs/swimmers.md): a point alone 10.7-11.3 min; two points on one
# DNS with run.flow_thread: true, 10.7 min each; rows of four on one DNS
# 28.7-29.4 min (docs/reproduction.md 5.5-5.7). As this file runs them (12 points
# a process on one DNS, two seeds at once on the two cores): 24 points in 1 h 11 min,
# 5.7-5.9 min a point (docs/reproduction.md 5.12). The paper's own δt = 5·10⁻⁴
# (flow.dt_max: 0.0005) would cost ≈ 12× more.
sweep:
  name: paper
  output: runs/sweeps
  runner: engine
  processes: 0                # one Dask worker process per core (--processes N overrides)
  points_per_process: 12      # the 12 (Ṽ_s, B̃) points of a seed share one DNS: one process a seed
  swim_speed_ratios: [0.5, 1.0, 1.5, 2.0]
  reorientation_ratios: [0.25, 0.5, 2.0]
  seeds: [1, 2, 3]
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
  graph:
    log_level: study          # arrivals, Q every 100 iterations, diagnostics: what the figures need
  run:
    flow_state: auto
    spinup_time: 40.0
    spinup_average: 20.0
  flow:
    dimension: 2
    nu: 0.002
    alpha: 0.05
  swimmers:
    controller: adversarial_q
  states:
    omega0_ratio: 1.0
  learning:
    learning_rate: 0.01
    discount: 0.99
    epsilon: 0.001
    update_rule: one_random
    q_initial: 0.0
    tie_break: random         # greedy ties at random (the paper does not say; 'lowest' never
                              # learns in these runs: docs/reproduction.md)
