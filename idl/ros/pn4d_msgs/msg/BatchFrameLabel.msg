# One frame's offline labels in a BatchReply.
uint64 seq
int32 action_label
float32 confidence
float32[] action_probs
int32[] point_labels
