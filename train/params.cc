#include "train/params.h"

#include <ATen/ATen.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace pn4d::train {
namespace {

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool StartsWith(const std::string& s, const std::string& prefix) {
  return s.compare(0, prefix.size(), prefix) == 0;
}

std::string Prefix(const std::string& name) { return name.substr(0, name.rfind('.')); }

bool IsNorm(const std::string& name) {
  const std::string p = Prefix(name);
  return EndsWith(p, ".norm") || EndsWith(p, ".norm1") || EndsWith(p, ".norm2") ||
         p == "temporal.norm" || EndsWith(p, ".bn");
}

at::Tensor Uniform(at::IntArrayRef shape, double bound) {
  return at::rand(shape, at::kFloat).mul_(2 * bound).sub_(bound);
}

}  // namespace

ParamStore::ParamStore(const ModelConfig& config) : ParamStore(ExpectedTensors(config)) {}

ParamStore::ParamStore(const std::vector<TensorSpec>& specs) {
  for (const TensorSpec& spec : specs) {
    index_[spec.name] = tensors_.size();
    names_.push_back(spec.name);
    tensors_.push_back(at::zeros(spec.shape, at::kFloat));
  }
}

bool ParamStore::IsBuffer(const std::string& name) {
  return EndsWith(name, ".running_mean") || EndsWith(name, ".running_var");
}

const at::Tensor& ParamStore::Get(const std::string& name) const {
  auto it = index_.find(name);
  if (it == index_.end()) {
    std::fprintf(stderr, "pn4d-train bug: tensor '%s' is not part of this model\n", name.c_str());
    std::abort();
  }
  return tensors_[it->second];
}

at::Tensor& ParamStore::Mutable(const std::string& name) {
  return const_cast<at::Tensor&>(static_cast<const ParamStore*>(this)->Get(name));
}

void ParamStore::InitDefault(uint64_t seed) {
  at::manual_seed(seed);
  at::NoGradGuard no_grad;
  // Weight shapes first: a bias takes its bound from its weight's fan-in.
  std::map<std::string, int64_t> fan_in;
  for (size_t i = 0; i < names_.size(); ++i) {
    if (EndsWith(names_[i], ".weight") && tensors_[i].dim() == 2) {
      fan_in[Prefix(names_[i])] = tensors_[i].size(1);
    }
  }
  for (size_t i = 0; i < names_.size(); ++i) {
    const std::string& n = names_[i];
    at::Tensor& t = tensors_[i];
    const std::string p = Prefix(n);
    at::Tensor v;
    if (IsNorm(n)) {
      v = (EndsWith(n, ".weight") || EndsWith(n, ".running_var")) ? at::ones_like(t)
                                                                  : at::zeros_like(t);
    } else if (EndsWith(n, "_log")) {
      // S4D-real: A[c, s] = -(s + 1).
      const int64_t ds = t.size(1);
      v = at::arange(1, ds + 1, at::kFloat).log().unsqueeze(0).expand(t.sizes()).clone();
    } else if (EndsWith(n, ".D") || EndsWith(n, ".D_b")) {
      v = at::ones_like(t);
    } else if (p.find(".dt_proj") != std::string::npos && EndsWith(n, ".bias")) {
      // dt log-uniform in [1e-3, 1e-1], stored as its inverse softplus.
      const double lo = std::log(1e-3), hi = std::log(1e-1);
      at::Tensor dt = (at::rand(t.sizes(), at::kFloat) * (hi - lo) + lo).exp().clamp_min(1e-4);
      v = dt + at::log(-at::expm1(-dt));
    } else if (p.find(".dt_proj") != std::string::npos) {
      v = Uniform(t.sizes(), 1.0 / std::sqrt(static_cast<double>(t.size(1))));
    } else {
      auto it = fan_in.find(p);
      const int64_t in = it != fan_in.end() ? it->second : t.size(-1);
      v = Uniform(t.sizes(), 1.0 / std::sqrt(static_cast<double>(in)));
    }
    t.copy_(v);
  }
  for (size_t i = 0; i < names_.size(); ++i) {
    if (!IsBuffer(names_[i])) tensors_[i].requires_grad_(true);
  }
}

std::vector<at::Tensor> ParamStore::Parameters(const std::string& prefix) const {
  std::vector<at::Tensor> out;
  for (size_t i = 0; i < names_.size(); ++i) {
    if (!IsBuffer(names_[i]) && StartsWith(names_[i], prefix)) out.push_back(tensors_[i]);
  }
  return out;
}

int64_t ParamStore::ParameterCount() const {
  int64_t n = 0;
  for (size_t i = 0; i < names_.size(); ++i) {
    if (!IsBuffer(names_[i])) n += tensors_[i].numel();
  }
  return n;
}

void ParamStore::To(at::ScalarType type) {
  for (size_t i = 0; i < tensors_.size(); ++i) {
    at::Tensor t = tensors_[i].detach().to(type).contiguous();
    if (!IsBuffer(names_[i])) t.requires_grad_(true);
    tensors_[i] = t;
  }
}

int ParamStore::CopyFrom(const ParamStore& source, const std::string& prefix) {
  at::NoGradGuard no_grad;
  int copied = 0;
  for (size_t i = 0; i < names_.size(); ++i) {
    if (!StartsWith(names_[i], prefix) || !source.Has(names_[i])) continue;
    const at::Tensor& s = source.Get(names_[i]);
    if (s.sizes() != tensors_[i].sizes()) continue;
    tensors_[i].copy_(s);
    ++copied;
  }
  return copied;
}

ParamStore ParamStore::Clone() const {
  ParamStore c;
  c.names_ = names_;
  c.index_ = index_;
  for (size_t i = 0; i < tensors_.size(); ++i) {
    at::Tensor t = tensors_[i].detach().clone();
    if (!IsBuffer(names_[i])) t.requires_grad_(true);
    c.tensors_.push_back(t);
  }
  return c;
}

}  // namespace pn4d::train
