# Offline batch request (idl/pn4d_batch.idl): frames inline, or when frames is
# empty, seq range [first_seq, last_seq] of stream_id's retained history.
string request_id
string client_id
BatchFrame[] frames
string stream_id
uint64 first_seq
uint64 last_seq
bool want_point_labels
