// pn4d-fuzz-seeds OUT_DIR: writes a seed corpus for each binary-input
// harness into OUT_DIR/<harness>/, made by the same writers the service,
// the clients and the tests use (the text-format harnesses take the
// checked-in configs as seeds; scripts/fuzz.sh copies them). Seeds are
// small on purpose: libFuzzer's inputs grow from the largest seed.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "datasets/hoi4d_h5.h"
#include "datasets/recording.h"
#include "engine/model_config.h"
#include "engine/model_file.h"
#include "engine/random_model.h"
#include "pn4d_batchPubSubTypes.h"
#include "pn4d_framesPubSubTypes.h"
#include "sensor_msgs_pointcloud2PubSubTypes.h"

namespace {

namespace fs = std::filesystem;
using Cloud = sensor_msgs::msg::dds_::PointCloud2_;

void WriteBytes(const fs::path& path, const void* data, size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
  if (!out) {
    std::fprintf(stderr, "pn4d-fuzz-seeds: cannot write %s\n", path.c_str());
    std::exit(1);
  }
}

template <typename Type, typename Sample>
void WriteSample(const fs::path& path, Sample sample) {
  Type type;
  eprosima::fastrtps::rtps::SerializedPayload_t payload(type.getSerializedSizeProvider(&sample)());
  if (!type.serialize(&sample, &payload)) {
    std::fprintf(stderr, "pn4d-fuzz-seeds: cannot serialise %s\n", path.c_str());
    std::exit(1);
  }
  WriteBytes(path, payload.data, payload.length);
}

std::vector<float> Points(int n, float scale) {
  std::vector<float> xyz(static_cast<size_t>(n) * 3);
  for (size_t i = 0; i < xyz.size(); ++i) xyz[i] = scale * std::sin(0.7f * static_cast<float>(i));
  return xyz;
}

void PutFloat(std::vector<uint8_t>* data, size_t at, float v, bool big_endian) {
  uint32_t bits;
  std::memcpy(&bits, &v, 4);
  if (big_endian) bits = __builtin_bswap32(bits);
  std::memcpy(data->data() + at, &bits, 4);
}

// xyz float32 at offsets 0, 4, 8 of each point_step-byte point, and an
// intensity field after them when there is room; rows padded by row_pad.
Cloud MakeCloud(uint32_t width, uint32_t height, uint32_t point_step, uint32_t row_pad,
                bool big_endian, bool with_nan) {
  Cloud c;
  c.header().frame_id("lidar_front");
  c.header().stamp().sec(1700000000);
  c.width(width);
  c.height(height);
  c.point_step(point_step);
  c.row_step(width * point_step + row_pad);
  c.is_bigendian(big_endian);
  c.is_dense(!with_nan);
  const char* names[] = {"x", "y", "z", "intensity"};
  for (uint32_t k = 0; k < 4 && (k + 1) * 4 <= point_step; ++k) {
    sensor_msgs::msg::dds_::PointField_ f;
    f.name(names[k]);
    f.offset(4 * k);
    f.datatype(7);
    f.count(1);
    c.fields().push_back(f);
  }
  c.data().assign(static_cast<size_t>(c.row_step()) * height, 0);
  for (uint32_t r = 0; r < height; ++r) {
    for (uint32_t i = 0; i < width; ++i) {
      const size_t base = static_cast<size_t>(r) * c.row_step() + i * point_step;
      for (uint32_t k = 0; k < 3; ++k) {
        const bool nan = with_nan && i % 3 == 1;
        PutFloat(&c.data(), base + 4 * k, nan ? NAN : 0.1f * (i + k + r), big_endian);
      }
    }
  }
  return c;
}

pn4d::msg::PointFrame MakeFrame(const std::string& id, uint64_t seq, int points, bool channel) {
  pn4d::msg::PointFrame f;
  f.stream_id(id);
  f.seq(seq);
  f.source_stamp_ns(1700000000000000000 + static_cast<int64_t>(seq));
  f.episode_id(3);
  f.xyz(Points(points, 1.5f));
  if (channel) {
    pn4d::msg::PointChannel c;
    c.name("intensity");
    c.values(std::vector<float>(static_cast<size_t>(points), 0.5f));
    f.channels().push_back(c);
  }
  f.want_point_labels(seq % 2 == 0);
  return f;
}

void DdsSeeds(const fs::path& out) {
  fs::create_directories(out / "fuzz_pointcloud2");
  using CloudType = sensor_msgs::msg::dds_::PointCloud2_PubSubType;
  WriteSample<CloudType>(out / "fuzz_pointcloud2" / "xyz", MakeCloud(16, 1, 12, 0, false, false));
  WriteSample<CloudType>(out / "fuzz_pointcloud2" / "padded_rows",
                         MakeCloud(4, 2, 20, 8, false, false));
  WriteSample<CloudType>(out / "fuzz_pointcloud2" / "big_endian",
                         MakeCloud(8, 1, 16, 0, true, false));
  WriteSample<CloudType>(out / "fuzz_pointcloud2" / "organised_nan",
                         MakeCloud(3, 3, 16, 0, false, true));

  fs::create_directories(out / "fuzz_point_frame");
  using FrameType = pn4d::msg::PointFramePubSubType;
  WriteSample<FrameType>(out / "fuzz_point_frame" / "plain", MakeFrame("robot_0", 1, 16, false));
  WriteSample<FrameType>(out / "fuzz_point_frame" / "channel", MakeFrame("robot_1", 2, 8, true));
  pn4d::msg::PointFrame nan = MakeFrame("robot_2", 3, 4, false);
  nan.xyz()[0] = NAN;
  WriteSample<FrameType>(out / "fuzz_point_frame" / "nan", nan);

  fs::create_directories(out / "fuzz_batch_request");
  using BatchType = pn4d::msg::BatchRequestPubSubType;
  pn4d::msg::BatchRequest inline_frames;
  inline_frames.request_id("req-1");
  inline_frames.client_id("operator");
  for (uint64_t s = 0; s < 3; ++s) {
    pn4d::msg::BatchFrame f;
    f.seq(s);
    f.xyz(Points(8, 2.0f));
    inline_frames.frames().push_back(f);
  }
  WriteSample<BatchType>(out / "fuzz_batch_request" / "inline", inline_frames);
  pn4d::msg::BatchRequest range;
  range.request_id("req-2");
  range.client_id("operator");
  range.stream_id("robot_0");
  range.first_seq(10);
  range.last_seq(20);
  range.want_point_labels(true);
  WriteSample<BatchType>(out / "fuzz_batch_request" / "range", range);
}

void Must(const pn4d::Status& st) {
  if (!st.ok()) {
    std::fprintf(stderr, "pn4d-fuzz-seeds: %s\n", st.ToString().c_str());
    std::exit(1);
  }
}

void ModelSeeds(const fs::path& out) {
  fs::create_directories(out / "fuzz_model_file");
  // The smallest model with every part: SA levels, FP, both temporal block
  // kinds, the three heads.
  pn4d::ModelConfig c;
  const std::string text = R"(
    name: "seed" num_points: 16
    sa { npoint: 8 radius: 0.4 nsample: 4 mlp: [4, 8] }
    sa { global: true mlp: [8] }
    fp { mlp: [8] }
    fp { mlp: [4] }
    d_model: 8 layers: "MT"
    mamba { d_state: 2 d_conv: 2 expand: 1 }
    attention { num_heads: 1 head_dim: 4 ffn_dim: 8 window: 2 }
    heads { action_seg_classes: 2 action_rec_classes: 2 sem_seg_classes: 2 sem_seg_hidden: 4 })";
  Must(pn4d::ParseConfigText(text, "seed config", &c));
  for (const bool bidirectional : {false, true}) {
    pn4d::ModelConfig v = c;
    if (bidirectional) v.set_direction(pn4d::proto::DIRECTION_BIDIRECTIONAL);
    pn4d::proto::ModelFile file = pn4d::RandomModelFile(v, 5);
    Must(pn4d::ValidateModelFile(file, nullptr));
    file.set_version(pn4d::kModelFileVersion);
    file.set_end_marker(pn4d::kModelFileEndMarker);
    const std::string bytes = file.SerializeAsString();
    WriteBytes(out / "fuzz_model_file" / (bidirectional ? "offline" : "online"), bytes.data(),
               bytes.size());
  }
}

pn4d::datasets::Episode MakeEpisode(int frames, int points, int64_t id, bool full) {
  pn4d::datasets::Episode e;
  e.id = id;
  for (int t = 0; t < frames; ++t) {
    pn4d::PointCloud cloud(points, 3);
    for (int i = 0; i < points; ++i) {
      for (int k = 0; k < 3; ++k) cloud(i, k) = 0.1f * static_cast<float>(i + k + t);
    }
    e.frames.push_back(cloud);
    e.action_labels.push_back(t % 2);
    if (!full) continue;
    e.point_labels.push_back(std::vector<int>(static_cast<size_t>(points), t % 3));
    pn4d::datasets::LidarFields l;
    l.intensity.assign(static_cast<size_t>(points), 0.25f);
    l.time.assign(static_cast<size_t>(points), 0.001f);
    l.ring.assign(static_cast<size_t>(points), 2);
    e.lidar.push_back(l);
  }
  e.clip_label = full ? 1 : -1;
  e.centers = pn4d::datasets::FrameCenters(e.frames);
  return e;
}

void DatasetSeeds(const fs::path& out) {
  fs::create_directories(out / "fuzz_hoi4d_h5");
  for (const bool full : {false, true}) {
    pn4d::datasets::Hoi4dWriter::Options o;
    o.frames = 2;
    o.points = 3;
    o.point_labels = full;
    o.clip_labels = full;
    o.lidar_fields = full;
    o.deflate_level = full ? 1 : 0;
    if (full) {
      o.classes.action = {"reach", "grasp"};
      o.classes.clip = {"a", "b"};
      o.classes.point = {"p0", "p1", "p2"};
    }
    std::unique_ptr<pn4d::datasets::Hoi4dWriter> w;
    const fs::path path = out / "fuzz_hoi4d_h5" / (full ? "labelled.h5" : "bare.h5");
    Must(pn4d::datasets::Hoi4dWriter::Create(path.string(), o, &w));
    Must(w->Append(MakeEpisode(2, 3, 0, full)));
    Must(w->Close());
  }

  fs::create_directories(out / "fuzz_recording");
  const fs::path path = out / "fuzz_recording" / "three_frames";
  std::unique_ptr<pn4d::datasets::RecordingWriter> w;
  Must(pn4d::datasets::RecordingWriter::Open(path.string(), false, &w));
  for (int k = 0; k < 3; ++k) {
    pn4d::datasets::RecordedFrame f;
    f.stream_id = "robot_" + std::to_string(k % 2);
    f.seq = static_cast<uint64_t>(k);
    f.stamp_ns = 1000 * k;
    f.points = pn4d::PointCloud::Constant(4, 3, 0.5f * static_cast<float>(k));
    if (k == 1) {
      f.lidar.intensity.assign(4, 1.0f);
      f.lidar.ring.assign(4, 3);
      f.lidar.time.assign(4, 0.5f);
      f.point_labels.assign(4, 2);
      f.action_label = 1;
      f.clip_label = 0;
      f.episode_id = 7;
    }
    Must(w->Write(f));
  }
  Must(w->Close());
}

// A 30 Hz stream for a 15 Hz model, then a clock that restarts and a stamp
// near the largest int64 (tests/fuzz/fuzz_stamps.cc's layout).
void StampSeeds(const fs::path& out) {
  fs::create_directories(out / "fuzz_stamps");
  std::string bytes = {static_cast<char>(15), static_cast<char>(8 + 16 * 2)};
  auto frame = [&](int64_t stamp, uint8_t points) {
    char b[8];
    std::memcpy(b, &stamp, 8);
    bytes.append(b, 8);
    bytes.push_back(static_cast<char>(points));
  };
  for (int k = 0; k < 12; ++k) frame(1'000'000'000 + k * 33'333'333LL, 5);
  frame(2'000, 6);
  frame(std::numeric_limits<int64_t>::max() - 10, 7);
  frame(std::numeric_limits<int64_t>::max(), 7);
  WriteBytes(out / "fuzz_stamps" / "rate_30hz", bytes.data(), bytes.size());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: pn4d-fuzz-seeds OUT_DIR\n");
    return 2;
  }
  const fs::path out = argv[1];
  DdsSeeds(out);
  ModelSeeds(out);
  DatasetSeeds(out);
  StampSeeds(out);
  return 0;
}
