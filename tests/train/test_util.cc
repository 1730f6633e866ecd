#include "tests/train/test_util.h"

#include <ATen/ATen.h>

#include <cmath>
#include <limits>

namespace pn4d::train::testing {
namespace {

int Uniform(std::mt19937_64& rng, int lo, int hi) {
  return std::uniform_int_distribution<int>(lo, hi)(rng);
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace

ModelConfig RandomConfig(std::mt19937_64& rng, const std::string& layers, proto::Direction dir) {
  ModelConfig c;
  c.set_name("random");
  c.set_num_points(Uniform(rng, 20, 40));
  const int levels = Uniform(rng, 1, 2);
  int points = c.num_points();
  for (int i = 0; i < levels; ++i) {
    auto* sa = c.add_sa();
    sa->set_npoint(Uniform(rng, 4, std::max(4, points / 2)));
    sa->set_radius(std::uniform_real_distribution<float>(0.4f, 1.0f)(rng) * (i + 1));
    sa->set_nsample(Uniform(rng, 2, 8));
    for (int j = Uniform(rng, 1, 3); j > 0; --j) sa->add_mlp(Uniform(rng, 4, 12));
    points = sa->npoint();
  }
  auto* global = c.add_sa();
  global->set_global(true);
  for (int j = Uniform(rng, 1, 2); j > 0; --j) global->add_mlp(Uniform(rng, 8, 20));
  const bool projection = Uniform(rng, 0, 1) == 1;
  c.set_d_model(projection ? Uniform(rng, 8, 20) : GlobalFeatureDim(c));
  for (int k = 0; k < c.sa_size(); ++k) {
    auto* fp = c.add_fp();
    for (int j = Uniform(rng, 1, 2); j > 0; --j) fp->add_mlp(Uniform(rng, 4, 12));
  }
  c.set_layers(layers);
  c.mutable_mamba()->set_d_state(Uniform(rng, 2, 6));
  c.mutable_mamba()->set_d_conv(Uniform(rng, 1, 4));
  c.mutable_mamba()->set_expand(Uniform(rng, 1, 2));
  c.mutable_mamba()->set_dt_rank(Uniform(rng, 0, 3));
  auto* a = c.mutable_attention();
  a->set_num_heads(Uniform(rng, 1, 3));
  a->set_head_dim(Uniform(rng, 2, 6));
  a->set_ffn_dim(Uniform(rng, 8, 24));
  a->set_window(Uniform(rng, 1, 4));
  a->set_out_gelu(Uniform(rng, 0, 1) == 1);
  a->set_position(Uniform(rng, 0, 1) == 1 ? proto::AttentionConfig::POSITION_NONE
                                          : proto::AttentionConfig::POSITION_ALIBI);
  auto* h = c.mutable_heads();
  h->set_action_seg_classes(Uniform(rng, 2, 6));
  h->set_action_rec_classes(Uniform(rng, 2, 5));
  h->set_sem_seg_classes(Uniform(rng, 2, 5));
  h->set_sem_seg_hidden(Uniform(rng, 4, 12));
  // Drawn last, so that the draws above are those of configs made before it.
  h->set_action_rec_pool(Uniform(rng, 0, 1) == 1 ? proto::CLIP_POOL_MEAN_MAX
                                                 : proto::CLIP_POOL_MEAN);
  c.set_direction(dir);
  FillConfigDefaults(&c);
  return c;
}

void Randomize(Network* network, uint64_t seed) {
  at::manual_seed(seed);
  at::NoGradGuard no_grad;
  ParamStore& p = network->params();
  for (const std::string& n : p.names()) {
    at::Tensor& t = p.Mutable(n);
    at::Tensor v;
    if (EndsWith(n, ".running_mean")) {
      v = at::randn(t.sizes()) * 0.3;
    } else if (EndsWith(n, ".running_var")) {
      v = at::rand(t.sizes()) * 1.5 + 0.5;
    } else if (t.dim() == 1 && EndsWith(n, ".weight")) {  // BN and LayerNorm scale
      v = at::rand(t.sizes()) + 0.5;
    } else if (EndsWith(n, "_log")) {
      v = t + at::randn(t.sizes()) * 0.5;
    } else if (EndsWith(n, ".D") || EndsWith(n, ".D_b")) {
      v = at::randn(t.sizes());
    } else if (n.find("dt_proj") != std::string::npos && EndsWith(n, ".bias")) {
      v = at::randn(t.sizes()) - 1.0;
    } else if (t.dim() == 1) {  // biases
      v = at::randn(t.sizes()) * 0.2;
    } else {  // weights: the default init is already random; rescale a little
      v = t * (at::rand(t.sizes()) + 0.75);
    }
    t.copy_(v);
  }
}

std::vector<PointCloud> RandomFrames(std::mt19937_64& rng, int frames, int num_points) {
  std::normal_distribution<float> g(0.f, 0.5f);
  std::vector<PointCloud> out;
  for (int t = 0; t < frames; ++t) {
    const int kind = Uniform(rng, 0, 2);
    const int n = kind == 0   ? num_points
                  : kind == 1 ? Uniform(rng, 5, num_points - 1)
                              : Uniform(rng, num_points + 1, 2 * num_points);
    PointCloud p(n, 3);
    for (int i = 0; i < n; ++i) {
      p(i, 0) = g(rng) + 0.1f * t;
      p(i, 1) = g(rng) + 0.05f * std::sin(0.7f * t);
      p(i, 2) = g(rng);
    }
    if (n > 8 && Uniform(rng, 0, 3) == 0) p(Uniform(rng, 0, n - 1), 1) = std::nanf("");
    out.push_back(p);
  }
  return out;
}

}  // namespace pn4d::train::testing
