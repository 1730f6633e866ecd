#include "engine/model_file.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "engine/parameter_contract.h"

namespace pn4d {

Status ReadModelFile(const std::string& path, proto::ModelFile* file) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::IoError("cannot open model file '" + path + "'");
  std::stringstream ss;
  ss << in.rdbuf();
  return ParseModelFile(ss.str(), "model file '" + path + "'", file);
}

Status ParseModelFile(const std::string& bytes, const std::string& origin, proto::ModelFile* file) {
  proto::ModelFile parsed;
  if (!parsed.ParseFromString(bytes)) {
    return Status::Corrupt(origin + " (" + std::to_string(bytes.size()) +
                           " bytes): not a pn4d model file, or truncated mid-record");
  }
  if (parsed.version() != kModelFileVersion) {
    return Status::Unsupported(origin + ": version " + std::to_string(parsed.version()) +
                               ", this build reads version " + std::to_string(kModelFileVersion));
  }
  if (parsed.end_marker() != kModelFileEndMarker) {
    return Status::Corrupt(origin + " (" + std::to_string(bytes.size()) +
                           " bytes): truncated (the end marker is missing)");
  }
  *file = std::move(parsed);
  return Status::Ok();
}

Status WriteModelFile(const std::string& path, proto::ModelFile file) {
  file.set_version(kModelFileVersion);
  file.set_end_marker(kModelFileEndMarker);
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return Status::IoError("cannot write model file '" + tmp + "'");
    if (!file.SerializeToOstream(&out)) {
      return Status::IoError("failed writing model file '" + tmp + "'");
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return Status::IoError("cannot rename '" + tmp + "' to '" + path + "': " + ec.message());
  return Status::Ok();
}

Status ValidateModelFile(const proto::ModelFile& file, Weights* weights) {
  ModelConfig config = file.config();
  PN4D_RETURN_IF_ERROR(ValidateConfig(config));
  const auto& h = config.heads();
  auto check_names = [](int classes, int names, const std::string& head) {
    if (names != 0 && names != classes) {
      return Status::InvalidArgument(head + " class names: " + std::to_string(names) +
                                     " given, expected " + std::to_string(classes));
    }
    return Status::Ok();
  };
  PN4D_RETURN_IF_ERROR(
      check_names(h.action_seg_classes(), file.action_seg_classes_size(), "action_seg"));
  PN4D_RETURN_IF_ERROR(
      check_names(h.action_rec_classes(), file.action_rec_classes_size(), "action_rec"));
  PN4D_RETURN_IF_ERROR(check_names(h.sem_seg_classes(), file.sem_seg_classes_size(), "sem_seg"));

  std::map<std::string, const proto::Tensor*> by_name;
  for (const auto& t : file.tensors()) {
    if (!by_name.emplace(t.name(), &t).second) {
      return Status::InvalidArgument("tensor '" + t.name() + "' appears twice");
    }
  }
  const std::vector<TensorSpec> expected = ExpectedTensors(config);
  std::set<std::string> expected_names;
  for (const TensorSpec& spec : expected) {
    expected_names.insert(spec.name);
    auto it = by_name.find(spec.name);
    if (it == by_name.end()) {
      return Status::InvalidArgument("missing tensor '" + spec.name + "' (expected shape " +
                                     ShapeString(spec.shape) + ")");
    }
    const proto::Tensor& t = *it->second;
    std::vector<int64_t> shape(t.shape().begin(), t.shape().end());
    if (shape != spec.shape) {
      return Status::InvalidArgument("tensor '" + spec.name + "' has shape " + ShapeString(shape) +
                                     ", expected " + ShapeString(spec.shape));
    }
    size_t count = 1;
    for (int64_t d : shape) count *= static_cast<size_t>(d);
    if (t.data().size() != count * sizeof(float)) {
      return Status::Corrupt("tensor '" + spec.name + "' holds " + std::to_string(t.data().size()) +
                             " bytes, expected " + std::to_string(count * sizeof(float)) +
                             " (shape " + ShapeString(shape) + " float32)");
    }
    std::vector<float> values(count);
    std::memcpy(values.data(), t.data().data(), t.data().size());
    for (size_t i = 0; i < count; ++i) {
      if (!std::isfinite(values[i])) {
        return Status::InvalidArgument("tensor '" + spec.name + "' holds a non-finite value (" +
                                       std::to_string(values[i]) + ") at flat index " +
                                       std::to_string(i) + "; expected finite weights");
      }
    }
    if (weights) weights->Set(spec.name, shape, values.data());
  }
  for (const auto& [name, t] : by_name) {
    if (!expected_names.count(name)) {
      return Status::InvalidArgument("unexpected tensor '" + name +
                                     "' (not part of a model with layers '" + config.layers() +
                                     "' and this config)");
    }
  }
  const auto& heads = config.heads();
  for (const std::string& head : file.metadata().untrained_heads()) {
    const bool held = (head == "action_seg" && heads.action_seg_classes() > 0) ||
                      (head == "action_rec" && heads.action_rec_classes() > 0) ||
                      (head == "sem_seg" && heads.sem_seg_classes() > 0);
    if (!held) {
      return Status::InvalidArgument("metadata.untrained_heads names '" + head +
                                     "'; expected a head this file holds (action_seg, "
                                     "action_rec or sem_seg with classes > 0)");
    }
  }
  if (!(file.metadata().frame_rate_hz() >= 0 && file.metadata().frame_rate_hz() <= 1000)) {
    return Status::InvalidArgument("metadata.frame_rate_hz is " +
                                   std::to_string(file.metadata().frame_rate_hz()) +
                                   "; expected 0 (unknown) or a rate in (0, 1000] Hz");
  }
  return Status::Ok();
}

void AddTensor(proto::ModelFile* file, const std::string& name, const std::vector<int64_t>& shape,
               const float* data) {
  proto::Tensor* t = file->add_tensors();
  t->set_name(name);
  size_t count = 1;
  for (int64_t d : shape) {
    t->add_shape(d);
    count *= static_cast<size_t>(d);
  }
  t->set_data(reinterpret_cast<const char*>(data), count * sizeof(float));
}

}  // namespace pn4d
