// StoreRange: one stream's frames read back from the recording store
// (service/recording_store.h) for the batch endpoint, by seq or by source
// stamp, for a range of any length, in two streaming passes:
//   1. Index: the stream's labels topic, in (timestamp, row id) order; each
//      label in range gives the frame's seq, source stamp and the message
//      timestamp its cloud was stored under (a frame's cloud and label share
//      it, the service's wall clock at receipt). Memory: 24 B a frame.
//   2. Clouds: the stream's points topic between the first and last indexed
//      timestamps, each cloud paired with its label by timestamp, handed to a
//      visitor one at a time.
// A frame whose cloud or label retention deleted in between is skipped and
// counted. The store is SQLite in WAL mode, so a reader runs beside the
// service's writer and sees what was committed when each pass began.
//
// A plain function of its arguments: one reader per request.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "common/status.h"
#include "datasets/rosbag2_sqlite.h"

namespace pn4d::service {

struct StoreRangeQuery {
  std::string stream_id;
  bool by_stamp = false;  // [first_stamp_ns, last_stamp_ns] of source stamps, else seqs
  uint64_t first_seq = 0, last_seq = 0;
  int64_t first_stamp_ns = 0, last_stamp_ns = 0;
};

struct StoreFrameRef {
  int64_t timestamp_ns = 0;  // the message timestamp of the frame's cloud and label
  uint64_t seq = 0;
  int64_t stamp_ns = 0;  // the frame's source stamp
};

// Pass 1. NotFound, naming the stream and the range, when the store has no
// such stream or no frame of it in range.
Status IndexStoreRange(const datasets::Rosbag2Reader& store, const StoreRangeQuery& query,
                       std::vector<StoreFrameRef>* frames);

// Pass 2 over `frames` from IndexStoreRange: `visit(k, xyz, num_points)` for
// each frame k whose cloud is there, in order. `missing` counts the frames
// without one. A visitor's error stops the read and is returned.
Status ReadStoreClouds(const datasets::Rosbag2Reader& store, const std::string& stream_id,
                       const std::vector<StoreFrameRef>& frames,
                       const std::function<Status(size_t k, const float* xyz, int points)>& visit,
                       int64_t* missing);

}  // namespace pn4d::service
