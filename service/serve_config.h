// The daemon's configuration: reading config/serve.textproto (protobuf text
// format), filling documented defaults for fields left at zero, and
// validation whose messages name the offending field. Pure functions, safe
// from any thread.
#pragma once

#include <string>

#include "common/status.h"
#include "engine/model.h"
#include "pn4d/proto/serve_config.pb.h"

namespace pn4d::service {

// Parses `text` (from `origin`, for messages); does not fill defaults.
Status ParseServeConfig(const std::string& text, const std::string& origin,
                        proto::ServeConfig* config);
Status LoadServeConfig(const std::string& path, proto::ServeConfig* config);

// Zero-valued fields (and absent QoS messages) take their documented defaults.
void FillServeDefaults(proto::ServeConfig* config);

// Every field in range; the message names the field, its value and the range.
Status ValidateServeConfig(const proto::ServeConfig& config);

// How pn4d-serve loads its models: `precision` for both; for the online one
// (`online`), the label hysteresis of the file unless pipeline.label_filter
// is LABEL_FILTER_NONE.
LoadOptions ModelLoadOptions(const proto::ServeConfig& config, bool online);

}  // namespace pn4d::service
