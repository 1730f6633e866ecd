// The PointNet4D architecture as configuration: validation, derived sizes
// and presets. The tensors a config implies are engine/parameter_contract.h.
// All functions are pure and safe to call from any thread.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/status.h"
#include "pn4d/proto/model_file.pb.h"

namespace pn4d {

using ModelConfig = proto::ModelConfig;

// Checks every field; the message names the field and what was expected.
Status ValidateConfig(const ModelConfig& config);

// Reads a ModelConfig in protobuf text format (config/models/*.textproto),
// fills defaults for unset optional fields, and validates it.
Status LoadConfigText(const std::string& path, ModelConfig* config);
Status ParseConfigText(const std::string& text, const std::string& origin, ModelConfig* config);

// Fills zero-valued optional fields with their documented defaults.
void FillConfigDefaults(ModelConfig* config);

// Looks for config/models/<name>.textproto on the data search path
// (common/data_path.h), then takes `name` as a path to such a file.
Status LoadPreset(const std::string& name, ModelConfig* config);

int DInner(const ModelConfig& c);
int DtRank(const ModelConfig& c);
int AttnInner(const ModelConfig& c);            // heads * head_dim
bool ClipPoolsMax(const ModelConfig& c);        // heads.action_rec_pool is CLIP_POOL_MEAN_MAX
int ClipPoolDim(const ModelConfig& c);          // the clip head's input width (d or 2d)
int GlobalFeatureDim(const ModelConfig& c);     // width of the last SA MLP
bool HasFrameProjection(const ModelConfig& c);  // global feature width != d_model
// The heads the config holds (classes > 0), by their tensor names'
// stems: "action_seg", "action_rec", "sem_seg".
std::vector<std::string> HeadNames(const ModelConfig& c);
int FpOutDim(const ModelConfig& c);             // width of the last FP MLP (0 if none)
int SaOutDim(const ModelConfig& c, int level);  // width of SA level `level`'s MLP
int SaInDim(const ModelConfig& c, int level);   // input width of SA level `level`

// Multiply-accumulates x2 per frame for the online step (extract + temporal
// + heads) as the engine computes it, the figure benchmarks report as
// flops_per_frame.
double OnlineFlopsPerFrame(const ModelConfig& config);
double ExtractorFlopsPerFrame(const ModelConfig& config);
double TemporalFlopsPerFrame(const ModelConfig& config);

// A stable fingerprint of the architecture, used to refuse restoring a
// session snapshot into a model of another shape.
uint64_t ConfigFingerprint(const ModelConfig& config);

std::string ShapeString(const std::vector<int64_t>& shape);

}  // namespace pn4d
