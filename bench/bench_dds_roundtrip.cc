// pn4d-bench-dds: the raw Fast DDS cost of moving one frame, with no
// inference — a ping-pong of a PointFrame of the loadgen's size between two
// processes (fork; the child echoes every frame back), over the same XML
// profile and the same input QoS as pn4d-serve's frames path. Half the
// round trip is the transport share of the service's end-to-end latency, so
// service overhead = end-to-end - transport - engine step.
// Run inside a network namespace (scripts/netns-exec.sh). Prints a markdown
// table; --json writes a JSON copy.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fstream>
#include <functional>
#include <mutex>
#include <random>
#include <thread>

#include "clients/loadgen/latency_histogram.h"
#include "pn4d_frames.h"
#include "pn4d_framesPubSubTypes.h"
#include "wire/participant.h"
#include "wire/qos.h"

namespace {

namespace dds = eprosima::fastdds::dds;
using eprosima::fastrtps::types::ReturnCode_t;
using Clock = std::chrono::steady_clock;
constexpr uint64_t kStopSeq = ~uint64_t{0};

// Calls `on_frame` for every PointFrame taken from the reader.
class FrameListener : public dds::DataReaderListener {
 public:
  explicit FrameListener(std::function<void(const pn4d::msg::PointFrame&)> f) : f_(std::move(f)) {}
  void on_data_available(dds::DataReader* reader) override {
    pn4d::msg::PointFrame m;
    dds::SampleInfo info;
    while (reader->take_next_sample(&m, &info) == ReturnCode_t::RETCODE_OK) {
      if (info.valid_data) f_(m);
    }
  }

 private:
  std::function<void(const pn4d::msg::PointFrame&)> f_;
};

struct Endpoint {
  dds::DomainParticipant* participant = nullptr;
  dds::DataWriter* writer = nullptr;
  dds::DataReader* reader = nullptr;
  std::unique_ptr<FrameListener> listener;
};

// `reliable`: both directions with the service's labels QoS instead of its
// frames input QoS (best effort), to split the two paths' costs.
pn4d::Status Open(const pn4d::wire::ParticipantOptions& po, bool reliable,
                  const std::string& out_topic, const std::string& in_topic,
                  std::function<void(const pn4d::msg::PointFrame&)> cb, Endpoint* e) {
  PN4D_RETURN_IF_ERROR(pn4d::wire::CreateParticipant(po, &e->participant));
  dds::TypeSupport type(new pn4d::msg::PointFramePubSubType());
  type.register_type(e->participant, "pn4d::msg::PointFrame");
  dds::Topic* out =
      e->participant->create_topic(out_topic, "pn4d::msg::PointFrame", dds::TOPIC_QOS_DEFAULT);
  dds::Topic* in =
      e->participant->create_topic(in_topic, "pn4d::msg::PointFrame", dds::TOPIC_QOS_DEFAULT);
  dds::Publisher* pub = e->participant->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
  dds::Subscriber* sub = e->participant->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
  if (!out || !in || !pub || !sub) return pn4d::Status::IoError("cannot create DDS topics");
  const pn4d::proto::DdsQos qos =
      reliable ? pn4d::wire::DefaultLabelsQos() : pn4d::wire::DefaultInputQos();
  e->writer = pub->create_datawriter(out, pn4d::wire::WriterQos(qos, 1));
  e->listener = std::make_unique<FrameListener>(std::move(cb));
  e->reader = sub->create_datareader(in, pn4d::wire::ReaderQos(qos, 1), e->listener.get());
  if (!e->writer || !e->reader) return pn4d::Status::IoError("cannot create DDS writer/reader");
  return pn4d::Status::Ok();
}

bool WaitMatched(const Endpoint& e, int timeout_ms) {
  const auto end = Clock::now() + std::chrono::milliseconds(timeout_ms);
  while (Clock::now() < end) {
    dds::PublicationMatchedStatus p;
    dds::SubscriptionMatchedStatus s;
    e.writer->get_publication_matched_status(p);
    e.reader->get_subscription_matched_status(s);
    if (p.current_count > 0 && s.current_count > 0) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

// The child: echoes every frame back until the stop frame (or 120 s).
int Pong(const pn4d::wire::ParticipantOptions& po, bool reliable) {
  Endpoint e;
  std::mutex mu;
  std::condition_variable cv;
  bool stop = false;
  dds::DataWriter* writer = nullptr;
  auto echo = [&](const pn4d::msg::PointFrame& f) {
    if (f.seq() == kStopSeq) {
      std::lock_guard lock(mu);
      stop = true;
      cv.notify_all();
      return;
    }
    std::lock_guard lock(mu);
    if (writer) writer->write(const_cast<pn4d::msg::PointFrame*>(&f));
  };
  if (!Open(po, reliable, "pn4d/bench/pong", "pn4d/bench/ping", echo, &e).ok()) return 1;
  {
    std::lock_guard lock(mu);
    writer = e.writer;
  }
  std::unique_lock lock(mu);
  cv.wait_for(lock, std::chrono::seconds(120), [&] { return stop; });
  lock.unlock();
  pn4d::wire::DeleteParticipant(e.participant);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"pn4d-bench-dds: raw Fast DDS PointFrame ping-pong (no inference)"};
  int points = 1024, reps = 2000, domain = 0;
  bool reliable = false;
  std::string profiles = "config/dds/pn4d_profiles.xml", profile = "pn4d_default", json_path;
  app.add_option("--points", points, "Points per frame (12 B each)")
      ->check(CLI::Range(1, 10000000))
      ->capture_default_str();
  app.add_option("--reps", reps, "Round trips")
      ->check(CLI::Range(10, 10000000))
      ->capture_default_str();
  app.add_option("--domain", domain, "DDS domain id")->capture_default_str();
  app.add_option("--dds-profiles", profiles, "Fast DDS XML profiles (as pn4d-serve)")
      ->capture_default_str();
  app.add_option("--dds-profile", profile, "Participant profile")->capture_default_str();
  app.add_option("--json", json_path, "Also write the results as JSON here");
  app.add_flag("--reliable", reliable,
               "Both ways with the labels' QoS (reliable) instead of the frames'");
  CLI11_PARSE(app, argc, argv);

  pn4d::wire::ParticipantOptions po;
  po.domain_id = domain;
  po.profiles_file = profiles;
  po.profile = profile;
  po.name = "pn4d-bench-dds-pong";
  // Fork before any DDS entity exists in this process.
  const pid_t child = fork();
  if (child < 0) return 2;
  if (child == 0) _exit(Pong(po, reliable));

  po.name = "pn4d-bench-dds-ping";
  Endpoint e;
  std::mutex mu;
  std::condition_variable cv;
  uint64_t echoed = kStopSeq;
  auto on_pong = [&](const pn4d::msg::PointFrame& f) {
    std::lock_guard lock(mu);
    echoed = f.seq();
    cv.notify_all();
  };
  pn4d::Status st = Open(po, reliable, "pn4d/bench/ping", "pn4d/bench/pong", on_pong, &e);
  if (!st.ok() || !WaitMatched(e, 15000)) {
    std::fprintf(stderr, "pn4d-bench-dds: %s\n",
                 st.ok() ? "ping and pong did not match within 15 s" : st.ToString().c_str());
    kill(child, SIGKILL);
    waitpid(child, nullptr, 0);
    return 1;
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the remote side's match

  pn4d::msg::PointFrame f;
  f.stream_id("bench");
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-1, 1);
  f.xyz().resize(static_cast<size_t>(points) * 3);
  for (float& v : f.xyz()) v = u(rng);
  pn4d::clients::LatencyHistogram rtt;
  int64_t timeouts = 0;
  for (int i = 0; i < reps + 20; ++i) {  // the first 20 warm up
    f.seq(static_cast<uint64_t>(i));
    const auto t0 = Clock::now();
    e.writer->write(&f);
    std::unique_lock lock(mu);
    const bool got = cv.wait_for(lock, std::chrono::seconds(1),
                                 [&] { return echoed == static_cast<uint64_t>(i); });
    const auto t1 = Clock::now();
    lock.unlock();
    if (!got) {
      ++timeouts;
      continue;
    }
    if (i >= 20) rtt.Record(std::chrono::duration_cast<std::chrono::nanoseconds>(t1 - t0).count());
  }
  f.seq(kStopSeq);
  for (int i = 0; i < 3; ++i) e.writer->write(&f);  // best effort: say it more than once
  int status = 0;
  waitpid(child, &status, 0);
  pn4d::wire::DeleteParticipant(e.participant);

  auto ms = [](int64_t ns) { return 1e-6 * static_cast<double>(ns); };
  std::printf(
      "raw Fast DDS PointFrame ping-pong, %d points (%d B of xyz), profile %s, %lld round "
      "trips, %lld timed out\n\n",
      points, points * 12, profile.c_str(), static_cast<long long>(rtt.count()),
      static_cast<long long>(timeouts));
  std::printf(
      "| | p50 ms | p90 ms | p99 ms | p99.9 ms | max ms |\n|---|---:|---:|---:|---:|---:|\n");
  std::printf("| round trip | %.3f | %.3f | %.3f | %.3f | %.3f |\n", ms(rtt.ValueAtQuantile(0.5)),
              ms(rtt.ValueAtQuantile(0.9)), ms(rtt.ValueAtQuantile(0.99)),
              ms(rtt.ValueAtQuantile(0.999)), ms(rtt.max()));
  std::printf("| one way (half) | %.3f | %.3f | %.3f | %.3f | %.3f |\n",
              ms(rtt.ValueAtQuantile(0.5)) / 2, ms(rtt.ValueAtQuantile(0.9)) / 2,
              ms(rtt.ValueAtQuantile(0.99)) / 2, ms(rtt.ValueAtQuantile(0.999)) / 2,
              ms(rtt.max()) / 2);
  if (!json_path.empty()) {
    std::ofstream j(json_path);
    j << "{\"points\": " << points << ", \"reliable\": " << (reliable ? "true" : "false")
      << ", \"round_trips\": " << rtt.count() << ", \"timeouts\": " << timeouts
      << ", \"rtt_p50_ms\": " << ms(rtt.ValueAtQuantile(0.5))
      << ", \"rtt_p90_ms\": " << ms(rtt.ValueAtQuantile(0.9))
      << ", \"rtt_p99_ms\": " << ms(rtt.ValueAtQuantile(0.99))
      << ", \"rtt_max_ms\": " << ms(rtt.max()) << "}\n";
  }
  return timeouts > reps / 100 ? 3 : 0;
}
