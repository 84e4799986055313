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

# Swimmer positions, rows * dimension numbers, row-major per swimmer:
# positions[i * dimension + d] = coordinate d of row i [m], wrapped into [0, L), L = 2*pi.
# Rows: the shard's masters, then its slaves apart from their master (a slave
# that is its master's copy takes the master's sample), then its naive
# swimmers, each block in id order: 2 * count <= rows <= 3 * count.
float64[] positions
