// Weights: the named float32 tensors of one model, as loaded from a model
// file. Immutable once the model is built; const access from any thread.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "common/tensor.h"

namespace pn4d {

class Weights {
 public:
  struct Entry {
    std::vector<int64_t> shape;
    Mat value;  // rows = shape[0], cols = product(shape[1:]); a 1-D tensor is 1 x n
  };

  void Set(const std::string& name, std::vector<int64_t> shape, const float* data);
  bool Has(const std::string& name) const { return entries_.count(name) > 0; }
  // The tensor as a matrix; the name must exist (the loader checked every name).
  const Mat& Matrix(const std::string& name) const;
  // A 1-D tensor as a row vector.
  RowVec Row(const std::string& name) const;
  const std::map<std::string, Entry>& entries() const { return entries_; }

 private:
  std::map<std::string, Entry> entries_;
};

}  // namespace pn4d
