# Where a frame's time went, in nanoseconds (received_ns: service wall clock).
int64 received_ns
uint64 decode_ns
uint64 queue_wait_ns
uint64 extract_ns
uint64 temporal_ns
uint64 step_ns
uint64 publish_ns
