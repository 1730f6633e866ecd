#include "datasets/ros_cdr.h"

#include <bit>
#include <cstring>
#include <type_traits>

namespace pn4d::datasets {
namespace {

constexpr size_t kHeaderBytes = 4;

// Little-endian CDR: each primitive is aligned to its size, measured from
// the end of the encapsulation header.
class CdrWriter {
 public:
  CdrWriter() : buf_{0x00, 0x01, 0x00, 0x00} {}

  template <typename T>
  void Put(T value) {
    static_assert(std::is_arithmetic_v<T>);
    Align(sizeof(T));
    const size_t at = buf_.size();
    buf_.resize(at + sizeof(T));
    std::memcpy(buf_.data() + at, &value, sizeof(T));
  }
  void PutBool(bool b) { Put<uint8_t>(b ? 1 : 0); }
  void PutString(const std::string& s) {
    Put<uint32_t>(static_cast<uint32_t>(s.size() + 1));
    buf_.insert(buf_.end(), s.begin(), s.end());
    buf_.push_back(0);
  }
  template <typename T>
  void PutSequence(const std::vector<T>& v) {
    Put<uint32_t>(static_cast<uint32_t>(v.size()));
    if (v.empty()) return;
    Align(sizeof(T));
    const size_t at = buf_.size();
    buf_.resize(at + v.size() * sizeof(T));
    std::memcpy(buf_.data() + at, v.data(), v.size() * sizeof(T));
  }
  std::vector<uint8_t> Take() { return std::move(buf_); }

 private:
  void Align(size_t n) {
    const size_t pos = buf_.size() - kHeaderBytes;
    buf_.resize(buf_.size() + (n - pos % n) % n, 0);
  }
  std::vector<uint8_t> buf_;
};

template <typename T>
T ByteSwap(T v) {
  uint8_t b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  for (size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
  std::memcpy(&v, b, sizeof(T));
  return v;
}

// Reads what CdrWriter writes, either endianness, every length checked.
class CdrReader {
 public:
  CdrReader(const uint8_t* data, size_t size, const char* type)
      : data_(data), size_(size), what_(type) {}

  Status Start() {
    if (size_ < kHeaderBytes) return Fail("shorter than the 4-byte CDR encapsulation header");
    if (data_[0] != 0x00 || (data_[1] != 0x00 && data_[1] != 0x01)) {
      return Fail("encapsulation " + std::to_string(data_[0]) + " " + std::to_string(data_[1]) +
                  " is not plain CDR (expected 0 0 big endian or 0 1 little endian)");
    }
    swap_ = (data_[1] == 0x01) != (std::endian::native == std::endian::little);
    pos_ = kHeaderBytes;
    return Status::Ok();
  }

  template <typename T>
  bool Get(T* out) {
    if (!Align(sizeof(T)) || size_ - pos_ < sizeof(T)) return false;
    std::memcpy(out, data_ + pos_, sizeof(T));
    if (swap_) *out = ByteSwap(*out);
    pos_ += sizeof(T);
    return true;
  }
  bool GetBool(bool* b) {
    uint8_t v = 0;
    if (!Get(&v)) return false;
    *b = v != 0;
    return true;
  }
  bool GetString(std::string* s) {
    uint32_t n = 0;
    if (!Get(&n) || n > size_ - pos_) return false;
    // A CDR string's length counts its terminating NUL; tolerate a 0 length.
    s->assign(reinterpret_cast<const char*>(data_ + pos_), n == 0 ? 0 : n - 1);
    pos_ += n;
    return true;
  }
  template <typename T>
  bool GetSequence(std::vector<T>* v) {
    uint32_t n = 0;
    if (!Get(&n)) return false;
    if (n == 0) {
      v->clear();
      return true;
    }
    if (!Align(sizeof(T)) || (size_ - pos_) / sizeof(T) < n) return false;
    v->resize(n);
    std::memcpy(v->data(), data_ + pos_, size_t{n} * sizeof(T));
    if (swap_ && sizeof(T) > 1) {
      for (T& x : *v) x = ByteSwap(x);
    }
    pos_ += size_t{n} * sizeof(T);
    return true;
  }
  // A sequence of structs: the count, checked against the bytes left
  // (every element takes at least `min_element_bytes`).
  bool GetCount(uint32_t* n, size_t min_element_bytes) {
    return Get(n) && *n <= (size_ - pos_) / min_element_bytes;
  }

  Status Truncated() const {
    return Fail("ends early or holds a length past its end at byte " + std::to_string(pos_) +
                " of " + std::to_string(size_));
  }

 private:
  bool Align(size_t n) {
    const size_t pad = (n - (pos_ - kHeaderBytes) % n) % n;
    if (size_ - pos_ < pad) return false;
    pos_ += pad;
    return true;
  }
  Status Fail(const std::string& why) const {
    return Status::Corrupt(std::string(what_) + " CDR message: " + why);
  }

  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
  bool swap_ = false;
  const char* what_;
};

}  // namespace

std::vector<uint8_t> SerializePointCloud2(const RosPointCloud2& m) {
  CdrWriter w;
  w.Put(m.stamp_sec);
  w.Put(m.stamp_nanosec);
  w.PutString(m.frame_id);
  w.Put(m.height);
  w.Put(m.width);
  w.Put<uint32_t>(static_cast<uint32_t>(m.fields.size()));
  for (const RosPointField& f : m.fields) {
    w.PutString(f.name);
    w.Put(f.offset);
    w.Put(f.datatype);
    w.Put(f.count);
  }
  w.PutBool(m.is_bigendian);
  w.Put(m.point_step);
  w.Put(m.row_step);
  w.PutSequence(m.data);
  w.PutBool(m.is_dense);
  return w.Take();
}

Status DeserializePointCloud2(const uint8_t* data, size_t size, RosPointCloud2* m) {
  CdrReader r(data, size, kPointCloud2Type);
  PN4D_RETURN_IF_ERROR(r.Start());
  *m = RosPointCloud2();
  uint32_t fields = 0;
  bool ok = r.Get(&m->stamp_sec) && r.Get(&m->stamp_nanosec) && r.GetString(&m->frame_id) &&
            r.Get(&m->height) && r.Get(&m->width) && r.GetCount(&fields, 13);
  if (ok) m->fields.resize(fields);
  for (uint32_t i = 0; ok && i < fields; ++i) {
    RosPointField& f = m->fields[i];
    ok = r.GetString(&f.name) && r.Get(&f.offset) && r.Get(&f.datatype) && r.Get(&f.count);
  }
  ok = ok && r.GetBool(&m->is_bigendian) && r.Get(&m->point_step) && r.Get(&m->row_step) &&
       r.GetSequence(&m->data) && r.GetBool(&m->is_dense);
  return ok ? Status::Ok() : r.Truncated();
}

std::vector<uint8_t> SerializeFrameLabels(const RosFrameLabels& m) {
  CdrWriter w;
  w.PutString(m.stream_id);
  w.Put(m.seq);
  w.Put(m.source_stamp_ns);
  w.Put(m.episode_id);
  w.Put(m.status);
  w.PutString(m.status_detail);
  w.Put(m.dropped_queue_full);
  w.Put(m.dropped_duplicate);
  w.Put(m.dropped_shutdown);
  w.Put(m.seq_gap);
  w.Put(m.frame_index);
  w.Put(m.action_label);
  w.PutString(m.action_name);
  w.Put(m.confidence);
  w.PutSequence(m.action_probs);
  w.Put(m.clip_label);
  w.Put(m.clip_confidence);
  w.PutSequence(m.point_labels);
  w.PutSequence(m.labelled_xyz);
  w.PutSequence(m.feature);
  w.Put(m.points_in);
  w.Put(m.points_invalid);
  const RosLatency& l = m.latency;
  w.Put(l.received_ns);
  w.Put(l.decode_ns);
  w.Put(l.queue_wait_ns);
  w.Put(l.extract_ns);
  w.Put(l.temporal_ns);
  w.Put(l.step_ns);
  w.Put(l.publish_ns);
  w.PutString(m.served_by);
  w.PutBool(m.stepped);
  return w.Take();
}

Status DeserializeFrameLabels(const uint8_t* data, size_t size, RosFrameLabels* m) {
  CdrReader r(data, size, kFrameLabelsType);
  PN4D_RETURN_IF_ERROR(r.Start());
  *m = RosFrameLabels();
  RosLatency& l = m->latency;
  const bool ok = r.GetString(&m->stream_id) && r.Get(&m->seq) && r.Get(&m->source_stamp_ns) &&
                  r.Get(&m->episode_id) && r.Get(&m->status) && r.GetString(&m->status_detail) &&
                  r.Get(&m->dropped_queue_full) && r.Get(&m->dropped_duplicate) &&
                  r.Get(&m->dropped_shutdown) && r.Get(&m->seq_gap) && r.Get(&m->frame_index) &&
                  r.Get(&m->action_label) && r.GetString(&m->action_name) &&
                  r.Get(&m->confidence) && r.GetSequence(&m->action_probs) &&
                  r.Get(&m->clip_label) && r.Get(&m->clip_confidence) &&
                  r.GetSequence(&m->point_labels) && r.GetSequence(&m->labelled_xyz) &&
                  r.GetSequence(&m->feature) && r.Get(&m->points_in) && r.Get(&m->points_invalid) &&
                  r.Get(&l.received_ns) && r.Get(&l.decode_ns) && r.Get(&l.queue_wait_ns) &&
                  r.Get(&l.extract_ns) && r.Get(&l.temporal_ns) && r.Get(&l.step_ns) &&
                  r.Get(&l.publish_ns) && r.GetString(&m->served_by) && r.GetBool(&m->stepped);
  return ok ? Status::Ok() : r.Truncated();
}

RosPointCloud2 PointCloud2FromXyz(const PointCloud& points, const std::string& frame_id,
                                  int64_t stamp_ns) {
  RosPointCloud2 c;
  c.stamp_sec = static_cast<int32_t>(stamp_ns / 1'000'000'000);
  c.stamp_nanosec = static_cast<uint32_t>(stamp_ns % 1'000'000'000);
  c.frame_id = frame_id;
  c.height = 1;
  c.width = static_cast<uint32_t>(points.rows());
  c.fields = {{"x", 0, 7, 1}, {"y", 4, 7, 1}, {"z", 8, 7, 1}};
  c.is_bigendian = false;
  c.point_step = 12;
  c.row_step = 12 * c.width;
  c.data.resize(static_cast<size_t>(points.size()) * sizeof(float));
  std::memcpy(c.data.data(), points.data(), c.data.size());
  c.is_dense = true;
  return c;
}

Status XyzFromPointCloud2(const RosPointCloud2& m, PointCloud* points) {
  auto bad = [&](const std::string& why) {
    return Status::InvalidArgument("PointCloud2 (frame_id '" + m.frame_id + "'): " + why);
  };
  uint32_t offset[3];
  const char* names[3] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    const RosPointField* found = nullptr;
    for (const RosPointField& f : m.fields) {
      if (f.name == names[k]) found = &f;
    }
    if (found == nullptr) return bad(std::string("no field '") + names[k] + "'");
    if (found->datatype != 7) {
      return bad(std::string("field '") + names[k] + "' has datatype " +
                 std::to_string(found->datatype) + ", expected FLOAT32 (7)");
    }
    if (uint64_t{found->offset} + 4 > m.point_step) {
      return bad(std::string("field '") + names[k] + "' at offset " +
                 std::to_string(found->offset) + " does not fit point_step " +
                 std::to_string(m.point_step));
    }
    offset[k] = found->offset;
  }
  const uint64_t row_bytes = uint64_t{m.width} * m.point_step;
  if (m.row_step < row_bytes) {
    return bad("row_step " + std::to_string(m.row_step) + " < width x point_step " +
               std::to_string(row_bytes));
  }
  if (uint64_t{m.row_step} * m.height != m.data.size()) {
    return bad("data holds " + std::to_string(m.data.size()) + " bytes, expected row_step x " +
               "height = " + std::to_string(uint64_t{m.row_step} * m.height));
  }
  const bool swap = m.is_bigendian != (std::endian::native == std::endian::big);
  points->resize(static_cast<Eigen::Index>(uint64_t{m.width} * m.height), 3);
  Eigen::Index i = 0;
  for (uint32_t row = 0; row < m.height; ++row) {
    const uint8_t* p = m.data.data() + size_t{row} * m.row_step;
    for (uint32_t col = 0; col < m.width; ++col, p += m.point_step, ++i) {
      for (int k = 0; k < 3; ++k) {
        float v;
        std::memcpy(&v, p + offset[k], sizeof(float));
        (*points)(i, k) = swap ? ByteSwap(v) : v;
      }
    }
  }
  return Status::Ok();
}

}  // namespace pn4d::datasets
