// Loading and checking a pn4d-train run configuration (TrainConfig in
// idl/train_config.proto, protobuf text format) and deriving the model
// config it trains. Errors name the file, the line and the field.
// Pure functions: thread-safe.
#pragma once

#include <string>

#include "common/status.h"
#include "datasets/augment.h"
#include "engine/model_config.h"
#include "pn4d/proto/train_config.pb.h"

namespace pn4d::train {

using TrainConfig = proto::TrainConfig;

// Parses `text` (from `origin`, for messages), fills defaults and validates.
Status ParseTrainConfig(const std::string& text, const std::string& origin, TrainConfig* config);
Status LoadTrainConfig(const std::string& path, TrainConfig* config);

// Documented defaults for unset (zero) fields.
void FillTrainDefaults(TrainConfig* config);
// Range checks; the message names the field and the expected range.
Status ValidateTrainConfig(const TrainConfig& config);

// datasets/augment.h's options with the config's set fields applied.
datasets::AugmentOptions AugmentOptionsOf(const proto::AugmentConfig& augmentation);

// The model preset with the run's direction and layer order applied and the
// heads sized to the dataset's class counts (0 = keep the preset's).
Status ResolveModelConfig(const TrainConfig& config, int action_classes, int clip_classes,
                          int point_classes, ModelConfig* model);

}  // namespace pn4d::train
