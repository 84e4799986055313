# A short 3D training through the ROS 2 node graph (make run; well under 10 minutes here).
#
#   python -m turbswim_ros.cli.launch_graph --config config/graph3d.yaml [--shards 2]
#   ros2 launch turbswim_ros graph3d.launch.py num_shards:=2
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
      spinup_time: 30.0
      spinup_average: 15.0
      diagnostics_interval: 200
      output: runs
      name: graph3d
    flow:
      dimension: 3
      n: 32
      nu: 0.01                   # resolves n = 32 (the paper's 0.002 needs n = 128)
      alpha: 0.0
      cfl: 0.3
      dt_max: 0.02
    swimmers:
      num_swimmers: 2000
      swim_speed_ratio: 1.5      # the paper's 3D figure: Ṽ_s = 1.5, B̃ = 0.5
      reorientation_ratio: 0.5
      controller: adversarial_q
    states:
      omega0_ratio: 0.3333333333333333
      omega1_ratio: 1.0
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
