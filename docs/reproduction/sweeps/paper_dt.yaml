# The paper's own time step δt = 5·10⁻⁴ (dt_max; the CFL step at 128² is 0.01),
# with the paper's rule of one Q update per iteration and ε_g = 0.001: 20× more
# iterations, hence Q updates, per τ_Ω. Shorter runs (100 + 50 τ_Ω) because
# each costs 20× more steps; the flow is spun up again at this δt.
sweep:
  name: paper_dt
  output: runs/sweeps
  runner: engine
  processes: 0
  n: 128
  num_swimmers: 2000
  cache_dir: cache
  swim_speed_ratios: [1.0]
  reorientation_ratios: [0.5]
  seeds: [1, 2, 3, 4, 5]
  training_tau: 100.0
  measurement_tau: 50.0
  diagnostics_interval: 40000
  swimmer_state_interval: 200000
base:
  run: {flow_state: auto, spinup_time: 40.0, spinup_average: 20.0}
  flow: {dimension: 2, nu: 0.002, alpha: 0.05}
  swimmers: {controller: adversarial_q}
  states: {omega0_ratio: 1.0}
  learning: {learning_rate: 0.01, discount: 0.99, epsilon: 0.001, update_rule: one_random, q_initial: 0.0, tie_break: lowest}
variants:
  dt5e-4: {flow: {dt_max: 0.0005}}
