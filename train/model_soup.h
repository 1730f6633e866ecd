// Model soups: a model file whose tensors are a weighted average of those of
// several model files of one network, fine-tuned from a common start (a
// stage and the stage it started from, or seeds of one stage). Averaging
// the weights of models on one linear path (WiSE-FT, Wortsman et al. 2022)
// often keeps what each gained: here, stage 7's accuracy at the trained
// rate and stage 8's at other rates. Every tensor is averaged, BatchNorm
// running statistics included (the engine folds them at load), except
// those named by a `take_from_last` prefix, which the last file gives (a
// head of another shape, refitted afterwards). The config, class names
// and metadata are the last file's. Pure function of its inputs.
#pragma once

#include <string>
#include <vector>

#include "common/status.h"
#include "pn4d/proto/model_file.pb.h"

namespace pn4d::train {

// `weights`: one per file, each > 0, summing to 1 (within 1e-6). Every
// file must hold the same tensors (by name and shape) as the last, but for
// those under `take_from_last`, and the same network (the config with the
// clip pooling set aside, which the take-from-last head decides).
Status AverageModelFiles(const std::vector<proto::ModelFile>& files,
                         const std::vector<double>& weights,
                         const std::vector<std::string>& take_from_last, proto::ModelFile* out);

}  // namespace pn4d::train
