// libFuzzer harness: source stamps as a stream sends them (any int64: a
// hostile peer's, a restarted clock's) through rate-aware stepping, the
// StepRateGate and the offline StampedForward on a small bidirectional
// model. Checks what users rely on, aborting when it breaks: every frame
// accepted gets exactly one output, in order; the stepped frames are those
// a gate of its own admits; every output's probabilities are finite and sum
// to 1. UBSan catches overflow in the step times.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <memory>
#include <vector>

#include "engine/model.h"
#include "engine/model_config.h"
#include "engine/random_model.h"
#include "engine/stamped_forward.h"

namespace {

const pn4d::Model& SmallModel() {
  static const std::unique_ptr<pn4d::Model> model = [] {
    pn4d::ModelConfig c;
    const char* text = R"(
      name: "fuzz"
      num_points: 8
      sa { npoint: 4 radius: 0.5 nsample: 4 mlp: [8] }
      sa { global: true mlp: [16] }
      d_model: 16
      layers: "MT"
      direction: DIRECTION_BIDIRECTIONAL
      mamba { d_state: 4 d_conv: 4 expand: 2 }
      attention { num_heads: 2 head_dim: 4 ffn_dim: 16 window: 4 }
      heads { action_seg_classes: 3 action_rec_classes: 2 }
    )";
    if (!pn4d::ParseConfigText(text, "fuzz config", &c).ok()) std::abort();
    std::unique_ptr<pn4d::Model> m;
    if (!pn4d::Model::FromModelFile(pn4d::RandomModelFile(c, 1), &m).ok()) std::abort();
    return m;
  }();
  return *model;
}

void Check(bool ok) {
  if (!ok) std::abort();
}

}  // namespace

// Input: one byte for the model's rate (0: none, else 1..64 Hz), one for
// the window, then up to 64 frames of 9 bytes: a little-endian int64 stamp
// and a byte whose low 3 bits are the point count (0: an empty frame) and
// whose bit 3 makes every point NaN.
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 2) return 0;
  const int rate = data[0] % 65;
  const int64_t period = pn4d::StepRateGate::PeriodNs(rate);
  pn4d::WindowOptions wo;
  wo.window = 2 + data[1] % 15;
  wo.overlap = 2 * ((data[1] / 16) % (wo.window / 2));
  if (wo.overlap >= wo.window) wo.overlap = 0;
  std::unique_ptr<pn4d::StampedForward> seq;
  Check(pn4d::StampedForward::Create(&SmallModel(), wo, period, &seq).ok());
  pn4d::StepRateGate gate;
  std::vector<bool> want_stepped;
  std::vector<pn4d::FrameOutput> out;
  for (size_t at = 2; at + 9 <= size && want_stepped.size() < 64; at += 9) {
    int64_t stamp;
    std::memcpy(&stamp, data + at, 8);
    const int points = data[at + 8] & 7;
    const bool nan = data[at + 8] & 8;
    std::vector<float> xyz(3 * static_cast<size_t>(points));
    for (size_t i = 0; i < xyz.size(); ++i) {
      xyz[i] = nan ? std::numeric_limits<float>::quiet_NaN()
                   : static_cast<float>((at * 7 + i * 13) % 17) / 17.0f;
    }
    const pn4d::Status st = seq->Push(xyz.data(), points, stamp);
    if (!st.ok()) {
      Check(points == 0 || nan);  // only a frame with no finite point is refused
      continue;
    }
    Check(points > 0 && !nan);
    want_stepped.push_back(gate.Admit(stamp, period));
    seq->TakeReady(&out);
  }
  Check(seq->Finish().ok());
  seq->TakeReady(&out);
  Check(out.size() == want_stepped.size());
  int64_t stepped = 0;
  for (size_t t = 0; t < out.size(); ++t) {
    Check(out[t].frame_index == static_cast<int64_t>(t));
    Check(out[t].stepped == want_stepped[t]);
    stepped += out[t].stepped;
    Check(out[t].action_probs.size() == 3);
    Check(out[t].action_probs.allFinite());
    Check(std::abs(out[t].action_probs.sum() - 1.0f) < 1e-3f);
    Check(out[t].action_label >= 0 && out[t].action_label < 3);
  }
  Check(stepped == seq->frames_stepped());
  Check(out.empty() || out[0].stepped);
  return 0;
}
