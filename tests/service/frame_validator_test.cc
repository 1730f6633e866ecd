#include "service/frame_validator.h"

#include <gtest/gtest.h>

#include <limits>
#include <vector>

namespace pn4d::service {
namespace {

const FrameLimits kLimits{/*max_points=*/100, /*max_stream_id_length=*/8};

TEST(FrameValidator, StreamIds) {
  EXPECT_TRUE(ValidateStreamId("robot-1", kLimits).ok());
  EXPECT_FALSE(ValidateStreamId("", kLimits).ok());
  const Status longer = ValidateStreamId("robot-123", kLimits);
  EXPECT_FALSE(longer.ok());
  EXPECT_NE(longer.message().find("at most 8"), std::string::npos);
  const Status control = ValidateStreamId(std::string("ro\nb", 4), kLimits);
  EXPECT_FALSE(control.ok());
  EXPECT_NE(control.message().find("0x0a"), std::string::npos) << control.message();
}

TEST(FrameValidator, PointCounts) {
  std::vector<float> xyz(3 * 100, 1.0f);
  EXPECT_TRUE(ValidatePoints(xyz.data(), xyz.size(), kLimits).ok());
  EXPECT_FALSE(ValidatePoints(xyz.data(), 0, kLimits).ok());  // empty frame
  EXPECT_FALSE(ValidatePoints(xyz.data(), 7, kLimits).ok());  // not a multiple of 3
  xyz.resize(3 * 101, 1.0f);
  const Status st = ValidatePoints(xyz.data(), xyz.size(), kLimits);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("101 points"), std::string::npos);
}

TEST(FrameValidator, NeedsOneFinitePoint) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  std::vector<float> xyz = {nan, 0, 0, 0, inf, 0, 0, 0, -inf};
  EXPECT_FALSE(ValidatePoints(xyz.data(), xyz.size(), kLimits).ok());
  xyz.insert(xyz.end(), {1, 2, 3});
  EXPECT_TRUE(ValidatePoints(xyz.data(), xyz.size(), kLimits).ok());
}

}  // namespace
}  // namespace pn4d::service
