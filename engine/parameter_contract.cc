#include "engine/parameter_contract.h"

#include <string>

namespace pn4d {
namespace {

void AddLinear(std::vector<TensorSpec>* out, const std::string& prefix, int64_t in, int64_t outd,
               bool bias = true) {
  out->push_back({prefix + ".weight", {outd, in}});
  if (bias) out->push_back({prefix + ".bias", {outd}});
}

void AddNorm(std::vector<TensorSpec>* out, const std::string& prefix, int64_t d) {
  out->push_back({prefix + ".weight", {d}});
  out->push_back({prefix + ".bias", {d}});
}

// Linear + BatchNorm (folded at load) + ReLU.
void AddSharedMlp(std::vector<TensorSpec>* out, const std::string& prefix, int64_t in,
                  const google::protobuf::RepeatedField<int32_t>& widths) {
  int64_t c = in;
  for (int j = 0; j < widths.size(); ++j) {
    std::string p = prefix + ".mlp" + std::to_string(j);
    AddLinear(out, p, c, widths[j]);
    out->push_back({p + ".bn.weight", {widths[j]}});
    out->push_back({p + ".bn.bias", {widths[j]}});
    out->push_back({p + ".bn.running_mean", {widths[j]}});
    out->push_back({p + ".bn.running_var", {widths[j]}});
    c = widths[j];
  }
}

}  // namespace

std::vector<TensorSpec> ExpectedTensors(const ModelConfig& c) {
  std::vector<TensorSpec> t;
  for (int i = 0; i < c.sa_size(); ++i) {
    AddSharedMlp(&t, "extractor.sa" + std::to_string(i), SaInDim(c, i), c.sa(i).mlp());
  }
  if (HasFrameProjection(c)) AddLinear(&t, "extractor.proj", GlobalFeatureDim(c), c.d_model());
  // fp[k] maps SA level L-1-k's features onto level L-2-k's points (-1 = the input points).
  int L = c.sa_size();
  int propagated = GlobalFeatureDim(c);
  for (int k = 0; k < c.fp_size(); ++k) {
    int target = L - 2 - k;
    int skip = target >= 0 ? SaOutDim(c, target) : 3;
    AddSharedMlp(&t, "extractor.fp" + std::to_string(k), propagated + skip, c.fp(k).mlp());
    propagated = c.fp(k).mlp(c.fp(k).mlp_size() - 1);
  }
  const int64_t d = c.d_model(), di = DInner(c), ds = c.mamba().d_state(), dc = c.mamba().d_conv();
  const int64_t r = DtRank(c);
  const bool bidir = c.direction() == proto::DIRECTION_BIDIRECTIONAL;
  for (size_t i = 0; i < c.layers().size(); ++i) {
    std::string p = "temporal.layers." + std::to_string(i);
    if (c.layers()[i] == 'M') {
      AddNorm(&t, p + ".norm", d);
      std::string m = p + ".mixer";
      AddLinear(&t, m + ".in_proj", d, 2 * di, false);
      const std::vector<std::string> branches =
          bidir ? std::vector<std::string>{"", "_b"} : std::vector<std::string>{""};
      for (const std::string& sfx : branches) {
        t.push_back({m + ".conv1d" + sfx + ".weight", {di, dc}});
        t.push_back({m + ".conv1d" + sfx + ".bias", {di}});
        AddLinear(&t, m + ".x_proj" + sfx, di, r + 2 * ds, false);
        AddLinear(&t, m + ".dt_proj" + sfx, r, di);
        t.push_back({m + ".A" + sfx + "_log", {di, ds}});
        t.push_back({m + ".D" + sfx, {di}});
      }
      AddLinear(&t, m + ".out_proj", di, d, false);
    } else {
      const int64_t inner = AttnInner(c), f = c.attention().ffn_dim();
      AddNorm(&t, p + ".norm1", d);
      AddLinear(&t, p + ".attn.qkv", d, 3 * inner, false);
      AddLinear(&t, p + ".attn.out", inner, d);
      AddNorm(&t, p + ".norm2", d);
      AddLinear(&t, p + ".ffn.fc1", d, f);
      AddLinear(&t, p + ".ffn.fc2", f, d);
    }
  }
  AddNorm(&t, "temporal.norm", d);
  const auto& h = c.heads();
  if (h.action_seg_classes() > 0) AddLinear(&t, "heads.action_seg", d, h.action_seg_classes());
  if (h.action_rec_classes() > 0) {
    AddLinear(&t, "heads.action_rec", ClipPoolDim(c), h.action_rec_classes());
  }
  if (h.sem_seg_classes() > 0) {
    AddLinear(&t, "heads.sem_seg.fc1", FpOutDim(c) + d, h.sem_seg_hidden());
    AddLinear(&t, "heads.sem_seg.fc2", h.sem_seg_hidden(), h.sem_seg_classes());
  }
  return t;
}

}  // namespace pn4d
