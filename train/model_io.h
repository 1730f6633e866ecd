// Moving a Network in and out of the engine's model file
// (idl/model_file.proto): export writes the config, class names, every
// tensor as float32 and the provenance (dataset, held-out metrics, command,
// commit, time); load checks the file with the engine's own validator, so a
// file the trainer accepts is one the engine accepts.
// Stateless functions: thread-safe.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "pn4d/proto/model_file.pb.h"
#include "train/network.h"

namespace pn4d::train {

struct ExportInfo {
  std::vector<std::string> action_classes, clip_classes, point_classes;
  std::string dataset;
  std::map<std::string, double> metrics;
  std::string command;
  std::string notes;
  bool trained = true;
  std::vector<std::string> untrained_heads;  // metadata.untrained_heads
  double frame_rate_hz = 0;                  // of the training sequences; 0 = unknown
};

// The model file of `network` (weights cast to float32).
proto::ModelFile ToModelFile(const Network& network, const ExportInfo& info);
Status ExportModel(const Network& network, const ExportInfo& info, const std::string& path);

// A network over the file's tensors (float32); `file` (when not null)
// receives the file without its tensors (config, classes, metadata).
Status NetworkFromModelFile(const proto::ModelFile& model_file, std::unique_ptr<Network>* network);
Status LoadNetwork(const std::string& path, std::unique_ptr<Network>* network,
                   proto::ModelFile* file);

// The git commit of the source tree this binary was built from, with
// "-dirty" when the tree has changes; "unknown" outside a git checkout.
std::string SourceCommit();

}  // namespace pn4d::train
