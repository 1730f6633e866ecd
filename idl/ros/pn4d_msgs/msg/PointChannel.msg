# An extra per-point channel of a PointFrame (same layout as pn4d::msg::PointChannel).
string name
float32[] values
