// InstanceReleaser over real Fast DDS: a keyed writer with room for 16
// instances serves hundreds of streams that come and go, each ended by the
// releaser, while reliable readers acknowledge, leave and join. Unregistering
// each stream right after its last label instead (what the service did
// before) leaves the writer without a free instance after a few hundred
// streams (Fast DDS 2.9, service/instance_releaser.h).
#include "service/instance_releaser.h"

#include <gtest/gtest.h>

#include <fastrtps/xmlparser/XMLProfileManager.h>
#include <unistd.h>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <utility>

#include "pn4d_labels.h"
#include "tests/service/serve_process.h"
#include "wire/participant.h"
#include "wire/qos.h"
#include "wire/topic_names.h"

namespace pn4d::service {
namespace {

namespace dds = eprosima::fastdds::dds;

constexpr int kInstances = 16;

// The readers here are in this process; with Fast DDS's intraprocess
// delivery they would acknowledge as no remote reader does. Off, they go
// through the transport, as the service's subscribers in other processes.
void IntraprocessOff() {
  eprosima::fastrtps::LibrarySettingsAttributes settings;
  settings.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
  eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(settings);
}

struct Peer {
  dds::DomainParticipant* participant = nullptr;
  dds::Topic* topic = nullptr;
  explicit Peer(const std::string& profile) {
    IntraprocessOff();
    wire::ParticipantOptions o;
    o.domain_id = testing::TestDomain();
    o.profiles_file = testing::ProfilesFile();
    o.profile = profile;
    EXPECT_TRUE(wire::CreateParticipant(o, &participant).ok());
    IntraprocessOff();  // loading the profiles file may have reset it
    const wire::ServiceNames names = wire::ResolveNames(proto::ServeTopics());
    EXPECT_TRUE(wire::RegisterTypes(participant, names).ok());
    topic =
        participant->create_topic(names.labels.topic, names.labels.type, dds::TOPIC_QOS_DEFAULT);
  }
  ~Peer() { wire::DeleteParticipant(participant); }
};

// A reliable labels subscriber that takes (and so acknowledges) everything.
class Subscriber : public dds::DataReaderListener {
 public:
  // `ack_delay_ms` > 0: the reader answers a heartbeat this late (a slow
  // subscriber), so that some label is always unacknowledged.
  explicit Subscriber(const std::string& profile, int ack_delay_ms = 0) : peer_(profile) {
    dds::Subscriber* sub = peer_.participant->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
    dds::DataReaderQos qos = wire::ReaderQos(wire::DefaultLabelsQos(), 4096);
    if (ack_delay_ms > 0) {
      qos.reliable_reader_qos().times.heartbeatResponseDelay =
          eprosima::fastrtps::Duration_t(0, static_cast<uint32_t>(ack_delay_ms) * 1'000'000);
    }
    reader_ = sub->create_datareader(peer_.topic, qos, this);
    EXPECT_NE(reader_, nullptr);
  }
  ~Subscriber() override { reader_->set_listener(nullptr); }
  void on_data_available(dds::DataReader* reader) override {
    msg::FrameLabels label;
    dds::SampleInfo info;
    while (reader->take_next_sample(&label, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      labels_.fetch_add(1);
      Record(label);
    }
  }
  int labels() const { return labels_.load(); }
  // True once this reader has matched `n` writers (each side of a match
  // learns of it on its own).
  bool WaitMatched(int n) const {
    for (int i = 0; i < 1000; ++i) {
      dds::SubscriptionMatchedStatus status;
      reader_->get_subscription_matched_status(status);
      if (status.current_count == n) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }
  // Each distinct (stream, seq) taken, and how many arrived out of order
  // within their stream.
  std::set<std::pair<std::string, uint64_t>> distinct() const {
    std::lock_guard lock(mu_);
    return distinct_;
  }
  int out_of_order() const {
    std::lock_guard lock(mu_);
    return out_of_order_;
  }

 private:
  void Record(const msg::FrameLabels& label) {
    std::lock_guard lock(mu_);
    auto [it, fresh] = last_seq_.emplace(label.stream_id(), label.seq());
    if (!fresh) {
      if (label.seq() <= it->second) ++out_of_order_;
      it->second = label.seq();
    }
    distinct_.emplace(label.stream_id(), label.seq());
  }

  // Declared before peer_: the participant goes first, and a callback in
  // flight while it is deleted still finds them (set_listener(nullptr)
  // does not wait for one).
  std::atomic<int> labels_{0};
  mutable std::mutex mu_;
  std::map<std::string, uint64_t> last_seq_;
  std::set<std::pair<std::string, uint64_t>> distinct_;
  int out_of_order_ = 0;
  Peer peer_;
  dds::DataReader* reader_ = nullptr;
};

// A labels writer as the service makes it: room for kInstances streams, a
// 20 ms heartbeat (dds_service.cc).
dds::DataWriter* LabelsWriter(const Peer& peer,
                              const proto::DdsQos& labels_qos = wire::DefaultLabelsQos()) {
  dds::Publisher* pub = peer.participant->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
  dds::DataWriterQos qos = wire::WriterQos(labels_qos, kInstances);
  qos.reliable_writer_qos().times.heartbeatPeriod = eprosima::fastrtps::Duration_t(0, 20'000'000);
  return pub->create_datawriter(peer.topic, qos);
}

// The releaser's unregistration of a stream's labels on `writer`.
std::function<bool(const std::string&)> Unregisters(dds::DataWriter* writer) {
  return [writer](const std::string& id) {
    msg::FrameLabels key;
    key.stream_id(id);
    return writer->unregister_instance(&key, dds::HANDLE_NIL) == ReturnCode_t::RETCODE_OK;
  };
}

bool WaitMatched(dds::DataWriter* w, size_t n) {
  for (int i = 0; i < 1000; ++i) {
    // (get_matched_subscriptions is unsupported in Fast DDS 2.9.)
    dds::PublicationMatchedStatus status;
    w->get_publication_matched_status(status);
    if (static_cast<size_t>(status.current_count) == n) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

std::string StreamId(int wave, int i) {
  std::string id = "robot-";
  id += std::to_string(wave);
  id += '-';
  id += std::to_string(i);
  return id;
}

InstanceReleaser::Options Options(int64_t round_ms) {
  InstanceReleaser::Options o;
  o.round_ms = round_ms;
  return o;
}

class InstanceReleaserDds : public ::testing::TestWithParam<const char*> {};

TEST_P(InstanceReleaserDds, StreamsThatComeAndGoNeverRunTheWriterOutOfInstances) {
  Peer peer(GetParam());
  dds::DataWriter* writer = LabelsWriter(peer);
  ASSERT_NE(writer, nullptr);
  InstanceReleaser releaser(writer, Unregisters(writer), Options(20));
  auto stays = std::make_unique<Subscriber>(GetParam());
  ASSERT_TRUE(WaitMatched(writer, 1));
  std::unique_ptr<Subscriber> comes_and_goes;

  constexpr int kWaves = 40, kPerWave = 4, kLabels = 4;
  int failed = 0, written = 0;
  for (int wave = 0; wave < kWaves; ++wave) {
    // Every fifth wave a second subscriber joins, and the next one it leaves
    // (with unacknowledged labels, as a robot that powers off).
    if (wave % 5 == 0) {
      comes_and_goes = std::make_unique<Subscriber>(GetParam());
      ASSERT_TRUE(WaitMatched(writer, 2)) << "wave " << wave;
    }
    for (int i = 0; i < kPerWave; ++i) {
      msg::FrameLabels label;
      label.stream_id(StreamId(wave, i));
      for (int k = 0; k < kLabels; ++k) {
        label.seq(k);
        ++written;
        if (!releaser.Write(label.stream_id(), [&] { return writer->write(&label); })) ++failed;
      }
      releaser.Release(label.stream_id());
    }
    if (wave % 5 == 1) comes_and_goes.reset();
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(failed, 0) << "of " << written << " labels, with room for " << kInstances
                       << " instances";
  for (int i = 0; i < 500 && releaser.pending() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(releaser.pending(), 0u);
  EXPECT_EQ(releaser.released(), static_cast<uint64_t>(kWaves * kPerWave));
  EXPECT_EQ(releaser.failed(), 0u);
  // The subscriber that stayed got every label.
  for (int i = 0; i < 500 && stays->labels() < written; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(stays->labels(), written);
}

TEST_P(InstanceReleaserDds, AStreamWrittenAgainBeforeItsReleaseKeepsItsInstance) {
  Peer peer(GetParam());
  dds::DataWriter* writer = LabelsWriter(peer);
  std::atomic<int> unregistered{0};
  // A long round: the stream is written again while its release waits.
  InstanceReleaser releaser(
      writer, [&](const std::string&) { return unregistered.fetch_add(1), true; }, Options(300));
  msg::FrameLabels label;
  label.stream_id("back");
  ASSERT_TRUE(releaser.Write("back", [&] { return writer->write(&label); }));
  releaser.Release("back");
  EXPECT_EQ(releaser.pending(), 1u);
  ASSERT_TRUE(releaser.Write("back", [&] { return writer->write(&label); }));
  EXPECT_EQ(releaser.pending(), 0u);
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  EXPECT_EQ(unregistered.load(), 0);
  // Ended for good, it is released.
  releaser.Release("back");
  for (int i = 0; i < 300 && unregistered.load() == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(unregistered.load(), 1);
}

// A label every millisecond on a stream that stays (a fleet in steady
// state), read by a subscriber that acknowledges 60 ms late, so some label
// is always in flight: streams that end are still released, by rounds that
// hold the writes until the reader has acknowledged.
TEST_P(InstanceReleaserDds, UnderASteadyFlowOfLabelsEndedStreamsAreStillReleased) {
  Peer peer(GetParam());
  dds::DataWriter* writer = LabelsWriter(peer);
  ASSERT_NE(writer, nullptr);
  InstanceReleaser::Options options = Options(20);
  options.pause_at_age_ms = 100;
  options.pause_ms = 300;
  InstanceReleaser releaser(writer, Unregisters(writer), options);
  Subscriber stays(GetParam(), 60);
  ASSERT_TRUE(WaitMatched(writer, 1));
  std::atomic<bool> done{false};
  std::atomic<int> failed{0}, written{0};
  std::thread steady([&] {
    msg::FrameLabels label;
    label.stream_id("steady");
    for (uint64_t seq = 0; !done.load(); ++seq) {
      label.seq(seq);
      written.fetch_add(1);
      if (!releaser.Write("steady", [&] { return writer->write(&label); })) failed.fetch_add(1);
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  });
  constexpr int kWaves = 30, kPerWave = 3;
  for (int wave = 0; wave < kWaves; ++wave) {
    for (int i = 0; i < kPerWave; ++i) {
      msg::FrameLabels label;
      label.stream_id(StreamId(wave, i));
      written.fetch_add(1);
      if (!releaser.Write(label.stream_id(), [&] { return writer->write(&label); })) {
        failed.fetch_add(1);
      }
      releaser.Release(label.stream_id());
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  for (int i = 0; i < 500 && releaser.pending() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  done = true;
  steady.join();
  EXPECT_EQ(failed.load(), 0) << "of " << written.load() << " labels, with room for " << kInstances
                              << " instances";
  EXPECT_EQ(releaser.pending(), 0u);
  EXPECT_EQ(releaser.released(), static_cast<uint64_t>(kWaves * kPerWave));
  EXPECT_EQ(releaser.failed(), 0u);
  EXPECT_GT(releaser.pauses(), 0u);  // the steady flow made them necessary
  std::printf("rounds waited %llu, pauses %llu (timed out %llu)\n",
              static_cast<unsigned long long>(releaser.rounds_waited()),
              static_cast<unsigned long long>(releaser.pauses()),
              static_cast<unsigned long long>(releaser.pauses_timed_out()));
}

// A subscriber that answers heartbeats only after 2 s (as good as never,
// for a hold of 40 ms): the held writes still take at most ~4% of the time
// (a hold that timed out is followed by 24 times the next one's length
// without any).
TEST_P(InstanceReleaserDds, AReaderThatDoesNotAnswerHoldsTheWritesAtMostAFewPercentOfTheTime) {
  Peer peer(GetParam());
  dds::DataWriter* writer = LabelsWriter(peer);
  ASSERT_NE(writer, nullptr);
  InstanceReleaser::Options options = Options(20);
  options.pause_at_pending = 1;
  InstanceReleaser releaser(writer, Unregisters(writer), options);
  Subscriber mute(GetParam(), 2000);
  ASSERT_TRUE(WaitMatched(writer, 1));
  msg::FrameLabels ended;
  ended.stream_id("ended");
  ASSERT_TRUE(releaser.Write("ended", [&] { return writer->write(&ended); }));
  releaser.Release("ended");
  msg::FrameLabels label;
  label.stream_id("steady");
  int64_t held_ns = 0;
  const auto start = std::chrono::steady_clock::now();
  for (uint64_t seq = 0; std::chrono::steady_clock::now() - start < std::chrono::seconds(4);
       ++seq) {
    label.seq(seq);
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_TRUE(releaser.Write("steady", [&] { return writer->write(&label); }));
    const int64_t ns =
        std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0)
            .count();
    if (ns > 5'000'000) held_ns += ns;  // a write that waited for a hold
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  const double held = static_cast<double>(held_ns) / 4e9;
  std::printf("held %.1f%% of 4 s; pauses %llu (timed out %llu)\n", 100 * held,
              static_cast<unsigned long long>(releaser.pauses()),
              static_cast<unsigned long long>(releaser.pauses_timed_out()));
  EXPECT_GT(releaser.pauses_timed_out(), 0u);
  EXPECT_LT(held, 0.06);
}

INSTANTIATE_TEST_SUITE_P(Transports, InstanceReleaserDds,
                         ::testing::Values("pn4d_udp", "pn4d_default"));

// Drops `percent` of the UDP datagrams that arrive on loopback, for as
// long as it lives: discovery, samples, heartbeats and acknowledgements
// alike. The test's network namespace is its own (netns-exec.sh).
class LoopbackLoss {
 public:
  explicit LoopbackLoss(int percent) {
    rule_ = "INPUT -i lo -p udp -m statistic --mode random --probability 0." +
            std::to_string(percent / 10) + std::to_string(percent % 10) + " -j DROP";
    ok_ = std::system(("iptables -A " + rule_ + " 2>/dev/null").c_str()) == 0;
  }
  ~LoopbackLoss() {
    if (ok_) (void)std::system(("iptables -D " + rule_ + " 2>/dev/null").c_str());
  }
  bool ok() const { return ok_; }
  // Datagrams the rule has dropped so far.
  long dropped() const {
    FILE* f =
        popen("iptables -L INPUT -v -n -x 2>/dev/null | awk '$3 == \"DROP\" {print $1}'", "r");
    if (f == nullptr) return -1;
    long n = -1;
    if (std::fscanf(f, "%ld", &n) != 1) n = -1;
    pclose(f);
    return n;
  }

 private:
  std::string rule_;
  bool ok_ = false;
};

// The labels writer with the opt-in nack suppression of 5 ms
// (docs/topics.md, "Reliability timing") ignores a resend request that
// comes within 5 ms of the sample; the reader asks again at the next
// heartbeat (20 ms). Through 20% loss each way, over UDP, every label of 8
// streams at 50 Hz each still arrives, in order, before keep-last 32
// overwrites it (640 ms per stream). A suppression longer than that window
// (1 s) would lose labels here.
TEST(ReliableLabels, EveryLabelArrivesThroughTwentyPercentLossWithAFiveMsNackSuppression) {
  if (geteuid() != 0) GTEST_SKIP() << "needs root, for iptables in the test's network namespace";
  const char* profile = "pn4d_loopback";  // UDP only: the loss applies to every message
  Peer peer(profile);
  proto::DdsQos labels_qos = wire::DefaultLabelsQos();
  labels_qos.set_nack_suppression_us(5000);
  dds::DataWriter* writer = LabelsWriter(peer, labels_qos);
  ASSERT_NE(writer, nullptr);
  dds::DataWriterQos qos;
  writer->get_qos(qos);
  ASSERT_EQ(qos.reliable_writer_qos().times.nackSupressionDuration,
            eprosima::fastrtps::Duration_t(0, 5'000'000));
  Subscriber subscriber(profile);
  // Matched on both sides before the loss starts: a label the reader gets
  // before it knows the writer is dropped, and through the loss its
  // discovery of the writer could take longer than keep-last 32 lasts.
  ASSERT_TRUE(WaitMatched(writer, 1));
  ASSERT_TRUE(subscriber.WaitMatched(1));
  LoopbackLoss loss(20);
  ASSERT_TRUE(loss.ok()) << "iptables could not add the loss rule";

  constexpr int kStreams = 8, kLabels = 150;
  for (int k = 0; k < kLabels; ++k) {
    for (int i = 0; i < kStreams; ++i) {
      msg::FrameLabels label;
      label.stream_id("lossy-" + std::to_string(i));
      label.seq(static_cast<uint64_t>(k));
      ASSERT_EQ(writer->write(&label), true);
      std::this_thread::sleep_for(std::chrono::microseconds(2500));  // 400 labels/s in all
    }
  }
  for (int i = 0; i < 1000 && subscriber.distinct().size() < size_t{kStreams * kLabels}; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const long dropped = loss.dropped();
  std::printf("datagrams dropped: %ld\n", dropped);
  EXPECT_GT(dropped, 100) << "the loss rule dropped too little to test anything";
  EXPECT_EQ(subscriber.distinct().size(), size_t{kStreams * kLabels});
  EXPECT_EQ(subscriber.labels(), kStreams * kLabels) << "a label arrived twice";
  EXPECT_EQ(subscriber.out_of_order(), 0);
}

// The contention counters measure whether the workers queue on the one
// writer: a write that finds another in progress waits for it, and is
// counted with its wait; a write that finds the mutex free is not.
TEST(InstanceReleaserContention, AWriteThatFindsAnotherInProgressIsCountedWithItsWait) {
  InstanceReleaser releaser(
      nullptr, [](const std::string&) { return true; }, Options(100));
  EXPECT_TRUE(releaser.Write("alone", [] { return true; }));
  EXPECT_EQ(releaser.contention().contended, 0u);

  std::promise<void> entered, finish;
  std::shared_future<void> finish_now = finish.get_future().share();
  std::thread first([&] {
    releaser.Write("first", [&] {
      entered.set_value();
      finish_now.wait();
      return true;
    });
  });
  entered.get_future().wait();
  std::promise<void> asking;
  std::thread second([&] {
    asking.set_value();
    releaser.Write("second", [] { return true; });
  });
  asking.get_future().wait();
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  finish.set_value();
  first.join();
  second.join();

  const InstanceReleaser::Contention c = releaser.contention();
  EXPECT_EQ(c.writes, 3u);
  EXPECT_EQ(c.contended, 1u);
  EXPECT_GT(c.wait_ns, 0);
  EXPECT_EQ(c.max_wait_ns, c.wait_ns);
  // The first write held the mutex for at least the 50 ms; the second
  // waited for part of that, and for the first's bookkeeping after it.
  EXPECT_GE(c.write_ns, 50'000'000);
  EXPECT_LE(c.wait_ns, c.write_ns + 5'000'000);
}

}  // namespace
}  // namespace pn4d::service
