// PointCloud2 decoding against clouds laid out byte by byte here, the way
// ROS 2 drivers lay them out: the reference is the xyz the cloud was built
// from.
#include "service/pointcloud2_decoder.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

namespace pn4d::service {
namespace {

using Cloud = sensor_msgs::msg::dds_::PointCloud2_;

struct FieldSpec {
  std::string name;
  uint32_t offset;
  uint8_t datatype;
};

void PutBytes(std::vector<uint8_t>* data, size_t at, const void* src, size_t n, bool big) {
  const auto* b = static_cast<const uint8_t*>(src);
  for (size_t i = 0; i < n; ++i) (*data)[at + i] = big ? b[n - 1 - i] : b[i];
}

// Builds a cloud of `xyz` (width*height points, row-major) with the given
// fields; fields other than x/y/z get a recognisable filler value.
Cloud MakeCloud(const std::vector<float>& xyz, uint32_t width, uint32_t height,
                const std::vector<FieldSpec>& fields, uint32_t point_step, uint32_t row_pad,
                bool big_endian) {
  Cloud c;
  c.header().frame_id("lidar");
  c.width(width);
  c.height(height);
  c.point_step(point_step);
  c.row_step(width * point_step + row_pad);
  c.is_bigendian(big_endian);
  for (const FieldSpec& f : fields) {
    sensor_msgs::msg::dds_::PointField_ pf;
    pf.name(f.name);
    pf.offset(f.offset);
    pf.datatype(f.datatype);
    pf.count(1);
    c.fields().push_back(pf);
  }
  std::vector<uint8_t> data(static_cast<size_t>(c.row_step()) * height, 0xAB);
  for (uint32_t r = 0; r < height; ++r) {
    for (uint32_t col = 0; col < width; ++col) {
      const size_t i = static_cast<size_t>(r) * width + col;
      const size_t base = static_cast<size_t>(r) * c.row_step() + col * point_step;
      for (const FieldSpec& f : fields) {
        if (f.name == "x" || f.name == "y" || f.name == "z") {
          const float v = xyz[3 * i + (f.name[0] - 'x')];
          PutBytes(&data, base + f.offset, &v, 4, big_endian);
        } else if (f.datatype == kFloat32) {
          const float v = 7.5f;
          PutBytes(&data, base + f.offset, &v, 4, big_endian);
        } else if (f.datatype == kUint16) {
          const uint16_t v = static_cast<uint16_t>(r);
          PutBytes(&data, base + f.offset, &v, 2, big_endian);
        } else if (f.datatype == kFloat64) {
          const double v = 0.125 * static_cast<double>(i);
          PutBytes(&data, base + f.offset, &v, 8, big_endian);
        }
      }
    }
  }
  c.data(std::move(data));
  return c;
}

std::vector<float> Points(int n) {
  std::vector<float> xyz(3 * n);
  for (int i = 0; i < 3 * n; ++i) xyz[i] = 0.01f * static_cast<float>(i) - 1.3f;
  return xyz;
}

void ExpectSame(const std::vector<float>& want, const std::vector<float>& got) {
  ASSERT_EQ(want.size(), got.size());
  for (size_t i = 0; i < want.size(); ++i) {
    if (std::isnan(want[i])) {
      EXPECT_TRUE(std::isnan(got[i])) << i;
    } else {
      EXPECT_EQ(want[i], got[i]) << i;  // a decode is a copy: bit-exact
    }
  }
}

const std::vector<FieldSpec> kPacked = {{"x", 0, kFloat32}, {"y", 4, kFloat32}, {"z", 8, kFloat32}};

TEST(PointCloud2Decoder, PackedXyz) {
  const auto xyz = Points(10);
  std::vector<float> out;
  ASSERT_TRUE(DecodePointCloud2(MakeCloud(xyz, 10, 1, kPacked, 12, 0, false), 1000, &out).ok());
  ExpectSame(xyz, out);
}

TEST(PointCloud2Decoder, PaddingAndExtraFieldsAtAnyOffset) {
  // A Velodyne/Ouster-like layout: intensity first, xyz after, a uint16 ring,
  // a float64 time, and padding to 40 bytes.
  const std::vector<FieldSpec> fields = {{"intensity", 0, kFloat32}, {"x", 4, kFloat32},
                                         {"y", 8, kFloat32},         {"z", 12, kFloat32},
                                         {"ring", 16, kUint16},      {"time", 24, kFloat64}};
  const auto xyz = Points(33);
  std::vector<float> out;
  const Status st = DecodePointCloud2(MakeCloud(xyz, 33, 1, fields, 40, 0, false), 1000, &out);
  ASSERT_TRUE(st.ok()) << st.ToString();
  ExpectSame(xyz, out);
}

TEST(PointCloud2Decoder, BigEndianData) {
  const auto xyz = Points(17);
  std::vector<float> out;
  ASSERT_TRUE(DecodePointCloud2(MakeCloud(xyz, 17, 1, kPacked, 16, 0, true), 1000, &out).ok());
  ExpectSame(xyz, out);
}

TEST(PointCloud2Decoder, OrganisedCloudWithRowPaddingAndNaNReturns) {
  auto xyz = Points(4 * 6);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int i : {1, 7, 8, 23}) xyz[3 * i] = xyz[3 * i + 1] = xyz[3 * i + 2] = nan;
  std::vector<float> out;
  const Status st = DecodePointCloud2(MakeCloud(xyz, 6, 4, kPacked, 16, 8, false), 1000, &out);
  ASSERT_TRUE(st.ok()) << st.ToString();
  ExpectSame(xyz, out);  // NaN kept in place: the engine drops and counts them
}

TEST(PointCloud2Decoder, LargeLidarFrame) {
  const auto xyz = Points(128 * 1024);
  std::vector<float> out;
  ASSERT_TRUE(
      DecodePointCloud2(MakeCloud(xyz, 1024, 128, kPacked, 16, 0, false), 200000, &out).ok());
  ExpectSame(xyz, out);
}

Status Decode(const Cloud& c, int max_points = 1000) {
  std::vector<float> out;
  return DecodePointCloud2(c, max_points, &out);
}

TEST(PointCloud2Decoder, RefusesMissingField) {
  const Cloud c =
      MakeCloud(Points(4), 4, 1, {{"x", 0, kFloat32}, {"y", 4, kFloat32}}, 12, 0, false);
  const Status st = Decode(c);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("no field 'z'"), std::string::npos) << st.message();
}

TEST(PointCloud2Decoder, RefusesNonFloat32Coordinates) {
  const Cloud c = MakeCloud(
      Points(4), 4, 1, {{"x", 0, kFloat64}, {"y", 8, kFloat32}, {"z", 12, kFloat32}}, 16, 0, false);
  const Status st = Decode(c);
  EXPECT_EQ(st.code(), Status::Code::kUnsupported);
  EXPECT_NE(st.message().find("FLOAT64"), std::string::npos) << st.message();
}

TEST(PointCloud2Decoder, RefusesPointStepSmallerThanFields) {
  Cloud c = MakeCloud(Points(4), 4, 1, kPacked, 12, 0, false);
  c.point_step(8);  // z at offset 8 no longer fits
  c.row_step(32);
  c.data().resize(32);
  const Status st = Decode(c);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("point_step"), std::string::npos) << st.message();
}

TEST(PointCloud2Decoder, RefusesDataLengthMismatch) {
  Cloud c = MakeCloud(Points(4), 4, 1, kPacked, 12, 0, false);
  c.data().pop_back();
  const Status st = Decode(c);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("row_step"), std::string::npos) << st.message();
}

TEST(PointCloud2Decoder, RefusesRowStepShorterThanARow) {
  Cloud c = MakeCloud(Points(4), 4, 1, kPacked, 12, 0, false);
  c.row_step(40);
  c.data().resize(40);
  EXPECT_FALSE(Decode(c).ok());
}

TEST(PointCloud2Decoder, RefusesWidthTimesHeightOverflowWithoutReading) {
  Cloud c = MakeCloud(Points(1), 1, 1, kPacked, 12, 0, false);
  c.width(0x80000000u);
  c.height(0x80000000u);  // 2^62 points; in 32 bits this would wrap to 0
  c.row_step(0xFFFFFFF0u);
  const Status st = Decode(c, 200000);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("at most 200000"), std::string::npos) << st.message();
}

TEST(PointCloud2Decoder, RefusesMorePointsThanConfigured) {
  const Status st = Decode(MakeCloud(Points(20), 20, 1, kPacked, 12, 0, false), 10);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("max_points"), std::string::npos);
}

TEST(PointCloud2Decoder, RefusesEmptyCloud) {
  Cloud c = MakeCloud({}, 0, 1, kPacked, 12, 0, false);
  const Status st = Decode(c);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("empty"), std::string::npos);
}

}  // namespace
}  // namespace pn4d::service
