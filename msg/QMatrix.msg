# The shared Q matrix after an iteration's update, with that update's entries.
#
# Learner -> swimmer shards (they choose actions from it, one iteration old) and
# -> logger (the control map over time).

# stamp = simulation time of the iteration `step`; frame_id is unused ("").
std_msgs/Header header

# Number of iterations whose state changes have been processed (monotonic).
uint64 version

# Iteration index n of the last update applied.
uint64 step

# Number of states S (rows of `values`): 12 in 2D, 13 in 3D.
uint32 num_states

# Number of actions A (columns of `values`): 4 in 2D, 6 in 3D.
uint32 num_actions

# Q values, S * A numbers, row-major: values[s * num_actions + a] = Q(s, a)
# [m] (expected discounted distance gained toward the target).
float64[] values

# Human-readable label of each state, e.g. "omega<-w0, theta in [0,pi/2)" (length S).
string[] state_labels

# Human-readable label of each action, e.g. "swim +x" (length A).
string[] action_labels

# The arbitrated updates applied at iteration `step` (the four updated_* arrays
# have the same length, one entry per update).
# Global id of the swimmer whose state change was applied.
uint64[] updated_swimmer

# State index s of the updated entry Q(s, a).
uint16[] updated_state

# Action index a of the updated entry Q(s, a).
uint16[] updated_action

# Reward R that entered the Bellman update [m].
float64[] updated_reward
