# Quick reproduction of the paper's figure ⟨T⟩/τ_Ω against Ṽ_s (smart vs naive),
# about 30 minutes on this 2-core machine with 2 worker processes (longer when it is
# shared). 3 Ṽ_s × 2 B̃ × 3 seeds = 18 points of 350 τ_Ω each.
#
#   python -m turbswim_ros.cli.sweep run config/sweep_quick.yaml
#   python -m turbswim_ros.cli.sweep aggregate config/sweep_quick.yaml
#
# What it gives up against the paper (and config/sweep_paper.yaml):
# - resolution 128² instead of 256² (same ν = 0.002 and α = 0.05: the 128² flow
#   is still resolved, k_max η ≈ 1.3, R_λ ≈ 130 as in the paper's table);
# - 2,000 instead of 10,000 smart swimmers (and as many naive): about 5× fewer
#   arrivals, so within-run intervals ≈ 2.2× wider;
# - 200 τ_Ω of training and a 150 τ_Ω measurement window: with random ties 31 of
#   36 control maps (6 seeds) were final within 55 τ_Ω, but swimmers with
#   T > 350 τ_Ω are never counted (a bias where ⟨T⟩ is large: Ṽ_s = 0.5, B̃ = 2,
#   where the paper preset's 1,000 τ_Ω show a gain the quick grid does not);
# - the time step comes from the CFL condition (δt = dt_max = 0.01 here), not
#   the paper's δt = 5·10⁻⁴: with the paper's one Q update per iteration this
#   means ≈ 20× fewer updates per τ_Ω than the paper had;
# - a coarse grid: Ṽ_s ∈ {0.5, 1, 2}, B̃ ∈ {0.5, 2}; 3 seeds per point.
sweep:
  name: quick
  output: runs/sweeps
  runner: engine
  processes: 0                # one Dask worker process per core (--processes N overrides)
  swim_speed_ratios: [0.5, 1.0, 2.0]
  reorientation_ratios: [0.5, 2.0]
  seeds: [1, 2, 3]
  training_tau: 200.0
  measurement_tau: 150.0
  n: 128
  num_swimmers: 2000
  cache_dir: cache
  diagnostics_interval: 2000
  swimmer_state_interval: 10000
  inset_swim_speed_ratio: 1.0
  inset_reorientation_ratio: 0.5
base:
  run:
    flow_state: auto          # one spin-up of the 128² flow, shared by every point
    spinup_time: 40.0
    spinup_average: 20.0
  flow:                       # the paper's 2D table (except n)
    dimension: 2
    nu: 0.002
    alpha: 0.05
  swimmers:
    controller: adversarial_q
  states:
    omega0_ratio: 1.0         # paper: ω₀ = ω_rms
  learning:                   # the paper's table
    learning_rate: 0.01
    discount: 0.99
    epsilon: 0.001
    update_rule: one_random
    q_initial: 0.0
    tie_break: random         # greedy ties at random (the paper does not say; 'lowest' never
                              # learns in these runs: docs/reproduction.md)
