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

# Velocity gradient A_ij = du_i/dx_j at the swimmer [1/s] (count * dimension * dimension,
# row-major per swimmer: du_x/dx, du_x/dy(, du_x/dz), du_y/dx, ...); empty unless sampled
# (swimmers.observe_velocity_gradient, or a controller that needs it).
float64[] velocity_gradient

# Distance |X - X_T| from the swimmer to its target, minimum image on the torus [m] (count entries).
float64[] target_distance

# The run's scales (the flow's reference statistics and the swimmers' parameters; the same
# every step except dt).
# Reference root-mean-square fluid velocity u_rms [m/s].
float64 u_rms
# Reference root-mean-square vorticity omega_rms [1/s].
float64 omega_rms
# Vorticity time tau_omega = 1 / omega_rms [s].
float64 tau_omega
# Time step dt_n the swimmers are about to be advanced by [s].
float64 dt
# Swimming speed V_s = swim_speed_ratio * u_rms [m/s].
float64 swim_speed
# Reorientation time B = reorientation_ratio / omega_rms [s] (0: p turns to o at once; may be inf).
float64 reorientation_time
# Side L of the periodic box [m].
float64 box_length
