# Replies to a BatchRequest with the same request_id, in chunks 0, 1, ...; the
# last has final_chunk true. status is BatchStatus (uint32).
uint32 BATCH_OK=0
uint32 BATCH_INVALID_REQUEST=1
uint32 BATCH_NOT_FOUND=2
uint32 BATCH_BUSY=3
uint32 BATCH_MODEL_ERROR=4
uint32 BATCH_NO_OFFLINE_MODEL=5

string request_id
string client_id
uint32 status
string status_detail
BatchFrameLabel[] frames
int32 clip_label
string clip_name
float32 clip_confidence
float32[] clip_probs
uint64 compute_ns
uint32 chunk
bool final_chunk
uint64 frames_done
uint64 frames_total
