# One label per processed or refused frame; DDS key: stream_id. Same CDR
# layout as pn4d::msg::FrameLabels (idl/pn4d_labels.idl); status is the
# LabelStatus enum, serialised as uint32.
uint32 STATUS_OK=0
uint32 STATUS_SESSION_RESET_EPISODE=1
uint32 STATUS_SESSION_RESET_SEQ=2
uint32 STATUS_INVALID_INPUT=3
uint32 STATUS_REJECTED_SESSION_LIMIT=4
uint32 STATUS_END_OF_SESSION_IDLE=5
uint32 STATUS_END_OF_SESSION_SHUTDOWN=6
uint32 STATUS_MODEL_ERROR=7
uint32 STATUS_SESSION_RESET_FAILOVER=8
uint32 STATUS_END_OF_SESSION_MOVED=9

string stream_id
uint64 seq
int64 source_stamp_ns
uint64 episode_id
uint32 status
string status_detail
uint32 dropped_queue_full
uint32 dropped_duplicate
uint32 dropped_shutdown
uint64 seq_gap
uint64 frame_index
int32 action_label
string action_name
float32 confidence
float32[] action_probs
int32 clip_label
float32 clip_confidence
int32[] point_labels
float32[] labelled_xyz
float32[] feature
uint32 points_in
uint32 points_invalid
LatencyBreakdown latency
string served_by
bool stepped
