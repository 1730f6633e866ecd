#include "datasets/recording.h"

#include <algorithm>
#include <cstring>
#include <filesystem>

#include "datasets/crc32.h"
#include "pn4d/proto/recording.pb.h"

namespace pn4d::datasets {
namespace {

// File header: magic, then the format version (little-endian u32), then a
// reserved u32. Each record: payload length (u32), CRC-32 of the payload
// (u32), payload (a proto::RecordedFrame).
constexpr char kMagic[8] = {'P', 'N', '4', 'D', 'R', 'E', 'C', '\n'};
constexpr uint32_t kVersion = 1;
constexpr size_t kHeaderSize = 16;
constexpr size_t kRecordHeaderSize = 8;
constexpr uint32_t kMaxRecordBytes = 1u << 30;

void PutU32(char* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<char>((v >> (8 * i)) & 0xFF);
}

uint32_t GetU32(const char* p) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(static_cast<uint8_t>(p[i])) << (8 * i);
  return v;
}

Status CheckHeader(std::istream& in, const std::string& path) {
  char header[kHeaderSize];
  in.read(header, kHeaderSize);
  if (in.gcount() != static_cast<std::streamsize>(kHeaderSize) ||
      std::memcmp(header, kMagic, sizeof(kMagic)) != 0) {
    return Status::Corrupt(path + ": not a pn4d recording (bad or missing header)");
  }
  const uint32_t version = GetU32(header + 8);
  if (version != kVersion) {
    return Status::Unsupported(path + ": recording format version " + std::to_string(version) +
                               ", expected " + std::to_string(kVersion));
  }
  return Status::Ok();
}

void ToProto(const RecordedFrame& f, proto::RecordedFrame* p) {
  p->set_stream_id(f.stream_id);
  p->set_seq(f.seq);
  p->set_stamp_ns(f.stamp_ns);
  p->mutable_points()->Add(f.points.data(), f.points.data() + f.points.size());
  p->mutable_intensity()->Add(f.lidar.intensity.begin(), f.lidar.intensity.end());
  p->mutable_ring()->Add(f.lidar.ring.begin(), f.lidar.ring.end());
  p->mutable_time()->Add(f.lidar.time.begin(), f.lidar.time.end());
  p->set_action_label_plus1(f.action_label + 1);
  p->set_clip_label_plus1(f.clip_label + 1);
  p->mutable_point_labels()->Add(f.point_labels.begin(), f.point_labels.end());
  p->set_episode_id_plus1(f.episode_id + 1);
}

Status FromProto(const proto::RecordedFrame& p, RecordedFrame* f, const std::string& where) {
  if (p.points_size() % 3 != 0) {
    return Status::Corrupt(where + ": " + std::to_string(p.points_size()) +
                           " point coordinates, expected a multiple of 3");
  }
  const int n = p.points_size() / 3;
  auto matches = [n](int size) { return size == 0 || size == n; };
  if (!matches(p.intensity_size()) || !matches(p.ring_size()) || !matches(p.time_size()) ||
      !matches(p.point_labels_size())) {
    return Status::Corrupt(where + ": per-point fields do not have one entry per point (" +
                           std::to_string(n) + ")");
  }
  f->stream_id = p.stream_id();
  f->seq = p.seq();
  f->stamp_ns = p.stamp_ns();
  f->points.resize(n, 3);
  std::copy(p.points().begin(), p.points().end(), f->points.data());
  f->lidar.intensity.assign(p.intensity().begin(), p.intensity().end());
  f->lidar.ring.assign(p.ring().begin(), p.ring().end());
  f->lidar.time.assign(p.time().begin(), p.time().end());
  f->action_label = p.action_label_plus1() - 1;
  f->clip_label = p.clip_label_plus1() - 1;
  f->point_labels.assign(p.point_labels().begin(), p.point_labels().end());
  f->episode_id = p.episode_id_plus1() - 1;
  return Status::Ok();
}

// Byte offset just past the last complete, checksum-valid record; any bytes
// after it are a torn tail.
Status ValidEnd(const std::string& path, std::streamoff* end) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::IoError(path + ": cannot open for reading");
  PN4D_RETURN_IF_ERROR(CheckHeader(in, path));
  std::streamoff pos = kHeaderSize;
  std::string payload;
  while (true) {
    char head[kRecordHeaderSize];
    in.read(head, kRecordHeaderSize);
    if (in.gcount() != static_cast<std::streamsize>(kRecordHeaderSize)) break;
    const uint32_t size = GetU32(head);
    if (size > kMaxRecordBytes) break;
    payload.resize(size);
    in.read(payload.data(), size);
    if (in.gcount() != static_cast<std::streamsize>(size)) break;
    if (Crc32(payload.data(), size) != GetU32(head + 4)) break;
    pos += static_cast<std::streamoff>(kRecordHeaderSize + size);
  }
  *end = pos;
  return Status::Ok();
}

}  // namespace

Status RecordingWriter::Open(const std::string& path, bool append,
                             std::unique_ptr<RecordingWriter>* out) {
  std::unique_ptr<RecordingWriter> w(new RecordingWriter());
  w->path_ = path;
  std::error_code ec;
  if (append && std::filesystem::exists(path, ec)) {
    // Cut a torn tail first, so new records follow the last good one.
    std::streamoff end = 0;
    PN4D_RETURN_IF_ERROR(ValidEnd(path, &end));
    std::filesystem::resize_file(path, static_cast<uintmax_t>(end), ec);
    if (ec) return Status::IoError(path + ": cannot trim the torn tail: " + ec.message());
    w->file_.open(path, std::ios::binary | std::ios::app);
    if (!w->file_) return Status::IoError(path + ": cannot open for appending");
  } else {
    w->file_.open(path, std::ios::binary | std::ios::trunc);
    if (!w->file_) return Status::IoError(path + ": cannot create");
    char header[kHeaderSize] = {};
    std::memcpy(header, kMagic, sizeof(kMagic));
    PutU32(header + 8, kVersion);
    w->file_.write(header, kHeaderSize);
    if (!w->file_) return Status::IoError(path + ": cannot write the header");
  }
  *out = std::move(w);
  return Status::Ok();
}

RecordingWriter::~RecordingWriter() { (void)Close(); }

Status RecordingWriter::Write(const RecordedFrame& frame) {
  if (!file_.is_open()) return Status::InvalidArgument(path_ + ": Write after Close");
  const int n = static_cast<int>(frame.points.rows());
  auto matches = [n](size_t size) { return size == 0 || size == static_cast<size_t>(n); };
  if (!matches(frame.lidar.intensity.size()) || !matches(frame.lidar.ring.size()) ||
      !matches(frame.lidar.time.size()) || !matches(frame.point_labels.size())) {
    return Status::InvalidArgument(
        path_ + ": frame seq " + std::to_string(frame.seq) +
        ": per-point fields must be empty or have one entry per point (" + std::to_string(n) + ")");
  }
  proto::RecordedFrame p;
  ToProto(frame, &p);
  const std::string payload = p.SerializeAsString();
  if (payload.size() > kMaxRecordBytes) {
    return Status::InvalidArgument(path_ + ": frame seq " + std::to_string(frame.seq) + " is " +
                                   std::to_string(payload.size()) + " bytes, over the 1 GiB limit");
  }
  char head[kRecordHeaderSize];
  PutU32(head, static_cast<uint32_t>(payload.size()));
  PutU32(head + 4, Crc32(payload.data(), payload.size()));
  file_.write(head, kRecordHeaderSize);
  file_.write(payload.data(), static_cast<std::streamsize>(payload.size()));
  if (!file_)
    return Status::IoError(path_ + ": write failed at record " + std::to_string(written_));
  ++written_;
  return Status::Ok();
}

Status RecordingWriter::Flush() {
  if (!file_.is_open()) return Status::Ok();
  file_.flush();
  return file_ ? Status::Ok() : Status::IoError(path_ + ": flush failed");
}

Status RecordingWriter::Close() {
  if (!file_.is_open()) return Status::Ok();
  file_.close();
  return file_ ? Status::Ok() : Status::IoError(path_ + ": close failed");
}

Status RecordingReader::Open(const std::string& path, std::unique_ptr<RecordingReader>* out) {
  std::unique_ptr<RecordingReader> r(new RecordingReader());
  r->path_ = path;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return Status::NotFound(path + ": no such file");
  r->file_bytes_ = std::filesystem::file_size(path, ec);
  r->file_.open(path, std::ios::binary);
  if (ec || !r->file_) return Status::IoError(path + ": cannot open for reading");
  PN4D_RETURN_IF_ERROR(CheckHeader(r->file_, path));
  *out = std::move(r);
  return Status::Ok();
}

Status RecordingReader::Next(RecordedFrame* frame, bool* end) {
  *end = false;
  if (!warning_.empty() || !file_.is_open()) {
    *end = true;
    return Status::Ok();
  }
  const std::streamoff offset = file_.tellg();
  const std::string where =
      path_ + ": record " + std::to_string(read_) + " at byte " + std::to_string(offset);
  char head[kRecordHeaderSize];
  file_.read(head, kRecordHeaderSize);
  const std::streamsize got = file_.gcount();
  if (got == 0) {
    *end = true;
    return Status::Ok();
  }
  if (got != static_cast<std::streamsize>(kRecordHeaderSize)) {
    warning_ = where + ": truncated record header (" + std::to_string(got) +
               " of 8 bytes); the recording ends after " + std::to_string(read_) + " frames";
    *end = true;
    return Status::Ok();
  }
  const uint32_t size = GetU32(head);
  if (size > kMaxRecordBytes) {
    return Status::Corrupt(where + ": record length " + std::to_string(size) +
                           " exceeds the 1 GiB limit");
  }
  // A length over what the file holds is a torn tail: found before the
  // payload is allocated (fuzz_recording: up to 1 GiB for 8 bytes of file).
  // The file may have grown since (a writer appending): looked up again then.
  if (size > file_bytes_ - static_cast<uint64_t>(offset) - kRecordHeaderSize) {
    std::error_code ec;
    const uint64_t now = std::filesystem::file_size(path_, ec);
    if (!ec) file_bytes_ = std::max(file_bytes_, now);
  }
  const uint64_t left = file_bytes_ - static_cast<uint64_t>(offset) - kRecordHeaderSize;
  std::string payload(std::min<uint64_t>(size, left), '\0');
  file_.read(payload.data(), static_cast<std::streamsize>(payload.size()));
  if (size > left || file_.gcount() != static_cast<std::streamsize>(size)) {
    warning_ = where + ": truncated record (" + std::to_string(file_.gcount()) + " of " +
               std::to_string(size) + " bytes); the recording ends after " + std::to_string(read_) +
               " frames";
    *end = true;
    return Status::Ok();
  }
  if (Crc32(payload.data(), size) != GetU32(head + 4)) {
    return Status::Corrupt(where + ": checksum mismatch");
  }
  proto::RecordedFrame p;
  if (!p.ParseFromString(payload)) return Status::Corrupt(where + ": payload does not parse");
  PN4D_RETURN_IF_ERROR(FromProto(p, frame, where));
  ++read_;
  return Status::Ok();
}

}  // namespace pn4d::datasets
