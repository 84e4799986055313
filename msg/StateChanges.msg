# The Q-learning transitions of one swimmer shard at one iteration (batched).
#
# Swimmer shard -> learner. One entry per master swimmer whose state changed
# (or that reached its target) during iteration `step`; all arrays have the same length.
# The learner arbitrates among the entries of one iteration and applies the
# Bellman update Q(previous_state, action) <- ... with `reward` and `next_state`.

# stamp = simulation time `time`; frame_id is unused ("").
std_msgs/Header header

# Iteration index n at which the state changes were sensed.
uint64 step

# Simulation time t_n [s].
float64 time

# Swimmer shard reporting (0-based).
uint32 shard_id

# Global id of each swimmer.
uint64[] swimmer_id

# State index s held before the change (index into the learner's state labels).
uint16[] previous_state

# Action index a taken in previous_state (index into the learner's action labels).
uint16[] action

# State index s' sensed now.
uint16[] next_state

# Reward R earned since the previous state change [m]. With the adversarial
# (master/slave) scheme R = |X_slave - X_T| - |X_master - X_T|: how much closer to
# its target the master got than its naive slave; canonical scheme:
# R = |X(t - n dt) - X_T| - |X(t) - X_T|, the distance gained toward the target.
float64[] reward

# True where the swimmer reached its target (episode ends; no bootstrap from next_state).
bool[] terminal

# Number of arrivals this shard detected at iteration `step` (entries of the
# Arrivals message with the same (step, shard_id); 0: none is sent), so the
# learner knows when it holds all of an iteration's arrivals.
uint32 num_arrivals

# True on the last iteration of the run (copied from FlowSamples.final).
bool final
