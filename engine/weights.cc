#include "engine/weights.h"

#include <stdexcept>

namespace pn4d {

void Weights::Set(const std::string& name, std::vector<int64_t> shape, const float* data) {
  int64_t rows = shape.empty() ? 1 : (shape.size() == 1 ? 1 : shape[0]);
  int64_t cols = 1;
  if (shape.size() == 1) {
    cols = shape[0];
  } else {
    for (size_t i = 1; i < shape.size(); ++i) cols *= shape[i];
  }
  Entry e;
  e.shape = std::move(shape);
  e.value = ConstMatMap(data, rows, cols);
  entries_[name] = std::move(e);
}

const Mat& Weights::Matrix(const std::string& name) const {
  auto it = entries_.find(name);
  if (it == entries_.end()) throw std::logic_error("engine bug: weight '" + name + "' not loaded");
  return it->second.value;
}

RowVec Weights::Row(const std::string& name) const {
  const Mat& m = Matrix(name);
  return Eigen::Map<const RowVec>(m.data(), m.size());
}

}  // namespace pn4d
