# Quick 2D training run: the paper's flow table (256², ν = 0.002, α = 0.05),
# 2,000 smart (master–slave) and 2,000 naive swimmers, 60 τ_Ω of training.
# `make run` runs it; keys are documented in docs/ and by `--help` of each tool.
run:
  name: quick2d
  seed: 1
  duration: 60.0            # in τ_Ω
  flow_state: auto          # spun up once, cached in cache/
  spinup_time: 40.0
  spinup_average: 20.0
  diagnostics_interval: 200
flow:
  dimension: 2
  n: 256
  nu: 0.002
  alpha: 0.05
swimmers:
  num_swimmers: 2000
  swim_speed_ratio: 1.0     # Ṽ_s
  reorientation_ratio: 0.5  # B̃
  controller: adversarial_q
states:
  omega0_ratio: 1.0
learning:
  learning_rate: 0.01
  discount: 0.99
  epsilon: 0.001
  update_rule: one_random
