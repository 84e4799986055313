# Positions, directions and learning states of one shard of swimmers at one iteration.
#
# Swimmer shard -> logger / visualisation. All per-swimmer arrays are in the
# same order; vectors are count * dimension numbers, row-major per swimmer.

# stamp = simulation time `time`; frame_id is unused ("").
std_msgs/Header header

# Iteration index n.
uint64 step

# Simulation time t_n [s].
float64 time

# Swimmer shard reporting (0-based).
uint32 shard_id

# Space dimension: 2 or 3.
uint32 dimension

# Global id of each swimmer (count entries).
uint64[] swimmer_id

# Population of each swimmer: 0 master (smart, learns), 1 slave (smart, uses Q
# without learning), 2 naive (always swims toward its target).
uint8[] population

# Positions X, wrapped into [0, L) [m] (count * dimension).
float64[] position

# Swimming direction p, unit vectors [1] (count * dimension).
float64[] direction

# Target positions X_T [m] (count * dimension).
float64[] target

# Current state index s (index into the learner's state labels).
uint16[] state

# Current action index a (index into the learner's action labels).
uint16[] action
