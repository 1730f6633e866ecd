# One point cloud frame of one stream; DDS key: stream_id. Same CDR layout as
# pn4d::msg::PointFrame (idl/pn4d_frames.idl).
string stream_id
uint64 seq
int64 source_stamp_ns
uint64 episode_id
float32[] xyz
PointChannel[] channels
bool want_point_labels
bool want_feature
