# Local flow sampled at the positions of one shard of swimmers, for one flow step.
#
# Flow solver -> swimmer shard, answering a SampleRequest. One message carries
# the whole shard (batched), never one message per swimmer.
# Row i of `values` belongs to the i-th position of the SampleRequest with the
# same (step, shard_id); count = len(values) / num_fields.

# stamp = simulation time `time` (not wall-clock time); frame_id is unused ("").
std_msgs/Header header

# Flow iteration index n at which the fields were sampled (0 = initial field).
uint64 step

# Simulation time t_n of the sampled field [s] (nondimensional simulation units
# where the box side is L = 2*pi).
float64 time

# Time step the flow will take next, t_{n+1} - t_n [s]; swimmers advance with it.
float64 dt

# Swimmer shard these samples belong to (0-based).
uint32 shard_id

# Space dimension: 2 or 3.
uint32 dimension

# Number of sampled quantities per swimmer (columns of `values`):
# 3 in 2D (u_x, u_y, omega_z), 6 in 3D (u_x, u_y, u_z, omega_x, omega_y, omega_z).
uint32 num_fields

# Name of each column of `values`, in order, e.g. ["u_x", "u_y", "omega_z"].
# u_* is the fluid velocity [m/s], omega_* the fluid vorticity [1/s].
string[] field_names

# Sampled values, count * num_fields numbers, row-major per swimmer:
# values[i * num_fields + j] = field j at swimmer i (units as in field_names).
float64[] values

# Root-mean-square velocity of the whole flow at this step,
# u_rms = sqrt(<|u|^2> / dimension) [m/s] (used to scale the swim speed).
float64 u_rms

# Root-mean-square vorticity of the whole flow at this step, sqrt(<|omega|^2>) [1/s]
# (tau_Omega = 1 / omega_rms sets the vorticity thresholds of the state space).
float64 omega_rms

# True on the last iteration of the run (t_n + dt >= end time, or graph.max_steps
# reached): the shard senses, reports and then stops instead of asking for step n + 1.
bool final
