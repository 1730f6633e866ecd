#include "clients/replay.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>

#include "clients/point_cloud2.h"
#include "common/format.h"
#include "datasets/ros_cdr.h"
#include "datasets/rosbag2_sqlite.h"
#include "wire/topic_names.h"

namespace pn4d::clients {
namespace {

using Clock = std::chrono::steady_clock;

struct Sent {
  int truth = -1;
  Clock::time_point at;
};

// Every frame of the recording, grouped by stream in recorded order.
Status LoadRecording(const std::string& path,
                     std::vector<std::vector<datasets::RecordedFrame>>* out) {
  std::unique_ptr<datasets::RecordingReader> reader;
  PN4D_RETURN_IF_ERROR(datasets::RecordingReader::Open(path, &reader));
  std::map<std::string, size_t> index;
  for (;;) {
    datasets::RecordedFrame f;
    bool end = false;
    PN4D_RETURN_IF_ERROR(reader->Next(&f, &end));
    if (end) break;
    auto [it, fresh] = index.emplace(f.stream_id, out->size());
    if (fresh) out->emplace_back();
    (*out)[it->second].push_back(std::move(f));
  }
  if (out->empty()) return Status::InvalidArgument("recording " + path + " holds no frame");
  return Status::Ok();
}

// Every PointCloud2 topic of a ROS 2 bag as a recorded stream (stamped with
// its messages' timestamps), with the ground truth beside it, if any.
Status LoadBag(const std::string& path, std::vector<std::vector<datasets::RecordedFrame>>* out,
               std::vector<std::string>* topics) {
  std::unique_ptr<datasets::Rosbag2Reader> bag;
  PN4D_RETURN_IF_ERROR(datasets::Rosbag2Reader::Open(path, &bag));
  for (const datasets::BagTopic& topic : bag->topics()) {
    if (topic.type != datasets::kPointCloud2Type) continue;
    std::map<int64_t, datasets::RosFrameLabels> truth;  // by source stamp
    const size_t slash = topic.name.rfind('/');
    const datasets::BagTopic* gt = bag->FindTopic(topic.name.substr(0, slash) + "/ground_truth");
    if (gt != nullptr && gt->type == datasets::kFrameLabelsType) {
      datasets::BagReadFilter f;
      f.topic_ids = {gt->id};
      PN4D_RETURN_IF_ERROR(bag->Read(f, [&](const datasets::BagMessage& m) {
        datasets::RosFrameLabels l;
        PN4D_RETURN_IF_ERROR(datasets::DeserializeFrameLabels(m.data.data(), m.data.size(), &l)
                                 .WithContext(path + " " + gt->name));
        truth[l.source_stamp_ns] = std::move(l);
        return Status::Ok();
      }));
    }
    std::vector<datasets::RecordedFrame> frames;
    datasets::BagReadFilter f;
    f.topic_ids = {topic.id};
    datasets::RosPointCloud2 cloud;
    PN4D_RETURN_IF_ERROR(bag->Read(f, [&](const datasets::BagMessage& m) {
      const std::string where = path + " " + topic.name + " message " + std::to_string(m.id);
      PN4D_RETURN_IF_ERROR(datasets::DeserializePointCloud2(m.data.data(), m.data.size(), &cloud)
                               .WithContext(where));
      datasets::RecordedFrame r;
      PN4D_RETURN_IF_ERROR(datasets::XyzFromPointCloud2(cloud, &r.points).WithContext(where));
      r.stream_id = cloud.frame_id;
      r.seq = frames.size();
      r.stamp_ns = m.timestamp_ns;
      const auto t = truth.find(cloud.stamp_ns());
      if (t != truth.end()) {
        r.action_label = t->second.action_label;
        r.clip_label = t->second.clip_label;
        r.episode_id = static_cast<int64_t>(t->second.episode_id);
      }
      frames.push_back(std::move(r));
      return Status::Ok();
    }));
    if (!frames.empty()) {
      out->push_back(std::move(frames));
      topics->push_back(topic.name);
    }
  }
  if (out->empty()) {
    return Status::InvalidArgument("bag " + path + " holds no " +
                                   std::string(datasets::kPointCloud2Type) + " message");
  }
  return Status::Ok();
}

// One recorded stream as a sequence with its recorded ground truth (-1 where
// the recording has none, which then never counts as correct) and stamps.
Status ToEpisode(const std::vector<datasets::RecordedFrame>& frames, datasets::Episode* ep,
                 std::vector<int64_t>* stamps) {
  *ep = datasets::Episode();
  stamps->clear();
  ep->id = frames.front().episode_id < 0 ? 0 : frames.front().episode_id;
  for (const auto& f : frames) {
    ep->frames.push_back(f.points);
    ep->action_labels.push_back(f.action_label);
    stamps->push_back(f.stamp_ns);
  }
  return Status::Ok();
}

}  // namespace

std::string ReplayReport::ToMarkdown() const {
  std::ostringstream os;
  os << "| stream | sent | labelled | dropped | refused | accuracy % | p50 ms | p99 ms |\n"
     << "|---|---:|---:|---:|---:|---:|---:|---:|\n";
  auto row = [&](const StreamReplayStats& s) {
    const double acc = s.labelled_ok ? 100.0 * s.correct / s.labelled_ok : 0.0;
    char buf[256];
    std::snprintf(buf, sizeof(buf), "| %s | %lld | %lld | %lld | %lld | %.1f | %.2f | %.2f |\n",
                  s.stream_id.c_str(), static_cast<long long>(s.frames_sent),
                  static_cast<long long>(s.labelled_ok), static_cast<long long>(s.dropped),
                  static_cast<long long>(s.refused), acc, NearestRankPercentile(s.latency_ms, 0.5),
                  NearestRankPercentile(s.latency_ms, 0.99));
    os << buf;
  };
  for (const auto& s : streams) row(s);
  row(total);
  return os.str();
}

Status RunReplay(Client* client, const ReplayOptions& opt,
                 const std::function<void(int64_t, int64_t)>& progress, ReplayReport* report) {
  if (opt.robots < 1 || opt.rate_hz <= 0 || opt.episodes_per_robot < 1) {
    return Status::InvalidArgument("replay needs robots >= 1, rate > 0 and episodes >= 1");
  }
  std::unique_ptr<datasets::Synth4D> synth;
  std::vector<std::vector<datasets::RecordedFrame>> recorded;  // per recorded stream
  std::vector<std::string> bag_topics;                         // the bag's, per recorded stream
  if (!opt.recording.empty() && !opt.bag.empty()) {
    return Status::InvalidArgument("replay takes a recording or a bag, not both");
  }
  if (opt.bag_topics && opt.bag.empty()) {
    return Status::InvalidArgument("replay: publishing on the bag's topics needs a bag");
  }
  if (!opt.bag.empty()) {
    PN4D_RETURN_IF_ERROR(LoadBag(opt.bag, &recorded, &bag_topics));
  } else if (!opt.recording.empty()) {
    PN4D_RETURN_IF_ERROR(LoadRecording(opt.recording, &recorded));
  } else {
    PN4D_RETURN_IF_ERROR(datasets::Synth4D::Create(opt.synth, &synth));
  }

  // Robot r's stream id and, for PointCloud2, the ROS topic it publishes on.
  const int num_robots = opt.bag_topics ? static_cast<int>(recorded.size()) : opt.robots;
  std::vector<std::string> ids(num_robots), cloud_topics(num_robots, opt.cloud_topic);
  for (int r = 0; r < num_robots; ++r) {
    ids[r] = opt.stream_prefix + std::to_string(r);
    if (!opt.bag_topics) continue;
    cloud_topics[r] = bag_topics[r].substr(bag_topics[r].front() == '/' ? 1 : 0);
    ids[r] = opt.stream_id_from_frame_id
                 ? recorded[r].front().stream_id
                 : wire::StreamIdFromRosTopic(wire::RosTopicName(cloud_topics[r]));
  }
  const ReplayFormat format = opt.bag_topics ? ReplayFormat::kPointCloud2 : opt.format;
  std::mutex mu;
  std::map<std::string, std::map<uint64_t, Sent>> sent;  // stream -> seq -> frame
  std::map<std::string, StreamReplayStats> stats;
  std::atomic<int64_t> frames_sent{0}, labels{0};
  for (int r = 0; r < num_robots; ++r) stats[ids[r]].stream_id = ids[r];
  if (static_cast<int>(stats.size()) != num_robots) {
    return Status::InvalidArgument(
        "replay: two of the bag's topics give the same stream id (" +
        std::string(opt.stream_id_from_frame_id ? "frame ids" : "topic names") + ")");
  }
  PN4D_RETURN_IF_ERROR(client->SubscribeLabels([&](const msg::FrameLabels& l) {
    const auto now = Clock::now();
    std::lock_guard lock(mu);
    auto st = stats.find(l.stream_id());
    if (st == stats.end()) return;
    StreamReplayStats& s = st->second;
    s.dropped += l.dropped_queue_full() + l.dropped_duplicate() + l.dropped_shutdown();
    auto it = sent[l.stream_id()].find(l.seq());
    if (it == sent[l.stream_id()].end()) return;  // an end-of-session status
    ++s.labels;
    labels.fetch_add(1);
    switch (l.status()) {
      case msg::STATUS_OK:
      case msg::STATUS_SESSION_RESET_EPISODE:
      case msg::STATUS_SESSION_RESET_SEQ:
        ++s.labelled_ok;
        s.correct += l.action_label() == it->second.truth;
        s.latency_ms.push_back(
            std::chrono::duration<double, std::milli>(now - it->second.at).count());
        break;
      case msg::STATUS_INVALID_INPUT:
      case msg::STATUS_REJECTED_SESSION_LIMIT:
        ++s.refused;
        break;
      default:
        break;
    }
  }));
  bool ready = true;
  if (format == ReplayFormat::kNative) {
    ready = client->WaitForService(10000, opt.replicas);
  } else {
    for (const std::string& topic :
         std::set<std::string>(cloud_topics.begin(), cloud_topics.end())) {
      ready = ready && client->WaitForCloudReader(topic, 10000);
    }
  }
  if (!ready) {
    client->UnsubscribeLabels();
    return Status::IoError(
        "no pn4d-serve reader matched within 10 s (domain, profile and topic "
        "must match the service's" +
        std::string(opt.replicas > 1
                        ? "; --replicas " + std::to_string(opt.replicas) + " asks for that many"
                        : "") +
        ")");
  }

  const auto start = Clock::now();
  std::vector<std::thread> robots;
  std::vector<Status> errors(num_robots);
  for (int r = 0; r < num_robots; ++r) {
    robots.emplace_back([&, r] {
      const std::string& id = ids[r];
      const auto period = std::chrono::duration_cast<Clock::duration>(
          std::chrono::duration<double>(1.0 / opt.rate_hz));
      auto next = Clock::now();
      uint64_t seq = 0;
      const int rounds = recorded.empty() ? opt.episodes_per_robot : 1;
      for (int k = 0; k < rounds; ++k) {
        const int64_t index =
            opt.first_episode + static_cast<int64_t>(r) * opt.episodes_per_robot + k;
        datasets::Episode ep;
        std::vector<int64_t> stamps;
        const Status gen = recorded.empty()
                               ? synth->Generate(index, &ep)
                               : ToEpisode(recorded[r % recorded.size()], &ep, &stamps);
        if (!gen.ok()) {
          errors[r] = gen;
          return;
        }
        const auto first = next;
        for (int t = 0; t < ep.num_frames(); ++t) {
          if (opt.speed > 0 && !stamps.empty()) {
            // As recorded, `speed` times faster.
            next = first +
                   std::chrono::duration_cast<Clock::duration>(
                       std::chrono::duration<double>((stamps[t] - stamps[0]) * 1e-9 / opt.speed));
            std::this_thread::sleep_until(next);
          } else {
            std::this_thread::sleep_until(next);
            next += period;
          }
          const int64_t stamp = std::chrono::duration_cast<std::chrono::nanoseconds>(
                                    std::chrono::system_clock::now().time_since_epoch())
                                    .count();
          // PointCloud2 carries no seq: the service uses the stamp instead.
          const uint64_t key = format == ReplayFormat::kNative ? seq : static_cast<uint64_t>(stamp);
          {
            std::lock_guard lock(mu);
            sent[id][key] = Sent{ep.action_labels[t], Clock::now()};
            ++stats[id].frames_sent;
          }
          Status st;
          if (format == ReplayFormat::kNative) {
            msg::PointFrame f;
            f.stream_id(id);
            f.seq(seq);
            f.episode_id(static_cast<uint64_t>(recorded.empty() ? index : ep.id));
            f.source_stamp_ns(stamp);
            f.xyz().assign(ep.frames[t].data(), ep.frames[t].data() + ep.frames[t].size());
            st = client->PublishFrame(f);
          } else {
            // As recorded: the bag's frame id, on the bag's topic.
            const std::string& frame_id = opt.bag_topics ? recorded[r].front().stream_id : id;
            st = client->PublishCloud(cloud_topics[r], ToCloud(ep.frames[t], frame_id, stamp));
          }
          if (!st.ok()) {
            errors[r] = st;
            return;
          }
          ++seq;
          frames_sent.fetch_add(1);
        }
      }
    });
  }
  // Progress from this thread while the robots run.
  std::atomic<bool> done{false};
  std::thread joiner([&] {
    for (auto& t : robots) t.join();
    done.store(true);
  });
  auto last_progress = Clock::now();
  while (!done.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    if (progress && Clock::now() - last_progress > std::chrono::seconds(1)) {
      progress(frames_sent.load(), labels.load());
      last_progress = Clock::now();
    }
  }
  joiner.join();
  for (const Status& st : errors) {
    if (!st.ok()) {
      client->UnsubscribeLabels();
      return st;
    }
  }
  const auto deadline = Clock::now() + std::chrono::milliseconds(opt.trailing_wait_ms);
  while (Clock::now() < deadline && labels.load() < frames_sent.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (progress) progress(frames_sent.load(), labels.load());
  client->UnsubscribeLabels();  // the callback refers to this frame's locals

  std::lock_guard lock(mu);
  *report = ReplayReport();
  report->seconds = std::chrono::duration<double>(Clock::now() - start).count();
  report->total.stream_id = "total";
  for (auto& [id, s] : stats) {
    report->total.frames_sent += s.frames_sent;
    report->total.labels += s.labels;
    report->total.labelled_ok += s.labelled_ok;
    report->total.correct += s.correct;
    report->total.dropped += s.dropped;
    report->total.refused += s.refused;
    report->total.latency_ms.insert(report->total.latency_ms.end(), s.latency_ms.begin(),
                                    s.latency_ms.end());
    report->streams.push_back(s);
  }
  return Status::Ok();
}

}  // namespace pn4d::clients
