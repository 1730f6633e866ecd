#include "engine/session_state.h"

#include <cstring>
#include <limits>

namespace pn4d {
namespace {

// PN4DSES2 appends the clip max and the published action label to
// PN4DSES1's layout.
constexpr char kMagic[8] = {'P', 'N', '4', 'D', 'S', 'E', 'S', '2'};
constexpr char kMagicV1[8] = {'P', 'N', '4', 'D', 'S', 'E', 'S', '1'};

void PutU64(std::string* out, uint64_t v) { out->append(reinterpret_cast<const char*>(&v), 8); }
void PutMat(std::string* out, const Mat& m) {
  PutU64(out, static_cast<uint64_t>(m.rows()));
  PutU64(out, static_cast<uint64_t>(m.cols()));
  // An empty matrix (a mean-pooled head's clip max) has no data pointer.
  if (m.size() > 0) out->append(reinterpret_cast<const char*>(m.data()), sizeof(float) * m.size());
}

struct Reader {
  const std::string& in;
  size_t pos = 0;
  bool U64(uint64_t* v) {
    if (pos + 8 > in.size()) return false;
    std::memcpy(v, in.data() + pos, 8);
    pos += 8;
    return true;
  }
  bool MatInto(Mat* m) {
    uint64_t r, c;
    if (!U64(&r) || !U64(&c)) return false;
    if (static_cast<int64_t>(r) != m->rows() || static_cast<int64_t>(c) != m->cols()) return false;
    const size_t bytes = sizeof(float) * m->size();
    if (pos + bytes > in.size()) return false;
    if (bytes > 0) std::memcpy(m->data(), in.data() + pos, bytes);
    pos += bytes;
    return true;
  }
};

}  // namespace

OnlineSession::OnlineSession(const ModelConfig& c, uint64_t sample_seed)
    : fingerprint_(ConfigFingerprint(c)), sample_seed_(sample_seed) {
  const int di = DInner(c), ds = c.mamba().d_state(), dc = c.mamba().d_conv();
  for (char l : c.layers()) {
    if (l == 'M') {
      mamba_.push_back({Mat::Zero(di, dc - 1), Mat::Zero(di, ds)});
    } else {
      attention_.push_back({Mat::Zero(c.attention().window(), AttnInner(c)),
                            Mat::Zero(c.attention().window(), AttnInner(c))});
    }
  }
  clip_sum_ = Vec::Zero(c.d_model());
  clip_max_ =
      Vec::Constant(ClipPoolsMax(c) ? c.d_model() : 0, -std::numeric_limits<float>::infinity());
}

void OnlineSession::Reset() {
  frames_seen_ = 0;
  for (auto& m : mamba_) {
    m.conv.setZero();
    m.ssm.setZero();
  }
  for (auto& a : attention_) {
    a.keys.setZero();
    a.values.setZero();
  }
  clip_sum_.setZero();
  clip_max_.setConstant(-std::numeric_limits<float>::infinity());
  action_label_ = -1;
}

size_t OnlineSession::StateBytes(const ModelConfig& c) {
  size_t floats = c.d_model() + (ClipPoolsMax(c) ? c.d_model() : 0);
  const size_t di = DInner(c), ds = c.mamba().d_state(), dc = c.mamba().d_conv();
  for (char l : c.layers()) {
    floats += l == 'M' ? di * (dc - 1) + di * ds
                       : 2 * static_cast<size_t>(c.attention().window()) * AttnInner(c);
  }
  return floats * sizeof(float);
}

size_t OnlineSession::StateBytes() const {
  size_t floats = clip_sum_.size() + clip_max_.size();
  for (const auto& m : mamba_) floats += m.conv.size() + m.ssm.size();
  for (const auto& a : attention_) floats += a.keys.size() + a.values.size();
  return floats * sizeof(float);
}

std::string OnlineSession::Serialize() const {
  std::string out(kMagic, sizeof(kMagic));
  PutU64(&out, fingerprint_);
  PutU64(&out, sample_seed_);
  PutU64(&out, static_cast<uint64_t>(frames_seen_));
  PutU64(&out, mamba_.size());
  PutU64(&out, attention_.size());
  for (const auto& m : mamba_) {
    PutMat(&out, m.conv);
    PutMat(&out, m.ssm);
  }
  for (const auto& a : attention_) {
    PutMat(&out, a.keys);
    PutMat(&out, a.values);
  }
  PutMat(&out, Mat(clip_sum_.transpose()));
  PutMat(&out, Mat(clip_max_.transpose()));
  PutU64(&out, static_cast<uint64_t>(static_cast<int64_t>(action_label_)));
  return out;
}

Status OnlineSession::Deserialize(const std::string& bytes) {
  const bool v1 = bytes.size() >= sizeof(kMagicV1) &&
                  std::memcmp(bytes.data(), kMagicV1, sizeof(kMagicV1)) == 0;
  if (!v1 &&
      (bytes.size() < sizeof(kMagic) || std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0)) {
    return Status::Corrupt(
        "session snapshot: bad magic (expected a PN4DSES2 or PN4DSES1 snapshot)");
  }
  Reader r{bytes, sizeof(kMagic)};
  uint64_t fp, seed, frames, nm, na;
  if (!r.U64(&fp) || !r.U64(&seed) || !r.U64(&frames) || !r.U64(&nm) || !r.U64(&na)) {
    return Status::Corrupt("session snapshot: truncated header");
  }
  if (fp != fingerprint_) {
    return Status::InvalidArgument(
        "session snapshot: taken from a model of another architecture (config fingerprint "
        "differs)");
  }
  if (nm != mamba_.size() || na != attention_.size()) {
    return Status::Corrupt("session snapshot: layer counts do not match the model");
  }
  OnlineSession restored = *this;
  restored.sample_seed_ = seed;
  restored.frames_seen_ = static_cast<int64_t>(frames);
  for (auto& m : restored.mamba_) {
    if (!r.MatInto(&m.conv) || !r.MatInto(&m.ssm)) {
      return Status::Corrupt("session snapshot: truncated or mis-shaped Mamba state");
    }
  }
  for (auto& a : restored.attention_) {
    if (!r.MatInto(&a.keys) || !r.MatInto(&a.values)) {
      return Status::Corrupt("session snapshot: truncated or mis-shaped KV ring");
    }
  }
  Mat clip(1, restored.clip_sum_.size());
  if (!r.MatInto(&clip)) return Status::Corrupt("session snapshot: truncated clip pool");
  restored.clip_sum_ = clip.row(0).transpose();
  restored.action_label_ = -1;
  restored.clip_max_.setConstant(-std::numeric_limits<float>::infinity());
  if (!v1) {
    Mat max(1, restored.clip_max_.size());
    if (!r.MatInto(&max))
      return Status::Corrupt("session snapshot: truncated or mis-shaped clip max");
    restored.clip_max_ = max.row(0).transpose();
    uint64_t label;
    if (!r.U64(&label)) return Status::Corrupt("session snapshot: truncated published label");
    const int64_t l = static_cast<int64_t>(label);
    if (l < -1 || l > std::numeric_limits<int>::max()) {
      return Status::Corrupt("session snapshot: published label " + std::to_string(l) +
                             " out of range");
    }
    restored.action_label_ = static_cast<int>(l);
  }
  if (r.pos != bytes.size()) return Status::Corrupt("session snapshot: trailing bytes");
  *this = std::move(restored);
  return Status::Ok();
}

}  // namespace pn4d
