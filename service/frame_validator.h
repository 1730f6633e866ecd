// Checks that apply to every input frame before it may enter a stream's
// queue, whatever its wire form: the stream id, the point count against the
// configured maximum, and that at least one point is finite. Pure functions,
// safe from any thread.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

#include "common/status.h"

namespace pn4d::service {

struct FrameLimits {
  int max_points = 200000;
  int max_stream_id_length = 128;
  int max_point_step = 64;  // PointCloud2 bytes per point (docs/design/hostile-input.md)
};

// Every byte of `text` printable ASCII (0x20..0x7e); else an error that
// names `what` and the first byte that is not.
Status ValidatePrintableAscii(std::string_view text, const std::string& what);

// Non-empty, at most max_stream_id_length bytes, printable ASCII (it names a
// DDS instance, log lines and telemetry rows).
Status ValidateStreamId(const std::string& stream_id, const FrameLimits& limits);

// `floats` values of xyz: a multiple of 3, 1..max_points points, and at
// least one point with three finite coordinates.
Status ValidatePoints(const float* xyz, size_t floats, const FrameLimits& limits);

}  // namespace pn4d::service
