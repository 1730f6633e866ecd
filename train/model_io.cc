#include "train/model_io.h"

#include <ATen/ATen.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>

#include "engine/model_file.h"
#include "engine/weights.h"

namespace pn4d::train {
namespace {

std::string IsoTimeNow() {
  std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string RunCapture(const std::string& command) {
  std::string out;
  FILE* pipe = popen(command.c_str(), "r");
  if (!pipe) return out;
  std::array<char, 256> buf{};
  while (std::fgets(buf.data(), buf.size(), pipe)) out += buf.data();
  if (pclose(pipe) != 0) return "";
  while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) out.pop_back();
  return out;
}

}  // namespace

std::string SourceCommit() {
  const std::string dir = PN4D_SOURCE_DIR;
  std::string commit = RunCapture("git -C '" + dir + "' rev-parse HEAD 2>/dev/null");
  if (commit.empty()) return "unknown";
  if (!RunCapture("git -C '" + dir + "' status --porcelain 2>/dev/null").empty()) {
    commit += "-dirty";
  }
  return commit;
}

proto::ModelFile ToModelFile(const Network& network, const ExportInfo& info) {
  proto::ModelFile file;
  file.set_version(kModelFileVersion);
  *file.mutable_config() = network.config();
  for (const auto& n : info.action_classes) file.add_action_seg_classes(n);
  for (const auto& n : info.clip_classes) file.add_action_rec_classes(n);
  for (const auto& n : info.point_classes) file.add_sem_seg_classes(n);
  const ParamStore& params = network.params();
  for (const std::string& name : params.names()) {
    at::Tensor t = params.Get(name).detach().to(at::kFloat).contiguous();
    AddTensor(&file, name, t.sizes().vec(), t.data_ptr<float>());
  }
  auto* meta = file.mutable_metadata();
  meta->set_dataset(info.dataset);
  for (const auto& [k, v] : info.metrics) (*meta->mutable_metrics())[k] = v;
  meta->set_command(info.command);
  meta->set_commit(SourceCommit());
  meta->set_created(IsoTimeNow());
  meta->set_trained(info.trained);
  meta->set_notes(info.notes);
  for (const auto& head : info.untrained_heads) meta->add_untrained_heads(head);
  meta->set_frame_rate_hz(info.frame_rate_hz);
  return file;
}

Status ExportModel(const Network& network, const ExportInfo& info, const std::string& path) {
  return WriteModelFile(path, ToModelFile(network, info));
}

Status NetworkFromModelFile(const proto::ModelFile& model_file, std::unique_ptr<Network>* network) {
  Weights weights;
  PN4D_RETURN_IF_ERROR(ValidateModelFile(model_file, &weights));
  ParamStore params(model_file.config());
  at::NoGradGuard no_grad;
  for (const proto::Tensor& t : model_file.tensors()) {
    at::Tensor& dst = params.Mutable(t.name());
    std::memcpy(dst.data_ptr<float>(), t.data().data(), t.data().size());
  }
  for (const std::string& name : params.names()) {
    if (!ParamStore::IsBuffer(name)) params.Mutable(name).requires_grad_(true);
  }
  *network = std::make_unique<Network>(model_file.config(), std::move(params));
  return Status::Ok();
}

Status LoadNetwork(const std::string& path, std::unique_ptr<Network>* network,
                   proto::ModelFile* file) {
  proto::ModelFile model_file;
  PN4D_RETURN_IF_ERROR(ReadModelFile(path, &model_file));
  PN4D_RETURN_IF_ERROR(NetworkFromModelFile(model_file, network).WithContext(path));
  if (file) {
    model_file.clear_tensors();
    *file = std::move(model_file);
  }
  return Status::Ok();
}

}  // namespace pn4d::train
