// The model file: a serialized pn4d.proto.ModelFile (idl/model_file.proto).
// Reading checks everything a user can get wrong — a truncated or corrupt
// file, an unknown version, an invalid config, a missing or extra tensor, a
// wrong shape or byte count, a NaN/Inf weight — and says which tensor and
// what was expected. Functions are stateless and thread-safe.
#pragma once

#include <string>

#include "common/status.h"
#include "engine/model_config.h"
#include "engine/weights.h"
#include "pn4d/proto/model_file.pb.h"

namespace pn4d {

inline constexpr uint32_t kModelFileVersion = 1;
inline constexpr uint64_t kModelFileEndMarker = 0x50'4e'34'44'45'4e'44'31ull;  // "PN4DEND1"

// Reads and parses; checks the version and end marker (not the tensors).
Status ReadModelFile(const std::string& path, proto::ModelFile* file);
// The same checks on a file's bytes; `origin` names them in messages.
Status ParseModelFile(const std::string& bytes, const std::string& origin, proto::ModelFile* file);
// Sets version and end marker, then writes atomically (temp file + rename).
Status WriteModelFile(const std::string& path, proto::ModelFile file);

// Checks config, tensor names, shapes, sizes and values against
// ExpectedTensors(config), and fills `weights`.
Status ValidateModelFile(const proto::ModelFile& file, Weights* weights);

// Appends a float32 tensor to `file`.
void AddTensor(proto::ModelFile* file, const std::string& name, const std::vector<int64_t>& shape,
               const float* data);

}  // namespace pn4d
