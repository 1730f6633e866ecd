// The input types' sample bounds (service/sample_bounds.h): the largest
// valid sample of each type fits its bound, a larger one is refused before
// decoding with its head read, and a payload Fast CDR cannot decode is
// refused instead of throwing. Also the regression tests of what the
// fuzzers found (docs/design/hostile-input.md).
#include "service/sample_bounds.h"

#include <fastcdr/exceptions/Exception.h>
#include <gtest/gtest.h>

#include <atomic>
#include <string>
#include <thread>
#include <vector>

#include "pn4d_labelsPubSubTypes.h"
#include "service/batch_validator.h"
#include "service/frame_from_wire.h"
#include "wire/key_locked_type.h"

namespace pn4d::service {
namespace {

using eprosima::fastrtps::rtps::SerializedPayload_t;
using Cloud = sensor_msgs::msg::dds_::PointCloud2_;

template <typename Type, typename Sample>
std::vector<uint8_t> Serialise(Sample sample) {
  Type type;
  SerializedPayload_t payload(type.getSerializedSizeProvider(&sample)());
  EXPECT_TRUE(type.serialize(&sample, &payload));
  return std::vector<uint8_t>(payload.data, payload.data + payload.length);
}

void ToPayload(const std::vector<uint8_t>& bytes, SerializedPayload_t* payload) {
  payload->reserve(static_cast<uint32_t>(bytes.size()));
  std::memcpy(payload->data, bytes.data(), bytes.size());
  payload->length = static_cast<uint32_t>(bytes.size());
}

FrameLimits Limits() {
  FrameLimits l;
  l.max_points = 1000;
  l.max_stream_id_length = 32;
  l.max_point_step = 48;
  return l;
}

// The largest frame the limits allow: the longest id, max_points points and
// the most channels, each with the longest name and a value per point.
msg::PointFrame LargestFrame(const FrameLimits& l) {
  msg::PointFrame f;
  f.stream_id(std::string(static_cast<size_t>(l.max_stream_id_length), 'r'));
  f.seq(9);
  f.source_stamp_ns(-5);
  f.episode_id(2);
  f.xyz().assign(static_cast<size_t>(l.max_points) * 3, 0.5f);
  for (int c = 0; c < kMaxPointChannels; ++c) {
    msg::PointChannel ch;
    ch.name(std::string(kMaxChannelNameBytes, 'c'));
    ch.values().assign(static_cast<size_t>(l.max_points), 1.0f);
    f.channels().push_back(ch);
  }
  f.want_point_labels(true);
  return f;
}

TEST(SampleBounds, TheLargestValidFrameFitsAndDecodes) {
  const FrameLimits l = Limits();
  BoundedPointFrameType type(PointFrameSampleBound(l));
  const std::vector<uint8_t> bytes = Serialise<msg::PointFramePubSubType>(LargestFrame(l));
  EXPECT_LE(bytes.size(), PointFrameSampleBound(l));
  SerializedPayload_t payload;
  ToPayload(bytes, &payload);
  msg::PointFrame got;
  ASSERT_TRUE(type.deserialize(&payload, &got));
  EXPECT_EQ(TakeRefusedSample().bytes, 0u);
  EXPECT_EQ(got.xyz().size(), 3000u);
  EXPECT_EQ(got.channels().size(), static_cast<size_t>(kMaxPointChannels));
}

TEST(SampleBounds, AnOversizedFrameIsRefusedBeforeDecodingWithItsHeadRead) {
  const FrameLimits l = Limits();
  msg::PointFrame f = LargestFrame(l);
  f.stream_id("robot-7");
  f.xyz().resize(f.xyz().size() + 3 * 4000, 1.0f);
  BoundedPointFrameType type(PointFrameSampleBound(l));
  SerializedPayload_t payload;
  ToPayload(Serialise<msg::PointFramePubSubType>(f), &payload);
  msg::PointFrame got;
  ASSERT_TRUE(type.deserialize(&payload, &got));
  const RefusedSample o = TakeRefusedSample();
  EXPECT_EQ(o.bytes, payload.length);
  EXPECT_EQ(o.bound, PointFrameSampleBound(l));
  EXPECT_EQ(TakeRefusedSample().bytes, 0u) << "reading it clears it";
  EXPECT_EQ(got.stream_id(), "robot-7");
  EXPECT_EQ(got.seq(), 9u);
  EXPECT_EQ(got.source_stamp_ns(), -5);
  EXPECT_EQ(got.episode_id(), 2u);
  EXPECT_TRUE(got.xyz().empty());
  EXPECT_TRUE(got.channels().empty());
  const Status st = OversizedStatus(o, "PointFrame", "pipeline.max_points");
  EXPECT_NE(st.message().find(std::to_string(o.bytes) + " bytes refused before decoding"),
            std::string::npos)
      << st.message();
  EXPECT_NE(st.message().find("pipeline.max_points"), std::string::npos);
}

TEST(SampleBounds, AnRefusedSampleWithAHugeIdLeavesTheIdUnread) {
  const FrameLimits l = Limits();
  msg::PointFrame f;
  f.stream_id(std::string(100000, 'x'));
  BoundedPointFrameType type(PointFrameSampleBound(l));
  SerializedPayload_t payload;
  ToPayload(Serialise<msg::PointFramePubSubType>(f), &payload);
  msg::PointFrame got;
  ASSERT_TRUE(type.deserialize(&payload, &got));
  EXPECT_GT(TakeRefusedSample().bytes, 0u);
  EXPECT_TRUE(got.stream_id().empty());
}

// Found by reading Fast CDR with the fuzzers' first crash in mind: a
// boolean byte other than 0 or 1, or an unknown encapsulation kind, makes
// Fast CDR throw BadParamException, which the generated deserialize does
// not catch; in pn4d-serve it would unwind through Fast DDS's take.
TEST(SampleBounds, UndecodablePayloadsAreRefusedNotThrown) {
  msg::PointFrame f;
  f.stream_id("robot");
  f.xyz({1, 2, 3});
  const std::vector<uint8_t> good = Serialise<msg::PointFramePubSubType>(f);
  std::vector<uint8_t> bad_bool = good;
  bad_bool[bad_bool.size() - 2] = 7;
  std::vector<uint8_t> bad_encapsulation = good;
  bad_encapsulation[1] = 0x07;
  const std::vector<uint8_t> truncated(good.begin(), good.begin() + 12);

  msg::PointFramePubSubType generated;
  SerializedPayload_t payload;
  msg::PointFrame got;
  ToPayload(bad_bool, &payload);
  EXPECT_THROW(generated.deserialize(&payload, &got), eprosima::fastcdr::exception::Exception)
      << "the generated type support now catches it: the guard may be simplified";

  BoundedPointFrameType bounded(PointFrameSampleBound(Limits()));
  const uint64_t before = MalformedSamples();
  for (const auto& bytes : {bad_bool, bad_encapsulation, truncated}) {
    ToPayload(bytes, &payload);
    EXPECT_FALSE(bounded.deserialize(&payload, &got));
    const RefusedSample refused = TakeRefusedSample();
    EXPECT_TRUE(refused.malformed);
    EXPECT_FALSE(refused.oversized());
    EXPECT_TRUE(got.stream_id().empty() && got.xyz().empty()) << "left empty";
  }
  EXPECT_EQ(MalformedSamples(), before + 3);
  ToPayload(good, &payload);
  EXPECT_TRUE(bounded.deserialize(&payload, &got));
  EXPECT_EQ(got.xyz().size(), 3u);
}

// Found by the overload soak (scripts/soak.sh): Fast DDS 2.9 deserialises a
// PointFrame that came without a key hash twice, once into a scratch sample
// for getKey and once at the take, and telemetry counted every malformed
// frame twice.
TEST(SampleBounds, AMalformedFrameCountsOnceThoughFastDdsDecodesItForItsKey) {
  msg::PointFrame f;
  f.stream_id("robot");
  f.xyz({1, 2, 3});
  std::vector<uint8_t> bad_bool = Serialise<msg::PointFramePubSubType>(f);
  bad_bool[bad_bool.size() - 2] = 7;
  BoundedPointFrameType bounded(PointFrameSampleBound(Limits()));
  SerializedPayload_t payload;
  ToPayload(bad_bool, &payload);
  const uint64_t before = MalformedSamples();
  msg::PointFrame key_scratch;
  msg::PointFrame got;
  EXPECT_FALSE(bounded.deserialize(&payload, &key_scratch));
  eprosima::fastrtps::rtps::InstanceHandle_t handle;
  bounded.getKey(&key_scratch, &handle, false);
  EXPECT_FALSE(bounded.deserialize(&payload, &got));
  EXPECT_TRUE(TakeRefusedSample().malformed);
  EXPECT_EQ(MalformedSamples(), before + 1);
  // getKey on a sample that decoded takes nothing back.
  f.stream_id("other");
  ToPayload(Serialise<msg::PointFramePubSubType>(f), &payload);
  EXPECT_TRUE(bounded.deserialize(&payload, &got));
  bounded.getKey(&got, &handle, false);
  EXPECT_EQ(MalformedSamples(), before + 1);
}

// Fast DDS drops a sample whose deserialisation failed and goes on to the
// next in the same take: that one must not inherit the refusal (the take
// loop would skip a valid frame).
TEST(SampleBounds, ADecodedSampleClearsTheRefusalOfTheOneBefore) {
  msg::PointFrame f;
  f.stream_id("robot");
  f.xyz({1, 2, 3});
  const std::vector<uint8_t> good = Serialise<msg::PointFramePubSubType>(f);
  std::vector<uint8_t> bad_encapsulation = good;
  bad_encapsulation[1] = 0x07;
  BoundedPointFrameType bounded(PointFrameSampleBound(Limits()));
  SerializedPayload_t payload;
  msg::PointFrame got;
  ToPayload(bad_encapsulation, &payload);
  EXPECT_FALSE(bounded.deserialize(&payload, &got));
  ToPayload(good, &payload);
  EXPECT_TRUE(bounded.deserialize(&payload, &got));
  const RefusedSample refused = TakeRefusedSample();
  EXPECT_FALSE(refused.malformed);
  EXPECT_FALSE(refused.oversized());
}

// Found by TSan: Fast DDS calls getKey from every writing thread (the
// service's workers all publish labels), and the generated getKey uses
// member buffers. Two threads' keys must each be their own.
TEST(SampleBounds, KeysComputedOnTwoThreadsAtOnceAreEachTheirOwn) {
  wire::KeyLockedType<msg::FrameLabelsPubSubType> type;
  msg::FrameLabels a;
  a.stream_id(std::string(200, 'a'));
  msg::FrameLabels b;
  b.stream_id(std::string(200, 'b'));
  eprosima::fastrtps::rtps::InstanceHandle_t want_a, want_b;
  type.getKey(&a, &want_a, false);
  type.getKey(&b, &want_b, false);
  ASSERT_NE(want_a, want_b);
  std::atomic<int> wrong{0};
  auto run = [&](msg::FrameLabels* l, const eprosima::fastrtps::rtps::InstanceHandle_t& want) {
    for (int i = 0; i < 20000; ++i) {
      eprosima::fastrtps::rtps::InstanceHandle_t got;
      type.getKey(l, &got, false);
      if (got != want) wrong.fetch_add(1);
    }
  };
  std::thread ta(run, &a, want_a);
  std::thread tb(run, &b, want_b);
  ta.join();
  tb.join();
  EXPECT_EQ(wrong.load(), 0);
}

Cloud LargestCloud(const FrameLimits& l) {
  Cloud c;
  c.header().frame_id(std::string(kMaxFrameIdBytes, 'f'));
  c.header().stamp().sec(17);
  c.header().stamp().nanosec(5);
  c.width(static_cast<uint32_t>(l.max_points));
  c.height(1);
  c.point_step(static_cast<uint32_t>(l.max_point_step));
  c.row_step(c.point_step() * c.width());
  for (int k = 0; k < kMaxPointFields; ++k) {
    sensor_msgs::msg::dds_::PointField_ f;
    f.name(k < 3 ? std::string(1, static_cast<char>('x' + k))
                 : std::string(kMaxFieldNameBytes, 'n'));
    f.offset(static_cast<uint32_t>(4 * std::min(k, 3)));
    f.datatype(7);
    f.count(1);
    c.fields().push_back(f);
  }
  c.data().assign(static_cast<size_t>(c.row_step()), 0);
  return c;
}

TEST(SampleBounds, TheLargestValidCloudFitsAndAnOversizedOneKeepsItsHeader) {
  const FrameLimits l = Limits();
  BoundedPointCloud2Type type(PointCloud2SampleBound(l));
  SerializedPayload_t payload;
  ToPayload(Serialise<sensor_msgs::msg::dds_::PointCloud2_PubSubType>(LargestCloud(l)), &payload);
  Cloud got;
  ASSERT_TRUE(type.deserialize(&payload, &got));
  EXPECT_EQ(TakeRefusedSample().bytes, 0u);
  FramePtr frame;
  EXPECT_TRUE(FrameFromPointCloud2(got, "lidar", l, SampleArrival::Now(), &frame).ok());

  // Over by more than the bound's slack (alignment padding and 64 bytes).
  Cloud over = LargestCloud(l);
  over.width(over.width() + 16);
  over.row_step(over.point_step() * over.width());
  over.data().resize(over.row_step());
  ToPayload(Serialise<sensor_msgs::msg::dds_::PointCloud2_PubSubType>(over), &payload);
  ASSERT_TRUE(type.deserialize(&payload, &got));
  EXPECT_GT(TakeRefusedSample().bytes, 0u);
  EXPECT_EQ(got.header().frame_id(), std::string(kMaxFrameIdBytes, 'f'));
  EXPECT_EQ(got.header().stamp().sec(), 17);
  EXPECT_TRUE(got.data().empty());
}

TEST(SampleBounds, APointStepOverTheLimitIsRefusedNamingTheField) {
  FrameLimits l = Limits();
  Cloud c = LargestCloud(l);
  l.max_point_step = 32;
  FramePtr frame;
  const Status st = FrameFromPointCloud2(c, "lidar", l, SampleArrival::Now(), &frame);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("pipeline.max_point_step"), std::string::npos) << st.message();
}

BatchLimits Batch() {
  BatchLimits b;
  b.frame = Limits();
  b.max_frames = 8;
  b.max_total_points = 3000;
  return b;
}

msg::BatchRequest Request(int frames, int points_each) {
  msg::BatchRequest r;
  r.request_id(std::string(kMaxBatchIdBytes, 'q'));
  r.client_id(std::string(kMaxBatchIdBytes, 'c'));
  for (int i = 0; i < frames; ++i) {
    msg::BatchFrame f;
    f.seq(static_cast<uint64_t>(i));
    f.xyz().assign(static_cast<size_t>(points_each) * 3, 0.25f);
    r.frames().push_back(f);
  }
  return r;
}

TEST(SampleBounds, TheLargestValidBatchRequestFitsAndAnOversizedOneKeepsItsIds) {
  const BatchLimits b = Batch();
  BoundedBatchRequestType type(BatchRequestSampleBound(b));
  // 8 frames, 3000 points in all (the last frames shorter).
  msg::BatchRequest largest = Request(8, 375);
  SerializedPayload_t payload;
  ToPayload(Serialise<msg::BatchRequestPubSubType>(largest), &payload);
  msg::BatchRequest got;
  ASSERT_TRUE(type.deserialize(&payload, &got));
  EXPECT_EQ(TakeRefusedSample().bytes, 0u);
  EXPECT_TRUE(ValidateBatchRequest(got, b).ok()) << ValidateBatchRequest(got, b).ToString();

  msg::BatchRequest over = Request(8, 500);
  over.request_id("r1");
  over.client_id("op");
  ToPayload(Serialise<msg::BatchRequestPubSubType>(over), &payload);
  ASSERT_TRUE(type.deserialize(&payload, &got));
  EXPECT_GT(TakeRefusedSample().bytes, 0u);
  EXPECT_EQ(got.request_id(), "r1");
  EXPECT_EQ(got.client_id(), "op");
  EXPECT_TRUE(got.frames().empty());
}

TEST(ValidateBatchRequest, TotalPointsAndIdsAreBounded) {
  const BatchLimits b = Batch();
  Status st = ValidateBatchRequest(Request(4, 900), b);  // 3600 points > 3000
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("3600 points in all"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("batch.max_total_points"), std::string::npos);

  msg::BatchRequest r = Request(1, 10);
  r.client_id(std::string(kMaxBatchIdBytes + 1, 'c'));
  st = ValidateBatchRequest(r, b);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("client_id has 257 bytes"), std::string::npos) << st.message();

  r = Request(0, 0);
  r.request_id("range");
  r.stream_id("bad\x01id");
  r.first_seq(1);
  r.last_seq(2);
  st = ValidateBatchRequest(r, b);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("printable ASCII"), std::string::npos) << st.message();
}

TEST(SampleBounds, BoundsGrowWithTheLimitsAndSaturate) {
  FrameLimits small = Limits();
  FrameLimits large = small;
  large.max_points = 200000;
  EXPECT_LT(PointFrameSampleBound(small), PointFrameSampleBound(large));
  EXPECT_LT(PointCloud2SampleBound(small), PointCloud2SampleBound(large));
  // A LiDAR-size default config: 200k points, a 2.4 MB xyz sequence.
  EXPECT_GT(PointFrameSampleBound(large), 200000u * 12);
  FrameLimits huge = large;
  huge.max_points = 10'000'000;
  huge.max_point_step = 4096;
  EXPECT_EQ(PointCloud2SampleBound(huge), std::numeric_limits<uint32_t>::max());
}

}  // namespace
}  // namespace pn4d::service
