# 2D DNS of eq. (1) with the paper's flow table (256², ν = 0.002, α = 0.05).
# Keys are Flow.parameters(2) names (the shared ones and the 2D forcing's; a key
# of the other dimension or `length` is refused); see docs/flow.md for the forcing and its tuning.
flow:
  dimension: 2
  n: 256
  nu: 0.002
  alpha: 0.05
  forcing_k_min: 3.0
  forcing_k_max: 5.0
  forcing_power: 0.04
  forcing_correlation_time: 0.05
  cfl: 0.5
  dt_max: 0.01
  scheme: auto
  threads: 1
  initial_condition: noise
  initial_energy: 0.5
  initial_peak_wavenumber: 4.0
  seed: 0
