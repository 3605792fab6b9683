# Counters a node keeps of what it did and what it refused, so that rejections are visible.
std_msgs/Header header
string node                   # fully qualified node name
string[] counter_names
uint64[] counter_values
string last_rejection         # reason of the most recent rejection ("" if none)
