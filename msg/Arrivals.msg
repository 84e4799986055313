# Swimmers of one shard that reached their targets during one iteration (batched).
#
# Swimmer shard -> learner / statistics logger. All arrays have the same length;
# the arrival time used in the statistics is T = arrival_time - release_time.

# stamp = simulation time `time`; frame_id is unused ("").
std_msgs/Header header

# Iteration index n at which the arrivals were detected.
uint64 step

# Simulation time t_n [s].
float64 time

# Swimmer shard reporting (0-based).
uint32 shard_id

# Global id of each arrived swimmer.
uint64[] swimmer_id

# Population of each arrived swimmer: 0 smart (master, Q-learning), 2 naive.
uint8[] population

# Simulation time at which the swimmer was released from its start point [s].
float64[] release_time

# Simulation time at which the swimmer came within the capture radius of its target [s].
float64[] arrival_time
