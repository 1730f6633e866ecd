// pn4d-hostile-peer: a broken or hostile peer for the overload soak
// (scripts/soak.sh, docs/performance.md). For --duration seconds it sends,
// round robin at --rate samples per second, every oversized and malformed
// input class of docs/design/hostile-input.md:
//   oversized   a native frame over its serialised bound, a PointCloud2 over
//               its bound, and every --huge-every-s a 48 MiB frame
//   invalid     a frame within its bound but over pipeline.max_points
//   malformed   a frame with a boolean byte of 7, one with an unknown
//               encapsulation, a truncated frame, a cloud with is_bigendian 9
// Then it waits for the service's final telemetry report (sent when it is
// stopped) for --wait-final-s, and prints one JSON object on stdout: what it
// sent per class, and the service's counters from the last report.
// Exits 0 when a report came (and, with --require-final, the final one), 1
// when none did, 2 on misuse.
#include <signal.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <iostream>
#include <mutex>
#include <random>
#include <thread>

#include "clients/client.h"
#include "clients/client_flags.h"
#include "pn4d_framesPubSubTypes.h"
#include "sensor_msgs_pointcloud2PubSubTypes.h"
#include "tests/service/raw_sample_type.h"
#include "wire/participant.h"
#include "wire/qos.h"
#include "wire/topic_names.h"

namespace pn4d::service::testing {
namespace {

namespace dds = eprosima::fastdds::dds;
using Cloud = sensor_msgs::msg::dds_::PointCloud2_;

struct PeerArgs {
  clients::ClientFlags flags;
  double duration_s = 60;
  double rate_hz = 20;
  int max_points = 1024;
  std::string cloud_topic = "pn4d/soak/lidar";
  double huge_every_s = 0;
  double wait_final_s = 60;
  bool require_final = false;
};

std::atomic<bool> g_stop{false};

std::vector<float> Points(uint32_t seed, size_t n) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<float> xyz(3 * n);
  for (float& v : xyz) v = u(rng);
  return xyz;
}

msg::PointFrame Frame(const std::string& id, uint64_t seq, size_t points) {
  msg::PointFrame f;
  f.stream_id(id);
  f.seq(seq);
  f.source_stamp_ns(static_cast<int64_t>(seq) + 1);
  f.xyz(Points(static_cast<uint32_t>(seq), points));
  return f;
}

// A cloud of `width` points of 64 bytes (x, y, z floats, then padding).
Cloud MakeCloud(uint32_t width, uint64_t seq) {
  Cloud cloud;
  cloud.header().frame_id("hostile-cloud");
  cloud.header().stamp().sec(static_cast<int32_t>(seq / 1000));
  cloud.header().stamp().nanosec(static_cast<uint32_t>(seq % 1000) * 1000000u);
  cloud.width(width);
  cloud.height(1);
  cloud.point_step(64);
  cloud.row_step(64 * width);
  for (const char* name : {"x", "y", "z"}) {
    sensor_msgs::msg::dds_::PointField_ f;
    f.name(name);
    f.offset(static_cast<uint32_t>(4 * (name[0] - 'x')));
    f.datatype(7);
    f.count(1);
    cloud.fields().push_back(f);
  }
  cloud.data().assign(static_cast<size_t>(64) * width, 0);
  return cloud;
}

// Where is_bigendian sits in a serialised MakeCloud(width) sample: after the
// encapsulation (4), stamp (8), frame id ("hostile-cloud\0", 4 + 14, padded
// to 4), height and width (8), the fields' count (4) and three fields of 20
// (name "x\0" 4 + 2 + 2 padding, offset 4, datatype 1 + 3 padding, count 4);
// point_step follows it, 4 bytes on.
constexpr size_t kIsBigendianOffset = 4 + 8 + 4 + 16 + 8 + 4 + 3 * 20;

struct Sent {
  uint64_t oversized_frames = 0, oversized_clouds = 0, huge_frames = 0, invalid_frames = 0,
           malformed_frames = 0, malformed_clouds = 0, write_failures = 0;
  uint64_t oversized() const { return oversized_frames + oversized_clouds + huge_frames; }
  uint64_t malformed() const { return malformed_frames + malformed_clouds; }
};

int Run(const PeerArgs& a) {
  // Declared before the client, so destroyed after its listener stopped.
  std::mutex mu;
  std::condition_variable cv;
  msg::Telemetry last;
  uint64_t reports = 0;
  clients::ClientOptions options = a.flags.ToOptions("pn4d-hostile-peer");
  std::unique_ptr<clients::Client> client;
  Status st = clients::Client::Create(options, &client);
  if (!st.ok()) {
    std::cerr << "pn4d-hostile-peer: " << st.ToString() << "\n";
    return 1;
  }
  st = client->SubscribeTelemetry([&](const msg::Telemetry& t) {
    std::lock_guard lock(mu);
    last = t;
    ++reports;
    cv.notify_all();
  });
  if (!st.ok()) {
    std::cerr << "pn4d-hostile-peer: telemetry: " << st.ToString() << "\n";
    return 1;
  }
  if (!client->WaitForService(30000)) {
    std::cerr << "pn4d-hostile-peer: no pn4d-serve matched on domain " << options.domain_id
              << " within 30 s\n";
    return 1;
  }
  if (!client->WaitForCloudReader(a.cloud_topic, 30000)) {
    std::cerr << "pn4d-hostile-peer: the service reads no PointCloud2 on '" << a.cloud_topic
              << "' (start it with --pointcloud2 " << a.cloud_topic << ")\n";
    return 1;
  }

  // The raw writers: the real type names, any bytes.
  wire::ParticipantOptions po;
  po.domain_id = options.domain_id;
  po.profiles_file = options.profiles_file;
  po.profile = options.profile;
  po.name = "pn4d-hostile-peer-raw";
  dds::DomainParticipant* raw = nullptr;
  st = wire::CreateParticipant(po, &raw);
  if (!st.ok()) {
    std::cerr << "pn4d-hostile-peer: raw participant: " << st.ToString() << "\n";
    return 1;
  }
  const wire::ServiceNames names = wire::ResolveNames(options.topics);
  auto writer = [&](const std::string& topic, const std::string& type, bool keyed) {
    dds::TypeSupport(new RawSampleType(type, keyed)).register_type(raw, type);
    dds::Topic* t = raw->create_topic(topic, type, dds::TOPIC_QOS_DEFAULT);
    dds::Publisher* p = t ? raw->create_publisher(dds::PUBLISHER_QOS_DEFAULT) : nullptr;
    return p ? p->create_datawriter(t, wire::WriterQos(wire::DefaultInputQos(), 16)) : nullptr;
  };
  dds::DataWriter* raw_frames = writer(names.frames.topic, names.frames.type, names.frames.keyed);
  dds::DataWriter* raw_cloud =
      writer(wire::RosTopicName(a.cloud_topic), wire::kPointCloud2TypeName, false);
  if (raw_frames == nullptr || raw_cloud == nullptr) {
    std::cerr << "pn4d-hostile-peer: could not create the raw writers\n";
    wire::DeleteParticipant(raw);
    return 1;
  }
  for (dds::DataWriter* w : {raw_frames, raw_cloud}) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    dds::PublicationMatchedStatus matched;
    while (w->get_publication_matched_status(matched) == ReturnCode_t::RETCODE_OK &&
           matched.current_count == 0 && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }

  const std::vector<uint8_t> good =
      SerialiseSample<msg::PointFramePubSubType>(Frame("hostile-malformed", 1, 10));
  std::vector<uint8_t> bad_bool = good;
  bad_bool[bad_bool.size() - 2] = 7;  // want_point_labels
  std::vector<uint8_t> bad_encapsulation = good;
  bad_encapsulation[1] = 0x07;
  const std::vector<uint8_t> truncated(good.begin(), good.begin() + 40);
  std::vector<uint8_t> bad_cloud =
      SerialiseSample<sensor_msgs::msg::dds_::PointCloud2_PubSubType>(MakeCloud(4, 1));
  if (kIsBigendianOffset + 4 >= bad_cloud.size() || bad_cloud[kIsBigendianOffset] != 0 ||
      bad_cloud[kIsBigendianOffset + 4] != 64) {
    std::cerr << "pn4d-hostile-peer: is_bigendian is not where this tool expects it\n";
    wire::DeleteParticipant(raw);
    return 1;
  }
  bad_cloud[kIsBigendianOffset] = 9;
  // Over the frames' bound (max_points x 12 B plus four channels of
  // max_points floats): three times max_points points.
  const size_t oversized_points = 3 * static_cast<size_t>(a.max_points);
  // Within the bound, over max_points: the validator's refusal.
  const size_t invalid_points = static_cast<size_t>(a.max_points) + 64;
  const size_t huge_points = size_t{4} << 20;

  Sent sent;
  auto write_raw = [&](dds::DataWriter* w, const std::vector<uint8_t>& bytes, uint8_t instance) {
    RawSample s{bytes, instance};
    return w->write(&s);
  };
  const auto start = std::chrono::steady_clock::now();
  const auto end = start + std::chrono::duration<double>(a.duration_s);
  const auto period = std::chrono::duration<double>(1.0 / a.rate_hz);
  auto next_huge = start;  // the first one early, inside the soak's warm-up
  uint64_t i = 0;
  std::cerr << "pn4d-hostile-peer: sending " << a.rate_hz << " hostile samples/s for "
            << a.duration_s << " s\n";
  while (!g_stop && std::chrono::steady_clock::now() < end) {
    const auto now = std::chrono::steady_clock::now();
    bool ok = true;
    if (a.huge_every_s > 0 && now >= next_huge) {
      ok = client->PublishFrame(Frame("hostile-huge", i + 1, huge_points)).ok();
      if (ok) ++sent.huge_frames;
      next_huge = now + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                            std::chrono::duration<double>(a.huge_every_s));
    } else {
      switch (i % 7) {
        case 0:
          ok = client->PublishFrame(Frame("hostile-oversized", i + 1, oversized_points)).ok();
          if (ok) ++sent.oversized_frames;
          break;
        case 1:
          ok = client->PublishFrame(Frame("hostile-invalid", i + 1, invalid_points)).ok();
          if (ok) ++sent.invalid_frames;
          break;
        case 2:
          ok = write_raw(raw_frames, bad_bool, 1);
          if (ok) ++sent.malformed_frames;
          break;
        case 3:
          ok = write_raw(raw_frames, bad_encapsulation, 2);
          if (ok) ++sent.malformed_frames;
          break;
        case 4:
          ok = write_raw(raw_frames, truncated, 3);
          if (ok) ++sent.malformed_frames;
          break;
        case 5:
          ok = client->PublishCloud(a.cloud_topic, MakeCloud(4 * a.max_points, i + 1)).ok();
          if (ok) ++sent.oversized_clouds;
          break;
        case 6:
          ok = write_raw(raw_cloud, bad_cloud, 0);
          if (ok) ++sent.malformed_clouds;
          break;
      }
      ++i;
    }
    if (!ok) ++sent.write_failures;
    std::this_thread::sleep_until(start + period * static_cast<double>(i + sent.huge_frames));
  }
  std::cerr << "pn4d-hostile-peer: sent " << sent.oversized() << " oversized, "
            << sent.invalid_frames << " invalid, " << sent.malformed()
            << " malformed; waiting for the final telemetry report\n";

  bool final_report = false;
  {
    // In slices: a signal sets g_stop without waking the wait.
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::duration<double>(a.wait_final_s);
    std::unique_lock lock(mu);
    while (!last.final_report() && !g_stop && std::chrono::steady_clock::now() < deadline) {
      cv.wait_for(lock, std::chrono::milliseconds(200));
    }
    final_report = last.final_report();
  }
  wire::DeleteParticipant(raw);
  std::lock_guard lock(mu);
  const msg::StreamTelemetry& t = last.total();
  std::printf(
      "{\"sent\": {\"oversized_frames\": %llu, \"oversized_clouds\": %llu, \"huge_frames\": %llu, "
      "\"invalid_frames\": %llu, \"malformed_frames\": %llu, \"malformed_clouds\": %llu, "
      "\"write_failures\": %llu},\n \"telemetry\": {\"reports\": %llu, \"final_report\": %s, "
      "\"samples_oversized\": %llu, \"samples_malformed\": %llu, \"frames_in\": %llu, "
      "\"frames_processed\": %llu, \"dropped_queue_full\": %llu, \"dropped_duplicate\": %llu, "
      "\"dropped_shutdown\": %llu, \"rejected_invalid\": %llu, \"rejected_session_limit\": %llu, "
      "\"seq_gaps\": %llu, \"dds_samples_lost\": %llu, \"dds_samples_rejected\": %llu, "
      "\"sessions_active\": %u, \"sessions_evicted\": %llu}}\n",
      static_cast<unsigned long long>(sent.oversized_frames),
      static_cast<unsigned long long>(sent.oversized_clouds),
      static_cast<unsigned long long>(sent.huge_frames),
      static_cast<unsigned long long>(sent.invalid_frames),
      static_cast<unsigned long long>(sent.malformed_frames),
      static_cast<unsigned long long>(sent.malformed_clouds),
      static_cast<unsigned long long>(sent.write_failures),
      static_cast<unsigned long long>(reports), final_report ? "true" : "false",
      static_cast<unsigned long long>(last.samples_oversized()),
      static_cast<unsigned long long>(last.samples_malformed()),
      static_cast<unsigned long long>(t.frames_in()),
      static_cast<unsigned long long>(t.frames_processed()),
      static_cast<unsigned long long>(t.dropped_queue_full()),
      static_cast<unsigned long long>(t.dropped_duplicate()),
      static_cast<unsigned long long>(t.dropped_shutdown()),
      static_cast<unsigned long long>(t.rejected_invalid()),
      static_cast<unsigned long long>(t.rejected_session_limit()),
      static_cast<unsigned long long>(t.seq_gaps()),
      static_cast<unsigned long long>(last.dds_samples_lost()),
      static_cast<unsigned long long>(last.dds_samples_rejected()), last.sessions_active(),
      static_cast<unsigned long long>(last.sessions_evicted()));
  if (reports == 0) {
    std::cerr << "pn4d-hostile-peer: no telemetry report came from the service\n";
    return 1;
  }
  if (a.require_final && !final_report) {
    std::cerr << "pn4d-hostile-peer: the service sent no final telemetry report within "
              << a.wait_final_s << " s\n";
    return 1;
  }
  return 0;
}

}  // namespace
}  // namespace pn4d::service::testing

int main(int argc, char** argv) {
  using pn4d::service::testing::PeerArgs;
  PeerArgs a;
  CLI::App app{
      "pn4d-hostile-peer: oversized and malformed input samples against pn4d-serve, for the "
      "overload soak (scripts/soak.sh)"};
  pn4d::clients::AddClientFlags(&app, &a.flags);
  app.add_option("--duration", a.duration_s, "Seconds of hostile input")
      ->check(CLI::Range(0.0, 86400.0))
      ->capture_default_str();
  app.add_option("--rate", a.rate_hz, "Hostile samples per second")
      ->check(CLI::Range(0.1, 10000.0))
      ->capture_default_str();
  app.add_option("--max-points", a.max_points, "The service's pipeline.max_points")
      ->check(CLI::Range(1, 10000000))
      ->capture_default_str();
  app.add_option("--cloud-topic", a.cloud_topic,
                 "ROS 2 PointCloud2 topic the service reads (its --pointcloud2)")
      ->capture_default_str();
  app.add_option("--huge-every-s", a.huge_every_s, "Send a 48 MiB frame this often (0: never)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--wait-final-s", a.wait_final_s,
                 "After sending, wait this long for the final telemetry report")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_flag("--require-final", a.require_final,
               "Fail unless the service's final report (sent when it stops) came");
  CLI11_PARSE(app, argc, argv);
  struct sigaction sa {};
  sa.sa_handler = [](int) { pn4d::service::testing::g_stop = true; };
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  return pn4d::service::testing::Run(a);
}
