#include "cli/bag_batch.h"

#include <chrono>
#include <deque>
#include <map>
#include <memory>

#include "datasets/ros_cdr.h"
#include "datasets/rosbag2_sqlite.h"

namespace pn4d::cli {
namespace {

std::string GroundTruthTopic(const std::string& points_topic) {
  const size_t slash = points_topic.rfind('/');
  return (slash == std::string::npos ? std::string() : points_topic.substr(0, slash)) +
         "/ground_truth";
}

struct PendingFrame {
  int64_t timestamp_ns;  // the message's, in the bag
  int64_t stamp_ns;      // header.stamp
  std::string frame_id;
};

// Reads the ground truth of one points topic: stamp -> action label, and the clip label.
Status ReadTruth(const datasets::Rosbag2Reader& bag, const std::string& topic,
                 std::map<int64_t, int>* actions, int* clip) {
  const datasets::BagTopic* t = bag.FindTopic(GroundTruthTopic(topic));
  if (t == nullptr || t->type != datasets::kFrameLabelsType) return Status::Ok();
  datasets::BagReadFilter f;
  f.topic_ids = {t->id};
  return bag.Read(f, [&](const datasets::BagMessage& m) {
    datasets::RosFrameLabels l;
    PN4D_RETURN_IF_ERROR(datasets::DeserializeFrameLabels(m.data.data(), m.data.size(), &l)
                             .WithContext(t->name + " message " + std::to_string(m.id)));
    (*actions)[l.source_stamp_ns] = l.action_label;
    *clip = l.clip_label;
    return Status::Ok();
  });
}

}  // namespace

Status RelabelBag(const Model& model, const BagBatchOptions& options,
                  const std::function<void(int64_t frames)>& progress,
                  std::vector<TopicBatchResult>* results) {
  std::unique_ptr<datasets::Rosbag2Reader> bag;
  PN4D_RETURN_IF_ERROR(datasets::Rosbag2Reader::Open(options.bag, &bag));
  std::vector<const datasets::BagTopic*> topics;
  if (options.topics.empty()) {
    for (const datasets::BagTopic& t : bag->topics()) {
      if (t.type == datasets::kPointCloud2Type) topics.push_back(&t);
    }
    if (topics.empty()) {
      return Status::NotFound(options.bag + ": the bag has no " +
                              std::string(datasets::kPointCloud2Type) + " topic");
    }
  } else {
    for (const std::string& name : options.topics) {
      const datasets::BagTopic* t = bag->FindTopic(name);
      if (t == nullptr) return Status::NotFound(options.bag + ": no topic '" + name + "'");
      if (t->type != datasets::kPointCloud2Type) {
        return Status::InvalidArgument(options.bag + ": topic '" + name + "' is " + t->type +
                                       ", expected " + datasets::kPointCloud2Type);
      }
      topics.push_back(t);
    }
  }
  std::unique_ptr<datasets::Rosbag2Writer> out;
  if (!options.out.empty()) {
    PN4D_RETURN_IF_ERROR(datasets::Rosbag2Writer::Create(options.out, {}, &out));
  }
  const auto& action_names = model.action_classes();
  int64_t done = 0;
  results->clear();
  for (const datasets::BagTopic* topic : topics) {
    const auto start = std::chrono::steady_clock::now();
    TopicBatchResult r;
    r.topic = topic->name;
    std::map<int64_t, int> truth;
    PN4D_RETURN_IF_ERROR(ReadTruth(*bag, topic->name, &truth, &r.clip_truth));
    int64_t labels_topic = 0;
    if (out) {
      PN4D_RETURN_IF_ERROR(out->AddTopic(topic->name + "/labels", datasets::kFrameLabelsType,
                                         datasets::OfferedQosYaml(datasets::BagQos::kReliable),
                                         &labels_topic));
    }
    std::unique_ptr<StampedForward> windows;
    PN4D_RETURN_IF_ERROR(StampedForward::Create(
        &model, options.window,
        options.rate_aware ? StepRateGate::PeriodNs(model.frame_rate_hz()) : 0, &windows));
    std::deque<PendingFrame> pending;
    std::vector<FrameOutput> ready;
    // Labels the frames that became final: collects them and writes them out.
    auto drain = [&]() -> Status {
      ready.clear();
      windows->TakeReady(&ready);
      for (const FrameOutput& f : ready) {
        const PendingFrame p = std::move(pending.front());
        pending.pop_front();
        r.labels.push_back(f.action_label);
        const auto gt = truth.find(p.stamp_ns);
        r.truth.push_back(gt == truth.end() ? -1 : gt->second);
        if (!out) continue;
        datasets::RosFrameLabels l;
        l.stream_id = p.frame_id;
        l.seq = static_cast<uint64_t>(p.stamp_ns);  // ROS 2 headers have no seq: the stamp
        l.source_stamp_ns = p.stamp_ns;
        l.frame_index = static_cast<uint64_t>(f.frame_index);
        l.action_label = f.action_label;
        if (f.action_label >= 0) {
          l.confidence = f.action_probs[f.action_label];
          l.action_probs.assign(f.action_probs.data(),
                                f.action_probs.data() + f.action_probs.size());
          if (f.action_label < static_cast<int>(action_names.size())) {
            l.action_name = action_names[f.action_label];
          }
        }
        l.clip_label = f.clip_label;
        if (f.clip_label >= 0 && f.clip_label < f.clip_probs.size()) {
          l.clip_confidence = f.clip_probs[f.clip_label];
        }
        l.stepped = f.stepped;
        l.points_in = static_cast<uint32_t>(f.points_in);
        l.points_invalid = static_cast<uint32_t>(f.points_invalid);
        l.served_by = "pn4d batch";
        PN4D_RETURN_IF_ERROR(
            out->Write(labels_topic, p.timestamp_ns, datasets::SerializeFrameLabels(l)));
      }
      done += static_cast<int64_t>(ready.size());
      if (!ready.empty() && progress) progress(done);
      return Status::Ok();
    };
    datasets::BagReadFilter filter;
    filter.topic_ids = {topic->id};
    filter.from_ns = options.from_ns;
    filter.to_ns = options.to_ns;
    datasets::RosPointCloud2 cloud;
    PointCloud xyz;
    PN4D_RETURN_IF_ERROR(bag->Read(filter, [&](const datasets::BagMessage& m) {
      const std::string where = topic->name + " message " + std::to_string(m.id);
      PN4D_RETURN_IF_ERROR(datasets::DeserializePointCloud2(m.data.data(), m.data.size(), &cloud)
                               .WithContext(where));
      PN4D_RETURN_IF_ERROR(datasets::XyzFromPointCloud2(cloud, &xyz).WithContext(where));
      PN4D_RETURN_IF_ERROR(windows->Push(xyz.data(), static_cast<int>(xyz.rows()), cloud.stamp_ns())
                               .WithContext(where));
      pending.push_back({m.timestamp_ns, cloud.stamp_ns(), cloud.frame_id});
      return drain();
    }));
    PN4D_RETURN_IF_ERROR(windows->Finish());
    PN4D_RETURN_IF_ERROR(drain());
    r.frames = windows->frames_pushed();
    r.windows = windows->windows_run();
    r.clip_label = windows->clip_label();
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    results->push_back(std::move(r));
  }
  return out ? out->Close() : Status::Ok();
}

}  // namespace pn4d::cli
