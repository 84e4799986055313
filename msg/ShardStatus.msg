# Progress and health of one swimmer shard, published periodically.
#
# Swimmer shard -> launcher / monitor. Counters are cumulative since the shard started.

# stamp = simulation time of iteration `step`; frame_id is unused ("").
std_msgs/Header header

# Last iteration index n completed by the shard.
uint64 step

# This shard's index (0-based).
uint32 shard_id

# Number of shards in the run.
uint32 num_shards

# Number of swimmers this shard owns (all populations).
uint32 num_swimmers

# State changes reported so far (entries of StateChanges messages).
uint64 state_changes

# Arrivals reported so far (entries of Arrivals messages).
uint64 arrivals

# Messages from outside that the shard refused (unreadable, stale, future, duplicate, malformed).
uint64 dropped_messages

# The same messages per topic and reason, as parallel arrays sorted by topic then reason
# (the counts add up to dropped_messages).
# Topic of each row of refused messages.
string[] rejected_topic
# Why they were refused (one of turbswim_ros/nodes/input_checks.py REASONS).
string[] rejected_reason
# How many messages of that topic were refused for that reason [messages].
uint64[] rejected_count

# External control (swimmers.controller: external; 0 and empty otherwise).
# Iterations whose masters swam naive (o = T) for want of the controller's answer: each control
# timeout, and every iteration after graph.on_controller_loss: naive switched for good [iterations].
uint64 control_fallbacks
# The node(s) last seen publishing ControlAction for this shard ("/namespace/name"; empty: none).
string[] controller_nodes
