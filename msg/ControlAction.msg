# The control chosen by an external controller for one shard of swimmers.
#
# External controller -> swimmer shard, answering the ControlObservation with
# the same (step, shard_id), rows in the same order.

# stamp = simulation time of the observation answered; frame_id is unused ("").
std_msgs/Header header

# Iteration index n of the observation answered.
uint64 step

# Swimmer shard addressed (0-based).
uint32 shard_id

# Global id of each swimmer (count entries).
uint64[] swimmer_id

# Preferred swimming direction o-hat the swimmer reorients toward, unit vectors [1]
# (count * dimension, row-major). Ignored for rows where `action` >= 0; may be
# empty when every row has an action >= 0. The transition a swimmer reports
# records the action in force when it entered its state (for a direction: the
# nearest discrete action, largest o-hat . o-hat_a).
float64[] control_direction

# Discrete action index a of the state space, or -1 where a direction
# (control_direction) is given instead.
int16[] action
