# A short 2D training through the ROS 2 node graph (make run; well under 10 minutes here):
# the paper's flow table (256², ν = 0.002, α = 0.05, spun up once and cached in cache/),
# 2,000 smart (master–slave) and 2,000 naive swimmers, Ṽ_s = 1, B̃ = 0.5, the paper's
# learning parameters. The in-process engine runs the same file:
#   python -m turbswim_ros.cli.train --config config/graph2d.yaml
#
#   python -m turbswim_ros.cli.launch_graph --config config/graph2d.yaml [--shards 2]
#   ros2 launch turbswim_ros graph2d.launch.py num_shards:=2
#
# One parameter file for every node (ROS format; nested sections become dotted
# parameter names, e.g. flow.n), and for the in-process engine too
# (python -m turbswim_ros.cli.train takes this file). num_shards is the number of
# swimmer shards: the graph's swimmer nodes, or the engine's in-process shards
# (results do not depend on it); graph holds the node graph's own settings. Every
# name is declared in turbswim_ros/core/run_file.py (docs/protocol.md); an unknown
# one is an error.
/**:
  ros__parameters:
    num_shards: 2
    run:
      seed: 1
      duration: 100.0            # in τ_Ω = 1/ω_rms
      flow_state: auto           # spun up once (spinup_time, then spinup_average), cached
      spinup_time: 40.0
      spinup_average: 20.0
      diagnostics_interval: 200
      output: runs
      name: graph2d
    flow:
      dimension: 2
      n: 256
      nu: 0.002
      alpha: 0.05
      cfl: 0.5
      dt_max: 0.01
    swimmers:
      num_swimmers: 2000
      swim_speed_ratio: 1.0
      reorientation_ratio: 0.5
      controller: adversarial_q
    states:
      omega0_ratio: 1.0
    learning:
      learning_rate: 0.01
      discount: 0.99
      epsilon: 0.001
      tie_break: random          # greedy ties at random (docs/learning.md)
    graph:
      max_steps: 0               # 0: until run.duration
      timeout_s: 60.0
      control_timeout_s: 2.0
      control_max_timeouts: 10   # unanswered steps in a row: the external controller is lost
      on_controller_loss: stop   # stop (error naming it) or naive (warn once, go on naive)
      progress_interval: 500
      swimmer_states_interval: 200
      snapshot_interval: 1000
      log_samples_interval: 500
      checkpoint_interval: 2000
