# Offline batch request (idl/pn4d_batch.idl): frames inline, or when frames is
# empty, seq range [first_seq, last_seq] of stream_id's retained history; or,
# with source BATCH_SOURCE_STORE, a range of any length of stream_id in the
# service's recording store, by seq or by source stamp.
uint32 BATCH_SOURCE_REQUEST=0
uint32 BATCH_SOURCE_STORE=1
uint32 BATCH_RANGE_SEQ=0
uint32 BATCH_RANGE_STAMP=1

string request_id
string client_id
BatchFrame[] frames
string stream_id
uint64 first_seq
uint64 last_seq
bool want_point_labels
uint32 source
uint32 range
int64 first_stamp_ns
int64 last_stamp_ns
uint32 chunk_frames
