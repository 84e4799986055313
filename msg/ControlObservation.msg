# What an external controller observes for one shard of swimmers at one iteration.
#
# Swimmer shard -> external controller (a user's policy outside the Q-learning
# scheme). The controller answers with a ControlAction carrying the same
# (step, shard_id), rows in the same order. Vectors are row-major per swimmer.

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

# Positions X, wrapped into [0, L) [m] (count * dimension).
float64[] position

# Current swimming direction p, unit vectors [1] (count * dimension).
float64[] direction

# Unit vector from the swimmer toward its target, minimum image on the torus [1] (count * dimension).
float64[] target_direction

# Fluid velocity u(X) at the swimmer [m/s] (count * dimension).
float64[] velocity

# Fluid vorticity omega(X) at the swimmer [1/s] (count * n_omega;
# n_omega = 1 in 2D (omega_z), 3 in 3D).
float64[] vorticity

# State index s of the discrete state space (for controllers that use it).
uint16[] state
