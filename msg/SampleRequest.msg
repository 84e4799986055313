# Positions at which a swimmer shard needs the local flow, for one flow step.
#
# Swimmer shard -> flow solver. The flow solver answers with one FlowSamples
# message carrying the same (step, shard_id), rows in the same order.

# stamp = simulation time of the positions (time t_step) ; frame_id is unused ("").
std_msgs/Header header

# Flow iteration index n at which the positions X_n hold.
uint64 step

# Swimmer shard asking (0-based).
uint32 shard_id

# Space dimension: 2 or 3.
uint32 dimension

# Swimmer positions, count * dimension numbers, row-major per swimmer:
# positions[i * dimension + d] = coordinate d of swimmer i [m], wrapped into [0, L), L = 2*pi.
float64[] positions
