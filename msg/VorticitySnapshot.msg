# A (possibly decimated) vorticity field for visualisation and figures.
#
# Flow solver -> logger / report. In 2D the whole scalar field omega_z; in 3D
# one plane (see `slice`) of the vorticity magnitude or of one component.

# stamp = simulation time `time`; frame_id is unused ("").
std_msgs/Header header

# Flow iteration index n.
uint64 step

# Simulation time t_n [s].
float64 time

# Space dimension of the simulated flow: 2 or 3.
uint32 dimension

# Shape of `data` as stored, C order, axis order (x, y): data[i * shape[1] + j] is
# the value at x = i * decimation * L / n, y = j * decimation * L / n.
uint32[] shape

# Box side lengths (L_x, L_y, L_z) [m]; L_z = 0 in 2D.
geometry_msgs/Vector3 box_size

# Keep every `decimation`-th grid point along each axis (1 = full resolution).
uint32 decimation

# Which part of the field: "full" (2D omega_z), "z=0" (3D plane z = 0, |omega|), ...
string slice

# Vorticity values [1/s], row-major with `shape` (float32 to halve the size).
float32[] data
