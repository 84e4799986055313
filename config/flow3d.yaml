# 3D DNS of eq. (2) with the paper's flow table (128³, ν = 0.002, α = 0).
# Keys are Flow.parameters(3) names (the shared ones and the 3D forcing's; a key
# of the other dimension or `length` is refused); see docs/flow.md for the forcing and the measured statistics.
flow:
  dimension: 3
  n: 128
  nu: 0.002
  alpha: 0.0
  injection_rate: 0.004
  injection_k_max: 3.0
  cfl: 0.3
  dt_max: 0.02
  scheme: auto
  threads: 1
  initial_condition: noise
  initial_energy: 0.05
  initial_peak_wavenumber: 3.0
  seed: 0
