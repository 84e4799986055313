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

# Messages that arrived too late or out of order and were dropped.
uint64 dropped_messages
