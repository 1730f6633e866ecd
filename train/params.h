// ParamStore: every tensor of one PointNet4D network in libtorch, keyed by
// the engine's names (pn4d::ExpectedTensors) with exactly its shapes, so the
// trainer and the engine agree on every parameter by construction
// (invariant 6 of docs/design/invariants.md). BatchNorm running statistics
// are buffers (no gradient); all other tensors are trainable parameters.
// Not thread-safe: one training loop owns a store.
#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "common/status.h"
#include "engine/parameter_contract.h"

namespace pn4d::train {

class ParamStore {
 public:
  ParamStore() = default;
  // Allocates every expected tensor (float32, zero) in ExpectedTensors order.
  explicit ParamStore(const ModelConfig& config);
  // Allocates the given tensors (for auxiliary modules such as the 4DMAP decoder).
  explicit ParamStore(const std::vector<TensorSpec>& specs);

  // Initialises every tensor as a fresh PyTorch/Mamba model would be
  // (uniform linear init, unit norms, S4D-real A, inverse-softplus dt bias).
  void InitDefault(uint64_t seed);

  bool Has(const std::string& name) const { return index_.count(name) > 0; }
  // The tensor `name`; aborts with the name if it does not exist (a bug).
  const at::Tensor& Get(const std::string& name) const;
  at::Tensor& Mutable(const std::string& name);

  const std::vector<std::string>& names() const { return names_; }
  static bool IsBuffer(const std::string& name);
  // Trainable tensors, optionally only those whose name starts with `prefix`.
  std::vector<at::Tensor> Parameters(const std::string& prefix = "") const;
  int64_t ParameterCount() const;

  // Converts every tensor (float32 for export, float64 for reference runs).
  void To(at::ScalarType type);

  // Copies `source`'s tensors whose names start with `prefix` and exist here
  // with the same shape; returns how many were copied.
  int CopyFrom(const ParamStore& source, const std::string& prefix);

  // A deep copy (for keeping the last good state).
  ParamStore Clone() const;

 private:
  std::vector<std::string> names_;
  std::map<std::string, size_t> index_;
  std::vector<at::Tensor> tensors_;
};

}  // namespace pn4d::train
