#include "train/model_soup.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>

#include <google/protobuf/util/message_differencer.h>

namespace pn4d::train {
namespace {

bool Taken(const std::string& name, const std::vector<std::string>& prefixes) {
  for (const std::string& p : prefixes) {
    if (name.compare(0, p.size(), p) == 0) return true;
  }
  return false;
}

std::string Shape(const proto::Tensor& t) {
  std::string s = "[";
  for (int i = 0; i < t.shape_size(); ++i) {
    if (i) s += ", ";
    s += std::to_string(t.shape(i));
  }
  return s + "]";
}

}  // namespace

Status AverageModelFiles(const std::vector<proto::ModelFile>& files,
                         const std::vector<double>& weights,
                         const std::vector<std::string>& take_from_last, proto::ModelFile* out) {
  if (files.size() < 2) {
    return Status::InvalidArgument("model soup of " + std::to_string(files.size()) +
                                   " model files; expected at least 2");
  }
  if (weights.size() != files.size()) {
    return Status::InvalidArgument("model soup: " + std::to_string(weights.size()) +
                                   " weights for " + std::to_string(files.size()) +
                                   " model files; expected one per file");
  }
  double sum = 0;
  for (size_t i = 0; i < weights.size(); ++i) {
    if (!(weights[i] > 0)) {
      return Status::InvalidArgument("model soup: weight " + std::to_string(i) + " is " +
                                     std::to_string(weights[i]) + "; expected > 0");
    }
    sum += weights[i];
  }
  if (std::abs(sum - 1) > 1e-6) {
    return Status::InvalidArgument("model soup: the weights sum to " + std::to_string(sum) +
                                   "; expected 1");
  }
  const proto::ModelFile& last = files.back();
  proto::ModelConfig want = last.config();
  want.mutable_heads()->clear_action_rec_pool();
  std::vector<std::map<std::string, const proto::Tensor*>> by_name(files.size());
  for (size_t f = 0; f < files.size(); ++f) {
    proto::ModelConfig c = files[f].config();
    c.mutable_heads()->clear_action_rec_pool();
    if (!google::protobuf::util::MessageDifferencer::Equals(c, want)) {
      return Status::InvalidArgument("model soup: file " + std::to_string(f) +
                                     " is another network than the last (its config differs, "
                                     "the clip pooling aside); expected one network");
    }
    auto same = [](const auto& a, const auto& b) {
      return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin());
    };
    if (!same(files[f].action_seg_classes(), last.action_seg_classes()) ||
        !same(files[f].action_rec_classes(), last.action_rec_classes()) ||
        !same(files[f].sem_seg_classes(), last.sem_seg_classes())) {
      return Status::InvalidArgument("model soup: file " + std::to_string(f) +
                                     " names other classes than the last; expected the same");
    }
    for (const proto::Tensor& t : files[f].tensors()) by_name[f][t.name()] = &t;
  }
  *out = last;
  for (proto::Tensor& t : *out->mutable_tensors()) {
    if (Taken(t.name(), take_from_last)) continue;
    int64_t n = 1;
    for (int64_t d : t.shape()) n *= d;
    if (static_cast<int64_t>(t.data().size()) != 4 * n) {
      return Status::InvalidArgument("model soup: tensor '" + t.name() + "' of the last file has " +
                                     std::to_string(t.data().size()) + " bytes for shape " +
                                     Shape(t) + "; expected " + std::to_string(4 * n));
    }
    std::vector<double> acc(static_cast<size_t>(n), 0.0);
    for (size_t f = 0; f < files.size(); ++f) {
      const auto it = by_name[f].find(t.name());
      if (it == by_name[f].end()) {
        return Status::InvalidArgument("model soup: file " + std::to_string(f) +
                                       " has no tensor '" + t.name() +
                                       "'; expected the last "
                                       "file's tensors in every file");
      }
      const proto::Tensor& src = *it->second;
      if (Shape(src) != Shape(t) || src.data().size() != t.data().size()) {
        return Status::InvalidArgument("model soup: tensor '" + t.name() + "' is " + Shape(src) +
                                       " in file " + std::to_string(f) + " and " + Shape(t) +
                                       " in the last; expected the same shape (or name it "
                                       "with --take-from-last)");
      }
      for (int64_t i = 0; i < n; ++i) {
        float v;
        std::memcpy(&v, src.data().data() + 4 * i, 4);
        acc[static_cast<size_t>(i)] += weights[f] * static_cast<double>(v);
      }
    }
    std::string data(static_cast<size_t>(4 * n), '\0');
    for (int64_t i = 0; i < n; ++i) {
      const float v = static_cast<float>(acc[static_cast<size_t>(i)]);
      std::memcpy(data.data() + 4 * i, &v, 4);
    }
    t.set_data(std::move(data));
  }
  return Status::Ok();
}

}  // namespace pn4d::train
