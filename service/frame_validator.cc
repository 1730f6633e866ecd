#include "service/frame_validator.h"

#include <cmath>
#include <cstdio>

namespace pn4d::service {

Status ValidateStreamId(const std::string& id, const FrameLimits& limits) {
  if (id.empty()) return Status::InvalidArgument("stream id is empty");
  if (id.size() > static_cast<size_t>(limits.max_stream_id_length)) {
    return Status::InvalidArgument("stream id has " + std::to_string(id.size()) +
                                   " bytes, expected at most " +
                                   std::to_string(limits.max_stream_id_length));
  }
  return ValidatePrintableAscii(id, "stream id");
}

Status ValidatePrintableAscii(std::string_view text, const std::string& what) {
  for (size_t i = 0; i < text.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    if (c < 0x20 || c > 0x7e) {
      char hex[8];
      std::snprintf(hex, sizeof(hex), "0x%02x", c);
      return Status::InvalidArgument(what + " byte " + std::to_string(i) + " is " + hex +
                                     ", expected printable ASCII");
    }
  }
  return Status::Ok();
}

Status ValidatePoints(const float* xyz, size_t floats, const FrameLimits& limits) {
  if (floats % 3 != 0) {
    return Status::InvalidArgument("xyz has " + std::to_string(floats) +
                                   " floats, expected a multiple of 3");
  }
  const size_t n = floats / 3;
  if (n == 0) return Status::InvalidArgument("frame has no point, expected at least 1");
  if (n > static_cast<size_t>(limits.max_points)) {
    return Status::InvalidArgument("frame has " + std::to_string(n) + " points, expected at most " +
                                   std::to_string(limits.max_points) + " (pipeline.max_points)");
  }
  for (size_t i = 0; i < n; ++i) {
    if (std::isfinite(xyz[3 * i]) && std::isfinite(xyz[3 * i + 1]) &&
        std::isfinite(xyz[3 * i + 2])) {
      return Status::Ok();
    }
  }
  return Status::InvalidArgument("all " + std::to_string(n) +
                                 " points have a NaN or Inf coordinate, expected at least one "
                                 "finite point");
}

}  // namespace pn4d::service
