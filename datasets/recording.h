// Stream recordings: point cloud frames of one or more streams, in the order
// they were captured, for replay and load tests. A recording is a file of
// length-prefixed, checksummed protobuf records (idl/recording.proto) after a
// fixed header, so it can be appended to and read back in order, and a tail
// cut short by a crash loses only the last record: the reader stops there and
// reports a warning instead of failing.
//
// A writer or a reader belongs to one thread at a time; different objects
// may be used from different threads.
#pragma once

#include <cstdint>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "datasets/episode.h"

namespace pn4d::datasets {

struct RecordedFrame {
  std::string stream_id;
  uint64_t seq = 0;      // per-stream sequence number
  int64_t stamp_ns = 0;  // capture time
  PointCloud points;
  LidarFields lidar;  // empty when the sensor gives none
  // Optional ground truth: -1 / empty when absent.
  int action_label = -1;
  int clip_label = -1;
  std::vector<int> point_labels;
  int64_t episode_id = -1;
};

class RecordingWriter {
 public:
  // Creates `path`, or with `append` opens an existing recording (whose
  // header must be valid) and writes after its last record.
  static Status Open(const std::string& path, bool append, std::unique_ptr<RecordingWriter>* out);
  ~RecordingWriter();

  Status Write(const RecordedFrame& frame);
  Status Flush();
  Status Close();
  int64_t frames_written() const { return written_; }

 private:
  RecordingWriter() = default;
  std::string path_;
  std::ofstream file_;
  int64_t written_ = 0;
};

class RecordingReader {
 public:
  static Status Open(const std::string& path, std::unique_ptr<RecordingReader>* out);

  // Reads the next frame. At the end sets *end = true and returns Ok; a
  // truncated last record also ends the recording, with warning() set. A
  // record that is complete but fails its checksum or does not parse is
  // Corrupt, naming the file, the record index and its byte offset.
  Status Next(RecordedFrame* frame, bool* end);
  // Non-empty after a truncated tail was met: what was lost and where.
  const std::string& warning() const { return warning_; }
  int64_t frames_read() const { return read_; }

 private:
  RecordingReader() = default;
  std::string path_;
  std::ifstream file_;
  uint64_t file_bytes_ = 0;  // at Open: a record longer than what is left is a torn tail
  int64_t read_ = 0;
  std::string warning_;
};

}  // namespace pn4d::datasets
