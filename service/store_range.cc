#include "service/store_range.h"

#include "datasets/ros_cdr.h"
#include "service/recording_store.h"

namespace pn4d::service {
namespace {

std::string DescribeRange(const StoreRangeQuery& q) {
  return q.by_stamp ? "source stamps " + std::to_string(q.first_stamp_ns) + ".." +
                          std::to_string(q.last_stamp_ns) + " ns"
                    : "seqs " + std::to_string(q.first_seq) + ".." + std::to_string(q.last_seq);
}

}  // namespace

Status IndexStoreRange(const datasets::Rosbag2Reader& store, const StoreRangeQuery& query,
                       std::vector<StoreFrameRef>* frames) {
  frames->clear();
  const std::string prefix = StoreTopicPrefix(query.stream_id);
  const datasets::BagTopic* labels = store.FindTopic(prefix + "/labels");
  if (labels == nullptr || store.FindTopic(prefix + "/points") == nullptr) {
    return Status::NotFound("stream '" + query.stream_id + "' is not in the recording store (" +
                            store.db_path() + ", topics " + prefix + "/{points,labels})");
  }
  datasets::BagReadFilter filter;
  filter.topic_ids = {labels->id};
  datasets::RosFrameLabels l;
  PN4D_RETURN_IF_ERROR(store.Read(filter, [&](const datasets::BagMessage& m) {
    PN4D_RETURN_IF_ERROR(datasets::DeserializeFrameLabels(m.data.data(), m.data.size(), &l)
                             .WithContext(labels->name + " message " + std::to_string(m.id)));
    const bool in = query.by_stamp ? l.source_stamp_ns >= query.first_stamp_ns &&
                                         l.source_stamp_ns <= query.last_stamp_ns
                                   : l.seq >= query.first_seq && l.seq <= query.last_seq;
    if (in) frames->push_back({m.timestamp_ns, l.seq, l.source_stamp_ns});
    return Status::Ok();
  }));
  if (frames->empty()) {
    return Status::NotFound("stream '" + query.stream_id + "' has no frame with " +
                            DescribeRange(query) + " in the recording store");
  }
  return Status::Ok();
}

Status ReadStoreClouds(const datasets::Rosbag2Reader& store, const std::string& stream_id,
                       const std::vector<StoreFrameRef>& frames,
                       const std::function<Status(size_t k, const float* xyz, int points)>& visit,
                       int64_t* missing) {
  *missing = 0;
  if (frames.empty()) return Status::Ok();
  const std::string topic = StoreTopicPrefix(stream_id) + "/points";
  const datasets::BagTopic* points = store.FindTopic(topic);
  if (points == nullptr) {
    return Status::NotFound("stream '" + stream_id + "' has no " + topic + " in the store");
  }
  datasets::BagReadFilter filter;
  filter.topic_ids = {points->id};
  filter.from_ns = frames.front().timestamp_ns;
  filter.to_ns = frames.back().timestamp_ns;
  size_t k = 0;
  datasets::RosPointCloud2 cloud;
  PointCloud xyz;
  PN4D_RETURN_IF_ERROR(store.Read(filter, [&](const datasets::BagMessage& m) {
    // Frames whose cloud is gone (retention) come before this message.
    while (k < frames.size() && frames[k].timestamp_ns < m.timestamp_ns) {
      ++k;
      ++*missing;
    }
    // A cloud without a label in range (outside it, or its label deleted).
    if (k == frames.size() || frames[k].timestamp_ns != m.timestamp_ns) return Status::Ok();
    const std::string where = topic + " message " + std::to_string(m.id);
    PN4D_RETURN_IF_ERROR(
        datasets::DeserializePointCloud2(m.data.data(), m.data.size(), &cloud).WithContext(where));
    PN4D_RETURN_IF_ERROR(datasets::XyzFromPointCloud2(cloud, &xyz).WithContext(where));
    PN4D_RETURN_IF_ERROR(visit(k, xyz.data(), static_cast<int>(xyz.rows())));
    ++k;
    return Status::Ok();
  }));
  *missing += static_cast<int64_t>(frames.size() - k);
  return Status::Ok();
}

}  // namespace pn4d::service
